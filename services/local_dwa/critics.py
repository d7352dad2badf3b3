"""The evaluation function of the paper's eq. 8, one small scoring function per term.

``G(v, w) = sigma [alpha head(v, w) + beta dist(v, w) + gamma vel(v, w)]`` (eq. 8), each term
normalised over the admissible candidates before weighting (the classic DWA normalisation:
``term_i / sum_j term_j``, so every term sums to 1 over the set and the weights alone set
their balance). Every raw term is non-negative, larger is better. Two optional terms of ours
(``progress``, ``path``) use the same shape; a weight of 0 disables a term.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np

from services.core.motion import wrap_angle

from .params import DWAParams, ParamsError

__all__ = ["CRITICS", "Context", "Critic", "CriticSpec", "Leg", "clearance_term", "critics",
           "heading_term", "leg_polyline", "make_context", "normalise", "path_term", "progress_term", "score",
           "velocity_term", "weights"]


class Leg(NamedTuple):
    """Where the AGV is on its key-point path: the current segment and the one after."""

    seg_from: tuple[float, float]  # [m] previous sub-target (start of the current segment)
    target: tuple[float, float]  # [m] current sub-target
    after: tuple[float, float] | None  # [m] the next sub-target, None when ``target`` is the goal
    rem_target: float  # [m] path length from ``target`` to the goal
    rem_after: float  # [m] path length from ``after`` to the goal


class Context(NamedTuple):
    """Everything a term may look at, for ``M`` candidates and ``T`` rollout steps.

    ``aim_x, aim_y`` is where each rollout's end should head: the current sub-target, as the
    paper has it, until the end comes within ``lookahead`` (along the path) of it; from there
    the aim slides on around the corner along the next segment, ``lookahead`` ahead of the
    end's projection on the path. The aim is continuous in the end position: with a fixed
    sub-target every fast rollout near a corner ends beyond it, 'faces away' and scores low,
    and the AGV crawls into every corner.
    """

    v: np.ndarray  # (M,) [m/s]
    w: np.ndarray  # (M,) [rad/s]
    xs: np.ndarray  # (M, T) [m] rollout positions
    ys: np.ndarray  # (M, T) [m]
    ths: np.ndarray  # (M, T) [rad]
    min_clear: np.ndarray  # (M,) [m] minimum clearance along the rollout, footprint radius removed
    target: tuple[float, float]  # [m] the current sub-target
    aim_x: np.ndarray  # (M,) [m] each rollout's aim point
    aim_y: np.ndarray  # (M,)
    off_path: np.ndarray  # (M,) [m] distance from each rollout's end to the path
    rem0: float  # [m] path length left now
    rem_end: np.ndarray  # (M,) [m] path length left from each rollout's end


def _on_path(px: np.ndarray, py: np.ndarray, pts: np.ndarray, cum: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """Arc length of the nearest point on the polyline ``pts`` and the distance to it [m].

    For each point and each segment ``a -> b``: ``t = clip(((p - a) . (b - a)) / |b - a|^2, 0, 1)``,
    ``d = |p - (a + t (b - a))|``; the segment with the smallest ``d`` wins, ties (within
    1e-9 m) going to the later segment, so that progress wins. Compiled: the numpy form was
    a handful of calls per segment on arrays of ~44 points.
    """
    px = np.ascontiguousarray(px, dtype=np.float64).reshape(-1)
    py = np.ascontiguousarray(py, dtype=np.float64).reshape(-1)
    return _on_path_kernel(px, py, np.ascontiguousarray(pts, dtype=np.float64),
                           np.ascontiguousarray(cum, dtype=np.float64))


@numba.njit(cache=True)
def _on_path_kernel(px, py, pts, cum):  # pragma: no cover - compiled
    n = px.shape[0]
    best_d = np.full(n, np.inf)
    best_s = np.zeros(n)
    for k in range(pts.shape[0] - 1):
        ax, ay, bx, by = pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1]
        dx, dy = bx - ax, by - ay
        l2 = dx * dx + dy * dy
        for i in range(n):
            t = ((px[i] - ax) * dx + (py[i] - ay) * dy) / l2
            t = min(max(t, 0.0), 1.0)
            d = math.hypot(px[i] - (ax + t * dx), py[i] - (ay + t * dy))
            if d <= best_d[i] + 1e-9:
                best_d[i] = d
                best_s[i] = cum[k] + t * (cum[k + 1] - cum[k])
    return best_s, best_d


def _point_at(s: np.ndarray, pts: np.ndarray, cum: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])


def leg_polyline(leg: Leg, p: DWAParams) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The polyline the rollouts are placed on: ``(points (P, 2), arc lengths (P,), s_target, rem_last)``.

    Previous sub-target, current one, next one. On the last leg the goal's segment is
    extended beyond the goal by ``v_max * horizon + lookahead``, so that a rollout ending past
    the goal still has an aim ahead of it (without it every fast rollout near the goal 'faces
    away' from it and the AGV crawls in; the speed profile does the stopping). ``s_target``
    is the arc length of the current sub-target; ``rem_last`` the path length beyond the last
    real point (the next sub-target), 0 on the last leg.
    """
    key = (leg, float(p.v_max), float(p.horizon), float(p.lookahead))
    hit = _POLYLINES.get(key)
    if hit is None:  # a leg stays the same for many cycles: built once (callers only read it)
        if len(_POLYLINES) >= 256:
            _POLYLINES.clear()
        hit = _POLYLINES[key] = _leg_polyline(leg, p)
    return hit


