"""Replanning latency through the ROS 2 node, message in -> Path out, beside its budget.

The budgets are issue 22's targets: 1 s for every event at 1024^2; beyond, 5 s for a goal (the
cold plan's) and 2 s for an obstacle (the replan's).

The node (``lightning-trav ros2 --costmap ...``, K = 4 distinct routes) runs in its own process
on a synthetic off-road costmap (``bench_deploy.terrain``) of 1024^2 and 4096^2 one-metre cells;
this process publishes over the real middleware (Fast DDS, loopback only, a domain id of its own)
and times from ``publish()`` of a goal (PoseStamped) or an obstacle (PointCloud2, r = 8 m on the
current best route) to the arrival of the next ``~/path``. Pose and goal sit in opposite corners
(the longest search). The first goal (numba cache load) is reported apart.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python benchmarks/bench_ros2.py [--sizes 1024 4096] [--repeat 3]

``--burn-in 50000 1000000`` times the node's obstacle burn-in instead (no ROS): a PointCloud2's
points burnt in at once (``Replanner.add_obstacles``) beside the per-point burn-in the node did
before (a cell lookup and a windowed disk a point, as ``per_point_burn``; timed on at most
``--per-point-max`` points and scaled).
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil
from rasterio.crs import CRS

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
DOMAIN_ID = 1 + os.getpid() % 100
BUDGET_S = 1.0  # issue 22's target at 1024^2: every event, message to Path
LARGE_BUDGET_S = {"goal": 5.0, "obstacle": 2.0}  # beyond: its 4096^2 targets (cold plan, obstacle replan)

import rclpy  # noqa: E402 - after the environment above: rclpy reads it on import
from bench_deploy import terrain  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from lightning_trav_deploy.replan import Replanner  # noqa: E402
from lightning_trav_deploy.ros2 import LATCHED  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402

from lightning_trav.geo.grid import SceneGrid  # noqa: E402
from lightning_trav.planning import snap_to_traversable  # noqa: E402
from lightning_trav.runtime.costmap_io import write_costmaps  # noqa: E402


def budget(n: int, label: str) -> float:
    """The latency target of one event on an n^2 map."""
    if n <= 1024:
        return BUDGET_S
    return LARGE_BUDGET_S["obstacle" if label.startswith("obstacle") else "goal"]

NODE = "/lightning_trav_planner"


def pose_msg(x: float, y: float) -> PoseStamped:
    m = PoseStamped()
    m.header.frame_id = "map"
    m.pose.position.x, m.pose.position.y = float(x), float(y)
    m.pose.orientation.w = 1.0
    return m


def obstacle_msg(x: float, y: float, r: float) -> PointCloud2:
    m = PointCloud2()
    m.header.frame_id = "map"
    m.height, m.width = 1, 1
    m.fields = [
        PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
        for i, n in enumerate(("x", "y", "radius"))
    ]
    m.point_step = m.row_step = 12
    m.data = np.array([x, y, r], np.float32).tobytes()
    return m


class Client(Node):
    """Publishes goals/poses/obstacles, records when each Path and map arrive."""

    def __init__(self, context: rclpy.context.Context) -> None:
        super().__init__("bench_client", context=context)
        self.paths: list[tuple[float, PathMsg]] = []
        self.maps: list[float] = []
        self.create_subscription(
            PathMsg, f"{NODE}/path", lambda m: self.paths.append((time.perf_counter(), m)), LATCHED
        )
        self.create_subscription(OccupancyGrid, "/map", lambda m: self.maps.append(time.perf_counter()), LATCHED)
        self.goal = self.create_publisher(PoseStamped, f"{NODE}/goal", 10)
        self.pose = self.create_publisher(PoseStamped, f"{NODE}/pose", 10)
        self.obstacles = self.create_publisher(PointCloud2, f"{NODE}/obstacles", 10)


def bench_size(n: int, repeat: int, context: rclpy.context.Context, tmp: Path) -> list[tuple[str, float, float, float]]:
    """(label, latency s, node CPU s, same replan in this process s) per event at n x n cells."""
    cost = terrain(n)
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0 + n, 1.0, n, n)
    f, _ = write_costmaps(tmp / str(n), cost, grid)
    start = snap_to_traversable(cost, (n - 20, 20), 50)
    goals = [snap_to_traversable(cost, (20, n - 20), 50), snap_to_traversable(cost, (20, n - 60), 50)]

    def xy(cell: tuple[int, int]) -> tuple[float, float]:  # map frame: origin at the lower-left corner
        return cell[1] + 0.5, n - cell[0] - 0.5

    # this checkout first, then the caller's path (where lightning_trav_deploy may be linked to this deploy/)
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen([sys.executable, "-m", "lightning_trav_deploy.ros2",
            "--costmap", str(f), "--ros-args", "-p", "k:=4"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node_cpu = psutil.Process(proc.pid)
    local = Replanner(cost, grid, k=4)  # the same replan without ROS, for reference
    local.set_pose_cell(start)
    client = Client(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(client)

    def spin_until(done, what: str, timeout: float = 300.0) -> None:
        end = time.monotonic() + timeout
        while not done():
            if proc.poll() is not None or time.monotonic() > end:
                raise RuntimeError(f"{n}^2: node exited or timed out waiting for {what}")
            ex.spin_once(timeout_sec=0.01)

    out = []
    try:
        t0 = time.perf_counter()
        spin_until(
            lambda: (
                client.maps
                and client.goal.get_subscription_count()
                and client.obstacles.get_subscription_count()
                and client.pose.get_subscription_count()
            ),
            "the map",
        )
        out.append(("start-up -> map received", client.maps[-1] - t0, float("nan"), float("nan")))

        def timed(pub, msg, label: str, apply_local) -> None:
            k = len(client.paths)
            c = node_cpu.cpu_times()
            t = time.perf_counter()
            pub.publish(msg)
            spin_until(lambda: len(client.paths) > k, label)
            dt = client.paths[-1][0] - t
            c2 = node_cpu.cpu_times()
            apply_local()
            t = time.perf_counter()
            local.plan()
            out.append((label, dt, c2.user + c2.system - c.user - c.system, time.perf_counter() - t))

        client.pose.publish(pose_msg(*xy(start)))
        timed(
            client.goal, pose_msg(*xy(goals[0])), "first goal (numba cache load)", lambda: local.set_goal_cell(goals[0])
        )
        for i in range(repeat):
            g = goals[(i + 1) % 2]
            timed(client.goal, pose_msg(*xy(g)), f"goal {i + 1} -> Path", lambda g=g: local.set_goal_cell(g))
        for i in range(repeat):
            poses = client.paths[-1][1].poses
            p = poses[len(poses) * (i + 1) // (repeat + 1)].pose.position
            e, nn = p.x + grid.x0, p.y + grid.y0 - n  # map frame -> UTM (origin: lower-left corner)
            n_maps = len(client.maps)
            timed(client.obstacles, obstacle_msg(p.x, p.y, 8.0), f"obstacle {i + 1} -> Path",
                  lambda e=e, nn=nn: local.add_obstacle(e, nn, 8.0))
            spin_until(lambda m=n_maps: len(client.maps) > m, "the updated map")  # not timed: after the Path
    finally:
        ex.shutdown()
        client.destroy_node()
        proc.terminate()
        proc.wait(timeout=30)
    return out


def per_point_burn(rp: Replanner, e: np.ndarray, n: np.ndarray, radius: float) -> None:
    """The burn-in as the node did it before add_obstacles: one cell lookup and one windowed disk a point."""
    h, w = rp.grid.shape
    for x, y in zip(e.tolist(), n.tolist()):
        r0, c0 = rp.to_cell(x, y, what="obstacle")
        rc = radius / rp.res_m
        k = math.ceil(rc)
        ra, rb, ca, cb = max(0, r0 - k), min(h, r0 + k + 1), max(0, c0 - k), min(w, c0 + k + 1)
        rr, cc = np.mgrid[ra:rb, ca:cb]
        disk = np.hypot(rr - r0, cc - c0) <= rc + 0.5 * math.sqrt(2.0)
        win = rp.cost[ra:rb, ca:cb]
        np.copyto(win, np.maximum(np.nan_to_num(win, nan=rp.lethal), rp.lethal), where=disk)


def bench_burn_in(sizes: list[int], counts: list[int], per_point_max: int) -> None:
    """Print the burn-in time of clouds of ``counts`` points (r = 1 m, on a 200 m square) per costmap size."""
    print("obstacle burn-in (no ROS): a cloud at once (Replanner.add_obstacles) vs point by point (as before)")
    print(f"{'cells':>10} {'points':>9} {'at once s':>10} {'per point s':>12} {'speed-up':>9}")
    rng = np.random.default_rng(0)
    for n in sizes:
        cost = terrain(n)
        grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0 + n, 1.0, n, n)
        for count in counts:
            e = grid.x0 + n / 2 + rng.uniform(-100, 100, count)
            nn = grid.y0 - n / 2 + rng.uniform(-100, 100, count)
            rp = Replanner(cost, grid)
            t = time.perf_counter()
            rp.add_obstacles(e, nn, 1.0)
            fast = time.perf_counter() - t
            m = min(count, per_point_max)
            rp = Replanner(cost, grid)
            t = time.perf_counter()
            per_point_burn(rp, e[:m], nn[:m], 1.0)
            slow = (time.perf_counter() - t) * count / m
            est = "" if m == count else f" (est. from {m})"
            print(f"{f'{n}^2':>10} {count:>9} {fast:>10.3f} {slow:>12.2f} {slow / fast:>8.0f}x{est}")


def main(argv: list[str] | None = None) -> int:
    """Run every size and print latency beside the budget (or the burn-in times)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--burn-in", type=int, nargs="+", metavar="POINTS", help="time the burn-in of clouds this big")
    ap.add_argument("--per-point-max", type=int, default=20_000, help="points burnt one by one for the reference")
    args = ap.parse_args(argv)
    if args.burn_in:
        bench_burn_in(args.sizes, args.burn_in, args.per_point_max)
        return 0
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    print(f"ROS 2 node replanning latency (message published -> ~/path received), K = 4 distinct, "
          f"domain {DOMAIN_ID}, loopback; budget {BUDGET_S:.1f} s up to 1024^2, beyond: goal "
          f"{LARGE_BUDGET_S['goal']:.0f} s, obstacle {LARGE_BUDGET_S['obstacle']:.0f} s")
    print("   latency = wall time on this (shared) machine; node cpu s = CPU the node process used meanwhile;")
    print("   planner alone = the same replan by deploy.replan.Replanner in this process, without ROS")
    print(
        f"{'cells':>10} {'event':>30} {'latency s':>10} {'node cpu s':>11} {'planner alone s':>16} "
        f"{'budget s':>9} {'verdict':>8}"
    )
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for n in args.sizes:
                rows = bench_size(n, args.repeat, context, Path(tmp))
                for label, dt, cpu, alone in rows:
                    timed = "->" in label and "Path" in label
                    b = budget(n, label)
                    verdict = ("ok" if dt < b else ("cpu ok" if cpu < b else "MISSED")) if timed else "-"
                    print(f"{f'{n}^2':>10} {label:>30} {dt:>10.3f} {cpu:>11.3f} {alone:>16.3f} "
                          f"{b if timed else float('nan'):>9.1f} {verdict:>8}")
                sel = [r for r in rows if r[0].startswith(("goal ", "obstacle "))]
                lat, cpu = [r[1] for r in sel], [r[2] for r in sel]
                print(
                    f"{f'{n}^2':>10} {'median / max (goals, obstacles)':>30} {np.median(lat):>6.3f}/{max(lat):.3f} "
                    f"{np.median(cpu):>6.3f}/{max(cpu):.3f} "
                    f"{np.median([r[3] for r in sel]):>10.3f}/{max(r[3] for r in sel):.3f}"
                )
    finally:
        rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
