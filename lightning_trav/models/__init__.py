"""Networks: imagery encoders (DINOv3 loader, small CNN), FPN, LiDAR CNN, FiLM fusion, goal encoder, heads, TravNet."""
