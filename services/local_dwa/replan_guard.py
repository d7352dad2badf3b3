"""Replans that go round in circles: detected, and escalated instead of repeated forever.

A replan loop is a run of replans each of which returns the path it replaced, or the one
before it (A, B, A, B, ...), while the remaining distance to the goal does not shrink: the
planner learns nothing new and the AGV swings between the same two places (issue #10's
livelock: two alternating plans of 23.49 m and 21.04 m, every second, until the timeout).
``ReplanGuard.observe`` counts such replans; the DWA escalates at ``recover_after`` (the
recovery manoeuvre) and gives up at ``fail_after`` (``failed``, reason ``replan_loop``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ReplanGuard", "same_route", "LOOP_REASON"]

LOOP_REASON = "replan_loop"


def same_route(a: np.ndarray | None, b: np.ndarray | None, tol: float = 1e-6) -> bool:
    """Do two key-point paths ``(N, 2)`` [m] lead the same way? Their first point is where the
    AGV stood when each was planned, so only the turning points and the goal are compared."""
    if a is None or b is None:
        return False
    a, b = np.asarray(a, dtype=float)[1:], np.asarray(b, dtype=float)[1:]
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol))


@dataclass
class ReplanGuard:
    """Counts the replans of a loop; see the module docstring."""

    recover_after: int = 3  # repeated replans before the recovery manoeuvre
    fail_after: int = 6  # repeated replans before the mission fails
    progress: float = 1.0  # [m] a path this much shorter than the best of the run ends the run
    repeats: int = 0
    _recent: list[np.ndarray] = field(default_factory=list)  # the current path and the one before
    _best: float = float("inf")  # [m] shortest remaining path length of the run

    def reset(self, path: np.ndarray | None = None, length: float = float("inf")) -> None:
        """A new mission (or a first plan): forget the run."""
        self.repeats = 0
        self._recent = [] if path is None else [np.asarray(path, dtype=float)]
        self._best = float(length)

    def observe(self, path: np.ndarray, length: float, learned: bool = False) -> str:
        """A replan returned ``path`` of ``length`` [m]: ``"ok"``, ``"recover"`` or ``"fail"``.

        ``learned``: the request told the planner something (cells sensed blocked or free): the
        same answer then is the planner's judgement on news, not a loop (walkers come and go).
        """
        wp = np.asarray(path, dtype=float)
        repeated = not learned and any(same_route(wp, p) for p in self._recent)
        if repeated and length > self._best - self.progress:
            self.repeats += 1
        else:
            self.repeats = 0
            self._best = min(self._best, float(length)) if repeated else float(length)
        self._best = min(self._best, float(length))
        self._recent = (self._recent + [wp])[-2:]
        if self.repeats >= self.fail_after:
            return "fail"
        if self.repeats == self.recover_after:
            return "recover"
        return "ok"
