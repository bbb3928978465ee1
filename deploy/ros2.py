"""ROS 2 node: the learned costmap as an OccupancyGrid and K routes as nav_msgs/Path.

Routes are replanned on goals, poses and obstacle messages (no torch; needs the ``ros`` extra:
rclpy, ROS 2 Jazzy). Callbacks only record the newest state (``deploy.plan_inbox``); one planner
thread burns obstacles in and plans on the newest pose, goal and obstacles, so a long plan or a
million-point cloud never stalls the intake, a burst of goals is planned once (for the newest),
and no Path planned for a superseded goal is published.

``lightning-trav ros2 --model model.onnx --scene SCENES/<id> [--ros-args -p k:=4 ...]`` runs the
network once over the scene (as ``deploy.onboard``); ``--costmap OUT/costmap.tif`` starts from a
costmap ``deploy.onboard`` wrote. Every position is in the ``map`` frame of ``deploy.nav2_map``
(UTM shifted by ``map_origin_easting``/``map_origin_northing``, default the costmap's lower-left
corner, as in ``map.yaml``); NavSatFix goals are converted from WGS84. Topics and parameters: see
``deploy/README.md``. A bad message is logged and dropped; the node keeps running.
"""

from __future__ import annotations

import argparse
import array
import functools
import math
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import Point, PoseStamped
from lightning_trav_deploy.nav2_map import MapFrame, cost_to_occupancy, map_frame_for, nav2_origin
from lightning_trav_deploy.plan_inbox import PlanInbox, Snapshot
from lightning_trav_deploy.replanner import DEFAULT_SPACING_M, Replanner, Route
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import NavSatFix, NavSatStatus, PointCloud2, PointField
from std_msgs.msg import ColorRGBA, Empty
from visualization_msgs.msg import Marker, MarkerArray

