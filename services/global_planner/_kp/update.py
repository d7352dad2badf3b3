"""The incremental map update of the key-point graph: which nodes see a change, and their edges.

Only the nodes that may see a changed cell are touched, and those only in the directions that
touch one (``rescan_windowed``), or, when cells were only blocked, by re-checking the edges
that cross a changed block (``prune_blocked``); ``improved.KeyPointGraph.update`` drives them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from services.core._line_kernels import cell_blocked, segment_free

from .build import begin_node, emit, grow
from .common import QSX, QSY, first_crossing, node_pos, pa, taut_at, taut_quadrants
from .scan import scan_visible
from .shadows import gaps, iv_insert, ring_ranges, scan_scratch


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
        wlo = pa(x1, max(y0, 0.0)) - 1e-9
        whi = pa(max(x0, 0.0), y1) + 1e-9
        ci, ex = first_crossing(ox, sx)
        cj, ey = first_crossing(oy, sy)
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
            m = gaps(lo, hi, n, gl, gh)
            for gi in range(m):
                amin, amax, bmin, bmax = ring_ranges(gl[gi], gh[gi], ex, ey, r)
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
                    tlo = pa(cx1, cy0) if cy0 >= 0.0 else -1.0
                    thi = pa(cx0, cy1) if cx0 >= 0.0 else 2.0
                    n = iv_insert(lo, hi, n, tlo, thi)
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
                a = pa(x1, max(y0, 0.0)) - 1e-9
                z = pa(max(x0, 0.0), y1) + 1e-9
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
    """The direction (dx, dy) lies in one of the windows of ``_cell_windows``: its edge may
    have changed, so ``rescan_windowed`` drops it and scans that direction again."""
    for q in range(4):
        sx = QSX[q]
        sy = QSY[q]
        xp = sx * dx
        yp = sy * dy
        if xp < 0.0 or yp < 0.0 or xp + yp <= 0.0:
            continue
        t = pa(xp, yp)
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
        role, ox, oy, sv = begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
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
            pool_nb, pool_len, pool_d = grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        if rr > reach[u]:
            reach[u] = rr
        pool_n = emit(out, kept, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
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
    return ok and taut_at(role_v, dx, dy)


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
        role, ox, oy, sv = begin_node(u, rflat, w, lattice, stamp, sv, cnt, cnt, False)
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
            pool_nb, pool_len, pool_d = grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        pool_n = emit(out, kept, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
    return pool_nb, pool_len, pool_d, pool_n, sv