_POLYLINES: dict[tuple, tuple[np.ndarray, np.ndarray, float, float]] = {}


def _leg_polyline(leg: Leg, p: DWAParams) -> tuple[np.ndarray, np.ndarray, float, float]:
    pts = [leg.seg_from, leg.target] + ([leg.after] if leg.after is not None else [])
    poly = np.array(pts, dtype=float)
    seg = np.hypot(*(poly[1:] - poly[:-1]).T)
    poly = poly[np.concatenate([[True], seg > 1e-9])]
    if len(poly) < 2:  # degenerate leg (standing on the sub-target): a tiny segment at it
        poly = np.array([leg.target, leg.target], dtype=float) + np.array([[0.0, 0.0], [1e-9, 0.0]])
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*(poly[1:] - poly[:-1]).T))])
    if leg.after is not None:
        return poly, cum, float(cum[1]), float(leg.rem_after)
    u = (poly[-1] - poly[-2]) / max(cum[-1] - cum[-2], 1e-12)
    ext = p.v_max * p.horizon + p.lookahead
    poly = np.vstack([poly, poly[-1] + u * ext])
    return poly, np.append(cum, cum[-1] + ext), float(cum[-1]), 0.0


def make_context(v: np.ndarray, w: np.ndarray, xs: np.ndarray, ys: np.ndarray, ths: np.ndarray,
                 min_clear: np.ndarray, x0: float, y0: float, leg: Leg, p: DWAParams) -> Context:
    """Place every rollout's end on the path (current and next segment) and pick its aim point."""
    poly, cum, s_target, rem_last = leg_polyline(leg, p)
    s_end = float(cum[-1]) if leg.after is not None else s_target  # where the remaining length is 0
    xe, ye = xs[:, -1], ys[:, -1]
    s_e, d_e = _on_path(xe, ye, poly, cum)
    aim_s = np.where(s_target - s_e >= p.lookahead, s_target, np.minimum(s_e + p.lookahead, cum[-1]))
    ax, ay = _point_at(aim_s, poly, cum)
    s0, d0 = _on_path(np.array([x0]), np.array([y0]), poly, cum)
    rem0 = float(d0[0] + abs(s_end - s0[0]) + rem_last)
    rem_end = d_e + np.abs(s_end - s_e) + rem_last
    return Context(v, w, xs, ys, ths, min_clear, leg.target, ax, ay, d_e, rem0, rem_end)


def heading_term(c: Context, p: DWAParams) -> np.ndarray:
    """``head(v, w)``: ``pi`` minus the angle between the rollout's final heading and its aim [rad].

    Evaluated at the rollout's end pose, as classic DWA does (paper eq. 8, 'the angle between
    the predicted trajectory and the target point'); the aim is the current sub-target, or,
    within ``lookahead`` of it, the point that far along the path (``Context``). In ``[0, pi]``.
    """
    xe, ye, the = c.xs[:, -1], c.ys[:, -1], c.ths[:, -1]
    bearing = np.arctan2(c.aim_y - ye, c.aim_x - xe)
    return np.pi - np.abs(wrap_angle(bearing - the))


def clearance_term(c: Context, p: DWAParams) -> np.ndarray:
    """``dist(v, w)``: clearance [m] left around the footprint along the rollout, capped.

    The cap is ``clearance_cap``: farther than that from obstacles all rollouts are equal.
    """
    return np.clip(c.min_clear, 0.0, p.clearance_cap)


