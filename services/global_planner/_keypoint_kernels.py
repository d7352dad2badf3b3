"""Numba kernels of the key-point A*: the visibility scan, the graph build, the search.

Node ids: lattice point ``(X, Y)`` -> ``Y * (W + 1) + X`` ("corners"), cell ``(i, j)`` ->
``j * W + i`` ("cells", "paper"); ``roles`` is the 2-D role array of ``keypoints.py``.

``scan_visible`` finds the key points visible from a point ``o`` whose line from ``o`` is
tangent at them (paper Fig. 6: the "extreme" key points, whose line would cut into their own
obstacle, are excluded). It walks each requested quadrant ring by ring (Chebyshev rings
around ``o``) and keeps the directions shadowed by blocked cells already passed as a sorted
set of open intervals of the pseudo-angle ``t = y' / (x' + y')`` (monotone in the angle).
A candidate whose direction lies strictly inside a shadow is skipped; the others get the exact
line check of ``_kernels.segment_free``, so the shadow set only prunes and never decides. A
quadrant ends when the shadows cover it: the cost is the visible area, not the map. Lines
along the axes through ``o`` are walked separately when they run along a grid line.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import EPS, cell_blocked, point_blocked, segment_free

from ._kernels import heap_pop, heap_push, heap_reserve, heuristic


@numba.njit(cache=True, inline="always")
def _first_crossing(o: float, s: int) -> tuple[int, float]:
    """The first lattice line at or beyond ``o`` in direction ``s`` (> 0: up) and its distance
    (0 when ``o`` lies within EPS of it)."""
    if s > 0:
        c = math.ceil(o)
        e = c - o
    else:
        c = math.floor(o)
        e = o - c
    if e < EPS:
        e = 0.0
    return c, e


SHADOWS_ONLY = 16  # scan_visible's qmask flag: follow the shadows only (the reach)
IV_CAP = 4096  # shadow intervals per quadrant; beyond it a shadow is dropped (pruning only)
QSX = np.array([1, -1, -1, 1], dtype=np.int64)
QSY = np.array([1, 1, -1, -1], dtype=np.int64)


@numba.njit(cache=True, inline="always")
def _pa(x: float, y: float) -> float:
    return y / (x + y)


@numba.njit(cache=True)
def _iv_insert(lo: np.ndarray, hi: np.ndarray, n: int, a: float, c: float) -> int:
    """Union the open interval (a, c) into the sorted disjoint set; returns the new size."""
    # first interval ending after a (binary search: hi is sorted too)
    i = 0
    k = n
    while i < k:
        m = (i + k) >> 1
        if hi[m] <= a:
            i = m + 1
        else:
            k = m
    if i < n and lo[i] <= a and c <= hi[i]:
        return n  # already inside one shadow
    j = i
    while j < n and lo[j] < c:
        if lo[j] < a:
            a = lo[j]
        if hi[j] > c:
            c = hi[j]
        j += 1
    if j - i == 1:
        lo[i] = a
        hi[i] = c
        return n
    if j == i:
        if n >= lo.shape[0]:
            return n
        for k in range(n, i, -1):
            lo[k] = lo[k - 1]
            hi[k] = hi[k - 1]
        lo[i] = a
        hi[i] = c
        return n + 1
    lo[i] = a
    hi[i] = c
    shift = j - i - 1
    for k in range(j, n):
        lo[k - shift] = lo[k]
        hi[k - shift] = hi[k]
    return n - shift


@numba.njit(cache=True)
def _iv_inside(lo: np.ndarray, hi: np.ndarray, n: int, t: float) -> bool:
    """True when t lies strictly inside one interval (binary search)."""
    a = 0
    b = n
    while a < b:
        m = (a + b) >> 1
        if lo[m] < t:
            a = m + 1
        else:
            b = m
    k = a - 1
    return k >= 0 and t < hi[k]


@numba.njit(cache=True)
def _iv_near_end(lo: np.ndarray, hi: np.ndarray, n: int, t: float, tol: float) -> bool:
    """True when t (outside every interval) is within tol of an interval end."""
    a = 0
    b = n
    while a < b:
        m = (a + b) >> 1
        if lo[m] < t:
            a = m + 1
        else:
            b = m
    if a - 1 >= 0 and t - hi[a - 1] <= tol:
        return True
    return a < n and lo[a] - t <= tol


@numba.njit(cache=True)
def _iv_full(lo: np.ndarray, hi: np.ndarray, n: int) -> bool:
    """The shadows cover every direction of the quadrant, leaving no gap, not even one of
    zero width: a line through the point where two shadows touch (a graze) may see on."""
    return n == 1 and lo[0] <= 0.0 and hi[0] >= 1.0


@numba.njit(cache=True)
def _gaps(lo: np.ndarray, hi: np.ndarray, n: int, gl: np.ndarray, gh: np.ndarray) -> int:
    """The closed gaps between the shadows that meet [0, 1]; returns their number."""
    m = 0
    prev = -3.0
    for k in range(n + 1):
        nxt = lo[k] if k < n else 3.0
        if nxt >= 0.0 and prev <= 1.0 and nxt >= prev:
            gl[m] = max(prev, 0.0)
            gh[m] = min(nxt, 1.0)
            m += 1
        if k < n:
            prev = hi[k]
    return m


@numba.njit(cache=True)
def _ring_ranges(g0: float, g1: float, ex: float, ey: float, r: int):
    """Positions of ring r whose cell or point may lie in pseudo-angles [g0, g1] (padded).

    Top row (a, r), a in [amin, amax]; right column (r, b), b in [bmin, bmax]. A feature of
    the top row spans x' in [ex + a - 1, ex + a], y' in [ey + r - 1, ey + r]; t = y' / (x' + y')
    is in the gap when x' lies between y' (1 - g1) / g1 and y' (1 - g0) / g0.
    """
    g0 -= 1e-9
    g1 += 1e-9
    ylo = ey + r - 1.0
    yhi = ey + r
    xlo = ex + r - 1.0
    xhi = ex + r
    if g1 >= 1.0 or ylo <= 0.0:
        amin = 0
    elif g1 <= 0.0:
        amin = r + 1
    else:
        amin = max(0, int(math.floor(ylo * (1.0 - g1) / g1 - ex)) - 1)
    if g0 <= 0.0:
        amax = r
    else:
        amax = min(r, int(math.ceil(yhi * (1.0 - g0) / g0 - ex + 1.0)) + 1)
    if g0 <= 0.0 or xlo <= 0.0:
        bmin = 0
    elif g0 >= 1.0:
        bmin = r
    else:
        bmin = max(0, int(math.floor(xlo * g0 / (1.0 - g0) - ey)) - 1)
    if g1 >= 1.0:
        bmax = r - 1
    else:
        bmax = min(r - 1, int(math.ceil(xhi * g1 / (1.0 - g1) - ey + 1.0)) + 1)
    if amax < amin:
        amax = amin - 1  # empty top row: the combined index runs over the column only
    return amin, amax, bmin, bmax


@numba.njit(cache=True, inline="always")
def _taut_at(role: int, dx: float, dy: float) -> bool:
    """The line of direction (dx, dy) through a key point does not cut into one of its obstacles."""
    p = dx * dy
    if p == 0.0:
        return True
    for k in range(4):
        if role & (1 << k):
            if QSX[k] * QSY[k] * p < 0.0:
                return True
    # obstacle beside the point (E/W, N/S): the line must be at least as steep as 45 degrees
    if role & 80 and abs(dy) >= abs(dx):
        return True
    if role & 160 and abs(dx) >= abs(dy):
        return True
    return False


@numba.njit(cache=True)
def taut_quadrants(role: int) -> int:
    """Quadrant mask of the directions leaving a key point tangentially (both neighbours of each role)."""
    if role & 240:
        return 15
    m = 0
    for k in range(4):
        if role & (1 << k):
            m |= 1 << ((k + 1) & 3)
            m |= 1 << ((k + 3) & 3)
    return m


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


@numba.njit(cache=True, nogil=True)
def scan_scratch():  # pragma: no cover - compiled
    """The interval scratch arrays of one scan (one per thread): ``lo, hi`` (IV_CAP) and
    ``gl, gh`` (IV_CAP + 1), as ``scan_visible`` takes them."""
    return (np.empty(IV_CAP, dtype=np.float64), np.empty(IV_CAP, dtype=np.float64),
            np.empty(IV_CAP + 1, dtype=np.float64), np.empty(IV_CAP + 1, dtype=np.float64))


@numba.njit(cache=True, nogil=True)
def no_windows():  # pragma: no cover - compiled
    """``scan_visible``'s angular windows ``wl, wh, nw`` meaning "none: scan whole quadrants"."""
    wl = np.empty((4, 1), dtype=np.float64)
    return wl, np.empty((4, 1), dtype=np.float64), np.full(4, -1, dtype=np.int64)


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
        ci, ex = _first_crossing(ox, sx)
        cj, ey = _first_crossing(oy, sy)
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
                    n = _iv_insert(lo, hi, n, prev, wl[q, k])
                if wh[q, k] > prev:
                    prev = wh[q, k]
            n = _iv_insert(lo, hi, n, prev, 3.0)
        r = 0
        while r <= rmax:
            # (A) shadows of the blocked cells of ring r - lag that are not in shadow yet
            rc = r - lag
            if rc >= 0:
                m = _gaps(lo, hi, n, gl, gh)
                for gi in range(m):
                    amin, amax, bmin, bmax = _ring_ranges(gl[gi], gh[gi], ex, ey, rc)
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
                        tlo = _pa(x1, y0) if y0 >= 0.0 else -1.0
                        thi = _pa(x0, y1) if x0 >= 0.0 else 2.0
                        n = _iv_insert(lo, hi, n, tlo, thi)
            rc_done = r - lag
            # (B) candidates of ring r in the gaps between the shadows
            m = _gaps(lo, hi, n, gl, gh) if cands else 0
            for gi in range(m):
                amin, amax, bmin, bmax = _ring_ranges(gl[gi], gh[gi], ex, ey, r)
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
                    tp = _pa(xp, yp)
                    if _iv_inside(lo, hi, n, tp):
                        continue
                    stamp[node] = sv
                    if not _taut_at(role, px - ox, py - oy):
                        continue
                    if n >= lo.shape[0] - 1 or _iv_near_end(lo, hi, n, tp, 1e-9):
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
            if _iv_full(lo, hi, n):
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
def node_pos(node, w, lattice):
    if lattice:
        return float(node % (w + 1)), float(node // (w + 1))
    return node % w + 0.5, node // w + 0.5


@numba.njit(cache=True, inline="always")
def pangle(dx: float, dy: float) -> float:
    """Pseudo-angle of the direction (dx, dy) in [0, 4): increases counter-clockwise from +x
    like the angle / 90 degrees, quadrant q (``floor``) = 0: dx > 0, dy >= 0; 1: dx <= 0, dy > 0;
    2: dx < 0, dy <= 0; 3: dx >= 0, dy < 0. Two whole-cell offsets have equal pseudo-angles
    exactly when they point the same way (a correctly rounded division of equal ratios)."""
    if dy >= 0.0 and dx > 0.0:
        return dy / (dx + dy)
    if dx <= 0.0 and dy > 0.0:
        return 1.0 + (-dx) / (dy - dx)
    if dy <= 0.0 and dx < 0.0:
        return 2.0 + (-dy) / (-dx - dy)
    return 3.0 + dx / (dx - dy)


@numba.njit(cache=True, inline="always")
def _before(key, ln, a, c):
    """Edge a sorts before edge c: smaller pseudo-angle, then shorter."""
    return key[a] < key[c] or (key[a] == key[c] and ln[a] < ln[c])


@numba.njit(cache=True, inline="always")
def _nearest_first(order, key, ln):
    """``order`` (indices sorted by ``key``, stably): within each run of equal keys (edges in
    one direction, nodes on one ray) put the smaller ``ln`` first, in place (stable)."""
    n = order.shape[0]
    k = 0
    while k < n:
        z = k + 1
        while z < n and key[order[z]] == key[order[k]]:
            z += 1
        for a in range(k + 1, z):
            x = order[a]
            c = a
            while c > k and ln[order[c - 1]] > ln[x]:
                order[c] = order[c - 1]
                c -= 1
            order[c] = x
        k = z


@numba.njit(cache=True)
def _emit(out, m0, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n):
    """Append the edges from (ox, oy) to the nodes ``out[:m]`` at ``pool_n``, sorted by the
    pseudo-angle of their direction (then by length): the search finds the edges of a turn's
    angular range by binary search. ``out[:m0]`` are already in that order (the edges an
    update kept): only the rest is sorted, then merged in. Returns the new pool size (the
    pool must have room)."""
    key = np.empty(m, dtype=np.float64)
    ln = np.empty(m, dtype=np.float64)
    for k in range(m):
        vx, vy = node_pos(out[k], w, lattice)
        key[k] = pangle(vx - ox, vy - oy)
        ln[k] = math.sqrt((vx - ox) ** 2 + (vy - oy) ** 2)
    order = np.empty(m, dtype=np.int64)
    tail = m0 + np.argsort(key[m0:m], kind="mergesort")
    nt = m - m0
    _nearest_first(tail, key, ln)  # equal directions (nodes on one ray): nearest first
    a = 0
    c = 0
    for k in range(m):  # merge the kept run 0..m0 with the sorted tail
        if c >= nt or (a < m0 and not _before(key, ln, tail[c], a)):
            order[k] = a
            a += 1
        else:
            order[k] = tail[c]
            c += 1
    for k in range(m):
        v = out[order[k]]
        vx, vy = node_pos(v, w, lattice)
        pool_nb[pool_n] = v
        pool_len[pool_n] = ln[order[k]]
        pool_d[pool_n, 0] = round(vx - ox)  # exact: node offsets are whole cells
        pool_d[pool_n, 1] = round(vy - oy)
        pool_n += 1
    return pool_n


@numba.njit(cache=True)
def _grow(pool_nb, pool_len, pool_d, pool_n, m):
    """Larger copies of the edge pool arrays with room for ``m`` more edges."""
    cap = max(2 * pool_nb.shape[0], pool_n + m + 1024)
    nb2 = np.empty(cap, dtype=pool_nb.dtype)
    ln2 = np.empty(cap, dtype=np.float64)
    d2 = np.empty((cap, 2), dtype=pool_d.dtype)
    nb2[:pool_n] = pool_nb[:pool_n]
    ln2[:pool_n] = pool_len[:pool_n]
    d2[:pool_n] = pool_d[:pool_n]
    return nb2, ln2, d2


@numba.njit(cache=True, inline="always")
def _begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, clear):
    """The start of a pass's work at node ``u``: ``(role, ox, oy, sv)``, ``u`` stamped with the
    next stamp. A node that is no longer a key point (role 0) gets no stamp and, when
    ``clear``, an empty edge list and no scan reach."""
    role = rflat[u]
    if role == 0:
        if clear:
            cnt[u] = 0
            reach[u] = -1
        return role, 0.0, 0.0, sv
    sv += 1
    ox, oy = node_pos(u, w, lattice)
    stamp[u] = sv
    return role, ox, oy, sv


