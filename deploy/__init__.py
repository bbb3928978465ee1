"""The robot side (no torch): onboard planning, replanning, Nav2 maps and the ROS 2 node."""
