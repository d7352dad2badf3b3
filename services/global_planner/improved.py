"""The paper's improved A* (section 2): global key points, line-of-sight child nodes, A* over them.

Reading of the paper (details and figures in ``docs/improved-astar.md``):

* **Key points (2.1, Fig. 4)** sit at the corners of the inflated obstacles. Three readings
  (``keypoints.py``): ``"corners"`` puts them on the convex obstacle corners themselves
  (lattice points with exactly one blocked cell around them); ``"cells"`` on the free cell
  diagonally across each convex corner (Fig. 4(b) restricted to true corners: its centre keeps
  about 0.7 cell from the corner); ``"paper"`` is the literal Fig. 4(c, d), which drops every
  cell orthogonally adjacent to an obstacle and so leaves none in one- or two-cell passages.
* **Child nodes (2.2, Fig. 6)** of a node are the key points it reaches by a straight line
  that enters no obstacle; the paper's Bresenham check is replaced by the exact conservative
  check of ``los.py``. "Excluding the key nodes at extreme positions" is read as: drop a key
  point when the line from the current node to it would cut into that key point's own
  obstacle (the red arrows of Fig. 6 point past the obstacle's silhouette, the blue ones to
  its tangent corners). A shortest path can only bend around an obstacle corner it touches
  tangentially, so this prunes without losing the optimum; symmetrically a node only looks
  in the directions tangent to its own obstacle. The edges are the "taut" (bitangent) edges
  of a sparse visibility graph, computed once per map by a ring-by-ring shadow scan
  (``_kp.scan.scan_visible``) whose cost is the visible area, not the number of
  key points squared. The edge rule is symmetric (tangent at both ends), so the build scans
  only the forward half of each node's directions and mirrors (``scan_forward``,
  ``mirror_edges``), on several threads.
* **Search (2.3, Fig. 7)**: A* with F = G + H, G the Euclidean length (eq. 2), H Manhattan
  by default (eq. 3), or Euclidean / octile. The start is connected at query time by the
  same scan; the goal too when landmarks sharpen H, otherwise each expanded node checks its
  own line to the goal. The result is start, turning points, goal.

Completeness and optimality: in ``"corners"`` mode the graph is the tangent visibility graph
of the free space of the conservative rule, which contains the Euclidean shortest path
(a taut polyline bending only at convex corners); with ``heuristic="euclidean"`` (admissible
and consistent) A* returns it exactly. Manhattan and octile over-estimate a straight line,
so they trade a few per cent of length for fewer expansions, as in the paper. In ``"cells"``
mode the graph contains the shortest path among curves that keep an L-infinity clearance of
half a cell from every blocked cell (their bends are exactly the key cells), and every pair
of 4-connected free cells is joined by such a curve through their centres; the start and
goal cells' centres are added when the query points are elsewhere in the cell. So both
default modes find a path whenever one exists. ``"paper"`` mode is incomplete on purpose.

Map updates (``update``): only key points within one cell of a changed cell change, and
get a full scan. Any other node's edges can only change if it sees a changed cell (in the old
or the new map), and then only in the directions that touch that cell: those nodes keep the
rest of their edges and rescan the angular windows of the changed cells. The edge set is
canonical (every visible pair tangent at both ends), so an updated graph equals a freshly
built one; the tests check exactly that.
"""

from __future__ import annotations

import itertools
import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from services.core._line_kernels import segment_free

from ._kernels import HEURISTICS
from ._kp import build as kp_build
from ._kp import landmarks as kp_landmarks
from ._kp import path as kp_path
from ._kp import scan as kp_scan
from ._kp import search as kp_search
from ._kp import shadows as kp_shadows
from ._kp import update as kp_update
from .errors import NoPath
from .keypoints import MODES, keypoint_coords, keypoint_roles, update_roles

__all__ = ["KeyPointGraph", "warm_up"]

