"""DWA debug message (``agv/<robot>/dwa/debug``): the rollouts of one control cycle and their scores.

Candidate rollouts travel as one little-endian float32 block of shape ``(n_candidates,
n_points, 2)`` [m]: nested lists would cost milliseconds per message (see docs/messages.md).
A plain-msgpack client reads them with ``numpy.frombuffer(m["candidates"], "<f4")``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any

import msgspec
from msgspec import Meta

from .types import (
    MAX_CANDIDATES,
    MAX_ROLLOUT_POINTS,
    Finite,
    RobotId,
    StampNs,
    Step,
    Text,
)

if TYPE_CHECKING:
    import numpy as np

_MAX_BLOCK = MAX_CANDIDATES * MAX_ROLLOUT_POINTS * 2 * 4
Scores = Annotated[list[Finite], Meta(max_length=MAX_CANDIDATES)]

__all__ = ["DWADebug"]


class DWADebug(msgspec.Struct, frozen=True, kw_only=True):
    """Candidates, totals and per-term scores of one DWA cycle.

    The terms are those of the paper's evaluation function G(v, w) (eq. 8: heading, obstacle
    distance, velocity), plus any the controller adds; the window is that of eqs. 5-7.
    """

    stamp_ns: StampNs
    robot_id: RobotId
    n_candidates: Annotated[int, Meta(ge=0, le=MAX_CANDIDATES)]
    n_points: Annotated[int, Meta(ge=0, le=MAX_ROLLOUT_POINTS)]
    candidates: Annotated[bytes, Meta(max_length=_MAX_BLOCK)]  # <f4 (n_candidates, n_points, 2) [m]
    totals: Scores  # total score per candidate (higher is better)
    chosen: Annotated[list[tuple[Finite, Finite]], Meta(max_length=MAX_ROLLOUT_POINTS)] = []  # [[x, y]] [m]
    scores: Annotated[dict[Text, Finite], Meta(max_length=16)] = {}  # term -> score of the chosen
    candidate_scores: Annotated[dict[Text, Scores], Meta(max_length=16)] = {}  # term -> score per candidate
    chosen_index: Annotated[int, Meta(ge=-1, le=MAX_CANDIDATES)] = -1  # -1: no admissible candidate
    v: Finite = 0.0  # [m/s] the command sent
    w: Finite = 0.0  # [rad/s]
    step: Step = -1
    state: Text = ""
    subtarget_index: int = -1

    def __post_init__(self) -> None:
        expected = self.n_candidates * self.n_points * 2 * 4
        if len(self.candidates) != expected:
            raise ValueError(
                f"candidates block has {len(self.candidates)} bytes, expected n_candidates * n_points"
                f" * 2 * 4 = {expected}"
            )
        if len(self.totals) != self.n_candidates:
            raise ValueError(f"{len(self.totals)} totals for {self.n_candidates} candidates")
        for term, values in self.candidate_scores.items():
            if len(values) != self.n_candidates:
                raise ValueError(
                    f"score term {term!r} has {len(values)} values for {self.n_candidates} candidates"
                )
        if self.chosen_index >= self.n_candidates:
            raise ValueError(f"chosen_index {self.chosen_index} out of {self.n_candidates} candidates")

    def candidates_array(self) -> np.ndarray:
        """``(n_candidates, n_points, 2)`` float32 [m], read-only."""
        import numpy as np

        return np.frombuffer(self.candidates, dtype="<f4").reshape(self.n_candidates, self.n_points, 2)

    @classmethod
    def from_arrays(
        cls,
        *,
        stamp_ns: int,
        robot_id: str,
        candidates: Any,
        totals: Any,
        candidate_scores: dict[str, Any] | None = None,
        chosen: Any = None,
        scores: dict[str, float] | None = None,
        **fields: Any,
    ) -> DWADebug:
        """Build from numpy: ``candidates`` (M, T, 2), ``totals`` (M,), ``candidate_scores`` term -> (M,).

        Non-finite scores (inadmissible candidates scored -inf) are sent as -1e15.
        """
        import numpy as np

        from .types import FINITE_MAX

        def clean(a: Any) -> list[float]:
            a = np.asarray(a, dtype=float).ravel()
            return np.nan_to_num(a, nan=-FINITE_MAX, posinf=FINITE_MAX, neginf=-FINITE_MAX).tolist()

        c = np.asarray(candidates, dtype="<f4")
        if c.size == 0:
            c = c.reshape(0, 0, 2)
        c = np.ascontiguousarray(c.reshape(c.shape[0], -1, 2))
        c = np.nan_to_num(c, nan=0.0, posinf=FINITE_MAX, neginf=-FINITE_MAX)
        ch = (
            []
            if chosen is None
            else [tuple(p) for p in np.asarray(chosen, dtype=float).reshape(-1, 2).tolist()]
        )
        return cls(
            stamp_ns=stamp_ns,
            robot_id=robot_id,
            n_candidates=int(c.shape[0]),
            n_points=int(c.shape[1]),
            candidates=c.tobytes(),
            totals=clean(totals),
            candidate_scores={k: clean(v) for k, v in (candidate_scores or {}).items()},
            chosen=ch,
            scores={k: clean([v])[0] for k, v in (scores or {}).items()},
            **fields,
        )
