"""Local planning: the Dynamic Window Approach of the paper's Section 3."""

from .dwa import STATES, DWAController, DWAOutput, RobotState, warm_up
from .params import DWAParams, ParamsError, paper_params

__all__ = [
    "STATES",
    "DWAController",
    "DWAOutput",
    "DWAParams",
    "ParamsError",
    "RobotState",
    "paper_params",
    "warm_up",
]
