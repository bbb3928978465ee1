"""Feeding training: scenes -> torch datasets, windows, splits, heat maps, feature caches."""
