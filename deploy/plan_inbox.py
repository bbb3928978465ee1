"""What the ROS 2 node's callbacks hand its planner thread: the newest state, coalesced (no ROS, no torch).

Callbacks only record (the newest pose, the newest goal, the obstacle clouds since the last clear)
and wake the planner thread; it takes everything recorded so far in one :meth:`PlanInbox.take`
and plans once on it. A burst of 20 goals during a long plan is one plan for the newest goal.
A plan is published only while its goal is still the newest (:meth:`PlanInbox.publish_if_current`):
no Path for an old goal ever follows a newer goal's arrival.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Cell = tuple[int, int]


@dataclass(frozen=True)
class Snapshot:
    """Everything recorded since the previous take, for one planning pass."""

    pose: Cell | None  # newest pose cell (None: none yet)
    pose_xy: tuple[float, float] | None  # the same pose in the map frame
    goal: Cell | None  # newest goal cell
    goal_seq: int  # goals received so far; identifies the goal this pass plans for
    cleared: bool  # obstacles were cleared since the previous take (before ``clouds``)
    clouds: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]  # (easting, northing, radius) since then
    reasons: tuple[str, ...]  # what asked for this pass, first come first


class PlanInbox:
    """The newest pose and goal and the pending obstacle clouds; written by callbacks, taken by one planner thread."""

    def __init__(self, replan_distance: float) -> None:
        self.replan_distance = float(replan_distance)
        self._cv = threading.Condition()
        self._pose: Cell | None = None
        self._pose_xy: tuple[float, float] | None = None
        self._goal: Cell | None = None
        self._goal_seq = 0
        self._cleared = False
        self._clouds: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._reasons: dict[str, None] = {}  # an ordered set
        self._planned_from: tuple[float, float] | None = None  # map-frame pose of the last published plan
        self._closed = False

    @property
    def goal(self) -> Cell | None:
        """The newest goal received (planned or not)."""
        with self._cv:
            return self._goal

    def _want(self, reason: str) -> None:
        self._reasons[reason] = None
        self._cv.notify()

    def put_pose(self, cell: Cell, xy: tuple[float, float], reason: str) -> None:
        """A new robot pose; it asks for a plan once the robot moved ``replan_distance`` from the last plan's pose."""
        with self._cv:
            self._pose, self._pose_xy = cell, (float(xy[0]), float(xy[1]))
            moved = math.inf if self._planned_from is None else math.dist(self._pose_xy, self._planned_from)
            if moved >= self.replan_distance:
                self._want(reason)

    def put_goal(self, cell: Cell, reason: str) -> None:
        """A new goal: it supersedes every older one, planned, being planned or not."""
        with self._cv:
            self._goal = cell
            self._goal_seq += 1
            self._want(reason)

    def put_cloud(self, easting: np.ndarray, northing: np.ndarray, radius: np.ndarray) -> None:
        """Obstacle points (UTM) to burn in before the next plan."""
        with self._cv:
            self._clouds.append((easting, northing, radius))
            self._want("obstacles")

    def put_clear(self) -> None:
        """Back to the network's costmap: drops the clouds not burnt yet, and clears the burnt ones."""
        with self._cv:
            self._clouds.clear()
            self._cleared = True
            self._want("clear_obstacles")

    def take(self) -> Snapshot | None:
        """Wait for something to plan on and take it all (None once closed)."""
        with self._cv:
            self._cv.wait_for(lambda: self._closed or bool(self._reasons))
            if self._closed:
                return None
            snap = Snapshot(self._pose, self._pose_xy, self._goal, self._goal_seq, self._cleared,
                            tuple(self._clouds), tuple(self._reasons))
            self._cleared, self._clouds, self._reasons = False, [], {}
            return snap

    def publish_if_current(self, snap: Snapshot, publish: Callable[[], None], *, planned: bool) -> bool:
        """Run ``publish`` only while ``snap``'s goal is still the newest; False (nothing published) otherwise.

        Under the lock, so a goal arriving meanwhile waits until the publish is done: every Path
        published after a goal's arrival is planned for that goal or a newer one. ``planned``: the
        pass produced routes; the pose it planned from then gates pose-triggered replans.
        """
        with self._cv:
            if snap.goal_seq != self._goal_seq:
                return False
            publish()
            if planned:
                self._planned_from = snap.pose_xy
            return True

    def close(self) -> None:
        """Wake the planner thread for good: :meth:`take` returns None from now on."""
        with self._cv:
            self._closed = True
            self._cv.notify_all()
