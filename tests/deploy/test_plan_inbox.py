"""PlanInbox: what the ROS node's callbacks record for its planner thread, coalesced (no ROS needed)."""

from __future__ import annotations

import threading

import numpy as np
from lightning_trav_deploy.plan_inbox import PlanInbox


def cloud(v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.array([v]), np.array([v]), np.array([1.0])


def test_a_take_holds_the_newest_pose_and_goal_and_the_clouds_since_the_last_clear() -> None:
    box = PlanInbox(replan_distance=1.0)
    box.put_cloud(*cloud(1.0))
    for i in range(5):
        box.put_goal((i, i), "goal")
    box.put_pose((7, 7), (7.5, 7.5), "pose")
    box.put_clear()  # drops the cloud before it
    box.put_cloud(*cloud(2.0))
    snap = box.take()
    assert (snap.goal, snap.goal_seq, snap.pose, snap.pose_xy) == ((4, 4), 5, (7, 7), (7.5, 7.5))
    assert snap.cleared and [c[0].tolist() for c in snap.clouds] == [[2.0]]
    assert snap.reasons == ("obstacles", "goal", "pose", "clear_obstacles")
    box.put_goal((9, 9), "goal")
    again = box.take()  # what was taken is gone; the newest state stays
    assert not again.cleared and again.clouds == () and again.pose == (7, 7) and again.goal == (9, 9)


def test_a_plan_is_published_only_while_its_goal_is_the_newest() -> None:
    box = PlanInbox(replan_distance=1.0)
    box.put_goal((1, 1), "goal")
    snap = box.take()
    box.put_goal((2, 2), "goal")  # arrives while (1, 1) is being planned
    published = []
    assert not box.publish_if_current(snap, lambda: published.append(snap.goal), planned=True)
    newer = box.take()
    assert box.publish_if_current(newer, lambda: published.append(newer.goal), planned=True)
    assert published == [(2, 2)]


def test_a_pose_asks_for_a_plan_only_once_the_robot_moved_replan_distance() -> None:
    box = PlanInbox(replan_distance=1.0)
    box.put_goal((1, 1), "goal")
    box.put_pose((0, 0), (0.0, 0.0), "pose")
    snap = box.take()
    assert box.publish_if_current(snap, lambda: None, planned=True)  # planned from (0, 0)
    box.put_pose((0, 0), (0.5, 0.0), "pose")  # 0.5 m: no plan wanted
    woke = threading.Event()
    taker = threading.Thread(target=lambda: (box.take(), woke.set()), daemon=True)
    taker.start()
    assert not woke.wait(0.2)  # a bounded wait for something that must not happen
    box.put_pose((1, 0), (1.0, 0.0), "pose")  # 1 m from the planned pose: a plan
    assert woke.wait(20.0)
    box.close()
    assert box.take() is None