_REACH_PAD = 3  # [cells] slack on the scan reach when deciding which nodes to rescan
_PAR_MIN = 4096  # key points: smaller graphs are built on one thread
_DETOUR_MIN = 1.02  # [-] below this mean detour of the free space, landmarks are not built
_LM_MIN_NODES = 1000  # fewer key points: no landmarks (a search expands a few dozen nodes, and the
# goal scan and the bounds a landmark query needs cost more than they save: paper25 0.076 -> 0.039 ms)
_LAZY_CAP = 128  # expansions after which a query scans the goal (random512 cells: 7.4 -> 6.3 ms)
_STAMP_MAX = (1 << 31) - 1  # the int32 stamp arrays: restarted before a counter could pass this
_LM_ACTIVE = 8  # landmarks a query uses: those with the best bounds at its start
_DETOUR_MAZE = 2.0  # [-] above this mean detour (mazes) a query uses every landmark
_WARM = False  # True while warm_up builds its own graphs
_WARMED: set[str] = set()  # parts of WARM_PARTS warm in this process
_NO_IDS = np.empty(0, dtype=np.int64)
_NO_COST = np.empty(0, dtype=np.float64)
_NO_VIA = np.empty(0, dtype=np.int8)


# warm-up parts: what a plan needs ("build" the graph, "search" it) and what only some maps or
# missions call: "update" (map updates: sensed obstacles) and "landmarks" (large maps' bounds)
WARM_PARTS = ("build", "search", "update", "landmarks")
_OPTIONAL = {  # part -> the kernels it compiles (looked up by name: a missing one is skipped)
    "update": ("nodes_seeing", "scan_nodes", "prune_blocked"),
    "landmarks": ("landmark_distances", "landmark_bounds"),
}


def _part_cached(part: str) -> bool:
    from services.core.jitcache import kernels_cached

    mods = (kp_build, kp_landmarks, kp_update)
    found = (next((getattr(m, n) for m in mods if hasattr(m, n)), None) for n in _OPTIONAL[part])
    return kernels_cached(*found)


_WARM_GRID = np.zeros((4, 5), dtype=bool)  # the warm-up's map: a wall of two cells
_WARM_GRID[1:3, 2] = True


def warm_search(g: KeyPointGraph) -> None:
    """The warm-up's queries on a graph of ``_WARM_GRID``: both heuristics' kinds, both ends off
    and on cell centres."""
    for s, t, h in (((0.5, 1.5), (4.5, 2.5), "euclidean"), ((0.2, 1.7), (4.6, 2.1), "manhattan")):
        try:
            g.search(s, t, h)
        except NoPath:  # the paper reading finds no key point on this grid
            pass


def warm_up(parts: tuple[str, ...] | None = None) -> None:
    """Load the compiled kernels once (a few tens of ms from numba's cache), so that the first
    real query of a process is timed like the others.

    ``parts`` (of ``WARM_PARTS``), default: ``build`` and ``search``, plus ``update`` and
    ``landmarks`` when numba's cache already holds them. On a clean cache (a fresh clone) those
    two cost about 40 % of the key-point kernels' compile time (57 of 143 s measured on a loaded
    2-core machine) and a mission on a small map without unknown obstacles never calls them, so
    they are compiled on their first use, or when asked for (``agv-nav warm-up --updates``).
    Parts already warm in this process are skipped; graphs built here do not warm up again.
    """
    global _WARM
    if _WARM:  # a graph built by the warm-up below
        return
    if parts is None:
        optional = () if _WARMED else tuple(p for p in _OPTIONAL if _part_cached(p))  # read once
        parts = ("build", "search", *optional)
    todo = [p for p in parts if p not in _WARMED]
    if not todo:
        return
    unknown = set(todo) - set(WARM_PARTS)
    if unknown:
        raise ValueError(f"unknown warm-up parts {sorted(unknown)}; expected some of {WARM_PARTS}")
    _WARM = True
    b = _WARM_GRID.copy()
    try:
        lms_values = (0, 2) if "landmarks" in todo else (0,)
        for mode, lms in itertools.product(MODES, lms_values):  # both query paths: lazy goal, landmarks
            g = KeyPointGraph(b, mode, landmarks=lms)
            if "search" in todo or lms:
                warm_search(g)
            if "update" in todo:
                g.update(np.array([[2, 3]]), b)
        _WARMED.update(todo)
    finally:
        _WARM = False


