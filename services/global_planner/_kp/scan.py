"""The visibility scan of the key-point graph, and the key points a query point joins.

``scan_visible`` finds the key points visible from a point ``o`` whose line from ``o`` is
tangent at them (paper Fig. 6: the "extreme" key points, whose line would cut into their own
obstacle, are excluded). It walks each requested quadrant ring by ring (Chebyshev rings
around ``o``) and keeps the directions shadowed by blocked cells already passed as a sorted
set of open intervals of the pseudo-angle ``t = y' / (x' + y')`` (``shadows.py``). A candidate
whose direction lies strictly inside a shadow is skipped; the others get the exact line check
of ``_kernels.segment_free``, so the shadow set only prunes and never decides. A quadrant
ends when the shadows cover it: the cost is the visible area, not the map. Lines along the
axes through ``o`` are walked separately when they run along a grid line.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import EPS, cell_blocked, point_blocked, segment_free

from .common import QSX, QSY, first_crossing, pa, taut_at
from .shadows import gaps, iv_full, iv_insert, iv_inside, iv_near_end, no_windows, ring_ranges

SHADOWS_ONLY = 16  # scan_visible's qmask flag: follow the shadows only (the reach)


@numba.njit(cache=True)
def _axis_walks(b, roles, ox, oy, out, nout, stamp, sv):
    """Lattice key points straight along the axes through o when o sits on a grid line."""
    h = b.shape[0]
    w = b.shape[1]
    reach = 0
    for d in range(4):
        if d < 2:  # +-x along y = Y
            Y = math.floor(oy + 0.5)
            if abs(oy - Y) >= EPS:
                continue
            s = 1 if d == 0 else -1
            X = math.floor(ox + EPS) + 1 if s > 0 else math.ceil(ox - EPS) - 1
            prev = ox
            steps = 0
            while 0 <= X <= w:
                m = 0.5 * (prev + X)
                ci = int(math.floor(m))
                if cell_blocked(b, ci, int(Y) - 1) and cell_blocked(b, ci, int(Y)):
                    break
                if point_blocked(b, float(X), float(Y)):
                    break
                steps += 1
                node = int(Y) * (w + 1) + int(X)
                if 0 <= Y <= h and roles[int(Y), int(X)] != 0 and stamp[node] != sv:
                    stamp[node] = sv
                    out[nout] = node
                    nout += 1
                prev = X
                X += s
        else:  # +-y along x = X
            X = math.floor(ox + 0.5)
            if abs(ox - X) >= EPS:
                continue
            s = 1 if d == 2 else -1
            Y = math.floor(oy + EPS) + 1 if s > 0 else math.ceil(oy - EPS) - 1
            prev = oy
            steps = 0
            while 0 <= Y <= h:
                m = 0.5 * (prev + Y)
                cj = int(math.floor(m))
                if cell_blocked(b, int(X) - 1, cj) and cell_blocked(b, int(X), cj):
                    break
                if point_blocked(b, float(X), float(Y)):
                    break
                steps += 1
                node = int(Y) * (w + 1) + int(X)
                if 0 <= X <= w and roles[int(Y), int(X)] != 0 and stamp[node] != sv:
                    stamp[node] = sv
                    out[nout] = node
                    nout += 1
                prev = Y
                Y += s
        if steps > reach:
            reach = steps
    return nout, reach


@numba.njit(cache=True)
def scan_visible(b, roles, lattice, ox, oy, qmask, out, nout, stamp, sv, lo, hi, gl, gh, wl, wh, nw):
    """Append to ``out`` the key points visible from ``o`` and tangent there; see the module doc.

    ``lattice``: key points are lattice points (corners) or cell centres. ``qmask``: bit k
    scans quadrant ``(QSX[k], QSY[k])``. ``nw[q] >= 0`` restricts quadrant q to the
    pseudo-angle windows ``[wl[q, k], wh[q, k]]`` (everything else starts shadowed; 0 windows
    skips the quadrant); ``nw[q] < 0`` scans it whole. Nodes already stamped ``sv`` are
    skipped. ``lo, hi`` (IV_CAP) and ``gl, gh`` (IV_CAP + 1) are scratch arrays. ``qmask``
    bit 4 (``SHADOWS_ONLY``): only follow the shadows, test no candidate and walk no axis (the
    reach alone; the shadows never depend on the candidates). Returns (new count, Chebyshev
    reach in cells).
    """
    h = b.shape[0]
    w = b.shape[1]
    reach = 0
    rmax = max(w, h) + 3
    cands = (qmask & SHADOWS_ONLY) == 0
    for q in range(4):
        if not (qmask >> q) & 1:
            continue
        sx = QSX[q]
        sy = QSY[q]
        ci, ex = first_crossing(ox, sx)
        cj, ey = first_crossing(oy, sy)
        if lattice:
            lag = 0 if (ex == 0.0 and ey == 0.0) else 1
        else:
            lag = 1 if max(ex, ey) <= 0.5 else 2
        n = 0
        if nw[q] == 0:
            continue
        if nw[q] > 0:  # start with everything outside the windows in shadow
            prev = -3.0
            for k in range(nw[q]):
                if wl[q, k] > prev:
                    n = iv_insert(lo, hi, n, prev, wl[q, k])
                if wh[q, k] > prev:
                    prev = wh[q, k]
            n = iv_insert(lo, hi, n, prev, 3.0)
        r = 0
        while r <= rmax:
            # (A) shadows of the blocked cells of ring r - lag that are not in shadow yet
            rc = r - lag
            if rc >= 0:
                m = gaps(lo, hi, n, gl, gh)
                for gi in range(m):
                    amin, amax, bmin, bmax = ring_ranges(gl[gi], gh[gi], ex, ey, rc)
                    for k in range(amin, amax + 1 + (bmax - bmin + 1 if bmax >= bmin else 0)):
                        if k <= amax:
                            a = k
                            bb = rc
                        else:
                            a = rc
                            bb = bmin + k - amax - 1
                        x1 = ex + a
                        y1 = ey + bb
                        if x1 <= 0.0 or y1 <= 0.0:
                            continue
                        i = ci + a - 1 if sx > 0 else ci - a
                        j = cj + bb - 1 if sy > 0 else cj - bb
                        if not cell_blocked(b, i, j):
                            continue
                        x0 = x1 - 1.0
                        y0 = y1 - 1.0
                        tlo = pa(x1, y0) if y0 >= 0.0 else -1.0
                        thi = pa(x0, y1) if x0 >= 0.0 else 2.0
                        n = iv_insert(lo, hi, n, tlo, thi)
            rc_done = r - lag
            # (B) candidates of ring r in the gaps between the shadows
            m = gaps(lo, hi, n, gl, gh) if cands else 0
            for gi in range(m):
                amin, amax, bmin, bmax = ring_ranges(gl[gi], gh[gi], ex, ey, r)
                for k in range(amin, amax + 1 + (bmax - bmin + 1 if bmax >= bmin else 0)):
                    if k <= amax:
                        a = k
                        bb = r
                    else:
                        a = r
                        bb = bmin + k - amax - 1
                    if lattice:
                        xp = ex + a
                        yp = ey + bb
                        if xp == 0.0 or yp == 0.0:
                            continue  # on an axis: the walks handle it
                        X = ci + a if sx > 0 else ci - a
                        Y = cj + bb if sy > 0 else cj - bb
                        if X < 0 or Y < 0 or X > w or Y > h:
                            continue
                        role = roles[Y, X]
                        if role == 0:
                            continue
                        node = Y * (w + 1) + X
                        px = float(X)
                        py = float(Y)
                    else:
                        xp = ex + a - 0.5
                        yp = ey + bb - 0.5
                        if xp < 0.0 or yp < 0.0 or xp + yp <= 0.0:
                            continue
                        i = ci + a - 1 if sx > 0 else ci - a
                        j = cj + bb - 1 if sy > 0 else cj - bb
                        if i < 0 or j < 0 or i >= w or j >= h:
                            continue
                        role = roles[j, i]
                        if role == 0:
                            continue
                        node = j * w + i
                        px = i + 0.5
                        py = j + 0.5
                    if stamp[node] == sv:
                        continue
                    tp = pa(xp, yp)
                    if iv_inside(lo, hi, n, tp):
                        continue
                    stamp[node] = sv
                    if not taut_at(role, px - ox, py - oy):
                        continue
                    if n >= lo.shape[0] - 1 or iv_near_end(lo, hi, n, tp, 1e-9):
                        ok = segment_free(b, ox, oy, px, py)  # grazes a shadow edge: exact check
                    elif rc_done < 0:
                        ok = segment_free(b, ox, oy, px, py)
                    else:
                        # up to Chebyshev (ex + rc, ey + rc) the shadows are exact and clear;
                        # only the rest of the segment needs the cell walk
                        t0 = 1.0
                        if xp > 0.0:
                            t0 = min(t0, (ex + rc_done) / xp)
                        if yp > 0.0:
                            t0 = min(t0, (ey + rc_done) / yp)
                        if t0 >= 1.0:
                            ok = True
                        else:
                            ok = segment_free(b, ox + t0 * (px - ox), oy + t0 * (py - oy), px, py)
                    if ok:
                        out[nout] = node
                        nout += 1
            if iv_full(lo, hi, n):
                break
            r += 1
        if r > reach:
            reach = r
    if lattice and cands:
        nout, walk = _axis_walks(b, roles, ox, oy, out, nout, stamp, sv)
        if walk > reach:
            reach = walk
    return nout, reach


@numba.njit(cache=True)
def visible_from(b, roles, lattice, x, y, out, stamp, sv, lo, hi, gl, gh, nxy):
    """Key points visible from (x, y) in every direction (``scan_visible`` with stamp ``sv``)
    and their distances: (ids, costs)."""
    wl, wh, nw = no_windows()
    m, _ = scan_visible(b, roles, lattice, x, y, 15, out, 0, stamp, sv, lo, hi, gl, gh, wl, wh, nw)
    ids = out[:m].copy()
    cost = np.empty(m, dtype=np.float64)
    for k in range(m):
        cost[k] = math.sqrt((nxy[ids[k], 0] - x) ** 2 + (nxy[ids[k], 1] - y) ** 2)
    return ids, cost


@numba.njit(cache=True)
def side_points(b, roles, lattice, x, y, cx, cy, centre, out, stamp, sv, lo, hi, gl, gh, nxy):
    """The key points a query point (x, y) joins: (ids, costs, via flags, last stamp used).

    Those visible from it (``visible_from``, stamp ``sv + 1``) and, when ``centre``, also
    those visible from its cell centre (cx, cy) (stamp ``sv + 2``) at the cost through the
    centre (via 1); a point seen both ways keeps the cheaper cost (on a tie the direct one),
    and the merged lists are ordered by id.
    """
    ids, cost = visible_from(b, roles, lattice, x, y, out, stamp, sv + 1, lo, hi, gl, gh, nxy)
    if not centre:
        return ids, cost, np.zeros(ids.shape[0], dtype=np.int8), sv + 1
    ids2, cost2 = visible_from(b, roles, lattice, cx, cy, out, stamp, sv + 2, lo, hi, gl, gh, nxy)
    d = math.hypot(cx - x, cy - y)
    n1 = ids.shape[0]
    n = n1 + ids2.shape[0]
    ai = np.empty(n, dtype=np.int64)
    ac = np.empty(n, dtype=np.float64)
    ai[:n1] = ids
    ac[:n1] = cost
    ai[n1:] = ids2
    ac[n1:] = cost2 + d
    order = np.argsort(ai, kind="mergesort")  # stable: a direct entry precedes its via twin
    rid = np.empty(n, dtype=np.int64)
    rc = np.empty(n, dtype=np.float64)
    rv = np.empty(n, dtype=np.int8)
    m = 0
    for t in range(n):
        k = order[t]
        if m > 0 and rid[m - 1] == ai[k]:
            if ac[k] < rc[m - 1]:
                rc[m - 1] = ac[k]
                rv[m - 1] = 1 if k >= n1 else 0
            continue
        rid[m] = ai[k]
        rc[m] = ac[k]
        rv[m] = 1 if k >= n1 else 0
        m += 1
    return rid[:m].copy(), rc[:m].copy(), rv[:m].copy(), sv + 2
