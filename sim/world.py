"""The true world: the static map plus random obstacles the planner does not know.

Geometry is exact: blocked cells are squares of the grid resolution, random obstacles are
cell blocks (merged into the true occupancy) or discs, and the map's outer edge is a wall.
Distances are measured from a point to the nearest obstacle surface, so a disc footprint
of radius ``r`` at ``p`` is in collision exactly when ``distance(p) < r``. Moving discs and
walkers (``sim.walkers``) are discs where they are now; ``movers_state`` is their ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from services.core.grid import Grid
from sim.obstacles import DiscObstacle, MovingDisc, Obstacle, Walker, _rasterise_discs, blocked_with
from sim.walkers import PERSONAL_SPACE, WalkerMotion, WalkGraph

__all__ = ["World"]


class World:
    """Static grid + random obstacles (cells or discs), queried by the simulator and sensor."""

    def __init__(self, grid: Grid, obstacles: Sequence[Obstacle] = ()) -> None:
        self.grid = grid
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        self.truth = blocked_with(grid, self.obstacles)  # bool (H, W): static + cell obstacles
        discs = [(o.x, o.y, o.r) for o in self.obstacles if isinstance(o, DiscObstacle)]
        self._static_discs = np.array(discs, dtype=float).reshape(-1, 3)  # (D, 3): x, y, r [m]
        movers = [(o.x, o.y, o.r, o.vx, o.vy) for o in self.obstacles if isinstance(o, MovingDisc)]
        self.movers = np.array(movers, dtype=float).reshape(-1, 5)  # (M, 5): x, y, r, vx, vy; mutable
        res = grid.resolution
        self._lo = np.array([grid.origin_x, grid.origin_y])
        self._hi = self._lo + np.array([grid.width, grid.height]) * res
        graphs: dict[float, WalkGraph] = {}  # one per walker radius
        self.walkers: list[WalkerMotion] = []
        for o in self.obstacles:
            if isinstance(o, Walker):
                if o.r not in graphs:
                    graphs[o.r] = WalkGraph(grid, _rasterise_discs(grid, self.truth, self.obstacles), o.r)
                self.walkers.append(WalkerMotion(o, graphs[o.r], self.segment_clear))
        self._walker_discs = np.array([(*m.pos, m.w.r) for m in self.walkers], dtype=float).reshape(-1, 3)

    @property
    def moves(self) -> bool:
        """Does anything in this world move by itself (moving discs, walkers)?"""
        return len(self.movers) > 0 or len(self.walkers) > 0

    def movers_state(self) -> np.ndarray:
        """Ground truth of everything that moves, where it is now: (M, 5) x, y, r [m], vx, vy
        [m/s]; the moving discs first, then the walkers, each in scenario order. A walker's
        velocity is its last step's displacement over dt (0 while it waits)."""
        walkers = np.array([(*m.pos, m.w.r, *m.vel) for m in self.walkers], dtype=float).reshape(-1, 5)
        return np.vstack([self.movers, walkers])

    def segment_clear(self, x0: float, y0: float, x1: float, y1: float, r: float) -> bool:
        """True when a disc of radius ``r`` [m] swept from ``(x0, y0)`` to ``(x1, y1)`` touches no
        static obstacle (the map, cell obstacles, static discs; sampled every 5 cm, 3 cm to spare)."""
        n = max(int(math.ceil(math.hypot(x1 - x0, y1 - y0) / 0.05)), 1)
        f = np.arange(n + 1) / n
        pts = np.empty((n + 1, 2))
        pts[:, 0], pts[:, 1] = x0 + f * (x1 - x0), y0 + f * (y1 - y0)
        d = _distance(pts, *self._static_args(), r + 0.04, self._static_discs)
        return bool((d >= r + 0.03).all())  # 3 cm over the sampling gap: no point between fails

    @property
    def discs(self) -> np.ndarray:
        """All disc obstacles where they are now, static and moving: (D + M, 3) x, y, r [m]."""
        if len(self.movers) == 0 and len(self.walkers) == 0:
            return self._static_discs
        return np.vstack([self._static_discs, self.movers[:, :3], self._walker_discs])

    def move_obstacles(self, dt: float, robot_discs: np.ndarray, stopping: np.ndarray | None = None) -> None:
        """Advance the moving discs, then the walkers, by ``dt``; robots are never run into.

        A moving disc goes at constant velocity; one whose next position would overlap the map,
        another obstacle or a robot (``robot_discs`` (K, 3)) stays put this step and reverses the
        velocity component(s) whose move alone would overlap (both if neither alone does). A
        walker steps along its route and stands still while its next position would overlap a
        static obstacle or another mover, or come within ``PERSONAL_SPACE`` of a robot or of the
        discs ``stopping`` (K, 3) that cover a moving robot's stopping path: people do not step in
        front of a vehicle closer than it can stop (each sees the others where they are now).
        """
        robots = np.reshape(robot_discs, (-1, 3))
        nw = len(self.walkers)
        for m in range(len(self.movers)):
            x, y, r, vx, vy = self.movers[m]
            others = np.vstack([np.delete(self.movers, m, axis=0)[:, :3], self._walker_discs, robots])
            nx, ny = x + vx * dt, y + vy * dt
            if self._free(nx, ny, r, others):
                self.movers[m, :2] = nx, ny
                continue
            bx, by = not self._free(nx, y, r, others), not self._free(x, ny, r, others)
            if bx or not by:
                self.movers[m, 3] = -vx
            if by or not bx:
                self.movers[m, 4] = -vy
        if nw == 0:
            return
        # one discs array for every check: moving discs, walkers (updated as they move), robots,
        # these with the distance a person keeps from an AGV
        stop = np.reshape(stopping if stopping is not None else np.zeros((0, 3)), (-1, 3))
        near = np.vstack([robots, stop])
        near[:, 2] += PERSONAL_SPACE
        others = np.vstack([self.movers[:, :3], self._walker_discs, near])
        base = len(self.movers)
        props = [w.proposal(dt) for w in self.walkers]
        xy = np.array([(x, y) for x, y, _ in props], dtype=float).reshape(-1, 2)
        stay = np.array([(x, y) == w.pos for (x, y, _), w in zip(props, self.walkers, strict=True)])
        ok = _walker_moves(xy, stay, others, base, *self._static_args(), self._static_discs)
        for k, w in enumerate(self.walkers):
            if ok[k]:
                w.commit(props[k][0], props[k][1], props[k][2], dt)
            else:
                w.wait(dt, near)
        self._walker_discs = others[base : base + nw].copy()

    def _static_args(self) -> tuple:
        """The compiled kernels' view of the static world: occupancy, geometry, map bounds."""
        g = self.grid
        lo, hi = self._lo, self._hi
        return (self.truth, g.origin_x, g.origin_y, g.resolution, lo[0], lo[1], hi[0], hi[1])

    def _free(self, x: float, y: float, r: float, others: np.ndarray) -> bool:
        d = self.distance([[x, y]], extra_discs=others, reach=r + 1e-6, movers=False)[0]
        return bool(d >= r)

    def contains(self, x: float, y: float) -> bool:
        """True when the point lies on the map."""
        return self.grid.contains(x, y)

    def _discs_with(self, extra_discs: np.ndarray | None, movers: bool) -> np.ndarray:
        """The disc obstacles a distance query sees: static, moving (``movers``), ``extra_discs``."""
        discs = self.discs if movers else self._static_discs
        if extra_discs is not None:
            discs = np.vstack([discs, np.reshape(extra_discs, (-1, 3))])
        return discs

    def distance(
        self,
        points: np.ndarray,
        extra_discs: np.ndarray | None = None,
        reach: float = 1.0,
        movers: bool = True,
    ) -> np.ndarray:
        """Distance [m] from each point (N, 2) to the nearest obstacle surface, capped at ``reach``.

        Obstacles: blocked cells of the true occupancy (distance to the cell square), discs
        (``|p - c| - r``; moving ones where they are now unless ``movers=False``), ``extra_discs``
        (K, 3) such as other robots, and the map edge.
        0 for points inside an obstacle or off the map. Only cells within ``reach`` of the
        points' bounding box are examined, so values above ``reach`` come back as ``reach``.
        """
        p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        discs = self._discs_with(extra_discs, movers)
        g = self.grid
        d = np.ascontiguousarray(discs, dtype=np.float64)
        lo, hi = self._lo, self._hi
        return _distance(p, self.truth, g.origin_x, g.origin_y, g.resolution, lo[0], lo[1], hi[0], hi[1],
                         float(reach), d)

    def distance_numpy(
        self,
        points: np.ndarray,
        extra_discs: np.ndarray | None = None,
        reach: float = 1.0,
        movers: bool = True,
    ) -> np.ndarray:
        """``distance`` in numpy: the reading of the compiled kernel (tests hold it to this)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        g = self.grid
        res = g.resolution
        # the map edge as a wall: distance to the boundary from inside, 0 outside
        d = np.minimum((p - self._lo).min(axis=1), (self._hi - p).min(axis=1))
        d = np.clip(d, 0.0, reach)
        if len(p) == 0:
            return d
        i0, j0 = g.world_to_cell(*(p.min(axis=0) - reach))
        i1, j1 = g.world_to_cell(*(p.max(axis=0) + reach))
        i0, j0, i1, j1 = max(i0, 0), max(j0, 0), min(i1, g.width - 1), min(j1, g.height - 1)
        if i0 <= i1 and j0 <= j1:
            jj, ii = np.nonzero(self.truth[j0 : j1 + 1, i0 : i1 + 1])
            if len(ii):
                cx, cy = g.cell_center(ii + i0, jj + j0)
                dx = np.maximum(np.abs(p[:, :1] - cx[None, :]) - res / 2, 0.0)
                dy = np.maximum(np.abs(p[:, 1:] - cy[None, :]) - res / 2, 0.0)
                d = np.minimum(d, np.hypot(dx, dy).min(axis=1))
        discs = self._discs_with(extra_discs, movers)
        if len(discs):
            dd = np.hypot(p[:, :1] - discs[None, :, 0], p[:, 1:] - discs[None, :, 1]) - discs[None, :, 2]
            d = np.minimum(d, np.maximum(dd.min(axis=1), 0.0))
        return d


@numba.njit(cache=True)
def _distance(p, truth, ox, oy, res, lox, loy, hix, hiy, reach, discs):  # pragma: no cover - compiled
    """``World.distance_numpy`` in one compiled pass (the simulator calls it for every sub-step
    of every robot and for the clearance trace): the same operations, so the same numbers."""
    n = p.shape[0]
    d = np.empty(n)
    if n == 0:
        return d
    pminx, pminy, pmaxx, pmaxy = np.inf, np.inf, -np.inf, -np.inf
    for k in range(n):
        x, y = p[k, 0], p[k, 1]
        e = min(min(x - lox, y - loy), min(hix - x, hiy - y))
        d[k] = min(max(e, 0.0), reach)
        pminx, pminy = min(pminx, x), min(pminy, y)
        pmaxx, pmaxy = max(pmaxx, x), max(pmaxy, y)
    h, w = truth.shape
    i0 = max(int(math.floor((pminx - reach - ox) / res)), 0)
    j0 = max(int(math.floor((pminy - reach - oy) / res)), 0)
    i1 = min(int(math.floor((pmaxx + reach - ox) / res)), w - 1)
    j1 = min(int(math.floor((pmaxy + reach - oy) / res)), h - 1)
    half = res / 2
    for j in range(j0, j1 + 1):
        cy = oy + (j + 0.5) * res
        for i in range(i0, i1 + 1):
            if not truth[j, i]:
                continue
            cx = ox + (i + 0.5) * res
            for k in range(n):
                dx = max(abs(p[k, 0] - cx) - half, 0.0)
                dy = max(abs(p[k, 1] - cy) - half, 0.0)
                d[k] = min(d[k], math.hypot(dx, dy))
    if discs.shape[0]:
        for k in range(n):
            best = np.inf
            for q in range(discs.shape[0]):
                best = min(best, math.hypot(p[k, 0] - discs[q, 0], p[k, 1] - discs[q, 1]) - discs[q, 2])
            d[k] = min(d[k], max(best, 0.0))
    return d


@numba.njit(cache=True)
def _walker_moves(xy, stay, others, base, truth, ox, oy, res, lox, loy, hix, hiy, discs):  # pragma: no cover
    """Which walkers may take their proposed step ``xy`` (W, 2), in order: the new position
    must keep its radius from the static world (``_distance`` with the static ``discs``) and
    from every other disc in ``others`` (walker k is row ``base + k``; a walker that moves is
    updated there at once), unless it is already closer and the step takes it farther away."""
    n = xy.shape[0]
    ok = np.zeros(n, dtype=np.bool_)
    p = np.empty((1, 2))
    for k in range(n):
        if stay[k]:
            continue
        me = base + k
        x, y = xy[k, 0], xy[k, 1]
        x0, y0 = others[me, 0], others[me, 1]
        r = others[me, 2]
        free = True
        for q in range(others.shape[0]):
            if q == me:
                continue
            d = math.hypot(others[q, 0] - x, others[q, 1] - y)
            # too close, and closer than before: a walker already inside a disc's margin (a robot
            # drove up to it) may still step away from it, never toward it
            if d - others[q, 2] < r and d < math.hypot(others[q, 0] - x0, others[q, 1] - y0):
                free = False
                break
        if not free:
            continue
        p[0, 0], p[0, 1] = x, y
        if _distance(p, truth, ox, oy, res, lox, loy, hix, hiy, r + 1e-6, discs)[0] < r:
            continue
        ok[k] = True
        others[me, 0], others[me, 1] = x, y
    return ok
