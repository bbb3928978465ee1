"""Soak of the ROS 2 node under mixed traffic: memory over time, goal-to-Path latency, stale or dropped Paths.

The node (``lightning-trav ros2 --costmap ...``, K = 4) runs in its own process on the synthetic
costmap of ``bench_ros2`` (``bench_deploy.terrain``, ``--size`` one-metre cells). First a probe: a
goal alone (the reference), then a cloud of ``--cloud-points`` points on the route and half a
second later a goal; the goal-to-Path latency of each is printed (before the responsive node the
burn-in blocked the goal: 50,000 points took ~10 s). Then for ``--minutes``: poses at 10 Hz (the
robot creeping 0.2 m a pose, so it asks for a replan every 5 poses), a goal every ``--goal-every``
s, a burst of 10 goals every minute, clouds of 20,000 points every 15 s, one of 1,000,000 points
30 % in (with a goal, then no goal for 30 s), and clears. Printed: the node's RSS over time; for
each goal still the newest when its Path came, the goal-to-Path latency (median / p95 / max);
goals superseded before an answer (coalesced, by design); the newest goal left unanswered
(dropped); stale Paths (a Path for an older goal received after one for a newer). Exit status 1
on a stale or dropped Path. Everything over loopback with a domain id of its own.

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python benchmarks/soak_ros2.py [--minutes 10] [--size 1024]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import psutil
from rasterio.crs import CRS

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
DOMAIN_ID = 1 + (os.getpid() + 50) % 100  # not bench_ros2's id for the same pid

import rclpy  # noqa: E402 - after the environment above: rclpy reads it on import
from bench_deploy import terrain  # noqa: E402
from bench_ros2 import pose_msg  # noqa: E402 - its DOMAIN_ID is a constant of its own, not set here
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from nav_msgs.msg import Path as PathMsg  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Empty  # noqa: E402

from lightning_trav.geo.grid import SceneGrid  # noqa: E402
from lightning_trav.planning import snap_to_traversable  # noqa: E402
from lightning_trav.runtime.costmap_io import write_costmaps  # noqa: E402

NODE = "/lightning_trav_planner"
# Every Path the node publishes, not only the newest (the node's topic is latched with depth 1).
ALL_PATHS = QoSProfile(depth=100, durability=DurabilityPolicy.VOLATILE, reliability=ReliabilityPolicy.RELIABLE)
POSE_HZ = 10.0
POSE_STEP_M = 0.2
MATCH_M = 1.5  # a Path answers the goal its last pose lies within this distance of
FINAL_WAIT_S = 300.0  # after the traffic stops, the newest goal's Path is waited for this long at most


def cloud_msg(xy: np.ndarray) -> PointCloud2:
    """x, y as FLOAT32 fields (the node's obstacle_radius, 1 m, each)."""
    m = PointCloud2()
    m.header.frame_id = "map"
    m.height, m.width = 1, len(xy)
    m.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1) for i, n in enumerate("xy")]
    m.point_step, m.row_step, m.is_dense = 8, 8 * len(xy), True
    m.data = np.asarray(xy, np.float32).tobytes()
    return m


@dataclass
class Goal:
    """One goal sent: where, when, and when (if ever) its Path came while it was the newest."""

    xy: tuple[float, float]
    sent: float
    answered: float | None = None
    superseded: bool = False


@dataclass
class Tally:
    """What came back."""

    goals: list[Goal] = field(default_factory=list)
    paths: int = 0
    empty: int = 0
    stale: int = 0  # a Path for an older goal after a Path for a newer one
    in_flight: int = 0  # a Path for an older goal after the newer goal was sent (published before it arrived)
    unmatched: int = 0  # a Path ending at no goal sent (should not happen)
    newest_answered: int = -1  # index of the newest goal a Path has come for


