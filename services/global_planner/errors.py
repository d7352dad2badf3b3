"""Typed planning errors: one class per reason a plan can fail, each with a stable ``code``.

The core raises them; a node or the CLI catches ``PlanningError`` and reports ``code`` and
``str(exc)`` (the readable reason) without parsing messages. Every code is one of the wire's
``messages.navigation.ERROR_CODES`` (the one list; tests tie the two).
"""

from __future__ import annotations

__all__ = [
    "PlanningError",
    "OutOfBounds",
    "StartOccupied",
    "GoalOccupied",
    "NoPath",
    "BadRequest",
    "ERROR_CODES",
]


class PlanningError(Exception):
    """Base class of every planning failure: ``code`` (machine) and ``message`` (human)."""

    code: str = "planning_error"

    def __init__(self, message: str, code: str | None = None) -> None:
        super().__init__(message)
        if code is not None:
            self.code = code
        self.message = message

    def to_dict(self) -> dict[str, str]:
        """The JSON shape the CLI and the nodes report: ``{"error": code, "message": text}``."""
        return {"error": self.code, "message": self.message}


class OutOfBounds(PlanningError):
    """The start or the goal lies outside the map."""

    code = "out_of_bounds"


class StartOccupied(PlanningError):
    """The start lies in a blocked cell of the inflated map."""

    code = "start_occupied"


class GoalOccupied(PlanningError):
    """The goal lies in a blocked cell of the inflated map."""

    code = "goal_occupied"


class NoPath(PlanningError):
    """Start and goal are free but not connected in the inflated map."""

    code = "no_path"


class BadRequest(PlanningError):
    """The request itself is malformed: NaN coordinates, wrong shapes, unknown names."""

    code = "bad_request"


ERROR_CODES: dict[str, type[PlanningError]] = {
    cls.code: cls for cls in (OutOfBounds, StartOccupied, GoalOccupied, NoPath, BadRequest)
}