@numba.njit(cache=True, nogil=True)
def scan_nodes(b, roles, lattice, nodes, stamp, sv0, pool_nb, pool_len, pool_d, pool_n, ptr, cnt, reach):
    """Scan from every node in ``nodes`` (tangent directions only) and append its edge list.

    Lists go to the end of the pool (``ptr``/``cnt`` per node); when the pool is full the
    arrays are grown. ``pool_d`` (cap, 2) holds each edge's offset (dx, dy) [cells], whole
    numbers in every mode, so that the search reads an edge's direction from the pool instead
    of looking up the far node. Returns (pool_nb, pool_len, pool_d, pool_n, last stamp used).
    Releases the GIL: a build scans slices of the nodes on several threads, each with its own
    arrays (one node's scan depends on no other's), and joins them in node order.
    """
    w = b.shape[1]
    rflat = roles.ravel()
    out = np.empty(rflat.shape[0], dtype=np.int64)
    lo, hi, gl, gh = scan_scratch()
    wl0, wh0, nw0 = no_windows()
    sv = sv0
    for u in nodes:
        role, ox, oy, sv = _begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
        if role == 0:
            continue
        m, rr = scan_visible(
            b, roles, lattice, ox, oy, taut_quadrants(role), out, 0, stamp, sv, lo, hi, gl, gh, wl0, wh0, nw0
        )
        if pool_n + m > pool_nb.shape[0]:
            pool_nb, pool_len, pool_d = _grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        reach[u] = rr
        pool_n = _emit(out, 0, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
    return pool_nb, pool_len, pool_d, pool_n, sv


@numba.njit(cache=True, inline="always")
def _h(hkind, dx, dy, lm, lmg, sel, v):
    h = heuristic(hkind, dx, dy)
    for j in range(sel.shape[0]):
        k = sel[j]
        a = lmg[k]
        c = lm[v, k]
        if a == np.inf or c == np.inf:
            if a != c:
                return np.inf  # v and the goal lie in different components
            continue
        # only L -> goal minus L -> v: the graph distance to v over-estimates the true one
        # (its last edge must be tangent at v), which keeps this bound and never the reverse
        if a - c > h:
            h = a - c
    return h


@numba.njit(cache=True, nogil=True)
def landmark_distances(ptr, cnt, pool_nb, pool_len, rflat, sources):
    """Dijkstra over the key-point graph from each source node: (L, N) distances."""
    n = ptr.shape[0]
    out = np.full((sources.shape[0], n), np.inf)
    cap = 1 << 16
    for li in range(sources.shape[0]):
        d = out[li]
        done = np.zeros(n, dtype=np.bool_)
        hk = np.empty(cap, dtype=np.float64)
        hv = np.empty(cap, dtype=np.int64)
        d[sources[li]] = 0.0
        size = heap_push(hk, hv, 0, 0.0, sources[li])
        while size > 0:
            u = hv[0]
            size = heap_pop(hk, hv, size)
            if done[u]:
                continue
            done[u] = True
            du = d[u]
            for e in range(ptr[u], ptr[u] + cnt[u]):
                v = pool_nb[e]
                if rflat[v] == 0 or done[v]:
                    continue
                nd = du + pool_len[e]
                if nd < d[v]:
                    d[v] = nd
                    hk, hv = heap_reserve(hk, hv, size)
                    size = heap_push(hk, hv, size, nd, v)
    return out


@numba.njit(cache=True, inline="always")
def _landmarks_via(lm, ids, cost):
    """(L,) distance from each landmark to a query point through its key points ``ids``."""
    nl = lm.shape[1]
    out = np.full(nl, np.inf)
    for k in range(ids.shape[0]):
        v = ids[k]
        for j in range(nl):
            c = lm[v, j] + cost[k]
            if c < out[j]:
                out[j] = c
    return out


@numba.njit(cache=True)
def landmark_bounds(lm, g_ids, g_cost, s_ids, s_cost, active):
    """The landmarks a query reads: (``lmg`` (L,) landmark -> goal through the goal's visible
    key points, ``sel``: the ``active`` landmarks with the best lower bounds on the
    start-goal distance, ``d(L, goal) - d(L, start)``, ties in landmark order)."""
    nl = lm.shape[1]
    lmg = _landmarks_via(lm, g_ids, g_cost)
    lms = _landmarks_via(lm, s_ids, s_cost)
    key = np.empty(nl, dtype=np.float64)
    for j in range(nl):
        finite = lmg[j] < np.inf and lms[j] < np.inf
        key[j] = -(lmg[j] - lms[j]) if finite else np.inf
    order = np.argsort(key, kind="mergesort")
    return lmg, order[: min(active, nl)].copy()


@numba.njit(cache=True, inline="always")
def _first_angle_at(pool_d, a, b, t):
    """First edge in [a, b) (sorted by pseudo-angle) whose direction's pseudo-angle is >= t."""
    while a < b:
        m = (a + b) >> 1
        if pangle(float(pool_d[m, 0]), float(pool_d[m, 1])) < t:
            a = m + 1
        else:
            b = m
    return a


@numba.njit(cache=True)
def search(
    rflat,
    w,
    lattice,
    ptr,
    cnt,
    pool_nb,
    pool_len,
    pool_d,
    s_ids,
    s_cost,
    s_via,
    g_ids,
    g_cost,
    g_via,
    direct,
    direct_via,
    gx,
    gy,
    hkind,
    g,
    parent,
    via,
    seen,
    closed,
    gstamp,
    gcost,
    gvia,
    sv,
    hk,
    hv,
    path,
    prune,
    lm,
    lmg,
    sel,
    nxy,
    b,
    lazy,
    gcx,
    gcy,
    gcd,
    hw,
    lazy_cap,
    roles,
    stamp,
    scan_sv,
):
    """A* over the key-point graph (paper 2.3, Fig. 7): G Euclidean (eq. 2), H by ``hkind`` (eq. 3).

    Virtual start: its successors are ``s_ids`` at ``s_cost``; ``g_ids`` reach the goal at
    ``g_cost``; ``direct`` (inf if none) is the start-goal cost. Returns (status, expanded,
    path length in ``path`` ids, goal-side via flag, start-side via flag of the first node):
    status 1 found, 0 no path, -1 heap full (caller grows it and retries).

    ``prune``: only follow edges that turn around the node's own obstacle (a shortest path
    is taut: it bends toward the corner it wraps, never away from it). Exact for an admissible
    heuristic in corners mode; the caller re-runs without it if it finds nothing.

    ``nxy`` (N, 2): node positions [cells] (a lookup is cheaper than the id division).
    ``lm`` (N, L) graph distances from L landmarks and ``lmg`` (L,) their distances to the
    goal: H is raised to max over the landmarks ``sel`` of (lmg - lm[v, :]) (the triangle
    inequality, still admissible and consistent: a maximum of consistent bounds), used with
    the Euclidean heuristic only; an empty ``sel`` disables it.

    ``lazy``: ``g_ids`` is not given; instead each expanded node tests its own line to the goal
    (tangent at the node, as the goal's scan would accept it, then the exact line check on
    ``b``) and, when ``gcd >= 0``, to the goal cell's centre ``(gcx, gcy)``, which lies ``gcd``
    from the goal. Only expanded nodes are ever connected, so this gives the same goal costs
    as a scan from the goal, at the price of a line check per expansion that could still
    improve the best cost (most stop within a few cells) instead of a scan of the goal's whole
    visible area.

    ``lazy_cap``: after this many expansions a lazy search scans the goal (``side_points``
    with ``roles``, ``stamp`` and scan stamps ``scan_sv + 1``, ``+ 2``; ``path`` is its scratch
    until the end) and reads the goal costs of the nodes it expands from then on from it: the
    same costs, so the same result; the line checks of a long lazy search cost more than one
    scan of the goal (random512 cells: 2 ms of line checks against a 50 us scan).

    ``hw`` >= 1 weights H in the queue's key (weighted A*, nodes not reopened): with the
    Euclidean heuristic the path found is at most ``hw`` times the shortest one (Likhachev,
    Gordon and Thrun, ARA*, 2003: a consistent H keeps that bound without re-expansions);
    ``hw = 1`` is plain A*.
    """
    size = 0
    expanded = 0
    best = direct
    best_par = -1
    best_via = direct_via
    rs = np.empty(8, dtype=np.int64)
    re = np.empty(8, dtype=np.int64)
    wlo = np.empty(8, dtype=np.float64)
    whi = np.empty(8, dtype=np.float64)
    for k in range(g_ids.shape[0]):
        v = g_ids[k]
        gstamp[v] = sv
        gcost[v] = g_cost[k]
        gvia[v] = g_via[k]
    for k in range(s_ids.shape[0]):
        v = s_ids[k]
        if seen[v] != sv or s_cost[k] < g[v]:
            seen[v] = sv
            g[v] = s_cost[k]
            parent[v] = -1
            via[v] = s_via[k]
            vx, vy = (nxy[v, 0], nxy[v, 1])
            if size >= hk.shape[0]:
                return -1, expanded, 0, 0, 0
            size = heap_push(hk, hv, size, g[v] + hw * _h(hkind, gx - vx, gy - vy, lm, lmg, sel, v), v)
    goal = -2
    if best < np.inf:
        size = heap_push(hk, hv, size, best, goal)
    while size > 0:
        f = hk[0]
        u = hv[0]
        size = heap_pop(hk, hv, size)
        if u == goal:
            if f > best:
                continue
            # reconstruct: goal <- best_par <- ... <- start
            n = 0
            x = best_par
            sv_first = 0
            while x >= 0:
                path[n] = x
                n += 1
                sv_first = via[x]
                x = parent[x]
            return 1, expanded, n, best_via, sv_first
        if closed[u] == sv:
            continue
        closed[u] = sv
        expanded += 1
        if lazy and expanded > lazy_cap:  # a long search: scan the goal once from now on
            lo_, hi_, gl_, gh_ = scan_scratch()
            gi, gk, gv, _ = side_points(
                b, roles, lattice, gx, gy, gcx, gcy, gcd >= 0.0, path, stamp, scan_sv, lo_, hi_, gl_, gh_, nxy
            )
            for k in range(gi.shape[0]):
                v = gi[k]
                gstamp[v] = sv
                gcost[v] = gk[k]
                gvia[v] = gv[k]
            lazy = False
        gu = g[u]
        # u's own connection to the goal: straight, or (cells, paper) through the goal's cell centre
        cand = np.inf
        cvia = 0
        if lazy:
            ux, uy = (nxy[u, 0], nxy[u, 1])
            ru = rflat[u]
            c = gu + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2)
            if c < best and _taut_at(ru, gx - ux, gy - uy) and segment_free(b, ux, uy, gx, gy):
                cand = c
            if gcd >= 0.0:
                c = gu + math.sqrt((gcx - ux) ** 2 + (gcy - uy) ** 2) + gcd
                ok = c < min(best, cand) and _taut_at(ru, gcx - ux, gcy - uy)
                if ok and segment_free(b, ux, uy, gcx, gcy):
                    cand = c
                    cvia = 1
        elif gstamp[u] == sv:
            cand = gu + gcost[u]
            cvia = gvia[u]
        if cand < best:
            best = cand
            best_par = u
            best_via = cvia
            if size >= hk.shape[0]:
                return -1, expanded, 0, 0, 0
            size = heap_push(hk, hv, size, cand, goal)
        p0 = ptr[u]
        p1 = p0 + cnt[u]
        turn = prune and parent[u] >= 0
        dix = 0.0
        diy = 0.0
        left = False  # turning left (cross > 0) wraps one of u's obstacles
        right = False
        nr = 1  # edges looked at: the ranges [rs[k], re[k])
        rs[0] = p0
        re[0] = p1
        if turn:
            ux, uy = (nxy[u, 0], nxy[u, 1])
            qx, qy = (nxy[parent[u], 0], nxy[parent[u], 1])
            dix = ux - qx
            diy = uy - qy
            ru = rflat[u]
            for k in range(4):
                if ru & (1 << k):
                    a = dix * QSY[k] - diy * QSX[k]
                    if a > 0.0:
                        left = True
                    elif a < 0.0:
                        right = True
            if ru < 16 and p1 - p0 > 12:  # short lists: the exact test alone is cheaper
                # obstacle quadrant k spans pseudo-angles (k, k + 1): a taut turn around it
                # stays in the incoming direction's quadrant, up to the obstacle's near side
                pin = pangle(dix, diy)
                nwin = 0
                for k in range(4):
                    if ru & (1 << k):
                        a = dix * QSY[k] - diy * QSX[k]
                        if a > 0.0:
                            lo = pin
                            hi = float(k)
                        elif a < 0.0:
                            lo = float((k + 1) & 3)
                            hi = pin
                        else:
                            continue
                        if hi < lo:
                            hi += 4.0
                        wlo[nwin] = lo
                        whi[nwin] = min(hi, 4.0)
                        nwin += 1
                        if hi + 1e-9 >= 4.0:  # the window wraps past +x
                            wlo[nwin] = 0.0
                            whi[nwin] = hi - 4.0
                            nwin += 1
                if nwin == 0:  # straight on only
                    wlo[0] = pin
                    whi[0] = pin
                    nwin = 1
                for k in range(1, nwin):  # sort the windows by their lower end
                    x0 = wlo[k]
                    x1 = whi[k]
                    c = k
                    while c > 0 and wlo[c - 1] > x0:
                        wlo[c] = wlo[c - 1]
                        whi[c] = whi[c - 1]
                        c -= 1
                    wlo[c] = x0
                    whi[c] = x1
                nr = 0
                k = 0
                while k < nwin:  # merged windows -> edge ranges (binary search)
                    lo = wlo[k]
                    hi = whi[k]
                    k += 1
                    while k < nwin and wlo[k] <= hi + 2e-9:
                        hi = max(hi, whi[k])
                        k += 1
                    a = _first_angle_at(pool_d, p0, p1, lo - 1e-9)
                    z = _first_angle_at(pool_d, a, p1, hi + 1e-9)
                    if z > a:
                        rs[nr] = a
                        re[nr] = z
                        nr += 1
        for ri in range(nr):
            for e in range(rs[ri], re[ri]):
                if turn:  # the taut test first: it reads the pool only, not the far node
                    dox = float(pool_d[e, 0])
                    doy = float(pool_d[e, 1])
                    cr = dix * doy - diy * dox
                    if cr == 0.0:
                        if dix * dox + diy * doy <= 0.0:
                            continue
                    elif not (left if cr > 0.0 else right):
                        continue
                v = pool_nb[e]
                if rflat[v] == 0 or closed[v] == sv:
                    continue
                ng = gu + pool_len[e]
                if seen[v] != sv or ng < g[v]:
                    seen[v] = sv
                    g[v] = ng
                    parent[v] = u
                    vx, vy = (nxy[v, 0], nxy[v, 1])
                    if size >= hk.shape[0]:
                        return -1, expanded, 0, 0, 0
                    size = heap_push(hk, hv, size, ng + hw * _h(hkind, gx - vx, gy - vy, lm, lmg, sel, v), v)
    if best < np.inf:  # only the direct connection was left in the heap
        n = 0
        x = best_par
        sv_first = 0
        while x >= 0:
            path[n] = x
            n += 1
            sv_first = via[x]
            x = parent[x]
        return 1, expanded, n, best_via, sv_first
    return 0, expanded, 0, 0, 0