from lightning_trav import InputError
from lightning_trav.cli.parsers import command_parser
from lightning_trav.cli_errors import run_cli
from lightning_trav.geo.grid import SceneGrid
from lightning_trav.planning import DEFAULTS, MODES
from lightning_trav.runtime.constraints import add_constraint_args

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
COMMANDS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SHUTDOWN_WAIT_S = 60.0  # destroy_node waits this long for a plan in progress (a 4096^2 plan takes ~30 s CPU)
PARAMETERS: dict[str, Any] = {  # name -> default; read once at start-up
    "frame_id": "map",
    "k": DEFAULTS.k,
    "mode": DEFAULTS.mode,
    "spacing": DEFAULT_SPACING_M,  # waypoint spacing along each Path (m)
    "lethal": DEFAULTS.lethal,  # cost at or above which a cell is impassable (and 100 in the OccupancyGrid)
    # planner length term per cell; NaN = the calibrated one of the model (or costmap), else the planner default
    "length_weight": float("nan"),
    "obstacle_cost": float("nan"),  # cost burnt in for obstacles; NaN = lethal
    "obstacle_radius": 1.0,  # (m) for PointCloud2 points without a 'radius' field
    "snap_radius": DEFAULTS.snap_radius_m,  # (m) max snap of pose/goal off lethal cells
    "replan_distance": 1.0,  # (m) a new pose replans once the robot moved this far from the last plan's pose
    "map_origin_easting": float("nan"),  # UTM origin of the map frame; NaN = costmap's lower-left corner
    "map_origin_northing": float("nan"),
}


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def headings(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Yaw of each waypoint toward the next (the last keeps the final segment's)."""
    if len(x) < 2:
        return np.zeros(len(x))
    yaw = np.arctan2(np.diff(y), np.diff(x))
    return np.append(yaw, yaw[-1])


def cloud_points(msg: PointCloud2) -> tuple[np.ndarray, np.ndarray | None]:
    """(N, 2) x/y of a PointCloud2 and its per-point ``radius`` field (None when absent)."""
    kinds = {PointField.FLOAT32: "f4", PointField.FLOAT64: "f8"}
    fields = {f.name: f for f in msg.fields}
    if "x" not in fields or "y" not in fields:
        raise InputError("PointCloud2: needs float fields 'x' and 'y'")
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    if step <= 0 or len(msg.data) < n * step:
        raise InputError(f"PointCloud2: {len(msg.data)} data bytes for {n} points of {step} bytes")
    raw = np.frombuffer(bytes(msg.data), np.uint8, count=n * step).reshape(n, step)

    def column(name: str) -> np.ndarray:
        f = fields[name]
        if f.datatype not in kinds:
            raise InputError(f"PointCloud2: field '{name}' must be FLOAT32 or FLOAT64, got datatype {f.datatype}")
        size = int(kinds[f.datatype][1])
        dt = np.dtype(kinds[f.datatype]).newbyteorder(">" if msg.is_bigendian else "<")
        if f.offset + size > step:
            raise InputError(f"PointCloud2: field '{name}' lies outside the {step}-byte point")
        return raw[:, f.offset:f.offset + size].copy().view(dt).ravel().astype(np.float64)

    xy = np.stack([column("x"), column("y")], axis=1)
    return xy, (column("radius") if "radius" in fields else None)


def dropping_bad_messages(topic: str) -> Callable:
    """Decorate a subscription callback: a message that fails is logged and dropped, never fatal."""

    def wrap(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def run(self: PlannerNode, msg: Any) -> None:
            try:
                fn(self, msg)
            except InputError as exc:
                self.get_logger().warning(f"dropped {topic} message: {exc}")
            except Exception as exc:  # noqa: BLE001 - a malformed message must never stop the robot's planner
                self.get_logger().error(f"dropped {topic} message: {type(exc).__name__}: {exc}")

        return run

    return wrap


class PlannerNode(Node):
    """Publishes the costmap (``map``) and routes (``~/path``, ``~/alternatives/path_<i>``, ``~/routes``)."""

    def __init__(self, cost: np.ndarray, grid: SceneGrid, *, unknown: np.ndarray | None = None,
                 name: str = "lightning_trav_planner", length_weight: float = DEFAULTS.length_weight,
                 **node_kw: Any) -> None:
        """``length_weight``: the one the costmap's calibration asks for (the ROS parameter overrides it)."""
        super().__init__(name, **node_kw)
        try:
            p = {k: self._parameter(k, v) for k, v in PARAMETERS.items()}
            if p["k"] < 1 or not p["spacing"] > 0 or not p["lethal"] > 0 or p["mode"] not in MODES:
                raise InputError(f"parameters: need k >= 1, spacing > 0, lethal > 0, mode in {MODES} "
                                 f"(got {p['k']}, {p['spacing']}, {p['lethal']}, {p['mode']!r})")
            if math.isfinite(p["length_weight"]):
                length_weight = float(p["length_weight"])
            if not (math.isfinite(length_weight) and length_weight >= 0):
                raise InputError(f"parameters: need length_weight >= 0 (got {length_weight})")
            if p["obstacle_cost"] < 0 or not p["obstacle_radius"] > 0:  # checked once, not per cloud
                raise InputError(f"parameters: need obstacle_cost >= 0 (or NaN) and obstacle_radius > 0 "
                                 f"(got {p['obstacle_cost']}, {p['obstacle_radius']})")
            origin = None
            if math.isfinite(p["map_origin_easting"]) or math.isfinite(p["map_origin_northing"]):
                origin = (p["map_origin_easting"], p["map_origin_northing"])
            self.frame: MapFrame = map_frame_for(grid, origin)
        except InputError:
            self.destroy_node()
            raise
        self.frame_id = p["frame_id"]
        self.planner = Replanner(cost, grid, utm_crs=self.frame.utm_crs, k=int(p["k"]), mode=str(p["mode"]),
                                 lethal=float(p["lethal"]), spacing_m=float(p["spacing"]),
                                 snap_radius_m=float(p["snap_radius"]), length_weight=length_weight)
        try:  # before any publisher or subscription: discovery then matches a node that is ready
            self.get_logger().info(f"planner warmed up in {self.planner.warm_up():.2f} s")
        except Exception as exc:  # noqa: BLE001 - a failed warm-up only leaves the first plan slower
            self.get_logger().warning(f"planner warm-up failed ({type(exc).__name__}: {exc}); the first plan loads it")
        self.unknown = None if unknown is None else np.asarray(unknown, bool)
        self.obstacle_cost = None if math.isnan(p["obstacle_cost"]) else float(p["obstacle_cost"])
        self.obstacle_radius = float(p["obstacle_radius"])
        self.replan_distance = float(p["replan_distance"])
        self.inbox = PlanInbox(self.replan_distance)
        # Only this thread touches self.planner once the node is up; callbacks go through the inbox.
        self._planner_thread = threading.Thread(target=self._plan_loop, name=f"{name}_planner", daemon=True)

        self.map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED)
        self._map_msg: OccupancyGrid | None = None  # the last map published, patched in place (publish_map)
        self._occ: np.ndarray | None = None
        self.path_pub = self.create_publisher(Path, "~/path", LATCHED)
        self.alt_pubs = [
            self.create_publisher(Path, f"~/alternatives/path_{i}", LATCHED) for i in range(1, self.planner.k)
        ]
        self.markers_pub = self.create_publisher(MarkerArray, "~/routes", LATCHED)
        self.create_subscription(PoseStamped, "~/goal", self.on_goal, COMMANDS)
        self.create_subscription(NavSatFix, "~/goal_fix", self.on_goal_fix, COMMANDS)
        self.create_subscription(Odometry, "odom", self.on_odom, qos_profile_sensor_data)
        self.create_subscription(PoseStamped, "~/pose", self.on_pose, qos_profile_sensor_data)
        self.create_subscription(PointCloud2, "~/obstacles", self.on_obstacles, COMMANDS)
        self.create_subscription(Empty, "~/clear_obstacles", self.on_clear, COMMANDS)
        self.publish_map()
        self._planner_thread.start()
        h, w = grid.shape
        self.get_logger().info(
            f"costmap {w}x{h} cells at {self.planner.res_m:.2f} m in frame '{self.frame_id}' = "
            f"UTM EPSG:{self.frame.epsg} - ({self.frame.origin_e!r}, {self.frame.origin_n!r}); "
            f"k={self.planner.k}, spacing {self.planner.spacing_m} m"
        )

    def _parameter(self, name: str, default: Any) -> Any:
        """A start-up parameter cast to its default's type (``-p spacing:=2`` is fine for a float)."""
        value = self.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
        try:
            if isinstance(default, float) and isinstance(value, str):
                raise TypeError(value)
            return type(default)(value)
        except (TypeError, ValueError):
            raise InputError(f"parameters: '{name}' must be a {type(default).__name__}, got {value!r}") from None

    # -- frames ----------------------------------------------------------------------------
    def _check_frame(self, frame_id: str, what: str) -> None:
        if frame_id not in ("", self.frame_id):
            raise InputError(f"{what}: frame '{frame_id}' is not '{self.frame_id}' (this node does no TF lookups)")

    def _utm(self, x: float, y: float, what: str) -> tuple[float, float]:
        if not (math.isfinite(x) and math.isfinite(y)):
            raise InputError(f"{what}: non-finite position ({x}, {y})")
        e, n = self.frame.to_utm(x, y)
        return float(e), float(n)

    @property
    def latest_goal(self) -> tuple[int, int] | None:
        """Cell of the newest goal received (planned or not yet)."""
        return self.inbox.goal

    # -- callbacks: record and return; the planner thread does the work ------------------------
    @dropping_bad_messages("goal")
    def on_goal(self, msg: PoseStamped) -> None:
        """A goal in the map frame."""
        self._check_frame(msg.header.frame_id, "goal")
        cell = self.planner.to_cell(*self._utm(msg.pose.position.x, msg.pose.position.y, "goal"), what="goal")
        self.inbox.put_goal(cell, "goal")

    @dropping_bad_messages("goal_fix")
    def on_goal_fix(self, msg: NavSatFix) -> None:
        """A goal as WGS84 latitude/longitude."""
        if msg.status.status == NavSatStatus.STATUS_NO_FIX:  # unset (STATUS_UNKNOWN) is fine for a goal
            raise InputError("goal_fix: status says no fix")
        if not (math.isfinite(msg.latitude) and math.isfinite(msg.longitude)) or abs(msg.latitude) > 90:
            raise InputError(f"goal_fix: invalid latitude/longitude ({msg.latitude}, {msg.longitude})")
        self.inbox.put_goal(self.planner.to_cell(msg.longitude, msg.latitude, lonlat=True, what="goal"), "goal_fix")

    @dropping_bad_messages("odom")
    def on_odom(self, msg: Odometry) -> None:
        """Robot pose from odometry whose frame is the map frame."""
        self._check_frame(msg.header.frame_id, "odom")
        self._set_pose(msg.pose.pose.position.x, msg.pose.pose.position.y, "odom")

    @dropping_bad_messages("pose")
    def on_pose(self, msg: PoseStamped) -> None:
        """Robot pose in the map frame."""
        self._check_frame(msg.header.frame_id, "pose")
        self._set_pose(msg.pose.position.x, msg.pose.position.y, "pose")

    def _set_pose(self, x: float, y: float, what: str) -> None:
        cell = self.planner.to_cell(*self._utm(x, y, what), what="pose")
        self.inbox.put_pose(cell, (x, y), what)

    @dropping_bad_messages("obstacles")
    def on_obstacles(self, msg: PointCloud2) -> None:
        """Obstacle points (``radius`` field, else the ``obstacle_radius`` parameter), burnt in before the next plan."""
        self._check_frame(msg.header.frame_id, "obstacles")
        xy, radius = cloud_points(msg)
        e, n = self.frame.to_utm(xy[:, 0], xy[:, 1])
        self.inbox.put_cloud(e, n, np.full(len(xy), self.obstacle_radius) if radius is None else radius)

    @dropping_bad_messages("clear_obstacles")
    def on_clear(self, _msg: Empty) -> None:
        """Back to the network's costmap."""
        self.inbox.put_clear()

    # -- the planner thread -----------------------------------------------------------------
    def _plan_loop(self) -> None:
        """Plan on the newest state until the node is destroyed; a failing pass is logged, never fatal."""
        while (snap := self.inbox.take()) is not None:
            try:
                self._plan_pass(snap)
            except Exception as exc:  # noqa: BLE001 - the planner must outlive one bad pass
                self.get_logger().error(f"{'+'.join(snap.reasons)}: planning failed: {type(exc).__name__}: {exc}")

    def _plan_pass(self, snap: Snapshot) -> None:
        """Apply a snapshot to the planner (clear, burn in, pose, goal), replan, then publish the map if it changed.

        The map goes out after the routes: the Path an obstacle asks for does not wait behind a
        whole-grid message. Obstacles alone patch the kept map message on the cells they cover.
        """
        reason = "+".join(snap.reasons)
        patch: list[tuple[np.ndarray, np.ndarray]] = []
        if snap.cleared:
            self.planner.clear_obstacles()
        if snap.clouds:
            e, n, r = (np.concatenate(a) for a in zip(*snap.clouds))
            burn = self.planner.add_obstacles(e, n, r, cost=self.obstacle_cost)
            if burn.skipped:
                self.get_logger().warning(
                    f"obstacles: skipped {burn.skipped} of {len(e)} points (off the map or bad radius)")
            if burn.burnt > 0:
                patch.append((burn.rows, burn.cols))
            elif not snap.cleared and snap.reasons == ("obstacles",):
                return  # nothing burnt and nothing else new: the current routes stand
        try:
            if snap.pose is not None:
                self.planner.set_pose_cell(snap.pose)
            if snap.goal is not None:
                self.planner.set_goal_cell(snap.goal)
            self.replan(reason, snap)
        finally:  # a failed plan still leaves the map as the planner sees it
            if snap.cleared:
                self._map_msg = None  # rebuilt whole (the obstacles' cells are not recorded)
            if snap.cleared or patch:
                self.publish_map(patch)

    def replan(self, reason: str, snap: Snapshot) -> list[Route] | None:
        """Plan once pose and goal are known and publish every route unless a newer goal came meanwhile.

        None before pose and goal are known, when unreachable, or when the plan was dropped as stale.
        """
        if self.planner.pose is None or self.planner.goal is None:
            self.get_logger().info(f"{reason}: waiting for a {'pose' if self.planner.pose is None else 'goal'}")
            return None
        t0 = time.perf_counter()
        try:
            routes = self.planner.plan()
        except InputError as exc:
            if self.inbox.publish_if_current(snap, lambda: self.publish_routes([]), planned=False):
                self.get_logger().warning(f"{reason}: no route ({exc}); publishing an empty path")
            return None
        dt = time.perf_counter() - t0
        if not self.inbox.publish_if_current(snap, lambda: self.publish_routes(routes), planned=True):
            self.get_logger().info(f"{reason}: dropped a plan of {dt:.3f} s for a superseded goal")
            return None
        best = routes[0]
        self.get_logger().info(f"{reason}: {len(routes)} routes in {dt:.3f} s; best {best.length_m:.1f} m, "
                               f"mean cost {best.mean_cost:.3f}, {len(best.waypoints)} poses")
        return routes

    def route_path(self, route: Route | None) -> Path:
        """A route as a Path in the map frame, each pose heading to the next."""
        msg = Path()
        msg.header.frame_id = self.frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        if route is None:
            return msg
        x, y = self.frame.to_map(route.waypoints.easting, route.waypoints.northing)
        for xi, yi, yaw in zip(x.tolist(), y.tolist(), headings(x, y).tolist()):
            ps = PoseStamped()
            ps.header = msg.header
            ps.pose.position.x, ps.pose.position.y = xi, yi
            q = ps.pose.orientation
            q.x, q.y, q.z, q.w = yaw_quaternion(yaw)
            msg.poses.append(ps)
        return msg

    def publish_routes(self, routes: list[Route]) -> None:
        """The best route on ``~/path``, the others on ``~/alternatives/path_<i>`` and all as markers."""
        paths = [self.route_path(r) for r in routes]
        self.path_pub.publish(paths[0] if paths else self.route_path(None))
        for i, pub in enumerate(self.alt_pubs, start=1):
            pub.publish(paths[i] if i < len(paths) else self.route_path(None))
        markers = MarkerArray()
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame_id
        markers.markers.append(clear)
        for rank, path in enumerate(paths):
            m = Marker(ns="routes", id=rank, type=Marker.LINE_STRIP, action=Marker.ADD)
            m.header = path.header
            m.pose.orientation.w = 1.0
            m.scale.x = 1.0 if rank == 0 else 0.5
            m.color = ColorRGBA(r=0.0, g=0.9, b=1.0, a=1.0) if rank == 0 else ColorRGBA(r=1.0, g=0.8, b=0.0, a=0.8)
            m.points = [Point(x=ps.pose.position.x, y=ps.pose.position.y, z=0.0) for ps in path.poses]
            markers.markers.append(m)
        self.markers_pub.publish(markers)

    def occupancy_grid(self) -> OccupancyGrid:
        """The current costmap (obstacles included) coded as map.pgm is, rows from the south."""
        grid = self.planner.grid
        occ = cost_to_occupancy(self.planner.cost, lethal=self.planner.lethal, unknown=self.unknown)
        msg = OccupancyGrid()
        msg.header.frame_id = self.frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.info.map_load_time = msg.header.stamp
        msg.info.resolution = float(grid.res)
        msg.info.width, msg.info.height = grid.width, grid.height
        ox, oy, _ = nav2_origin(grid, self.frame)
        msg.info.origin.position.x, msg.info.origin.position.y = ox, oy
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array("b", occ[::-1].tobytes())
        return msg

    def publish_map(self, patch: list[tuple[np.ndarray, np.ndarray]] = ()) -> None:
        """Publish the OccupancyGrid (transient local, like map_server), rewriting only ``patch``'s cells if kept.

        The message is kept between publications with a view of its data in grid row order, so
        an obstacle rewrites its own cells, not the whole grid (ROS still serialises it whole).
        """
        if self._map_msg is None:
            self._map_msg = self.occupancy_grid()
            h, w = self.planner.grid.shape
            self._occ = np.frombuffer(self._map_msg.data, np.int8).reshape(h, w)[::-1]  # a writable view
        else:
            for rows, cols in patch:
                unknown = None if self.unknown is None else self.unknown[rows, cols]
                self._occ[rows, cols] = cost_to_occupancy(self.planner.cost[rows, cols], lethal=self.planner.lethal,
                                                          unknown=unknown)
            self._map_msg.header.stamp = self.get_clock().now().to_msg()
            self._map_msg.info.map_load_time = self._map_msg.header.stamp
        self.map_pub.publish(self._map_msg)

    def destroy_node(self) -> None:
        """Stop the planner thread (after the pass it is in, if any), then the node."""
        inbox = getattr(self, "inbox", None)  # absent when __init__ failed on a parameter
        if inbox is not None:
            inbox.close()
            if self._planner_thread.is_alive():
                self._planner_thread.join(timeout=SHUTDOWN_WAIT_S)
        super().destroy_node()


def load_costmap(args: argparse.Namespace) -> tuple[np.ndarray, SceneGrid, np.ndarray | None, float]:
    """(cost, grid, unknown, length weight) from ``--costmap`` or by running ``--model`` over ``--scene``.

    The model's cost is built as ``deploy.onboard`` builds it (the hard constraints of the
    model's metadata, overridable by the constraint flags, and its T-to-cost calibration):
    unknown cells are its NaN cells. The length weight is the calibration's (a ``--costmap``'s:
    the one onboard recorded in it), else the planner default.
    """
    if args.costmap:
        from lightning_trav.runtime.costmap_io import costmap_calibration, read_costmap

        cost, grid = read_costmap(args.costmap)
        lw = costmap_calibration(args.costmap).planner_length_weight(DEFAULTS.length_weight)
        return cost.astype(np.float64), grid, None, lw
    from lightning_trav_deploy.onboard import model_calibration, model_constraints, planner_length_weight, scene_cost

    from lightning_trav.data.scene import load_scene
    from lightning_trav.runtime.session import MAP_OUTPUTS, ModelSession

    session = ModelSession(args.model, intra_threads=args.threads, outputs=MAP_OUTPUTS)
    scene = load_scene(args.scene)
    constraints, source = model_constraints(session, args)
    print(f"hard constraints ({source}): {constraints.to_dict()}", file=sys.stderr)
    calibration, cal_source = model_calibration(session, args)
    print(f"calibration ({cal_source}): {calibration.describe()}", file=sys.stderr)
    cost = scene_cost(session, scene, constraints, args.tile, None, allow_res_mismatch=args.allow_res_mismatch,
                      calibration=calibration)
    return cost, scene.grid, None, planner_length_weight(calibration, None)


def build_parser() -> argparse.ArgumentParser:
    """Arguments before ``--ros-args`` (ROS parameters follow it: ``-p k:=4``)."""
    ap = command_parser(
        "ros2", description="ROS 2 route planner on the learned costmap."
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--costmap", help="costmap.tif written by `lightning-trav onboard`")
    src.add_argument("--model", help="ONNX model (with --scene): run the network once over the scene")
    ap.add_argument("--scene", help="prepared scene folder (with --model)")
    ap.add_argument("--tile", type=int, default=None, help="inference tile in cells (default: model's)")
    ap.add_argument("--threads", type=int, default=None, help="onnxruntime intra-op threads")
    ap.add_argument(
        "--allow-res-mismatch", action="store_true", help="run on a scene at another G_res than the model's"
    )
    ap.add_argument("--no-calibration", action="store_true",
                    help="with --model: plan on C = 1 - T, ignoring the model's T-to-cost calibration (the ROS "
                    "parameter length_weight overrides the calibrated length weight either way)")
    add_constraint_args(ap, "the model's metadata (with --model); docs/constraints.md")
    return ap


def main(argv: list[str] | None = None) -> int:
    """ROS 2 node: the costmap as an OccupancyGrid, K routes as nav_msgs/Path, replanned on every message."""
    argv = sys.argv if argv is None else ["lightning_trav_deploy.ros2", *argv]
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    if args.model and not args.scene:
        build_parser().error("--model needs --scene")
    return run_cli(lambda: _spin(args, argv))


def _spin(args: argparse.Namespace, argv: list[str]) -> int:
    """Load the costmap, start the node and spin until shutdown; bad input raises before any ROS traffic."""
    cost, grid, unknown, length_weight = load_costmap(args)
    rclpy.init(args=argv)
    try:
        node = PlannerNode(cost, grid, unknown=unknown, length_weight=length_weight)
    except (InputError, ParameterException) as exc:
        rclpy.try_shutdown()
        raise InputError(str(exc)) from exc
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or a shutdown from outside: a normal stop
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