class Client(Node):
    """Publishes poses, goals, clouds and clears; matches every Path to the goal it ends at."""

    def __init__(self, context: rclpy.context.Context) -> None:
        super().__init__("soak_client", context=context)
        self.tally = Tally()
        self.maps = 0
        self.create_subscription(PathMsg, f"{NODE}/path", self.on_path, ALL_PATHS)
        self.create_subscription(OccupancyGrid, "/map", self.on_map, QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE))
        self.goal = self.create_publisher(PoseStamped, f"{NODE}/goal", 10)
        self.pose = self.create_publisher(PoseStamped, f"{NODE}/pose", 10)
        self.obstacles = self.create_publisher(PointCloud2, f"{NODE}/obstacles", 10)
        self.clear = self.create_publisher(Empty, f"{NODE}/clear_obstacles", 10)
        self.last_path: PathMsg | None = None

    def on_map(self, _msg: OccupancyGrid) -> None:
        """Count the maps."""
        self.maps += 1

    def send_goal(self, xy: tuple[float, float]) -> int:
        """Publish a goal (the one before it, if unanswered, is superseded); its index."""
        t = self.tally
        if t.goals and t.goals[-1].answered is None:
            t.goals[-1].superseded = True
        t.goals.append(Goal(xy, time.perf_counter()))
        self.goal.publish(pose_msg(*xy))
        return len(t.goals) - 1

    def on_path(self, msg: PathMsg) -> None:
        """Match a Path to the goal it ends at: answered, in flight or stale."""
        now, t = time.perf_counter(), self.tally
        t.paths += 1
        if not msg.poses:
            t.empty += 1
            return
        self.last_path = msg
        end = msg.poses[-1].pose.position
        hits = [i for i, g in enumerate(t.goals) if np.hypot(end.x - g.xy[0], end.y - g.xy[1]) < MATCH_M]
        if not hits:
            t.unmatched += 1
            return
        i = hits[-1]  # the goals cycle through a few places: the newest goal there
        newest = len(t.goals) - 1
        if i < t.newest_answered:
            t.stale += 1
        elif i < newest:
            t.in_flight += 1
        t.newest_answered = max(t.newest_answered, i)
        g = t.goals[i]
        if i == newest and g.answered is None:
            g.answered = now


def route_point(client: Client, fallback: tuple[float, float], frac: float) -> tuple[float, float]:
    """A point ``frac`` along the newest Path received (``fallback`` before any)."""
    if client.last_path is None:
        return fallback
    p = client.last_path.poses[int(frac * (len(client.last_path.poses) - 1))].pose.position
    return p.x, p.y


def scatter(rng: np.random.Generator, centre: tuple[float, float], half: float, n: int, size: int) -> np.ndarray:
    """``n`` points uniform in a square of half-side ``half`` m around ``centre``, kept on the map."""
    xy = rng.uniform(-half, half, (n, 2)) + np.asarray(centre)
    return np.clip(xy, 0.5, size - 0.5)


def percentile(x: list[float], q: float) -> float:
    return float(np.percentile(x, q)) if x else float("nan")