@numba.njit(cache=True)
def refine_centres(b, pts):
    """Shorten a cell-centre path locally: drop a turning point when its neighbours see each
    other, or slide it to the free cell centre at most two cells away that makes the path
    shortest with both its segments free (ties: the first in the scan order of ``di``, then
    ``dj``, from -2 to 2); repeat until nothing changes. End points stay put.

    A point's shortcut depends only on its two neighbours and its slide on itself and them,
    so a sweep re-tests only what a change since the last test can have altered (``cut``,
    ``slide``), and the candidates of a slide are line-checked shortest first, stopping at
    the first free one: the result is the same as re-testing every point and checking every
    shorter candidate.
    """
    p = pts.copy()
    n = p.shape[0]
    cut = np.ones(n, dtype=np.bool_)
    slide = np.ones(n, dtype=np.bool_)
    cand = np.empty((24, 2), dtype=np.float64)
    cost = np.empty(24, dtype=np.float64)
    order = np.empty(24, dtype=np.int64)
    for _ in range(16):
        changed = False
        k = 1
        while k < n - 1:  # shortcuts
            if cut[k] and segment_free(b, p[k - 1, 0], p[k - 1, 1], p[k + 1, 0], p[k + 1, 1]):
                for m in range(k, n - 1):
                    p[m, 0] = p[m + 1, 0]
                    p[m, 1] = p[m + 1, 1]
                    cut[m] = cut[m + 1]
                    slide[m] = slide[m + 1]
                n -= 1
                cut[k - 1] = True  # both now have a new neighbour
                cut[k] = True
                slide[k - 1] = True
                slide[k] = True
                changed = True
            else:
                cut[k] = False
                k += 1
        for k in range(1, n - 1):  # slides
            if not slide[k]:
                continue
            slide[k] = False
            ax, ay = p[k - 1, 0], p[k - 1, 1]
            cx, cy = p[k + 1, 0], p[k + 1, 1]
            bx, by = p[k, 0], p[k, 1]
            best = math.hypot(bx - ax, by - ay) + math.hypot(cx - bx, cy - by)
            nc = 0
            for di in range(-2, 3):
                for dj in range(-2, 3):
                    if di == 0 and dj == 0:
                        continue
                    qx = bx + di
                    qy = by + dj
                    if cell_blocked(b, int(math.floor(qx)), int(math.floor(qy))):
                        continue
                    c = math.hypot(qx - ax, qy - ay) + math.hypot(cx - qx, cy - qy)
                    if c < best - 1e-12:
                        cand[nc, 0] = qx
                        cand[nc, 1] = qy
                        cost[nc] = c
                        # insertion by cost, stable: equal costs keep the scan order
                        m = nc
                        while m > 0 and cost[order[m - 1]] > c:
                            order[m] = order[m - 1]
                            m -= 1
                        order[m] = nc
                        nc += 1
            for t in range(nc):
                q = order[t]
                qx = cand[q, 0]
                qy = cand[q, 1]
                # both walks start at the candidate: what blocks a slide lies near the corner
                # it would cut, so they stop within a cell or two (segment_free is symmetric)
                if segment_free(b, qx, qy, ax, ay) and segment_free(b, qx, qy, cx, cy):
                    p[k, 0] = qx
                    p[k, 1] = qy
                    cut[k - 1] = True
                    cut[k + 1] = True
                    slide[k - 1] = True
                    slide[k] = True
                    slide[k + 1] = True
                    changed = True
                    break
        if not changed:
            break
    return p[:n].copy()


