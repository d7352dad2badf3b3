"""Global path planning: traditional A*, the paper's improved key-point A*, Theta*."""

from services.core.grid import Grid, inflate

from .errors import BadRequest, GoalOccupied, NoPath, OutOfBounds, PlanningError, StartOccupied
from .maps import MapFormatError, Scenario, load_map, load_scen
from .planner import GlobalPlanner, PlanResult

__all__ = [
    "BadRequest",
    "GlobalPlanner",
    "GoalOccupied",
    "Grid",
    "MapFormatError",
    "NoPath",
    "OutOfBounds",
    "PlanResult",
    "PlanningError",
    "Scenario",
    "StartOccupied",
    "inflate",
    "load_map",
    "load_scen",
]