def _probe_blocks(ch: np.ndarray, grow: int, w: int, h: int) -> np.ndarray:
    """(K, 4) int blocks ``i0, j0, i1, j1`` (inclusive) covering every changed cell grown by
    ``grow`` cells, clipped to the grid; blocks that overlap or touch are merged while the
    merged block is at most twice their cells, so a cluster of changes is tested once."""
    r = np.stack([ch[:, 0] - grow, ch[:, 1] - grow, ch[:, 0] + grow, ch[:, 1] + grow], axis=1)
    r = np.clip(r, 0, [w - 1, h - 1, w - 1, h - 1])
    blocks = [list(map(int, x)) for x in np.unique(r, axis=0)]
    merged = True
    while merged and len(blocks) > 1:
        merged = False
        for a in range(len(blocks)):
            for c in range(a + 1, len(blocks)):
                p, q = blocks[a], blocks[c]
                if p[0] > q[2] + 1 or q[0] > p[2] + 1 or p[1] > q[3] + 1 or q[1] > p[3] + 1:
                    continue
                u = [min(p[0], q[0]), min(p[1], q[1]), max(p[2], q[2]), max(p[3], q[3])]
                area = lambda z: (z[2] - z[0] + 1) * (z[3] - z[1] + 1)  # noqa: E731
                if area(u) <= 2 * (area(p) + area(q)):
                    blocks[a] = u
                    del blocks[c]
                    merged = True
                    break
            if merged:
                break
    return np.ascontiguousarray(np.array(blocks, dtype=np.int64).reshape(-1, 4))