@numba.njit(cache=True)
def drop_collinear(pts):
    """Remove repeated points and interior points where the heading does not change."""
    n = pts.shape[0]
    out = np.empty_like(pts)
    m = 0
    for k in range(n):
        if m > 0 and math.hypot(pts[k, 0] - out[m - 1, 0], pts[k, 1] - out[m - 1, 1]) <= 1e-12:
            continue
        if m >= 2:
            ax = out[m - 1, 0] - out[m - 2, 0]
            ay = out[m - 1, 1] - out[m - 2, 1]
            cx = pts[k, 0] - out[m - 1, 0]
            cy = pts[k, 1] - out[m - 1, 1]
            cr = ax * cy - ay * cx
            if abs(cr) <= 1e-9 * math.hypot(ax, ay) * math.hypot(cx, cy) and ax * cx + ay * cy > 0.0:
                m -= 1  # the previous point lies on the straight line: drop it
        out[m, 0] = pts[k, 0]
        out[m, 1] = pts[k, 1]
        m += 1
    return out[:m].copy()


@numba.njit(cache=True)
def sees_cell(b, ox, oy, ci0, cj0, lo, hi, gl, gh):
    """Conservative: False only when no line from o can reach the interior or boundary of
    cell (ci0, cj0), the cell itself counted free (what a map update needs to know)."""
    return sees_rect(b, ox, oy, ci0, cj0, ci0, cj0, lo, hi, gl, gh)


