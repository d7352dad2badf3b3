"""Content checks for well-formed messages that a node still must refuse (issue 5).

The codec rejects what is not a valid message; these reject valid messages that make no
sense for this deployment: a goal outside the map or inside an obstacle, a robot nobody
drives. Each raises ``MessageError`` with a counter kind, so a node does

```python
try:
    check_goal(goal, planner.grid, known_robots=odom.keys())
except MessageError as err:
    svc.rejections.reject_error(err)      # counted, logged once per kind, dropped
    return                                # the running mission is untouched
```
"""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

from messages import Goal, MessageError

__all__ = ["check_goal", "check_point"]


def check_point(
    x: float, y: float, grid: Any, *, what: str = "goal", type_name: str = "Goal", key: str = ""
) -> None:
    """Raise ``{what}_out_of_bounds`` / ``{what}_in_obstacle`` for a point off the map or in a blocked cell.

    ``grid`` is a ``services.core.grid.Grid`` (raw static map, or the inflated one
    to also refuse points the robot's footprint cannot reach).
    """
    if not grid.contains(x, y):
        w, h = grid.size_m
        x0, y0 = grid.origin_x, grid.origin_y
        reason = f"{what} ({x:g}, {y:g}) m is outside the map [{x0:g}, {x0 + w:g}) x [{y0:g}, {y0 + h:g}) m"
        raise MessageError(f"{what}_out_of_bounds", reason, type_name, key)
    if grid.is_blocked_at(x, y):
        i, j = grid.world_to_cell(x, y)
        reason = f"{what} ({x:g}, {y:g}) m is in a blocked cell ({i}, {j})"
        raise MessageError(f"{what}_in_obstacle", reason, type_name, key)


def check_goal(goal: Goal, grid: Any, *, known_robots: Collection[str] | None = None, key: str = "") -> None:
    """Refuse a goal for an unknown robot, outside the map, or inside an obstacle.

    ``known_robots`` None skips the robot check; ``grid`` None (no map yet) skips the map checks.
    """
    if known_robots is not None and goal.robot_id not in known_robots:
        known = ", ".join(sorted(known_robots))
        raise MessageError("unknown_robot", f"no robot {goal.robot_id!r} here (known: {known})", "Goal", key)
    if grid is not None:
        check_point(goal.x, goal.y, grid, key=key)
