"""The robot's side, without torch: onboard inference and planning, replanning, Nav2 map, ROS 2 node.

Installed as ``lightning_trav_deploy`` (the ``deploy`` extra); it uses ``lightning_trav``'s torch-free
layers and nothing in ``lightning_trav`` uses it. Commands: ``lightning-trav onboard``, ``replan``, ``ros2``.
"""