@numba.njit(cache=True)
def sees_rect(b, ox, oy, ci0, cj0, ci1, cj1, lo, hi, gl, gh):
    """Conservative: False only when no line from o can reach the closed block of cells
    [ci0, ci1] x [cj0, cj1], its cells counted free.

    For each quadrant around o the block meets, the directions outside the block's angular
    window start shadowed and the blocked cells of the rings before the block's nearest ring
    add their shadows; the window fully shadowed means the block is hidden. One test per
    block instead of one per cell (the 3 x 3 probes of a cells-mode update) only lets more
    lines through, so it stays conservative.
    """
    for q in range(4):
        sx = QSX[q]
        sy = QSY[q]
        # the cell in this quadrant's coordinates x' = sx (x - ox), y' = sy (y - oy)
        xa = sx * (ci0 - ox)
        xb = sx * (ci1 + 1.0 - ox)
        ya = sy * (cj0 - oy)
        yb = sy * (cj1 + 1.0 - oy)
        x0 = min(xa, xb)
        x1 = max(xa, xb)
        y0 = min(ya, yb)
        y1 = max(ya, yb)
        if x1 < 0.0 or y1 < 0.0:
            continue
        if x0 <= 0.0 and y0 <= 0.0:
            return True  # o touches the block
        wlo = _pa(x1, max(y0, 0.0)) - 1e-9
        whi = _pa(max(x0, 0.0), y1) + 1e-9
        ci, ex = _first_crossing(ox, sx)
        cj, ey = _first_crossing(oy, sy)
        # nearest ring of the block: column/row index of its nearest cells in this quadrant
        # (a cell's far side lies at ex + a; clamped at 0 when the block straddles the axis)
        a_c = max(int(math.floor(x0 + 1.0 - ex + 0.5)), 0)
        b_c = max(int(math.floor(y0 + 1.0 - ey + 0.5)), 0)
        rc_cell = max(a_c, b_c)
        lo[0] = -3.0
        hi[0] = wlo
        lo[1] = whi
        hi[1] = 3.0
        n = 2
        hidden = False
        for r in range(rc_cell):
            m = _gaps(lo, hi, n, gl, gh)
            for gi in range(m):
                amin, amax, bmin, bmax = _ring_ranges(gl[gi], gh[gi], ex, ey, r)
                for k in range(amin, amax + 1 + (bmax - bmin + 1 if bmax >= bmin else 0)):
                    if k <= amax:
                        a = k
                        bb = r
                    else:
                        a = r
                        bb = bmin + k - amax - 1
                    cx1 = ex + a
                    cy1 = ey + bb
                    if cx1 <= 0.0 or cy1 <= 0.0:
                        continue
                    i = ci + a - 1 if sx > 0 else ci - a
                    j = cj + bb - 1 if sy > 0 else cj - bb
                    if (ci0 <= i <= ci1 and cj0 <= j <= cj1) or not cell_blocked(b, i, j):
                        continue
                    cx0 = cx1 - 1.0
                    cy0 = cy1 - 1.0
                    tlo = _pa(cx1, cy0) if cy0 >= 0.0 else -1.0
                    thi = _pa(cx0, cy1) if cx0 >= 0.0 else 2.0
                    n = _iv_insert(lo, hi, n, tlo, thi)
            if n == 1 and lo[0] < -2.0 and hi[0] > 2.0:
                hidden = True
                break
        if not hidden:
            return True
    return False


