"""The planner's cost constants, in one place (cf. nav2 ``cost_values.hpp``).

Costs are floats in [0, 1] (C = 1 - T): ``FREE`` costs only length, a cell at or above
``LETHAL`` (or NaN: unknown) is impassable. ``DEFAULT_LENGTH_WEIGHT`` is the cost per cell of
length added to every edge, which makes a free route's objective its length.
"""

from __future__ import annotations

FREE = 0.0
LETHAL = 1.0
DEFAULT_LENGTH_WEIGHT = 0.05