def velocity_term(c: Context, p: DWAParams) -> np.ndarray:
    """``vel(v, w)``: the forward speed [m/s] (reverse speeds score 0)."""
    return np.maximum(c.v, 0.0)


def progress_term(c: Context, p: DWAParams) -> np.ndarray:
    """Ours: how much of the path the rollout eats [m], ``rem(now) - rem(end) + v_max horizon`` (>= 0).

    Breaks the classic DWA stall, where the clearance of shorter (slower) rollouts outvotes
    the heading term near obstacles; measured along the path, so it also rewards rounding
    a corner rather than cutting toward it.
    """
    return np.maximum(c.rem0 - c.rem_end + p.v_max * p.horizon, 0.0)


def path_term(c: Context, p: DWAParams) -> np.ndarray:
    """Ours: nearness of the rollout's end to the path, ``cap - min(distance, cap)`` [m].

    Beyond ``path_cap`` the term is 0: it only pulls the AGV back toward the global path when
    it has drifted less than that; farther away the heading term alone leads.
    """
    return p.path_cap - np.minimum(c.off_path, p.path_cap)


Term = Callable[[Context, DWAParams], np.ndarray]


class CriticSpec(NamedTuple):
    """One registry entry: the scoring function and its weight when ``DWAParams`` names none."""

    fn: Term
    weight: float = 0.0  # [-] default for a critic without a named DWAParams field (0: off)


# The critic registry, name -> critic, in scoring order: eq. 8 (heading, clearance, velocity)
# and ours. Adding a critic is one entry here; its weight is then ``DWAParams.weights[name]``
# (or the entry's default). The five below keep their weights in named fields (params.NAMED_WEIGHTS).
CRITICS: dict[str, CriticSpec] = {
    "heading": CriticSpec(heading_term),
    "clearance": CriticSpec(clearance_term),
    "velocity": CriticSpec(velocity_term),
    "progress": CriticSpec(progress_term),
    "path": CriticSpec(path_term),
}


class Critic(NamedTuple):
    name: str
    weight: float
    fn: Term


def weights(p: DWAParams) -> dict[str, float]:
    """Critic name -> weight of every registered critic under ``p`` (the registry's order).

    Raises ``ParamsError`` for a weight given to a critic that is not registered.
    """
    table = p.weight_table()
    unknown = sorted(set(table) - set(CRITICS))
    if unknown:
        raise ParamsError(f"DWAParams.weights: unknown critic(s) {', '.join(map(repr, unknown))}; "
                          f"expected names of {', '.join(CRITICS)}")
    return {name: table.get(name, spec.weight) for name, spec in CRITICS.items()}


# params (frozen: a Struct never changes) -> its critics; every control cycle scores with them
_CRITICS_OF: dict[int, tuple[DWAParams, tuple[Critic, ...], tuple]] = {}


def critics(p: DWAParams) -> list[Critic]:
    """The registered critics with their weights under ``p``, in scoring order."""
    hit = _CRITICS_OF.get(id(p))
    registry = tuple(CRITICS.items())  # a critic registered later changes the answer
    if hit is not None and hit[0] is p and hit[2] == registry:
        return list(hit[1])
    out = [Critic(name, w, CRITICS[name].fn) for name, w in weights(p).items()]
    if len(_CRITICS_OF) >= 64:
        _CRITICS_OF.clear()
    _CRITICS_OF[id(p)] = (p, tuple(out), registry)
    return out


def normalise(raw: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``raw / sum(raw over mask)`` on the masked candidates, 0 elsewhere (and everywhere if the sum is 0)."""
    out = np.zeros_like(raw, dtype=float)
    sel = raw[mask]
    total = float(sel.sum()) if len(sel) else 0.0
    if total > 0.0:
        out[mask] = sel / total
    return out


def score(c: Context, admissible: np.ndarray, p: DWAParams) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Eq. 8 over all candidates: ``(total (M,), {term: weighted normalised score (M,)})``.

    Inadmissible candidates get ``-inf`` totals. The per-term arrays hold
    ``sigma * weight * normalised term`` so that they add up to the total.
    """
    total = np.zeros(c.v.shape[0])
    terms: dict[str, np.ndarray] = {}
    for cr in critics(p):
        if cr.weight == 0.0:
            continue
        part = p.sigma * cr.weight * normalise(cr.fn(c, p), admissible)
        terms[cr.name] = part
        total += part
    total = np.where(admissible, total, -np.inf)
    return total, terms