@numba.njit(cache=True)
def nodes_seeing(b, nxy, keys, reach, rects, pad):
    """Key nodes that may see one of the blocks of changed cells (old or new grid: pass the
    one with the changed cells free); ``rects`` (K, 4) int ``i0, j0, i1, j1`` inclusive. A
    Chebyshev pre-filter on the node's last scan reach, then ``sees_rect``."""
    out = np.empty(keys.shape[0], dtype=np.int64)
    lo = np.empty(256, dtype=np.float64)
    hi = np.empty(256, dtype=np.float64)
    gl = np.empty(257, dtype=np.float64)
    gh = np.empty(257, dtype=np.float64)
    m = 0
    for t in range(keys.shape[0]):
        u = keys[t]
        ux = nxy[u, 0]
        uy = nxy[u, 1]
        if reach[u] < 0:
            out[m] = u
            m += 1
            continue
        for c in range(rects.shape[0]):
            i0 = rects[c, 0]
            j0 = rects[c, 1]
            i1 = rects[c, 2]
            j1 = rects[c, 3]
            dx = max(i0 - ux, ux - (i1 + 1.0), 0.0)
            dy = max(j0 - uy, uy - (j1 + 1.0), 0.0)
            if max(dx, dy) > reach[u] + pad:
                continue
            if max(dx, dy) <= 2.0 or sees_rect(b, ux, uy, i0, j0, i1, j1, lo, hi, gl, gh):
                out[m] = u
                m += 1
                break
    return out[:m].copy()


@numba.njit(cache=True)
def _cell_windows(ox, oy, rects, wl, wh, nw):
    """Per quadrant, the sorted pseudo-angle windows of the directions from o that touch
    each block's closed rectangle (``rects`` (K, 4) ``i0, j0, i1, j1`` inclusive; padded by
    1e-9). A block's window is the union of its cells' windows."""
    for q in range(4):
        nw[q] = 0
        sx = QSX[q]
        sy = QSY[q]
        for c in range(rects.shape[0]):
            xa = sx * (rects[c, 0] - ox)
            xb = sx * (rects[c, 2] + 1.0 - ox)
            ya = sy * (rects[c, 1] - oy)
            yb = sy * (rects[c, 3] + 1.0 - oy)
            x0 = min(xa, xb)
            x1 = max(xa, xb)
            y0 = min(ya, yb)
            y1 = max(ya, yb)
            if x1 < 0.0 or y1 < 0.0:
                continue
            if x0 <= 0.0 and y0 <= 0.0:
                a = -3.0
                z = 3.0
            else:
                a = _pa(x1, max(y0, 0.0)) - 1e-9
                z = _pa(max(x0, 0.0), y1) + 1e-9
            # insertion sort by lower end
            k = nw[q]
            while k > 0 and wl[q, k - 1] > a:
                wl[q, k] = wl[q, k - 1]
                wh[q, k] = wh[q, k - 1]
                k -= 1
            wl[q, k] = a
            wh[q, k] = z
            nw[q] += 1


@numba.njit(cache=True)
def _in_windows(dx, dy, wl, wh, nw):
    for q in range(4):
        sx = QSX[q]
        sy = QSY[q]
        xp = sx * dx
        yp = sy * dy
        if xp < 0.0 or yp < 0.0 or xp + yp <= 0.0:
            continue
        t = _pa(xp, yp)
        for k in range(nw[q]):
            if wl[q, k] <= t <= wh[q, k]:
                return True
    return False


