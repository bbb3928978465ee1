"""The ground model from the LiDAR points: ground filter, terrain, vegetation and water evidence."""
