"""Walkers: people-like moving obstacles that follow waypoints through the free space.

A walker walks at a constant speed along a route planned on the static world (map, cell
obstacles and static discs) grown by its radius: an 8-connected grid search that never cuts a
blocked corner (Dijkstra on a sparse graph, ``scipy.sparse.csgraph``), the cell path then
shortened wherever a straight segment stays clear. In "wander" mode the next waypoint is drawn
from the walker's own seed among the cells it can reach; with explicit waypoints (always in
"cross" mode: the two ends of a segment) it visits them in turn, forever.

A walker never moves into a robot or another obstacle: while its next position would overlap
one it stands still; after ``patience`` seconds of waiting it gives up the waypoint (a new
random one, or the next in its list) so two walkers meeting in a corridor do not wait forever.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from services.core.grid import Grid, inflate

# [m] a walker does not step closer than this to a robot's footprint: people keep a little
# distance from a vehicle (and stop rather than brush past it), so a contact is the AGV's doing
PERSONAL_SPACE = 0.25

__all__ = ["WalkGraph", "WalkerMotion"]

_ARRIVE = 1e-9  # [m] a waypoint closer than this is reached


class WalkGraph:
    """The cells a walker of radius ``r`` may stand on and the moves between them.

    ``static`` is the true static occupancy (H, W) with static discs rasterised; the map edge
    counts as a wall. A cell is free when its centre is at least ``r`` from every blocked square.
    """

    def __init__(self, grid: Grid, static: np.ndarray, r: float) -> None:
        self.grid = grid
        h, w = static.shape
        padded = np.ones((h + 2, w + 2), bool)
        padded[1:-1, 1:-1] = static
        self.free = ~inflate(padded, r, grid.resolution)[1:-1, 1:-1]  # (H, W)
        self.ids = np.flatnonzero(self.free.ravel())
        rows, cols, wts = [], [], []
        f = self.free
        res = grid.resolution
        diag = res * math.sqrt(2)
        for di, dj, cost in ((1, 0, res), (0, 1, res), (1, 1, diag), (-1, 1, diag)):
            a = np.zeros_like(f)
            # a[j, i]: the move (i, j) -> (i + di, j + dj) stays on free cells, corners included
            jj, ii = np.nonzero(f)
            ok = (ii + di >= 0) & (ii + di < w) & (jj + dj < h)
            jj, ii = jj[ok], ii[ok]
            ok = f[jj + dj, ii + di]
            if di and dj:
                ok &= f[jj, ii + di] & f[jj + dj, ii]
            a[jj[ok], ii[ok]] = True
            jj, ii = np.nonzero(a)
            rows.append(jj * w + ii)
            cols.append((jj + dj) * w + ii + di)
            wts.append(np.full(len(ii), cost))
        n = h * w
        self.graph = sparse.csr_matrix(
            (np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
        )

    def cell_of(self, x: float, y: float) -> int:
        """The flat index of the free cell nearest to ``(x, y)`` (-1 when there is none nearby)."""
        g = self.grid
        res = g.resolution
        i, j = g.world_to_cell(x, y)
        best, best_d = -1, math.inf
        for b in range(max(j - 1, 0), min(j + 2, g.height)):
            for a in range(max(i - 1, 0), min(i + 2, g.width)):
                if self.free[b, a]:
                    d = math.hypot(g.origin_x + (a + 0.5) * res - x, g.origin_y + (b + 0.5) * res - y)
                    if d < best_d:
                        best, best_d = b * g.width + a, d
        return best

    def centre(self, cell: int) -> tuple[float, float]:
        """[m] the centre of a flat cell index."""
        g = self.grid
        j, i = divmod(int(cell), g.width)
        return g.origin_x + (i + 0.5) * g.resolution, g.origin_y + (j + 0.5) * g.resolution

    def search(
        self, cell: int, avoid: np.ndarray | None = None, r: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Path lengths [m] from ``cell`` to every cell (inf: unreachable) and the predecessors.

        ``avoid`` (K, 3) discs ``x, y, r`` [m]: cells whose centre lies within a disc's radius
        plus ``r`` are left out (not ``cell`` itself), so the routes go around them."""
        graph = self.graph
        if avoid is not None and len(avoid):
            g = self.grid
            h, w = self.free.shape
            jj, ii = np.divmod(np.arange(h * w), w)
            cx = g.origin_x + (ii + 0.5) * g.resolution
            cy = g.origin_y + (jj + 0.5) * g.resolution
            a = np.asarray(avoid, dtype=float).reshape(-1, 3)
            near = (
                np.hypot(cx[:, None] - a[None, :, 0], cy[:, None] - a[None, :, 1]) < a[None, :, 2] + r
            ).any(axis=1)
            near[int(cell)] = False
            keep = sparse.diags((~near).astype(float))
            graph = (keep @ graph @ keep).tocsr()
            graph.eliminate_zeros()
        d, pred = csgraph.dijkstra(graph, directed=False, indices=int(cell), return_predecessors=True)
        return d, pred

    def cells_to(self, pred: np.ndarray, goal: int) -> list[int]:
        """The cell path to ``goal`` from the search's source (``search``'s predecessors)."""
        out = [int(goal)]
        while pred[out[-1]] >= 0:
            out.append(int(pred[out[-1]]))
        return out[::-1]