@numba.njit(cache=True)
def rescan_windowed(
    b, roles, lattice, nodes, rects, stamp, sv0, pool_nb, pool_len, pool_d, pool_n, ptr, cnt, reach
):
    """Map update for nodes whose key role did not change: keep the edges whose direction
    misses every block of changed cells (``rects`` as in ``nodes_seeing``), scan again only
    the directions that touch one."""
    w = b.shape[1]
    rflat = roles.ravel()
    out = np.empty(rflat.shape[0], dtype=np.int64)
    lo, hi, gl, gh = scan_scratch()
    nc = rects.shape[0]
    wl = np.empty((4, nc + 1), dtype=np.float64)
    wh = np.empty((4, nc + 1), dtype=np.float64)
    nw = np.zeros(4, dtype=np.int64)
    sv = sv0
    for u in nodes:
        role, ox, oy, sv = _begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
        if role == 0:
            continue
        _cell_windows(ox, oy, rects, wl, wh, nw)
        m = 0
        for e in range(ptr[u], ptr[u] + cnt[u]):
            v = pool_nb[e]
            if rflat[v] == 0 or stamp[v] == sv:
                continue
            vx, vy = node_pos(v, w, lattice)
            if not _in_windows(vx - ox, vy - oy, wl, wh, nw):
                stamp[v] = sv
                out[m] = v
                m += 1
        kept = m  # in the list's (sorted) order
        m, rr = scan_visible(
            b, roles, lattice, ox, oy, taut_quadrants(role), out, m, stamp, sv, lo, hi, gl, gh, wl, wh, nw
        )
        if pool_n + m > pool_nb.shape[0]:
            pool_nb, pool_len, pool_d = _grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        if rr > reach[u]:
            reach[u] = rr
        pool_n = _emit(out, kept, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
    return pool_nb, pool_len, pool_d, pool_n, sv


@numba.njit(cache=True)
def _accepts(role_u, role_v, lattice, dx, dy):
    """The scan from a node of role ``role_u`` would accept a visible key point of role
    ``role_v`` at offset (dx, dy): the quadrant test at u (lattice lines along the axes are
    walked whatever the quadrants) and tangency at v, as in ``scan_visible``."""
    if lattice and (dx == 0.0 or dy == 0.0):
        return True
    qm = taut_quadrants(role_u)
    ok = False
    for q in range(4):
        if (qm >> q) & 1 and QSX[q] * dx >= 0.0 and QSY[q] * dy >= 0.0:
            ok = True
    return ok and _taut_at(role_v, dx, dy)


@numba.njit(cache=True)
def _seg_free_in_rects(b, ax, ay, bx, by, rects):
    """Exact line check of a-b restricted to the closed blocks ``rects`` (padded by 0.01 cell;
    a slab clip per block): enough when a-b was free and only cells in the blocks changed,
    since whether a point is blocked depends only on the cells whose closed square holds it."""
    for c in range(rects.shape[0]):
        t0 = 0.0
        t1 = 1.0
        ok = True
        for axis in range(2):
            p0 = ax if axis == 0 else ay
            d = (bx - ax) if axis == 0 else (by - ay)
            lo = rects[c, axis] - 0.01
            hi = rects[c, axis + 2] + 1.0 + 0.01
            if d == 0.0:
                if p0 < lo or p0 > hi:
                    ok = False
                    break
            else:
                u0 = (lo - p0) / d
                u1 = (hi - p0) / d
                if u0 > u1:
                    u0, u1 = u1, u0
                t0 = max(t0, u0)
                t1 = min(t1, u1)
                if t0 > t1:
                    ok = False
                    break
        if ok and not segment_free(
            b, ax + t0 * (bx - ax), ay + t0 * (by - ay), ax + t1 * (bx - ax), ay + t1 * (by - ay)
        ):
            return False
    return True


@numba.njit(cache=True)
def prune_blocked(
    b, roles, lattice, nodes, rects, fresh, stamp, sv0, pool_nb, pool_len, pool_d, pool_n, ptr, cnt
):
    """Map update that only blocked cells, for nodes whose key role did not change.

    Blocking removes free space, so such a node keeps no edge it did not have, except to the
    key points ``fresh`` that appeared or changed role: the pieces of its edges inside the
    blocks of changed cells are checked again with the exact line check (a segment that
    became blocked touches a newly blocked cell's closed square: inside it, on its edges or at
    its corners; elsewhere nothing changed), and each fresh key point is tested as the scan
    would (visible, quadrant at the node, tangent at the key point). Equal to a rescan, at the
    cost of one clip per edge instead of the visible area behind the changed cells. The scan reach is left as
    it was (it can only shrink: still a valid pre-filter).
    """
    w = b.shape[1]
    rflat = roles.ravel()
    out = np.empty(rflat.shape[0], dtype=np.int64)
    sv = sv0
    for u in nodes:
        role, ox, oy, sv = _begin_node(u, rflat, w, lattice, stamp, sv, cnt, cnt, False)
        if role == 0:
            continue
        for k in range(fresh.shape[0]):
            stamp[fresh[k]] = sv  # handled below
        m = 0
        for e in range(ptr[u], ptr[u] + cnt[u]):
            v = pool_nb[e]
            if rflat[v] == 0 or stamp[v] == sv:
                continue
            stamp[v] = sv
            vx, vy = node_pos(v, w, lattice)
            if not _seg_free_in_rects(b, ox, oy, vx, vy, rects):
                continue
            out[m] = v
            m += 1
        kept = m  # in the list's (sorted) order
        for k in range(fresh.shape[0]):
            v = fresh[k]
            if v == u or rflat[v] == 0:
                continue
            vx, vy = node_pos(v, w, lattice)
            if _accepts(role, rflat[v], lattice, vx - ox, vy - oy) and segment_free(b, ox, oy, vx, vy):
                out[m] = v
                m += 1
        if pool_n + m > pool_nb.shape[0]:
            pool_nb, pool_len, pool_d = _grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        pool_n = _emit(out, kept, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
    return pool_nb, pool_len, pool_d, pool_n, sv


@numba.njit(cache=True)
def grid_detour(b, si, sj):
    """Mean detour of the free space seen from cell (si, sj): the sum of 4-connected
    breadth-first distances to every reachable free cell over the sum of their Manhattan
    distances (1.0: obstacles force no detour at all). A cheap test of whether graph
    distances can sharpen the straight-line heuristic (landmarks)."""
    h = b.shape[0]
    w = b.shape[1]
    d = np.full(h * w, -1, dtype=np.int64)
    q = np.empty(h * w, dtype=np.int64)
    d[sj * w + si] = 0
    q[0] = sj * w + si
    a = 0
    z = 1
    walked = 0
    straight = 0
    while a < z:
        c = q[a]
        a += 1
        j = c // w
        i = c % w
        walked += d[c]
        straight += abs(i - si) + abs(j - sj)
        for k in range(4):
            ii = i + (1 if k == 0 else -1 if k == 1 else 0)
            jj = j + (1 if k == 2 else -1 if k == 3 else 0)
            if 0 <= ii < w and 0 <= jj < h and not b[jj, ii] and d[jj * w + ii] < 0:
                d[jj * w + ii] = d[c] + 1
                q[z] = jj * w + ii
                z += 1
    if straight == 0:
        return 1.0
    return walked / straight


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


@numba.njit(cache=True)
def assemble_path(b, path, n, nxy, sx, sy, svia, scx, scy, gvia, gcx, gcy, gx, gy, refine):
    """The search's result as points: start, [start cell centre], the ``n`` key points of
    ``path`` (stored goal first), [goal cell centre], goal; then ``refine_centres`` (cells
    mode) and ``drop_collinear``, with the exact end points kept (two points at least)."""
    pts = np.empty((n + 4, 2), dtype=np.float64)
    pts[0, 0] = sx
    pts[0, 1] = sy
    m = 1
    if svia:
        pts[m, 0] = scx
        pts[m, 1] = scy
        m += 1
    for k in range(n - 1, -1, -1):
        pts[m, 0] = nxy[path[k], 0]
        pts[m, 1] = nxy[path[k], 1]
        m += 1
    if gvia:
        pts[m, 0] = gcx
        pts[m, 1] = gcy
        m += 1
    pts[m, 0] = gx
    pts[m, 1] = gy
    m += 1
    p = pts[:m]
    if refine:
        p = refine_centres(b, p.copy())
    p = drop_collinear(p.copy())
    if p.shape[0] == 1:
        q = np.empty((2, 2), dtype=np.float64)
        q[0] = p[0]
        q[1] = p[0]
        p = q
    p[0, 0] = sx
    p[0, 1] = sy
    p[p.shape[0] - 1, 0] = gx
    p[p.shape[0] - 1, 1] = gy
    return p


@numba.njit(cache=True, nogil=True)
def scan_forward(b, roles, lattice, nodes, stamp, sv0, pool_nb, pool_d, pool_n, ptr, cnt, reach):
    """The build's half scan: from each node only the edges pointing "forward", ``dy > 0`` or
    ``dy == 0, dx > 0``; ``mirror_edges`` adds each one's reverse to the far node's list.

    Exact because the edge rule is symmetric: a node keeps a visible key point when the line
    is tangent at the key point, and looks only into its own tangent quadrants, which for
    the roles of ``keypoints.py`` (bits 0-3) is the same as the line being tangent at the node
    itself (``_taut_at`` of its role: the open quadrants of the two opposite tangent quadrants,
    and every axis direction, which borders one of them). So an edge found from one end is
    found from the other, and scanning the upper quadrants (0, 1) of every node finds every
    edge once. In cells mode the ``+x`` direction borders quadrants 0 and 3: when only 3 is a
    tangent quadrant, that one row is walked directly. The lower quadrants are followed for
    the shadows only, so ``reach`` equals a full scan's. Lists are unsorted here.
    """
    w = b.shape[1]
    rflat = roles.ravel()
    out = np.empty(rflat.shape[0], dtype=np.int64)
    lo, hi, gl, gh = scan_scratch()
    wl0, wh0, nw0 = no_windows()
    sv = sv0
    for u in nodes:
        role, ox, oy, sv = _begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
        if role == 0:
            continue
        qm = taut_quadrants(role)
        m, rr = scan_visible(
            b, roles, lattice, ox, oy, qm & 3, out, 0, stamp, sv, lo, hi, gl, gh, wl0, wh0, nw0
        )
        if qm & 12:
            _, r2 = scan_visible(
                b, roles, lattice, ox, oy, (qm & 12) | SHADOWS_ONLY, out, m, stamp, sv,
                lo, hi, gl, gh, wl0, wh0, nw0,
            )
            if r2 > rr:
                rr = r2
        k = 0
        for t in range(m):  # keep the forward half
            vx, vy = node_pos(out[t], w, lattice)
            if vy > oy or (vy == oy and vx > ox):
                out[k] = out[t]
                k += 1
        m = k
        if not lattice and (qm & 8) and not (qm & 1):  # the +x row: in quadrant 3 only
            j = u // w
            i = u % w + 1
            while i < w and not b[j, i]:
                v = j * w + i
                if rflat[v] != 0 and stamp[v] != sv:
                    stamp[v] = sv
                    out[m] = v
                    m += 1
                i += 1
        if pool_n + m > pool_nb.shape[0]:
            cap = max(2 * pool_nb.shape[0], pool_n + m + 1024)
            nb2 = np.empty(cap, dtype=pool_nb.dtype)
            d2 = np.empty((cap, 2), dtype=pool_d.dtype)
            nb2[:pool_n] = pool_nb[:pool_n]
            d2[:pool_n] = pool_d[:pool_n]
            pool_nb, pool_d = nb2, d2
        ptr[u] = pool_n
        cnt[u] = m
        reach[u] = rr
        for t in range(m):
            vx, vy = node_pos(out[t], w, lattice)
            pool_nb[pool_n] = out[t]
            pool_d[pool_n, 0] = round(vx - ox)
            pool_d[pool_n, 1] = round(vy - oy)
            pool_n += 1
    return pool_nb, pool_d, pool_n, sv


@numba.njit(cache=True, parallel=True)
def mirror_edges(nodes, fptr, fcnt, fnb, fd, ptr, cnt, pool_nb, pool_len, pool_d):
    """Every forward edge u -> v of ``scan_forward`` (``fptr``/``fcnt`` into ``fnb``/``fd``)
    and its reverse v -> u, as per-node lists at ``ptr``/``cnt`` in the pool (sized by the
    caller: twice the forward edges), each sorted like ``_emit`` (pseudo-angle, then length),
    so the pool equals a full scan's. The sorts run in parallel (one node per iteration)."""
    n_nodes = nodes.shape[0]
    for t in range(n_nodes):
        u = nodes[t]
        cnt[u] = fcnt[u]
    for t in range(n_nodes):
        u = nodes[t]
        for e in range(fptr[u], fptr[u] + fcnt[u]):
            cnt[fnb[e]] += 1
    off = 0
    for t in range(n_nodes):
        u = nodes[t]
        ptr[u] = off
        off += cnt[u]
    pos = np.empty(n_nodes, dtype=np.int64)
    slot = np.full(ptr.shape[0], -1, dtype=np.int64)
    for t in range(n_nodes):
        u = nodes[t]
        pos[t] = ptr[u]
        slot[u] = t
    for t in range(n_nodes):
        u = nodes[t]
        for e in range(fptr[u], fptr[u] + fcnt[u]):
            v = fnb[e]
            k = pos[t]
            pool_nb[k] = v
            pool_d[k, 0] = fd[e, 0]
            pool_d[k, 1] = fd[e, 1]
            pos[t] = k + 1
            sv_ = slot[v]
            k = pos[sv_]
            pool_nb[k] = u
            pool_d[k, 0] = -fd[e, 0]
            pool_d[k, 1] = -fd[e, 1]
            pos[sv_] = k + 1
    maxdeg = 0
    for t in range(n_nodes):
        maxdeg = max(maxdeg, cnt[nodes[t]])
    nchunk = min(n_nodes, 256)
    for c in numba.prange(nchunk):  # scratch arrays once per chunk of nodes
        key = np.empty(maxdeg, dtype=np.float64)
        ln = np.empty(maxdeg, dtype=np.float64)
        nb = np.empty(maxdeg, dtype=pool_nb.dtype)
        dd = np.empty((maxdeg, 2), dtype=pool_d.dtype)
        for t in range(c * n_nodes // nchunk, (c + 1) * n_nodes // nchunk):
            u = nodes[t]
            a = ptr[u]
            m = cnt[u]
            for k in range(m):
                nb[k] = pool_nb[a + k]
                dd[k, 0] = pool_d[a + k, 0]
                dd[k, 1] = pool_d[a + k, 1]
                dx = float(dd[k, 0])
                dy = float(dd[k, 1])
                key[k] = pangle(dx, dy)
                ln[k] = math.sqrt(dx * dx + dy * dy)
            order = np.argsort(key[:m], kind="mergesort")
            _nearest_first(order, key, ln)
            for k in range(m):
                pool_nb[a + k] = nb[order[k]]
                pool_d[a + k, 0] = dd[order[k], 0]
                pool_d[a + k, 1] = dd[order[k], 1]
                pool_len[a + k] = ln[order[k]]
