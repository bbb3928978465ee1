"""The ROS 2 node's nav_msgs/Path poses never cross a blocked cell (its ``route_path`` on the L-shaped map)."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

try:
    from builtin_interfaces.msg import Time
except ImportError:
    if os.environ.get("LIGHTNING_TRAV_REQUIRE_ROS"):
        raise
    pytest.skip("rclpy not installed (the `ros` extra; `make test` installs it)", allow_module_level=True)

from lightning_trav_deploy.nav2_map import map_frame_for
from lightning_trav_deploy.replanner import Replanner
from lightning_trav_deploy.ros2 import PlannerNode

from tests.deploy.test_waypoints_safety import GOAL, GRID, START, crossings, l_costmap, to_rowcol


def test_route_path_poses_never_cross_a_blocked_cell() -> None:
    cost = l_costmap()
    rp = Replanner(cost, GRID, k=3, spacing_m=10.0)
    rp.set_pose_cell(START)
    rp.set_goal_cell(GOAL)
    frame = map_frame_for(GRID)
    # route_path needs only the node's frame and clock: no rclpy context for a pure message build
    node = SimpleNamespace(frame_id="map", frame=frame,
                           get_clock=lambda: SimpleNamespace(now=lambda: SimpleNamespace(to_msg=Time)))
    for r in rp.plan():
        path = PlannerNode.route_path(node, r)
        x = np.array([p.pose.position.x for p in path.poses]) + frame.origin_e
        y = np.array([p.pose.position.y for p in path.poses]) + frame.origin_n
        assert len(path.poses) == len(r.waypoints)
        assert crossings(to_rowcol(GRID, x, y), ~(cost < 1.0)) == [], r.rank