def default_workers() -> int:
    """Threads for a graph build: the CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _as_grid(blocked: np.ndarray) -> np.ndarray:
    b = np.asarray(blocked)
    if b.ndim != 2 or b.shape[0] < 1 or b.shape[1] < 1:
        raise ValueError(f"blocked must be a non-empty 2-D array, got shape {b.shape}")
    return np.ascontiguousarray(b, dtype=bool).copy()


class KeyPointGraph:
    """Key points and their tangent visibility edges over one inflated grid; A* queries on it.

    ``blocked[j, i]`` is the inflated (configuration-space) grid; coordinates are continuous
    cell units (cell ``(i, j)`` spans ``[i, i+1) x [j, j+1)``). ``mode`` in ``MODES``.
    ``landmarks``: graph distances from that many far-apart key points are kept to sharpen
    the Euclidean heuristic (triangle inequality; 0 disables; dropped after a map update).
    Default: none when the free space forces almost no detour (``kp_landmarks.grid_detour``
    below ``_DETOUR_MIN``: graph distances are then straight-line distances and cannot sharpen H),
    else 32 (fewer on grids of more than 262 144 nodes, keeping the table near 64 MB; at least
    4), or 4 on graphs of more than a million edges.
    ``workers``: threads of the build (default ``default_workers()``); the graph is the same
    for any number.
    """

    def __init__(self, blocked: np.ndarray, mode: str = "cells", landmarks: int | None = None,
                 workers: int | None = None) -> None:
        if mode not in MODES:
            raise ValueError(f"unknown key-point mode {mode!r}; expected one of {', '.join(MODES)}")
        self.mode = mode
        self._lattice = mode == "corners"
        self._b = _as_grid(blocked)
        self._roles = keypoint_roles(self._b, mode)
        n = self._roles.size
        self._ptr = np.zeros(n, dtype=np.int64)
        self._cnt = np.zeros(n, dtype=np.int64)
        self._reach = np.full(n, -1, dtype=np.int64)
        self._stamp = np.full(n, 0, dtype=np.int32)
        self._sv = 0
        nodes = np.flatnonzero(self._roles.ravel())
        self._workers = default_workers() if workers is None else max(1, int(workers))
        # edge offsets (dx, dy) [whole cells], read by the search's taut test
        self._ddt = np.int16 if max(self._b.shape) < 32000 else np.int32
        self._build(nodes)
        # per-query state, reused (stamps avoid clearing); written once here so that the
        # first queries do not pay the page faults of freshly mapped memory
        self._g = np.full(n, 0.0)
        self._parent = np.full(n, 0, dtype=np.int64)
        self._via = np.full(n, 0, dtype=np.int8)
        self._seen = np.full(n, 0, dtype=np.int32)
        self._closed = np.full(n, 0, dtype=np.int32)
        self._gstamp = np.full(n, 0, dtype=np.int32)
        self._gcost = np.full(n, 0.0)
        self._gvia = np.full(n, 0, dtype=np.int8)
        self._qsv = 0
        self._nxy = np.ascontiguousarray(self._node_xy(np.arange(n)))
        self._hk = np.empty(max(1 << 16, n), dtype=np.float64)  # grown (and the query rerun) if full
        self._hv = np.empty(self._hk.shape[0], dtype=np.int64)
        self._out = np.full(n, 0, dtype=np.int64)
        self._lo, self._hi, self._gl, self._gh = kp_shadows.scan_scratch()
        self._lm = np.empty((n, 0), dtype=np.float64)  # (N, L): one node's distances together
        self._lm_ids = np.empty(0, dtype=np.int64)
        detour = self._detour(nodes) if len(nodes) else 1.0
        if landmarks is None:  # each costs one Dijkstra over the graph at construction
            # up to 32, the table (N, L) float kept to about 64 MB; 4 on graphs of more than a
            # million edges, where each Dijkstra is expensive
            landmarks = 4 if self._pool_n > 1_000_000 else max(4, min(32, (1 << 23) // max(n, 1)))
            if detour < _DETOUR_MIN or len(nodes) < _LM_MIN_NODES:
                landmarks = 0
        # a query reads its _LM_ACTIVE best landmarks; in a maze the best one changes along the
        # route, and all of them pay for their reads (measured on maze512: 8 cost 8-15 %)
        self._lm_active = landmarks if detour > _DETOUR_MAZE else min(_LM_ACTIVE, landmarks)
        if landmarks > 0:
            self._build_landmarks(nodes, landmarks)
        warm_up()

    # -- public state ------------------------------------------------------------------------
    @property
    def keypoints(self) -> np.ndarray:
        """(M, 2) float positions [cells] of the current key points."""
        return keypoint_coords(self._roles, self.mode)

    @property
    def blocked(self) -> np.ndarray:
        """The grid the graph currently describes (read-only view)."""
        v = self._b.view()
        v.flags.writeable = False
        return v

    @property
    def n_edges(self) -> int:
        """Directed tangent edges currently stored (each undirected edge twice)."""
        live = self._roles.ravel() != 0
        return int(self._cnt[live].sum())

    def _detour(self, nodes: np.ndarray) -> float:
        """Mean detour of the free space seen from the free cell next to the key point
        farthest from the key points' centroid (where the first landmark goes)."""
        xy = self._node_xy(nodes)
        x, y = xy[int(np.argmax(np.hypot(*(xy - xy.mean(axis=0)).T)))]
        h, w = self._b.shape
        for i in (int(x), int(x) - 1):
            for j in (int(y), int(y) - 1):
                if 0 <= i < w and 0 <= j < h and not self._b[j, i]:
                    return float(kp_landmarks.grid_detour(self._b, i, j))
        return 1.0

    def _build_landmarks(self, nodes: np.ndarray, count: int) -> None:
        """Pick far-apart key points (farthest-point order) and store graph distances from them."""
        if len(nodes) == 0:
            return
        xy = self._node_xy(nodes)
        centre = xy.mean(axis=0)
        picks = [int(np.argmax(np.hypot(*(xy - centre).T)))]
        dmin = np.hypot(*(xy - xy[picks[0]]).T)
        while len(picks) < min(count, len(nodes)):
            k = int(np.argmax(dmin))
            if dmin[k] == 0:
                break
            picks.append(k)
            dmin = np.minimum(dmin, np.hypot(*(xy - xy[k]).T))
        self._lm_ids = nodes[picks]
        rflat = self._roles.ravel()

        def one(k: int) -> np.ndarray:  # one Dijkstra; the kernel releases the GIL
            return kp_landmarks.landmark_distances(self._ptr, self._cnt, self._pool_nb, self._pool_len,
                                                   rflat, self._lm_ids[k : k + 1])[0]

        with ThreadPoolExecutor(min(self._workers, len(picks))) as ex:
            self._lm = np.ascontiguousarray(np.stack(list(ex.map(one, range(len(picks)))), axis=1))

    # -- preprocessing -----------------------------------------------------------------------
    def _new_pool(self, cap: int) -> None:
        """Empty edge-pool arrays of ``cap`` edges: far node, length, offset (dx, dy)."""
        self._pool_nb = np.empty(cap, dtype=np.int32)
        self._pool_len = np.empty(cap, dtype=np.float64)
        self._pool_d = np.empty((cap, 2), dtype=self._ddt)

    def _build(self, nodes: np.ndarray) -> None:
        """Scan every key point into a fresh edge pool.

        Each edge is found once, from its lower end (``kp_build.scan_forward``: the forward half
        of the directions, the other half followed for the scan reach only) and mirrored
        (``kp_build.mirror_edges``): the same pool as a full scan of every node
        (``kp_build.scan_nodes``, which updates use), for about half the work. Slices of
        ``nodes`` are scanned on ``workers`` threads, each into its own arrays, and joined in
        node order.
        """
        nodes = np.ascontiguousarray(nodes, dtype=np.int64)
        n = self._roles.size
        if len(nodes) and int(self._roles.max()) >= 16:  # roles beside an obstacle: no symmetry
            self._new_pool(max(1024, 16 * len(nodes)))
            self._pool_n = 0
            self._scan(nodes)
            return
        threads = self._workers if len(nodes) >= _PAR_MIN else 1
        parts = np.array_split(nodes, 8 * threads) if threads > 1 else [nodes]

        def part(chunk: np.ndarray) -> tuple[np.ndarray, ...]:
            ptr = np.zeros(n, dtype=np.int64)
            cnt = np.zeros(n, dtype=np.int64)
            reach = np.full(n, -1, dtype=np.int64)
            cap = max(1024, 8 * len(chunk))
            nb, d, m, _ = kp_build.scan_forward(
                self._b, self._roles, self._lattice, chunk, np.zeros(n, dtype=np.int32), 0,
                np.empty(cap, dtype=np.int32), np.empty((cap, 2), dtype=self._ddt), 0, ptr, cnt, reach,
            )
            return ptr[chunk], cnt[chunk], reach[chunk], nb[:m], d[:m]

        if threads > 1:
            with ThreadPoolExecutor(threads) as ex:
                done = list(ex.map(part, parts))
        else:
            done = [part(parts[0])]
        fptr = np.zeros(n, dtype=np.int64)
        fcnt = np.zeros(n, dtype=np.int64)
        off = 0
        for chunk, (ptr, cnt, reach, nb, _d) in zip(parts, done, strict=True):
            fptr[chunk] = ptr + off
            fcnt[chunk] = cnt
            self._reach[chunk] = reach
            off += len(nb)
        fnb = np.concatenate([r[3] for r in done]) if done else np.empty(0, dtype=np.int32)
        fd = np.concatenate([r[4] for r in done]) if done else np.empty((0, 2), dtype=self._ddt)
        total = 2 * len(fnb)
        self._new_pool(max(1024, total + total // 8))
        kp_build.mirror_edges(nodes, fptr, fcnt, fnb, np.ascontiguousarray(fd), self._ptr, self._cnt,
                              self._pool_nb, self._pool_len, self._pool_d)
        self._pool_n = total

    def _scan(self, nodes: np.ndarray) -> None:
        nodes = np.ascontiguousarray(nodes, dtype=np.int64)
        self._pool_nb, self._pool_len, self._pool_d, self._pool_n, self._sv = kp_build.scan_nodes(
            self._b, self._roles, self._lattice, nodes, self._stamp, self._sv,
            self._pool_nb, self._pool_len, self._pool_d, self._pool_n, self._ptr, self._cnt, self._reach,
        )

    def _compact(self) -> None:
        live = np.flatnonzero((self._roles.ravel() != 0) & (self._cnt > 0))
        cnt = self._cnt[live]
        total = int(cnt.sum())
        starts = self._ptr[live]
        idx = np.repeat(starts - np.concatenate(([0], np.cumsum(cnt)[:-1])), cnt) + np.arange(total)
        nb = self._pool_nb[idx]
        ln = self._pool_len[idx]
        dd = self._pool_d[idx]
        self._new_pool(max(1024, 2 * total))
        self._pool_nb[:total] = nb
        self._pool_len[:total] = ln
        self._pool_d[:total] = dd
        self._ptr[:] = 0
        self._cnt[:] = 0
        self._ptr[live] = np.concatenate(([0], np.cumsum(cnt)[:-1]))
        self._cnt[live] = cnt
        self._pool_n = total

    def _check_stamps(self) -> None:
        """Restart the stamps (scan: ``_sv``, search: ``_qsv``) before they could overflow their
        int32 arrays: a wrapped stamp never matches, and a search would then reopen nodes
        forever. One pass of a build or an update takes at most one scan stamp per node, and
        an update makes three passes; a service that applies sensed updates at 10 Hz on
        random512 spends about 10 000 scan stamps a second, 2**31 in two and a half days."""
        if self._sv > _STAMP_MAX - 4 * self._roles.size - 64:
            self._stamp[:] = 0
            self._sv = 0
        if self._qsv > _STAMP_MAX - 64:
            self._seen[:] = 0
            self._closed[:] = 0
            self._gstamp[:] = 0
            self._qsv = 0

    # -- queries -----------------------------------------------------------------------------
    def _point(self, name: str, p: tuple[float, float]) -> tuple[float, float]:
        try:
            x, y = p
            x, y = float(x), float(y)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be two finite numbers (x, y) in cell units, got {p!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"{name} must be two finite numbers (x, y) in cell units, got {p!r}")
        h, w = self._b.shape
        if not (0 <= x < w and 0 <= y < h):
            raise ValueError(f"{name} ({x:g}, {y:g}) lies outside the {w} x {h} grid")
        if self._b[int(y), int(x)]:
            raise ValueError(f"{name} ({x:g}, {y:g}) lies in a blocked cell")
        return x, y

    def _node_xy(self, ids: np.ndarray) -> np.ndarray:
        w = self._b.shape[1]
        if self._lattice:
            return np.stack([ids % (w + 1), ids // (w + 1)], axis=-1).astype(float)
        return np.stack([ids % w + 0.5, ids // w + 0.5], axis=-1)

    def _cell_centre(self, p: tuple[float, float]) -> tuple[float, float] | None:
        """The centre of ``p``'s cell, through which cells and paper modes also join ``p`` to the
        graph; ``None`` in corners mode or when ``p`` is that centre."""
        if self._lattice:
            return None
        c = (math.floor(p[0]) + 0.5, math.floor(p[1]) + 0.5)
        return c if c != p else None

    def _side(self, p: tuple[float, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple | None]:
        """Key points joined to a query point: ids, costs, via-centre flags; the centre used
        (cells and paper modes: also those seen from the point's cell centre)."""
        centre = self._cell_centre(p)
        cx, cy = centre or p
        ids, cost, via, self._sv = kp_scan.side_points(
            self._b, self._roles, self._lattice, p[0], p[1], cx, cy, centre is not None, self._out,
            self._stamp, self._sv, self._lo, self._hi, self._gl, self._gh, self._nxy,
        )
        return ids, cost, via, centre

    def search(self, start: tuple[float, float], goal: tuple[float, float],
               heuristic: str = "manhattan", weight: float = 1.0) -> tuple[np.ndarray, int]:
        """Shortest key-point path from ``start`` to ``goal`` (x, y) [cells].

        ``weight`` >= 1 inflates H (weighted A*): with the Euclidean heuristic the path is at
        most ``weight`` times the shortest one through the key points, for far fewer
        expansions where the bound is tight (``kp_search.search``).

        Returns ``(points, expanded)``: (N, 2) float start, turning points, goal; nodes
        expanded. Raises ``NoPath`` when the goal cannot be reached.
        """
        if heuristic not in HEURISTICS:
            raise ValueError(f"unknown heuristic {heuristic!r}; expected one of {', '.join(HEURISTICS)}")
        hw = float(weight)
        if not (math.isfinite(hw) and hw >= 1.0):
            raise ValueError(f"weight must be a finite number >= 1, got {weight!r}")
        s = self._point("start", start)
        g = self._point("goal", goal)
        b = self._b
        self._check_stamps()
        if segment_free(b, s[0], s[1], g[0], g[1]):  # includes start == goal
            return np.array([s, g], dtype=float), 0
        s_ids, s_cost, s_via, sc = self._side(s)
        hkind = HEURISTICS[heuristic]
        use_lm = hkind == HEURISTICS["euclidean"] and self._lm.shape[1] > 0
        if use_lm:  # the landmarks' goal distances need the goal's visible key points
            g_ids, g_cost, g_via, gc = self._side(g)
        else:  # expanded nodes test their line to the goal themselves (``kp_search.search``)
            g_ids, g_cost, g_via = _NO_IDS, _NO_COST, _NO_VIA
            gc = self._cell_centre(g)
        # direct connections through the start / goal cell centres (cells and paper modes)
        direct, direct_pts = np.inf, None
        for a in ([s] + ([sc] if sc else [])):
            for c in ([g] + ([gc] if gc else [])):
                if (a, c) != (s, g) and segment_free(b, a[0], a[1], c[0], c[1]):
                    pts = [s] + ([a] if a != s else []) + ([c] if c != g else []) + [g]
                    d = float(np.sum(np.hypot(*np.diff(np.array(pts), axis=0).T)))
                    if d < direct:
                        direct, direct_pts = d, pts
        lm, lmg, sel = self._lm[:, :0], _NO_COST, _NO_IDS
        if use_lm and len(g_ids) and len(s_ids):
            lm = self._lm
            # landmark -> goal via the goal's key points; the active landmarks: the best lower
            # bounds on the start-goal distance (d(L, start) bounded via the start's key points)
            lmg, sel = kp_landmarks.landmark_bounds(lm, g_ids, g_cost, s_ids, s_cost, self._lm_active)
        # the argument groups of ``kp_search.search`` (its module doc)
        graph = (b, self._roles, self._lattice, self._roles.ravel(), self._nxy, self._ptr, self._cnt,
                 self._pool_nb, self._pool_len, self._pool_d)
        start_side, goal_side, marks = (s_ids, s_cost, s_via), (g_ids, g_cost, g_via), (lm, lmg, sel)
        gcx, gcy = gc or (0.0, 0.0)
        gcd = math.hypot(gc[0] - g[0], gc[1] - g[1]) if gc else -1.0
        query = (g[0], g[1], gcx, gcy, gcd, direct, hkind, hw, not use_lm, _LAZY_CAP)
        prune = True
        total = 0
        while True:
            self._qsv += 1
            state = (self._g, self._parent, self._via, self._seen, self._closed, self._gstamp,
                     self._gcost, self._gvia, self._hk, self._hv, self._out, self._stamp)
            status, expanded, n, gvia, svia = kp_search.search(
                graph, state, start_side, goal_side, query, marks, prune, self._qsv, self._sv
            )
            self._sv += 2  # the scan stamps the kernel may have used
            if status == -1:
                self._hk = np.empty(2 * self._hk.shape[0], dtype=np.float64)
                self._hv = np.empty(self._hk.shape[0], dtype=np.int64)
                continue
            total += expanded
            if status == 0 and prune:  # completeness does not rest on the pruning
                prune = False
                continue
            break
        expanded = total
        if status == 0:
            raise NoPath(
                f"no path from ({s[0]:g}, {s[1]:g}) to ({g[0]:g}, {g[1]:g}) through the "
                f"{self.mode} key points ({expanded} nodes expanded)"
            )
        if n == 0:
            pts = np.array(direct_pts, dtype=float)
            if self.mode == "cells":
                pts = kp_path.refine_centres(b, pts)
            pts = kp_path.drop_collinear(pts)
            if len(pts) == 1:  # start and goal closer than the tolerance
                pts = np.vstack([pts, pts])
            pts[0], pts[-1] = s, g
        else:  # start, [its centre], key points, [goal centre], goal; refined (cells), compressed
            sc_, gc_ = sc or s, gc or g
            pts = kp_path.assemble_path(b, self._out, n, self._nxy, s[0], s[1], bool(svia), sc_[0], sc_[1],
                                        bool(gvia), gc_[0], gc_[1], g[0], g[1], self.mode == "cells")
        return pts, int(expanded)

    # -- map updates -------------------------------------------------------------------------
    def update(self, changed_ij: np.ndarray, blocked: np.ndarray) -> None:
        """Take the new inflated grid and the (K, 2) int cells ``(i, j)`` whose state changed.

        Key points are recomputed around the changed cells; nodes that can see a changed cell
        (in the old or the new map) are scanned again; nothing else.
        """
        nb = _as_grid(blocked)
        if nb.shape != self._b.shape:
            raise ValueError(f"blocked has shape {nb.shape}, the graph was built on {self._b.shape}")
        ch = np.asarray(changed_ij, dtype=np.int64).reshape(-1, 2)
        h, w = nb.shape
        if ch.size and (ch.min() < 0 or np.any(ch[:, 0] >= w) or np.any(ch[:, 1] >= h)):
            raise ValueError(f"changed cells must lie in the {w} x {h} grid")
        self._check_stamps()
        old = self._b
        self._b = nb
        if ch.size == 0:
            return
        self._lm = self._lm[:, :0]  # landmark distances describe the old map: stop using them
        touched = update_roles(self._roles, nb, self.mode, ch)
        # a node's edges can only change if it sees a changed cell, in the old or the new
        # map: test against the union of both with the changed cells themselves free
        either = old & nb
        either[ch[:, 1], ch[:, 0]] = False
        # probed as blocks: in cells mode a cell-centre key point that appeared or changed
        # role lies in the 3 x 3 block around a changed cell (whoever sees it sees its cell)
        rects = _probe_blocks(ch, 0 if self._lattice else 1, w, h)
        keys = np.flatnonzero(self._roles.ravel())
        hit = kp_update.nodes_seeing(either, self._nxy, keys.astype(np.int64), self._reach, rects,
                                     float(_REACH_PAD))
        # key points that appeared or changed role get a full scan; nodes that merely see a
        # changed cell keep their edges in the other directions and rescan only toward it
        self._scan(touched)
        rest = np.setdiff1d(hit, touched)
        freed = bool(np.any(old[ch[:, 1], ch[:, 0]] & ~nb[ch[:, 1], ch[:, 0]]))
        if len(rest) and not freed:  # only blocking: re-check the edges toward the changes
            fresh = touched[self._roles.ravel()[touched] != 0].astype(np.int64)
            self._pool_nb, self._pool_len, self._pool_d, self._pool_n, self._sv = kp_update.prune_blocked(
                nb, self._roles, self._lattice, rest.astype(np.int64), rects, fresh,
                self._stamp, self._sv, self._pool_nb, self._pool_len, self._pool_d, self._pool_n,
                self._ptr, self._cnt,
            )
        elif len(rest):
            self._pool_nb, self._pool_len, self._pool_d, self._pool_n, self._sv = kp_update.rescan_windowed(
                nb, self._roles, self._lattice, rest.astype(np.int64), rects,
                self._stamp, self._sv, self._pool_nb, self._pool_len, self._pool_d, self._pool_n,
                self._ptr, self._cnt, self._reach,
            )
        if self._pool_n > 4 * max(self.n_edges, 1) + (1 << 20):
            self._compact()