class WalkerMotion:
    """One walker's state: where it is, its route, its random waypoints, its waiting time."""

    def __init__(self, walker, graph: WalkGraph, clear) -> None:
        self.w = walker
        self.graph = graph
        self.clear = clear  # (x0, y0, x1, y1, r) -> bool: the straight segment misses static obstacles
        self.rng = np.random.default_rng(walker.seed)
        self.pos = (float(walker.x), float(walker.y))
        self.vel = (0.0, 0.0)
        self.waited = 0.0  # [s] standing still in a row
        self.next_wp = 0  # index into walker.waypoints
        self.route: list[tuple[float, float]] = []  # points still to pass, the last is the waypoint
        self._new_leg()

    # -- routes ----------------------------------------------------------------------------
    def _new_leg(self, avoid: np.ndarray | None = None) -> None:
        """The route to the next waypoint (explicit or drawn); none when nothing is reachable.
        ``avoid`` (K, 3): discs the route keeps out of (the robots a walker gave up waiting for)."""
        g, w = self.graph, self.w
        src = g.cell_of(*self.pos)
        self.route = []
        if src < 0:
            return
        d, pred = g.search(src, avoid, w.r)
        if w.waypoints:
            tx, ty = w.waypoints[self.next_wp % len(w.waypoints)]
            self.next_wp = (self.next_wp + 1) % len(w.waypoints)
            if self.clear(*self.pos, tx, ty, w.r):
                self.route = [(float(tx), float(ty))]
                return
            goal = g.cell_of(tx, ty)
            if goal < 0 or not np.isfinite(d[goal]):
                return
            end = (float(tx), float(ty))
        else:
            reach = np.flatnonzero(np.isfinite(d) & (d > 0))
            if len(reach) == 0:
                return
            far = reach[d[reach] >= min(2.0, float(d[reach].max()))]  # [m] no trivial legs
            goal = int(far[self.rng.integers(len(far))])
            end = g.centre(goal)
        pts = [g.centre(c) for c in g.cells_to(pred, goal)[1:]]
        if not pts or pts[-1] != end:
            pts.append(end)
        self.route = self._shorten(pts)

    def _shorten(self, pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Drop the cell centres a straight segment can skip (a few cells ahead at most)."""
        out: list[tuple[float, float]] = []
        here = self.pos
        k = 0
        r = self.w.r
        while k < len(pts):
            far = k
            for m in range(min(len(pts) - 1, k + 8), k, -1):
                if self.clear(*here, *pts[m], r):
                    far = m
                    break
            out.append(pts[far])
            here = pts[far]
            k = far + 1
        return out

    # -- stepping --------------------------------------------------------------------------
    def proposal(self, dt: float) -> tuple[float, float, int]:
        """Where the walker would be after ``dt`` on its route and how many route points it
        passes; a step ends at a waypoint (the next leg starts from there on the next step)."""
        if not self.route:
            self._new_leg()
        x, y = self.pos
        left = self.w.speed * dt
        passed = 0
        while left > 0 and passed < len(self.route):
            tx, ty = self.route[passed]
            d = math.hypot(tx - x, ty - y)
            if d <= left + _ARRIVE:
                x, y = tx, ty
                left -= d
                passed += 1
                if passed == len(self.route):
                    break
            else:
                x, y = x + (tx - x) * left / d, y + (ty - y) * left / d
                left = 0.0
        return x, y, passed

    def commit(self, nx: float, ny: float, passed: int, dt: float) -> None:
        """Move to ``(nx, ny)`` past ``passed`` route points; the velocity is the displacement
        over ``dt``."""
        self.vel = ((nx - self.pos[0]) / dt, (ny - self.pos[1]) / dt)
        self.pos = (nx, ny)
        del self.route[:passed]
        self.waited = 0.0

    def wait(self, dt: float, avoid: np.ndarray | None = None) -> None:
        """Stand still this step; after ``patience`` seconds give the waypoint up and take a new
        one by a route around the discs ``avoid`` (K, 3), the robots it waited for: a person who
        waited for a vehicle walks around it or turns back, rather than wait for it again."""
        self.vel = (0.0, 0.0)
        self.waited += dt
        if self.waited >= self.w.patience - 1e-9:
            self.waited = 0.0
            self._new_leg(avoid)