def run(args: argparse.Namespace, context: rclpy.context.Context, tmp: Path) -> int:
    """Start the node, probe it, soak it, print the figures; 1 when a stale or dropped Path was seen."""
    n = args.size
    cost = terrain(n)
    grid = SceneGrid(CRS.from_epsg(26910), 500_000.0, 4_900_000.0 + n, 1.0, n, n)
    f, _ = write_costmaps(tmp, cost, grid)

    def xy(cell: tuple[int, int]) -> tuple[float, float]:  # map frame: origin at the lower-left corner
        return cell[1] + 0.5, n - cell[0] - 0.5

    start = xy(snap_to_traversable(cost, (n - 20, 20), 50))
    goals = [xy(snap_to_traversable(cost, rc, 50)) for rc in ((20, n - 20), (20, n - 60), (n // 2, n - 20),
                                                                (20, n // 2), (60, n - 40))]
    log_path = tmp / "node.log"
    # this checkout first, then the caller's path (where lightning_trav_deploy may point to another deploy/)
    env = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    with open(log_path, "w") as log:
        proc = subprocess.Popen([sys.executable, "-m", "lightning_trav_deploy.ros2", "--costmap", str(f),
                                 "--ros-args", "-p", "k:=4"], env=env, stdout=log, stderr=subprocess.STDOUT)
    node_ps = psutil.Process(proc.pid)
    client = Client(context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(client)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()

    def spin_until(done, what: str, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done():
            if proc.poll() is not None:
                raise RuntimeError(f"node exited while waiting for {what}: see {log_path}")
            if time.monotonic() > end:
                return False
            ex.spin_once(timeout_sec=0.01)
        return True

    def rss_mb() -> float:
        return node_ps.memory_info().rss / 2**20

    bad = 0
    try:
        ok = spin_until(lambda: client.maps and all(p.get_subscription_count() for p in
                                                    (client.goal, client.pose, client.obstacles, client.clear)),
                        "the map", 300.0)
        if not ok:
            raise RuntimeError("no map from the node in 300 s")
        print(f"node up at {n}^2 cells in {time.perf_counter() - t0:.1f} s, RSS {rss_mb():.0f} MB, domain {DOMAIN_ID}")
        # -- probe: a cloud, then at once a goal ------------------------------------------------
        client.pose.publish(pose_msg(*start))
        i = client.send_goal(goals[0])
        if not spin_until(lambda: client.tally.goals[i].answered is not None, "the first goal", 300.0):
            raise RuntimeError(f"no Path for the first goal in 300 s: see {log_path}")
        g = client.tally.goals[i]
        print(f"first goal (numba cache load) -> Path {g.answered - g.sent:.2f} s")
        i = client.send_goal(goals[2])  # the reference: a goal with no cloud before it
        if spin_until(lambda: client.tally.goals[i].answered is not None, "the reference goal", FINAL_WAIT_S):
            g = client.tally.goals[i]
            print(f"probe: a goal, no cloud before it: goal -> Path {g.answered - g.sent:.2f} s (reference)")
        cloud = scatter(rng, route_point(client, start, 0.5), 40.0, args.cloud_points, n)
        t = time.perf_counter()
        client.obstacles.publish(cloud_msg(cloud))
        # half a second later (the cloud is in the node by then), the goal: before the responsive node
        # it waited for the whole burn-in
        spin_until(lambda: False, "nothing", 0.5)
        i = client.send_goal(goals[1])
        answered = spin_until(lambda: client.tally.goals[i].answered is not None, "the probe goal", FINAL_WAIT_S)
        g = client.tally.goals[i]
        print(f"probe: cloud of {args.cloud_points} points published, then a goal: goal -> Path "
              f"{g.answered - g.sent:.2f} s" if answered else f"probe: no Path in {FINAL_WAIT_S:.0f} s")
        print(f"   (the cloud was published {g.sent - t:.2f} s before the goal)")
        if args.minutes <= 0:
            return 0
        # -- soak ---------------------------------------------------------------------------------
        t_start = time.perf_counter()
        t_end = t_start + 60.0 * args.minutes
        big_at = t_start + 0.3 * (t_end - t_start)
        next_pose, next_goal, next_cloud, next_clear = t_start, t_start + 1.0, t_start + 7.0, t_start + 45.0
        next_burst, next_print = t_start + 30.0, t_start
        n_pose, n_goal, n_cloud, n_clear, big_goal = 0, 0, 0, 0, None
        print(f"soak {args.minutes:g} min: poses {POSE_HZ:g} Hz, a goal every {args.goal_every:g} s, a burst "
              f"of 10 goals every 60 s, 20k-point clouds every 15 s, 1M points once, clears every 45 s")
        print(f"{'t s':>7} {'RSS MB':>8} {'node cpu s':>10} {'poses':>6} {'goals':>6} {'clouds':>6} "
              f"{'clears':>6} {'Paths':>6} {'maps':>5}")
        while (now := time.perf_counter()) < t_end:
            if proc.poll() is not None:
                raise RuntimeError(f"node exited: see {log_path}")
            if now >= next_print:
                c = node_ps.cpu_times()
                print(f"{now - t_start:>7.0f} {rss_mb():>8.0f} {c.user + c.system:>10.1f} {n_pose:>6} {n_goal:>6} "
                      f"{n_cloud:>6} {n_clear:>6} {client.tally.paths:>6} {client.maps:>5}", flush=True)
                next_print += args.print_every
            if now >= next_pose:  # creeping back and forth near the start
                s = POSE_STEP_M * (n_pose % 200)
                client.pose.publish(pose_msg(start[0] + (s if s < 20 else 40 - s), start[1]))
                n_pose += 1
                next_pose += 1.0 / POSE_HZ
            if now >= next_goal:
                client.send_goal(goals[n_goal % len(goals)])
                n_goal += 1
                next_goal += args.goal_every
            if now >= next_burst:
                for j in range(10):
                    client.send_goal(goals[(n_goal + j) % len(goals)])
                n_goal += 10
                next_burst += 60.0
            if now >= next_cloud or (big_goal is None and now >= big_at):
                big = big_goal is None and now >= big_at
                pts = scatter(rng, route_point(client, start, rng.uniform(0.2, 0.8)), 100.0 if big else 15.0,
                              1_000_000 if big else 20_000, n)
                client.obstacles.publish(cloud_msg(pts))
                n_cloud += 1
                if big:
                    big_goal = client.send_goal(goals[n_goal % len(goals)])
                    n_goal += 1
                    # no newer goal for a while, so this one's latency is measured, not superseded
                    next_goal, next_burst = max(next_goal, now + 30.0), max(next_burst, now + 30.0)
                else:
                    next_cloud += 15.0
            if now >= next_clear:
                client.clear.publish(Empty())
                n_clear += 1
                next_clear += 45.0
            ex.spin_once(timeout_sec=0.005)
        last = len(client.tally.goals) - 1
        answered = spin_until(lambda: client.tally.goals[last].answered is not None, "the last goal", FINAL_WAIT_S)
        c = node_ps.cpu_times()
        print(f"{time.perf_counter() - t_start:>7.0f} {rss_mb():>8.0f} {c.user + c.system:>10.1f} {n_pose:>6} "
              f"{n_goal:>6} {n_cloud:>6} {n_clear:>6} {client.tally.paths:>6} {client.maps:>5}   (traffic stopped)")
        t = client.tally
        lat = [g.answered - g.sent for g in t.goals[3:] if g.answered is not None]
        dropped = sum(1 for g in t.goals[3:] if g.answered is None and not g.superseded)
        print(f"goals {len(t.goals) - 3}: answered while newest {len(lat)}, superseded before an answer "
              f"(coalesced) {sum(g.superseded for g in t.goals[3:])}, dropped (newest, never answered) {dropped}")
        print(f"newest goal -> Path s: median {percentile(lat, 50):.2f}, p95 {percentile(lat, 95):.2f}, "
              f"max {max(lat, default=float('nan')):.2f}")
        if big_goal is not None:
            g = t.goals[big_goal]
            print("goal right after the 1M-point cloud -> Path s: "
                  + (f"{g.answered - g.sent:.2f}" if g.answered is not None else "superseded before its Path"))
        print(f"Paths {t.paths} (empty {t.empty}); stale (an older goal's after a newer's) {t.stale}; "
              f"older goal's in flight when a newer was sent {t.in_flight}; matching no goal {t.unmatched}")
        text = log_path.read_text()
        print(f"node log: {text.count('superseded goal')} plans dropped as superseded, "
              f"{text.count('planning failed')} failed passes, {text.count('Traceback')} tracebacks")
        bad = int(t.stale > 0 or dropped > 0 or not answered)
    finally:
        ex.shutdown()
        client.destroy_node()
        proc.terminate()
        try:
            proc.wait(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
    return bad


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments and soak."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak duration (0: the probe only)")
    ap.add_argument("--size", type=int, default=1024, help="costmap side in one-metre cells")
    ap.add_argument("--goal-every", type=float, default=4.0, help="seconds between goals")
    ap.add_argument("--cloud-points", type=int, default=1_000_000, help="points of the probe's cloud")
    ap.add_argument("--print-every", type=float, default=30.0, help="seconds between RSS lines")
    args = ap.parse_args(argv)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            return run(args, context, Path(tmp))
    finally:
        rclpy.shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
