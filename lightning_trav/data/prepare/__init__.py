"""The prepare pipeline: raw files -> one co-registered scene per stem, with its site."""
