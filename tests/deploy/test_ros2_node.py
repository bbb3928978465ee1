"""The ROS 2 node against the real rclpy (Fast DDS over loopback, a domain id of this test run's own).

Skipped only where the ``ros`` extra is absent and LIGHTNING_TRAV_REQUIRE_ROS is unset; ``make test``
sets it, so there a missing rclpy fails instead of skipping.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rasterio.crs import CRS

try:
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import OccupancyGrid, Odometry
    from nav_msgs.msg import Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import NavSatFix, PointCloud2, PointField
    from std_msgs.msg import Empty
except ImportError:
    if os.environ.get("LIGHTNING_TRAV_REQUIRE_ROS"):
        raise
    pytest.skip("rclpy not installed (the `ros` extra; `make test` installs it)", allow_module_level=True)

from lightning_trav_deploy import ros2
from lightning_trav_deploy.nav2_map import cost_to_occupancy
from lightning_trav_deploy.ros2 import LATCHED, PlannerNode

from lightning_trav import InputError
from lightning_trav.geo.crs import to_wgs84
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.runtime.costmap_io import write_costmaps

ROOT = Path(__file__).resolve().parents[2]
# 1..100, from the pid: parallel runs (other checkouts, CI) rarely share a domain; discovery stays on loopback.
DOMAIN_ID = 1 + os.getpid() % 100
TIMEOUT_S = 20.0
GRID = SceneGrid(CRS.from_epsg(32610), 500_000.0, 4_200_120.0, 1.0, 120, 120)
NODE = "/lightning_trav_planner"


def route_cost() -> np.ndarray:
    """Uniform cost 0.3 with a lethal wall (rows 0-39 free of it) north of the straight route."""
    c = np.full(GRID.shape, 0.3)
    c[20:40, 40:80] = 1.0
    return c


class Probe(Node):
    """The test's side of the wire: publishers of commands, subscribers of the node's outputs."""

    def __init__(self, context: rclpy.context.Context) -> None:
        super().__init__("probe", context=context)
        self.paths: list[PathMsg] = []
        self.alternatives: list[PathMsg] = []
        self.maps: list[OccupancyGrid] = []
        self.create_subscription(PathMsg, f"{NODE}/path", self.paths.append, LATCHED)
        self.create_subscription(PathMsg, f"{NODE}/alternatives/path_1", self.alternatives.append, LATCHED)
        self.create_subscription(OccupancyGrid, "/map", self.maps.append, LATCHED)
        self.goal = self.create_publisher(PoseStamped, f"{NODE}/goal", 10)
        self.pose = self.create_publisher(PoseStamped, f"{NODE}/pose", 10)
        self.fix = self.create_publisher(NavSatFix, f"{NODE}/goal_fix", 10)
        self.odom = self.create_publisher(Odometry, "/odom", 10)
        self.obstacles = self.create_publisher(PointCloud2, f"{NODE}/obstacles", 10)


def pose_msg(x: float, y: float, frame: str = "map") -> PoseStamped:
    m = PoseStamped()
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y = float(x), float(y)
    m.pose.orientation.w = 1.0
    return m


def cloud_msg(points: list[tuple[float, float, float]] | np.ndarray) -> PointCloud2:
    """x, y, radius as FLOAT32 fields (x, y only for an (N, 2) array)."""
    pts = np.asarray(points, np.float32)
    names = ("x", "y", "radius")[:pts.shape[1]]
    m = PointCloud2()
    m.header.frame_id = "map"
    m.height, m.width = 1, len(pts)
    m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate(names)]
    m.point_step, m.row_step, m.is_dense = 4 * len(names), 4 * len(names) * len(pts), True
    m.data = pts.tobytes()
    return m


def xy_of(path: PathMsg) -> np.ndarray:
    return np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])


@pytest.fixture(scope="module")
def context():
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture()
def wire(context):
    """(node, probe, spin_until) with the node on the synthetic costmap, waypoints 1 m apart."""
    node = PlannerNode(route_cost(), GRID, context=context,
                       parameter_overrides=[Parameter("spacing", value=1.0), Parameter("k", value=2)])
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    ex.add_node(probe)

    def spin_until(done: Callable[[], bool], what: str) -> None:
        end = time.monotonic() + TIMEOUT_S
        while not done():
            if time.monotonic() >= end:  # a bounded wait, not a timing target
                pytest.fail(f"timed out waiting for {what}")
            ex.spin_once(timeout_sec=0.05)

    for pub in (probe.goal, probe.pose, probe.fix, probe.obstacles, probe.odom):
        spin_until(lambda p=pub: p.get_subscription_count() > 0, f"{pub.topic_name} to match")
    yield node, probe, spin_until
    ex.shutdown()
    probe.destroy_node()
    node.destroy_node()


def send(probe: Probe, spin_until: Callable, pub, msg, n_paths: int | None = None) -> PathMsg:
    """Publish ``msg`` and wait for the next Path."""
    want = len(probe.paths) + 1 if n_paths is None else n_paths
    pub.publish(msg)
    spin_until(lambda: len(probe.paths) >= want, f"a Path after {pub.topic_name}")
    return probe.paths[-1]


def test_goal_in_path_out_and_an_obstacle_moves_it(wire) -> None:
    node, probe, spin_until = wire
    probe.pose.publish(pose_msg(10.5, 60.5))
    spin_until(lambda: node.planner.pose is not None, "the pose")  # topics are not ordered among each other
    path = send(probe, spin_until, probe.goal, pose_msg(110.5, 60.5))
    xy = xy_of(path)
    assert path.header.frame_id == "map"
    assert np.allclose(xy[0], [10.5, 60.5]) and np.allclose(xy[-1], [110.5, 60.5])
    assert np.allclose(xy[:, 1], 60.5)  # uniform cost: the straight row
    yaw = [2 * np.arctan2(p.pose.orientation.z, p.pose.orientation.w) for p in path.poses]
    assert np.allclose(yaw, 0.0, atol=1e-9)  # heading east, along the route
    spin_until(lambda: len(probe.alternatives) >= 1, "the alternative")
    assert len(probe.alternatives[-1].poses) > 0
    # an obstacle of radius 8 m on the route: the next Path goes round it
    path2 = send(probe, spin_until, probe.obstacles, cloud_msg([(60.5, 60.5, 8.0)]))
    xy2 = xy_of(path2)
    assert np.hypot(xy2[:, 0] - 60.5, xy2[:, 1] - 60.5).min() > 8.0
    assert np.allclose(xy2[-1], [110.5, 60.5]) and len(xy2) > len(xy)
    # and the published map now holds the obstacle as occupied
    # (the map topic is latched with depth 1: a subscription matched late sees only the newest map,
    # so wait for a map that holds the obstacle rather than counting maps)
    def occupancy() -> np.ndarray:
        return np.frombuffer(bytes(probe.maps[-1].data), np.int8).reshape(GRID.shape)[::-1]

    spin_until(lambda: bool(probe.maps) and occupancy()[59, 60] == 100, "the updated map")
    occ = occupancy()
    assert occ[59, 60] == 100 and occ[59, 10] == cost_to_occupancy(np.array([0.3]))[0]


def test_a_burst_of_goals_is_planned_once_for_the_newest(wire) -> None:
    node, probe, spin_until = wire
    published: list[PathMsg] = []  # every Path the node publishes (the wire keeps only the newest)
    publish = node.path_pub.publish
    node.path_pub.publish = lambda m: (published.append(m), publish(m))
    planned_for: list[tuple[int, int]] = []
    gate, plan = threading.Event(), node.planner.plan

    def held_plan():
        planned_for.append(node.planner.goal)
        if len(planned_for) == 1:
            gate.wait(TIMEOUT_S)  # the first plan runs long: the burst arrives meanwhile
        return plan()

    node.planner.plan = held_plan
    probe.pose.publish(pose_msg(10.5, 60.5))
    spin_until(lambda: node.planner.pose is not None, "the pose")
    goals = [(20.5 + 5 * i, 60.5) for i in range(20)]
    cells = [node.planner.to_cell(*node.frame.to_utm(x, y)) for x, y in goals]
    probe.goal.publish(pose_msg(*goals[0]))
    spin_until(lambda: len(planned_for) == 1, "the first goal's plan to start")
    for g in goals[1:]:
        probe.goal.publish(pose_msg(*g))
    # the node takes in every goal while its planner is busy
    spin_until(lambda: getattr(node, "latest_goal", None) == cells[-1], "the node to receive the whole burst")
    gate.set()
    spin_until(lambda: bool(probe.paths) and np.allclose(xy_of(probe.paths[-1])[-1], goals[-1]), "the newest Path")
    assert planned_for == [cells[0], cells[-1]]  # the 18 goals between were never planned
    # the first goal's plan finished after the newer goals came: dropped, never published
    assert len(published) == 1 and np.allclose(xy_of(published[0])[-1], goals[-1])


def test_an_obstacle_publishes_the_path_first_and_patches_only_its_cells_in_the_map(wire, monkeypatch) -> None:
    node, probe, spin_until = wire
    probe.pose.publish(pose_msg(10.5, 60.5))
    spin_until(lambda: node.planner.pose is not None, "the pose")
    send(probe, spin_until, probe.goal, pose_msg(110.5, 60.5))
    order: list[str] = []
    routes, maps = node.publish_routes, node.publish_map
    monkeypatch.setattr(node, "publish_routes", lambda r: (order.append("path"), routes(r)))
    monkeypatch.setattr(node, "publish_map", lambda *a: (order.append("map"), maps(*a)))
    coded: list[int] = []  # cells coded to occupancy per call
    whole = ros2.cost_to_occupancy
    monkeypatch.setattr(ros2, "cost_to_occupancy", lambda c, **k: (coded.append(np.size(c)), whole(c, **k))[1])
    send(probe, spin_until, probe.obstacles, cloud_msg([(60.5, 60.5, 8.0), (30.5, 20.5, 3.0)]))
    spin_until(lambda: order == ["path", "map"], "the map after the Path")
    assert 0 < sum(coded) < GRID.shape[0] * GRID.shape[1] // 10  # the disks' cells, not the grid
    # the patched message is the map a whole rebuild gives
    spin_until(lambda: bool(probe.maps) and bytes(probe.maps[-1].data) == bytes(node._map_msg.data), "the new map")
    full = whole(node.planner.cost, lethal=node.planner.lethal)[::-1]
    assert np.array_equal(np.frombuffer(bytes(probe.maps[-1].data), np.int8).reshape(GRID.shape), full)
    assert (full[::-1] == 100).sum() > (whole(node.planner.base, lethal=node.planner.lethal) == 100).sum()
    # clearing rebuilds the whole map: back to the network's costmap
    clear = probe.create_publisher(Empty, f"{NODE}/clear_obstacles", 10)
    spin_until(lambda: clear.get_subscription_count() > 0, "clear_obstacles to match")
    clear.publish(Empty())
    base = whole(node.planner.base, lethal=node.planner.lethal)[::-1]
    spin_until(lambda: bool(probe.maps) and np.array_equal(
        np.frombuffer(bytes(probe.maps[-1].data), np.int8).reshape(GRID.shape), base), "the cleared map")


def test_a_million_point_cloud_is_burnt_in_and_the_next_goal_answered(wire) -> None:
    node, probe, spin_until = wire
    rng = np.random.default_rng(0)
    block = np.column_stack([rng.uniform(55.0, 65.0, 1_000_000), rng.uniform(45.0, 75.0, 1_000_000)])
    probe.pose.publish(pose_msg(10.5, 60.5))
    spin_until(lambda: node.planner.pose is not None, "the pose")
    probe.obstacles.publish(cloud_msg(block))  # x, y only: the obstacle_radius parameter (1 m) each
    probe.goal.publish(pose_msg(110.5, 60.5))  # right behind it, across the block

    def around(path: PathMsg) -> bool:
        xy = xy_of(path)
        inside = (xy[:, 0] > 54.0) & (xy[:, 0] < 66.0) & (xy[:, 1] > 44.0) & (xy[:, 1] < 76.0)  # burnt cells
        return len(xy) > 0 and np.allclose(xy[-1], [110.5, 60.5]) and not inside.any()

    spin_until(lambda: bool(probe.paths) and around(probe.paths[-1]), "a Path to the goal around the cloud")
    # every point's cell and its 8 neighbours (a 1 m disk on 1 m cells reaches the diagonal ones), nothing else
    e, n = node.frame.to_utm(block[:, 0].astype(np.float32), block[:, 1].astype(np.float32))
    hit = np.zeros(GRID.shape, bool)
    hit[GRID.world_to_cell(e, n)] = True
    hit = np.pad(hit, 1)
    hit = np.any([np.roll(hit, (dr, dc), (0, 1)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)], axis=0)[1:-1, 1:-1]
    assert np.array_equal(node.planner.cost, np.where(hit, 1.0, route_cost()))
    assert node.planner.obstacles == [{"points": 1_000_000, "cells": node.planner.obstacles[0]["cells"],
                                       "cost": 1.0}]


def test_navsatfix_goal_gives_the_same_route_as_the_map_goal(wire) -> None:
    node, probe, spin_until = wire
    odom = Odometry()  # the robot's pose from odometry in the map frame
    odom.header.frame_id = "map"
    odom.pose.pose.position.x, odom.pose.pose.position.y = 5.5, 5.5
    probe.odom.publish(odom)
    gx, gy = 100.5, 110.5
    by_map = xy_of(send(probe, spin_until, probe.goal, pose_msg(gx, gy)))
    probe.goal.publish(pose_msg(10.5, 10.5))  # somewhere else first, so the fix must move it back
    spin_until(lambda: len(probe.paths) >= 2, "the intermediate Path")
    e, n = node.frame.to_utm(gx, gy)
    lon, lat = to_wgs84(GRID.crs, np.array([e]), np.array([n]))
    fix = NavSatFix()
    fix.header.frame_id = "gps"
    fix.latitude, fix.longitude = float(lat[0]), float(lon[0])
    by_fix = xy_of(send(probe, spin_until, probe.fix, fix))
    assert by_fix.shape == by_map.shape and np.allclose(by_fix, by_map, atol=1e-6)


def test_bad_messages_are_dropped(wire) -> None:
    node, probe, spin_until = wire
    probe.pose.publish(pose_msg(10.5, 60.5))
    probe.goal.publish(pose_msg(50.0, 50.0, frame="odom"))  # wrong frame
    probe.goal.publish(pose_msg(5000.0, 60.5))  # off the map
    bad = cloud_msg([(60.5, 60.5, 8.0)])
    bad.data = bad.data[:5]  # truncated
    probe.obstacles.publish(bad)
    fix = NavSatFix()
    fix.latitude = float("nan")
    probe.fix.publish(fix)
    path = send(probe, spin_until, probe.goal, pose_msg(110.5, 60.5))
    assert len(probe.paths) == 1 and np.allclose(xy_of(path)[-1], [110.5, 60.5])
    assert not node.planner.obstacles


def test_cli_node_publishes_map_and_routes(context, tmp_path) -> None:
    cost = route_cost()
    cost[0:5, 0:5] = np.nan
    f, _ = write_costmaps(tmp_path, cost.astype(np.float32), GRID)
    # this checkout first, then the caller's path (where lightning_trav_deploy may be linked to this deploy/)
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "lightning_trav_deploy.ros2",
            "--costmap", str(f), "--ros-args", "-p", "k:=2", "-p", "spacing:=5",
           "-p", "map_origin_easting:=500010.0", "-p", "map_origin_northing:=4200000.0"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Probe(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(probe)
    try:
        end = time.monotonic() + 180.0  # a cold start compiles the planner (minutes on a loaded 2-core box)

        def spin_until(done: Callable[[], bool], what: str) -> None:
            while not done():
                assert proc.poll() is None, f"node exited: {proc.communicate()[0]}"
                if time.monotonic() >= end:  # a bounded wait, not a timing target
                    pytest.fail(f"timed out waiting for {what}")
                ex.spin_once(timeout_sec=0.05)

        spin_until(lambda: bool(probe.maps), "the latched map")
        m = probe.maps[-1]
        assert (m.info.width, m.info.height, m.info.resolution) == (120, 120, 1.0)
        assert (m.info.origin.position.x, m.info.origin.position.y) == (-10.0, 0.0)
        occ = np.frombuffer(bytes(m.data), np.int8).reshape(GRID.shape)[::-1]
        assert np.array_equal(occ, cost_to_occupancy(cost.astype(np.float32).astype(np.float64)))
        spin_until(lambda: probe.goal.get_subscription_count() > 0 and probe.pose.get_subscription_count() > 0,
                   "the node's subscriptions")
        probe.goal.publish(pose_msg(0.0, 0.0, frame="utm"))  # dropped: wrong frame
        probe.pose.publish(pose_msg(0.5, 60.5))  # map frame x = easting - 500010 -> cell column 10
        probe.goal.publish(pose_msg(90.5, 60.5))
        spin_until(lambda: bool(probe.paths) and bool(probe.alternatives), "the routes")
        xy = xy_of(probe.paths[-1])
        assert np.allclose(xy[0], [0.5, 60.5]) and np.allclose(xy[-1], [90.5, 60.5])
        assert len(probe.alternatives[-1].poses) > 0
    finally:
        ex.shutdown()
        probe.destroy_node()
        proc.send_signal(signal.SIGINT)
        try:
            log = proc.communicate(timeout=15)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            log = proc.communicate()[0]
    assert "dropped goal message" in log and "frame 'utm'" in log and proc.returncode == 0, log


NO_TORCH = (
    "import runpy, sys; sys.modules['torch'] = None; sys.modules['lightning'] = None; "
    "sys.argv[0] = 'lightning_trav_deploy.ros2'; runpy.run_module('lightning_trav_deploy.ros2', run_name='__main__')"
)


def test_cli_bad_input_is_an_error_without_torch(tmp_path) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "ROS_DOMAIN_ID": str(DOMAIN_ID)}
    r = subprocess.run([sys.executable, "-c", NO_TORCH, "--costmap", str(tmp_path / "none.tif")],
                       capture_output=True, text=True, timeout=180, check=False, env=env)
    assert r.returncode == 2 and r.stderr.strip().startswith("error:") and "none.tif" in r.stderr, r.stderr[-2000:]


def test_bad_parameters_are_an_input_error(context) -> None:
    for name, value in (("spacing", "far"), ("k", 0), ("lethal", -1.0), ("mode", "fast"), ("obstacle_cost", -0.5),
                        ("obstacle_radius", 0.0)):
        with pytest.raises(InputError, match="parameters"):
            PlannerNode(route_cost(), GRID, context=context, parameter_overrides=[Parameter(name, value=value)])
