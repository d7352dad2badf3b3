"""The build of the key-point graph: every node's tangent edges, in one edge pool.

Each node's edges are stored sorted by the pseudo-angle of their direction (then by length),
so that the search finds the edges of a taut turn by binary search (``search.py``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .common import node_pos, pangle, taut_quadrants
from .scan import SHADOWS_ONLY, scan_visible
from .shadows import no_windows, scan_scratch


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
def emit(out, m0, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n):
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
def grow(pool_nb, pool_len, pool_d, pool_n, m):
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
def begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, clear):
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
        role, ox, oy, sv = begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
        if role == 0:
            continue
        m, rr = scan_visible(
            b, roles, lattice, ox, oy, taut_quadrants(role), out, 0, stamp, sv, lo, hi, gl, gh, wl0, wh0, nw0
        )
        if pool_n + m > pool_nb.shape[0]:
            pool_nb, pool_len, pool_d = grow(pool_nb, pool_len, pool_d, pool_n, m)
        ptr[u] = pool_n
        cnt[u] = m
        reach[u] = rr
        pool_n = emit(out, 0, m, ox, oy, w, lattice, pool_nb, pool_len, pool_d, pool_n)
    return pool_nb, pool_len, pool_d, pool_n, sv


@numba.njit(cache=True, nogil=True)
def scan_forward(b, roles, lattice, nodes, stamp, sv0, pool_nb, pool_d, pool_n, ptr, cnt, reach):
    """The build's half scan: from each node only the edges pointing "forward", ``dy > 0`` or
    ``dy == 0, dx > 0``; ``mirror_edges`` adds each one's reverse to the far node's list.

    Exact because the edge rule is symmetric: a node keeps a visible key point when the line
    is tangent at the key point, and looks only into its own tangent quadrants, which for
    the roles of ``keypoints.py`` (bits 0-3) is the same as the line being tangent at the node
    itself (``taut_at`` of its role: the open quadrants of the two opposite tangent quadrants,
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
        role, ox, oy, sv = begin_node(u, rflat, w, lattice, stamp, sv, cnt, reach, True)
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
    caller: twice the forward edges), each sorted like ``emit`` (pseudo-angle, then length),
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
