"""Global path planning: traditional A*, the paper's improved key-point A*, Theta*.

The errors and the planner registry load at once; the planners and map loaders (numba,
scipy) on first use, so that a command line can build its ``--help`` from the registry fast.
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import BadRequest, GoalOccupied, NoPath, OutOfBounds, PlanningError, StartOccupied

# name -> submodule, loaded on first access (PEP 562)
_EXPORTS = {
    "GlobalPlanner": "planner",
    "PlanResult": "planner",
    "MapFormatError": "maps",
    "Scenario": "maps",
    "load_map": "maps",
    "load_scen": "maps",
}

__all__ = [
    "BadRequest",
    "GlobalPlanner",
    "GoalOccupied",
    "MapFormatError",
    "NoPath",
    "OutOfBounds",
    "PlanResult",
    "PlanningError",
    "Scenario",
    "StartOccupied",
    "load_map",
    "load_scen",
]


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'services.global_planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value
