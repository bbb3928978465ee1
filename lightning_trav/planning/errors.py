"""Typed planner failures (cf. nav2 ``planner_exceptions.hpp``), each a user-facing ``InputError``.

A caller may catch one kind (e.g. replan on ``NoPathFound`` after clearing obstacles); the CLIs
catch ``InputError`` and print the one-line message, as before.
"""

from __future__ import annotations

from lightning_trav import InputError


class PlanningError(InputError):
    """A query the planner cannot answer."""


class EndpointOccupied(PlanningError):
    """A start or goal on impassable terrain with no traversable cell within the snap radius."""


class NoPathFound(PlanningError):
    """No passable route joins the start and the goal."""
