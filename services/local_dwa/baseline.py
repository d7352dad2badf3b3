"""The same DWA evaluation as ``evaluate.evaluate``, written as textbook nested loops.

For ``agv-nav bench dwa`` (and a test that both choose the same command): loops over the
sampled ``v`` and ``w``, over the horizon step by step with eq. 4, over the 3 x 3
neighbourhood of the distance field and over every sensed point, then the same terms, the
same normalisation and the same argmax. Only the inputs are shared: the window samples
(``window.sample_axis``) and the precomputed nearest-blocked-cell arrays of ``StaticField``.
"""

from __future__ import annotations

import math

from .critics import Leg, leg_polyline
from .evaluate import collision_limit
from .params import DWAParams
from .rollout import ObstacleModel, StaticField
from .window import Window, sample_axis

__all__ = ["evaluate_loops"]


def _static_distance(f: StaticField, x: float, y: float) -> float:
    u = (x - f.ox) / f.res
    t = (y - f.oy) / f.res
    border = min(u, f.w - u, t, f.h - t)
    if not f.any_blocked:
        return border * f.res
    ci = min(max(math.floor(u), 0), f.w - 1)
    cj = min(max(math.floor(t), 0), f.h - 1)
    best = math.inf
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            ni = min(max(ci + di, 0), f.w - 1)
            nj = min(max(cj + dj, 0), f.h - 1)
            bi = int(f.near_i[nj, ni])
            bj = int(f.near_j[nj, ni])
            dx = max(bi - u, u - (bi + 1), 0.0)
            dy = max(bj - t, t - (bj + 1), 0.0)
            best = min(best, dx * dx + dy * dy)
    return min(math.sqrt(best), border) * f.res


def _clearance(model: ObstacleModel, pts: list[tuple[float, float]], x: float, y: float) -> float:
    d = _static_distance(model.static, x, y)
    for px, py in pts:
        d = min(d, math.hypot(px - x, py - y))
    return d


def _on_path(x: float, y: float, poly: list[tuple[float, float]], cum: list[float]) -> tuple[float, float]:
    best_d, best_s = math.inf, 0.0
    for k in range(len(poly) - 1):
        (ax, ay), (bx, by) = poly[k], poly[k + 1]
        dx, dy = bx - ax, by - ay
        t = min(max(((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
        d = math.hypot(x - (ax + t * dx), y - (ay + t * dy))
        if d <= best_d + 1e-9:
            best_d, best_s = d, cum[k] + t * (cum[k + 1] - cum[k])
    return best_s, best_d


def _point_at(s: float, poly: list[tuple[float, float]], cum: list[float]) -> tuple[float, float]:
    for k in range(len(poly) - 1):
        if s <= cum[k + 1] or k == len(poly) - 2:
            f = 0.0 if cum[k + 1] == cum[k] else min(max((s - cum[k]) / (cum[k + 1] - cum[k]), 0.0), 1.0)
            (ax, ay), (bx, by) = poly[k], poly[k + 1]
            return ax + f * (bx - ax), ay + f * (by - ay)
    return poly[-1]


def evaluate_loops(x: float, y: float, theta: float, v0: float, w0: float, win: Window, leg: Leg,
                   obstacles: ObstacleModel, radius: float, p: DWAParams) -> tuple[float, float, float]:
    """``(v, w, total)`` of the best admissible candidate (``(nan, nan, -inf)`` when none)."""
    pts = [(float(a), float(b)) for a, b in obstacles.points]
    T = p.steps
    c0 = _clearance(obstacles, pts, x, y)
    limit = collision_limit(c0, radius, p)
    poly_a, cum_a, s_target, rem_last = leg_polyline(leg, p)
    poly = [(float(a), float(b)) for a, b in poly_a]
    cum = [float(c) for c in cum_a]
    s_end = cum[-1] if leg.after is not None else s_target
    s0, d0 = _on_path(x, y, poly, cum)
    rem0 = d0 + abs(s_end - s0) + rem_last

    rows = []  # (v, w, heading, clearance, velocity, progress, path)
    for v in sample_axis(win.v_lo, win.v_hi, p.v_res, v0):
        for w in sample_axis(win.w_lo, win.w_hi, p.w_res, w0):
            v, w = float(v), float(w)
            px, py, th = x, y, theta
            min_clear, first_hit = math.inf, T
            for k in range(T):  # eq. 4, one step at a time
                px, py, th = px + v * math.cos(th) * p.dt, py + v * math.sin(th) * p.dt, th + w * p.dt
                c = _clearance(obstacles, pts, px, py)
                min_clear = min(min_clear, c)
                if c < limit and first_hit == T:
                    first_hit = k
            ahead = max(first_hit - 1, 0) * p.dt
            dist = abs(v) * ahead if first_hit < T else math.inf
            ang = abs(w) * ahead if first_hit < T else math.inf
            ok = (abs(v) <= math.sqrt(2 * dist * p.dec_v) + 1e-12
                  and abs(w) <= math.sqrt(2 * ang * p.dec_w) + 1e-12)  # eq. 7
            if p.strict_horizon and first_hit < T:
                ok = False
            if not ok:
                continue
            s_e, d_e = _on_path(px, py, poly, cum)
            aim_s = s_target if s_target - s_e >= p.lookahead else min(s_e + p.lookahead, cum[-1])
            ax, ay = _point_at(aim_s, poly, cum)
            err = math.atan2(ay - py, ax - px) - th
            err = (err + math.pi) % (2 * math.pi) - math.pi
            rem_end = d_e + abs(s_end - s_e) + rem_last
            rows.append((v, w, math.pi - abs(err), min(max(min_clear - radius, 0.0), p.clearance_cap),
                         max(v, 0.0), max(rem0 - rem_end + p.v_max * p.horizon, 0.0),
                         p.path_cap - min(d_e, p.path_cap)))
    if not rows:
        return math.nan, math.nan, -math.inf
    table = p.weight_table()  # the five terms of the rows above, by critic name
    weights = [table[n] for n in ("heading", "clearance", "velocity", "progress", "path")]
    sums = [sum(r[2 + i] for r in rows) for i in range(5)]
    best = (math.nan, math.nan, -math.inf)
    for r in rows:
        total = 0.0
        for i, wt in enumerate(weights):
            if wt != 0.0 and sums[i] > 0.0:
                total += p.sigma * wt * (r[2 + i] / sums[i])
        if total > best[2]:
            best = (r[0], r[1], total)
    return best
