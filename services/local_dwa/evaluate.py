"""One DWA evaluation, vectorised: sample the window, roll out, check, score (eqs. 4-8).

This is the hot path of every control cycle. ``baseline.evaluate_loops`` is the same
algorithm written as textbook nested loops; ``agv-nav bench dwa`` times both.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from services.core.motion import rollout

from .critics import Leg, make_context, score
from .params import DWAParams
from .prediction import _brakes_clear, _moving_clearance, as_movers
from .rollout import ObstacleModel, clearance_along
from .window import Window, braking_admissible, sample_window

__all__ = ["Evaluation", "collision_limit", "evaluate"]


class Evaluation(NamedTuple):
    v: np.ndarray  # (M,) [m/s] candidates
    w: np.ndarray  # (M,) [rad/s]
    vy: np.ndarray  # (M,) [m/s]
    xs: np.ndarray  # (M, T) [m] rollouts
    ys: np.ndarray  # (M, T)
    ths: np.ndarray  # (M, T) [rad]
    min_clear: np.ndarray  # (M,) [m] minimum clearance minus the footprint radius
    collides: np.ndarray  # (M,) bool: comes closer than the collision limit within the horizon
    admissible: np.ndarray  # (M,) bool
    total: np.ndarray  # (M,) eq. 8 score (-inf where not admissible)
    terms: dict[str, np.ndarray]  # term -> (M,) weighted normalised scores
    best: int  # index of the chosen candidate, -1 when none is admissible


def collision_limit(c0: float, radius: float, p: DWAParams, creep: float = 1e-3) -> float:
    """Clearance [m] every rollout point must keep, given the clearance ``c0`` of the AGV now.

    Normally the footprint radius plus the safety margin. An AGV that stopped right at that
    limit (beside a wall of sensed points, say) could then move nowhere, so near it a dip of
    ``eps`` = 1 cm below the current clearance is tolerated, never deeper than half the margin;
    inside half the margin only rollouts that do not get closer than now are allowed, so it
    can turn and move away instead of freezing (``creep``: how much closer a rollout may come
    there, for the distance map's rounding). The footprint itself (``radius``) is never
    entered by choice.
    """
    eps = 0.01
    limit = radius + p.safety_margin
    hard = radius + 0.5 * p.safety_margin
    if c0 >= limit + eps:
        return limit
    if c0 > hard + eps:
        return max(min(limit, c0 - eps), hard)
    return max(c0 - creep, 0.0)


# [m] a mover's clearance is exact (no distance map): inside half the margin a rollout may come
# no closer to it at all. With 1 mm, two robots nose to nose, each turning on the spot to find a
# way out, closed their gap by a third of a millimetre a cycle until they touched (4-robot swap
# on paper25, seed 33)
_MOVER_CREEP = 1e-6


def collision_limits(c0: np.ndarray, radius: float, p: DWAParams) -> np.ndarray:
    """``collision_limit`` of each clearance in ``c0`` (one per mover: a few)."""
    return np.array(
        [collision_limit(float(c), radius, p, _MOVER_CREEP) for c in np.asarray(c0, dtype=float).ravel()]
    )


def evaluate(x: float, y: float, theta: float, v0: float, w0: float, win: Window,
             leg: Leg, obstacles: ObstacleModel, radius: float, p: DWAParams, vy0: float = 0.0,
             movers: np.ndarray | None = None) -> Evaluation:
    """Sample ``win`` at the Table 2 resolutions, roll each candidate out, keep the admissible, score.

    Admissible (eqs. 5-7): inside the window (by construction), can brake before the first
    collision on its rollout (eq. 7), and with ``strict_horizon`` no collision within the
    horizon at all. Scores by eq. 8 (``critics.score``); picks the best. ``movers`` ``(N, 5)``
    (x, y, vx, vy, r): moving discs, checked where they will be at each rollout step
    (``prediction.moving_clearance``), so the first contact is the first *predicted* one.
    """
    T = p.steps
    v, w, vy = sample_window(win, v0, w0, p, vy0)
    xs, ys, ths = rollout(x, y, theta, v, w, p.dt, T, vy)
    cap = radius + p.safety_margin + p.clearance_cap
    c0 = float(obstacles.clearance(np.array([x]), np.array([y]), cap)[0])
    limit = collision_limit(c0, radius, p)
    clear = obstacles.clearance(xs, ys, cap)
    mv = as_movers(movers)
    if len(mv):
        # each kind keeps its own limit (a walker close by must not relax the margin to the walls),
        # and so does each mover: the AGV inside one walker's margin must not relax it to another.
        # A mover's radius grows by its limit, so its clearance is the distance to that limit
        lim = collision_limits(np.hypot(mv[:, 0] - x, mv[:, 1] - y) - mv[:, 4], radius, p)
        grown = mv.copy()
        grown[:, 4] += lim
        cm = _moving_clearance(xs, ys, float(p.dt), grown, float(cap))  # [m] beyond each own limit
        _, first_hit = clearance_along(np.minimum(clear - limit, cm), 0.0)
        limit_m = radius + p.safety_margin
        min_clear = np.minimum(clear, cm + limit_m).min(axis=1)
    else:
        min_clear, first_hit = clearance_along(clear, limit)
    collides = first_hit < T
    speed = np.hypot(v, vy)
    # [m] and [rad] travelled before the hit, less one control period of reaction: the command
    # is held for dt before the next cycle can start braking
    ahead = np.maximum(first_hit - 1, 0) * p.dt
    dist = np.where(collides, speed * ahead, np.inf)
    ang = np.where(collides, np.abs(w) * ahead, np.inf)
    admissible = braking_admissible(speed, w, dist, ang, p)
    if len(mv):  # eq. 7 against movers: they keep moving while the AGV brakes
        admissible &= _brakes_clear(x, y, theta, v, w, p.dt, p.dec_v, p.dec_w, grown, 0.0, cap, vy)
    if p.strict_horizon:
        admissible &= ~collides
    ctx = make_context(v, w, xs, ys, ths, min_clear - radius, x, y, leg, p)
    total, terms = score(ctx, admissible, p)
    best = int(np.argmax(total)) if admissible.any() else -1
    return Evaluation(v, w, vy, xs, ys, ths, min_clear - radius, collides, admissible, total, terms, best)
