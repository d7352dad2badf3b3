"""Obstacle tracks from range hits: segmentation, disc fits, association, a CV Kalman filter.

Each cycle (issue 11):

1. **Segmentation.** Two hits belong to one cluster when they are closer than
   ``max(min_gap, gap_factor * r * beam_spacing)``, ``r`` the farther one's range: neighbouring
   beams on one surface are ``r * beam_spacing`` apart, so the gap grows with the range.
   Clusters are the connected components (union-find over the pairs, compiled).
2. **Disc fit.** The hits on a disc lie on its near-side arc, so their centroid is biased
   toward the sensor by up to the radius. A cluster of ``min_fit_points`` or more gets an
   algebraic circle fit (Kasa 1976: ``x^2 + y^2 + D x + E y + F = 0`` in least squares); if
   that radius is implausible or there are fewer points, the centre is fitted with the
   radius fixed to ``default_radius`` (Gauss-Newton on ``sum (|p - c| - R)^2``, started at the
   centroid moved ``R`` away from the sensor). Clusters wider than ``max_object_radius`` are
   *structure* (walls): static at once, never filtered for a velocity, since the visible part
   of a wall slides along it as the sensor moves.
3. **Association.** Predicted tracks and fitted centres are matched by the Hungarian method
   (``scipy.optimize.linear_sum_assignment``) on the distance, gated at ``gate`` (plus the
   track's radius for structure).
4. **Filter.** A constant-velocity Kalman filter per track, state ``(x, y, vx, vy)``, white
   acceleration noise ``accel_noise`` (a walker's changes of pace), measurement the centre.
   All tracks are predicted and updated together (batched 4x4 algebra).
5. **Life.** An unmatched cluster starts a tentative track with ``confidence = hit_gain``; a
   hit raises it by ``hit_gain * (1 - c)``, a miss multiplies it by ``1 - miss_loss``; a track
   is confirmed at ``confirm_confidence`` and deleted below ``delete_confidence``.
6. **Static or moving.** A track is static after its speed stayed below ``static_speed`` for
   ``static_time``; it is moving again as soon as the speed exceeds ``moving_speed``
   (hysteresis). New tracks are not static: only static ones may go to the planner's map.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
import numba
import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["TrackerParams", "Track", "Tracker", "segment_points", "fit_clusters"]

Pos = Annotated[float, msgspec.Meta(gt=0.0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0.0)]
Frac = Annotated[float, msgspec.Meta(gt=0.0, lt=1.0)]
_BIG = 1e9


class TrackerParams(msgspec.Struct, frozen=True, kw_only=True):
    """Parameters of the obstacle tracker."""

    beam_spacing: Pos = 2 * math.pi / 180  # [rad] sim.params.SensorParams: 180 beams over 2 pi
    gap_factor: Pos = 2.5  # [-] cluster gap in beam spacings at the range (issue 11: ~2)
    min_gap: Pos = 0.15  # [m] cluster gap near the sensor (half a 0.3 m walker's radius)
    min_fit_points: Annotated[int, msgspec.Meta(ge=3)] = 5  # [-] hits for a free circle fit
    default_radius: Pos = 0.3  # [m] radius assumed for short arcs: a walker (sim MovingDisc r)
    min_radius: Pos = 0.05  # [m] smallest plausible fitted radius
    max_object_radius: Pos = 0.8  # [m] wider clusters are structure (static, not filtered)
    gate: Pos = 0.8  # [m] largest distance between a prediction and a centre it may take
    accel_noise: Pos = 1.0  # [m/s^2] std of the white acceleration (a walker's changes of pace)
    measurement_noise: Pos = 0.05  # [m] std of a fitted centre
    initial_speed_std: Pos = 1.5  # [m/s] std of the velocity of a new track (walkers <= 1.5 m/s)
    hit_gain: Frac = 0.3  # [-] confidence gained per hit, times (1 - confidence)
    miss_loss: Frac = 0.3  # [-] fraction of the confidence lost per cycle without a hit
    confirm_confidence: Frac = 0.6  # [-] tentative -> confirmed (3 hits in a row)
    delete_confidence: Frac = 0.2  # [-] below this a track is deleted
    static_speed: NonNeg = 0.1  # [m/s] issue 11: "speed below ~0.1 m/s sustained"
    moving_speed: NonNeg = 0.25  # [m/s] above this a static track is moving again (hysteresis)
    static_time: NonNeg = 0.5  # [s] how long below static_speed before a track is static
    radius_gain: Frac = 0.2  # [-] weight of a new fitted radius in a track's running radius

    def __post_init__(self) -> None:
        if self.moving_speed < self.static_speed:
            raise ValueError(
                f"TrackerParams.moving_speed ({self.moving_speed}) must be >= static_speed "
                f"({self.static_speed})"
            )
        if self.delete_confidence >= self.confirm_confidence:
            raise ValueError("TrackerParams.delete_confidence must be below confirm_confidence")
        if self.min_radius > self.default_radius or self.default_radius > self.max_object_radius:
            raise ValueError("TrackerParams needs min_radius <= default_radius <= max_object_radius")


class Track(msgspec.Struct, frozen=True, kw_only=True):
    """One obstacle at time ``t``: the field names of ``messages.Track`` plus bookkeeping."""

    id: int
    x: float  # [m]
    y: float  # [m]
    vx: float  # [m/s]
    vy: float  # [m/s]
    radius: float  # [m]
    static: bool
    confidence: float  # [-] 0..1
    t: float  # [s] time of the estimate
    confirmed: bool = False
    structure: bool = False  # a wide cluster (wall): static, velocity 0
    hits: int = 0

    @property
    def speed(self) -> float:
        return math.hypot(self.vx, self.vy)

    def predict(self, dt: float) -> tuple[float, float]:
        """Centre [m] ``dt`` [s] after ``t`` at constant velocity."""
        return self.x + self.vx * dt, self.y + self.vy * dt


# -- segmentation and fits (compiled) ----------------------------------------------------------
@numba.njit(cache=True)
def _find(parent, k):  # pragma: no cover - compiled
    while parent[k] != k:
        parent[k] = parent[parent[k]]
        k = parent[k]
    return k


@numba.njit(cache=True)
def _segment(xy, sx, sy, min_gap, gap_per_m):  # pragma: no cover - compiled
    n = xy.shape[0]
    parent = np.arange(n)
    r = np.empty(n)
    for k in range(n):
        r[k] = math.hypot(xy[k, 0] - sx, xy[k, 1] - sy)
    for a in range(n):
        for b in range(a + 1, n):
            g = max(min_gap, gap_per_m * max(r[a], r[b]))
            dx, dy = xy[a, 0] - xy[b, 0], xy[a, 1] - xy[b, 1]
            if dx * dx + dy * dy <= g * g:
                ra, rb = _find(parent, a), _find(parent, b)
                if ra != rb:
                    parent[max(ra, rb)] = min(ra, rb)
    labels = np.empty(n, dtype=np.int64)
    root_label = np.full(n, -1, dtype=np.int64)
    m = 0
    for k in range(n):
        root = _find(parent, k)
        if root_label[root] < 0:
            root_label[root] = m
            m += 1
        labels[k] = root_label[root]
    return labels, m


def segment_points(xy: np.ndarray, sensor_xy: tuple[float, float], params: TrackerParams) -> np.ndarray:
    """Cluster label (N,) of each hit, ``0..M-1`` in order of first appearance."""
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    labels, _ = _segment(pts, float(sensor_xy[0]), float(sensor_xy[1]), float(params.min_gap),
                         float(params.gap_factor * params.beam_spacing))
    return labels


@numba.njit(cache=True)
def _fit(xy, labels, m, sx, sy, r0, rmin, rmax, min_fit):  # pragma: no cover - compiled
    out = np.zeros((m, 5))  # cx, cy, radius, half extent, fitted freely (1.0) or not
    count = np.zeros(m, dtype=np.int64)
    mean = np.zeros((m, 2))
    for k in range(xy.shape[0]):
        c = labels[k]
        count[c] += 1
        mean[c, 0] += xy[k, 0]
        mean[c, 1] += xy[k, 1]
    for c in range(m):
        mean[c] /= count[c]
    idx = np.argsort(labels)
    start = 0
    for c in range(m):
        n = count[c]
        pts = xy[idx[start:start + n]]
        start += n
        mx, my = mean[c, 0], mean[c, 1]
        ext = 0.0
        for k in range(n):
            ext = max(ext, math.hypot(pts[k, 0] - mx, pts[k, 1] - my))
        out[c, 3] = ext
        if ext > rmax:  # structure: the centroid and the extent are all we keep
            out[c, 0], out[c, 1], out[c, 2] = mx, my, ext
            continue
        cx, cy, rr, free = 0.0, 0.0, 0.0, False
        if n >= min_fit:  # Kasa: solve [x y 1] [D E F]^T = -(x^2 + y^2), centred for conditioning
            a = np.zeros((3, 3))
            bvec = np.zeros(3)
            for k in range(n):
                u, v = pts[k, 0] - mx, pts[k, 1] - my
                row = np.array([u, v, 1.0])
                z = -(u * u + v * v)
                for i in range(3):
                    bvec[i] += row[i] * z
                    for j in range(3):
                        a[i, j] += row[i] * row[j]
            if abs(np.linalg.det(a)) > 1e-18:
                d, e, f = np.linalg.solve(a, bvec)
                cx, cy = mx - d / 2, my - e / 2
                q = (d * d + e * e) / 4 - f
                if q > 0:
                    rr = math.sqrt(q)
                    far = math.hypot(cx - sx, cy - sy) >= math.hypot(mx - sx, my - sy)
                    free = rmin <= rr <= rmax and far
        if not free:  # radius fixed: Gauss-Newton from the centroid pushed away from the sensor
            rr = max(r0, ext)
            ux, uy = mx - sx, my - sy
            nrm = math.hypot(ux, uy)
            cx, cy = (mx + rr * ux / nrm, my + rr * uy / nrm) if nrm > 1e-9 else (mx, my)
            if n >= 3:
                for _ in range(5):
                    h = np.zeros((2, 2))
                    g = np.zeros(2)
                    for k in range(n):
                        dx, dy = cx - pts[k, 0], cy - pts[k, 1]
                        dist = max(math.hypot(dx, dy), 1e-9)
                        jx, jy = dx / dist, dy / dist
                        res = dist - rr
                        h[0, 0] += jx * jx
                        h[0, 1] += jx * jy
                        h[1, 1] += jy * jy
                        g[0] += jx * res
                        g[1] += jy * res
                    h[1, 0] = h[0, 1]
                    det = h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0]
                    if abs(det) < 1e-12:
                        break
                    stx = (h[1, 1] * g[0] - h[0, 1] * g[1]) / det
                    sty = (h[0, 0] * g[1] - h[1, 0] * g[0]) / det
                    cx, cy = cx - stx, cy - sty
                    if stx * stx + sty * sty < 1e-12:
                        break
                if math.hypot(cx - sx, cy - sy) < math.hypot(mx - sx, my - sy):  # fell onto the near side
                    cx, cy = (mx + rr * ux / nrm, my + rr * uy / nrm) if nrm > 1e-9 else (mx, my)
        out[c, 0], out[c, 1], out[c, 2], out[c, 4] = cx, cy, rr, 1.0 if free else 0.0
    return out


def fit_clusters(xy: np.ndarray, labels: np.ndarray, sensor_xy: tuple[float, float],
                 params: TrackerParams) -> np.ndarray:
    """Per cluster ``(M, 5)``: centre x, y [m], radius [m], half extent [m], free fit (1/0)."""
    pts = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
    lab = np.ascontiguousarray(labels, dtype=np.int64)
    m = int(lab.max()) + 1 if len(lab) else 0
    return _fit(pts, lab, m, float(sensor_xy[0]), float(sensor_xy[1]), float(params.default_radius),
                float(params.min_radius), float(params.max_object_radius), int(params.min_fit_points))


# -- the tracker -------------------------------------------------------------------------------
class Tracker:
    """Tracks of the obstacles seen by one sensor; ``update`` once per scan."""

    def __init__(self, params: TrackerParams | None = None) -> None:
        self.p = params or TrackerParams()
        self._next_id = 0
        self._t: float | None = None
        self._ids = np.zeros(0, dtype=np.int64)
        self._x = np.zeros((0, 4))  # x, y, vx, vy
        self._P = np.zeros((0, 4, 4))
        self._radius = np.zeros(0)
        self._conf = np.zeros(0)
        self._hits = np.zeros(0, dtype=np.int64)
        self._confirmed = np.zeros(0, dtype=bool)
        self._structure = np.zeros(0, dtype=bool)
        self._static = np.zeros(0, dtype=bool)
        self._slow_since = np.zeros(0)  # [s] start of the current run below static_speed (inf: not slow)
        self._motion: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None  # dt, F, F^T, Q
        self._r = self.p.measurement_noise**2 * np.eye(2)  # measurement covariance R

    def __len__(self) -> int:
        return len(self._ids)

    def update(self, points_xy: np.ndarray, t: float, sensor_xy: tuple[float, float] = (0.0, 0.0),
               confirmed_only: bool = True) -> list[Track]:
        """Take one scan's hits (N, 2) [m] seen from ``sensor_xy`` at ``t`` [s]; the tracks after it.

        Pass every hit, the static map's walls too (they become structure). ``sensor_xy`` [m]
        matters: the disc fits push short arcs away from it.
        """
        p = self.p
        dt = 0.0 if self._t is None else max(float(t) - self._t, 0.0)
        self._t = float(t)
        self._predict(dt)
        xy = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        fits = np.zeros((0, 5))
        if len(xy):
            fits = fit_clusters(xy, segment_points(xy, sensor_xy, p), sensor_xy, p)
        structure = fits[:, 3] > p.max_object_radius
        rows, cols = self._associate(fits, structure)
        if len(rows):
            matched = np.zeros(len(self._ids), dtype=bool)
            matched[rows] = True
            self._correct(rows, self._with_track_radius(rows, fits[cols], sensor_xy), structure[cols])
            self._conf[matched] += p.hit_gain * (1 - self._conf[matched])
            self._conf[~matched] *= 1 - p.miss_loss
            self._hits[rows] += 1
        else:
            self._conf *= 1 - p.miss_loss
        if len(self._ids):
            self._confirmed |= self._conf >= p.confirm_confidence
            self._classify(float(t))
            keep = self._conf >= p.delete_confidence
            if not keep.all():
                self._drop(keep)
        if len(cols) < len(fits):
            fresh = np.ones(len(fits), dtype=bool)  # the clusters no track took
            fresh[cols] = False
            self._birth(fits[fresh], structure[fresh], float(t))
        return self.tracks(confirmed_only)

    def tracks(self, confirmed_only: bool = True) -> list[Track]:
        """The current tracks (confirmed ones only, unless asked)."""
        t = 0.0 if self._t is None else self._t
        if len(self._ids) == 0:
            return []
        rows = zip(self._ids.tolist(), self._x.tolist(), self._radius.tolist(), self._static.tolist(),
                   self._conf.tolist(), self._confirmed.tolist(), self._structure.tolist(),
                   self._hits.tolist(), strict=True)  # fmt: skip
        return [Track(id=i, x=x[0], y=x[1], vx=x[2], vy=x[3], radius=r, static=st, confidence=c, t=t,
                      confirmed=cf, structure=sr, hits=h)
                for i, x, r, st, c, cf, sr, h in rows if cf or not confirmed_only]  # fmt: skip

    # -- steps ---------------------------------------------------------------------------------
    def _predict(self, dt: float) -> None:
        """CV prediction of every track: ``x <- F x``, ``P <- F P F^T + Q`` (white acceleration)."""
        if len(self._ids) == 0 or dt <= 0:
            return
        if self._motion is None or self._motion[0] != dt:  # the scan period: the same every cycle
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            q1 = self.p.accel_noise**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
            q = np.zeros((4, 4))
            q[np.ix_([0, 2], [0, 2])] = q1
            q[np.ix_([1, 3], [1, 3])] = q1
            self._motion = (dt, f, f.T, q)
        _, f, ft, q = self._motion
        self._x = self._x @ ft
        self._P = f @ self._P @ ft + q
        if self._structure.any():
            self._x[self._structure, 2:] = 0.0  # structure does not move

    def _associate(self, fits: np.ndarray, structure: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hungarian matching of tracks to clusters within the gate; structure only to structure."""
        n, m = len(self._ids), len(fits)
        if n == 0 or m == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        d = np.hypot(self._x[:, None, 0] - fits[None, :, 0], self._x[:, None, 1] - fits[None, :, 1])
        gate = self.p.gate + np.where(self._structure, self._radius, 0.0)[:, None]
        ok = (d <= gate) & (self._structure[:, None] == structure[None, :])
        cost = np.where(ok, d, _BIG)
        rows, cols = linear_sum_assignment(cost)
        good = ok[rows, cols]
        return rows[good], cols[good]

    def _with_track_radius(self, rows: np.ndarray, z: np.ndarray,
                           sensor_xy: tuple[float, float]) -> np.ndarray:
        """Free-fit centres moved to the track's running radius: the arc is on the near side, so
        a radius fitted ``d`` too large puts the centre ``d`` too far from the sensor (to first
        order). A noisy arc's radius wanders more than its position; the running radius does not."""
        z = z.copy()
        free = (z[:, 4] > 0) & ~self._structure[rows] & (self._hits[rows] >= 2)
        if free.any():
            u = z[free, :2] - np.asarray(sensor_xy, dtype=float)
            u /= np.maximum(np.hypot(u[:, 0], u[:, 1]), 1e-9)[:, None]
            z[free, :2] -= (z[free, 2] - self._radius[rows[free]])[:, None] * u
        return z

    def _correct(self, rows: np.ndarray, z: np.ndarray, structure: np.ndarray) -> None:
        """Kalman update of the matched tracks with the fitted centres (batched)."""
        if len(rows) == 0:
            return
        p = self.p
        x, P = self._x[rows], self._P[rows]
        s = P[:, :2, :2] + self._r  # H P H^T + R, H = [I 0]
        k = P[:, :, :2] @ np.linalg.inv(s)  # (n, 4, 2)
        innov = z[:, :2] - x[:, :2]
        x = x + (k @ innov[:, :, None])[:, :, 0]
        P = P - k @ P[:, :2, :]
        if structure.any():
            x[structure, :2] = z[structure, :2]  # a wall's centre is where its visible part is
            x[structure, 2:] = 0.0
        self._x[rows], self._P[rows] = x, P
        fitted = z[:, 4] > 0
        rad = self._radius[rows]
        rad = np.where(structure, z[:, 2], np.where(fitted, rad + p.radius_gain * (z[:, 2] - rad), rad))
        self._radius[rows] = rad

    def _classify(self, t: float) -> None:
        """Static after ``static_time`` below ``static_speed``; moving above ``moving_speed``."""
        p = self.p
        speed = np.hypot(self._x[:, 2], self._x[:, 3])
        slow = speed < p.static_speed
        self._slow_since = np.where(slow, np.minimum(self._slow_since, t), np.inf)
        settled = self._static | (t - self._slow_since >= p.static_time)
        self._static = np.where(speed > p.moving_speed, False, settled)
        self._static |= self._structure

    def _drop(self, keep: np.ndarray) -> None:
        for name in ("_ids", "_x", "_P", "_radius", "_conf", "_hits", "_confirmed", "_structure", "_static",
                     "_slow_since"):
            setattr(self, name, getattr(self, name)[keep])

    def _birth(self, fits: np.ndarray, structure: np.ndarray, t: float) -> None:
        """A tentative track per unmatched cluster: at the centre, velocity 0 with a wide spread."""
        n = len(fits)
        if n == 0:
            return
        p = self.p
        x = np.zeros((n, 4))
        x[:, :2] = fits[:, :2]
        P = np.zeros((n, 4, 4))
        P[:, 0, 0] = P[:, 1, 1] = p.measurement_noise**2
        P[:, 2, 2] = P[:, 3, 3] = np.where(structure, 1e-6, p.initial_speed_std**2)
        ids = np.arange(self._next_id, self._next_id + n)
        self._next_id += n
        self._ids = np.concatenate([self._ids, ids])
        self._x = np.vstack([self._x, x])
        self._P = np.concatenate([self._P, P])
        self._radius = np.concatenate([self._radius, fits[:, 2]])
        self._conf = np.concatenate([self._conf, np.full(n, p.hit_gain)])
        self._hits = np.concatenate([self._hits, np.ones(n, dtype=np.int64)])
        self._confirmed = np.concatenate([self._confirmed, np.zeros(n, dtype=bool)])
        self._structure = np.concatenate([self._structure, structure])
        self._static = np.concatenate([self._static, structure])
        self._slow_since = np.concatenate([self._slow_since, np.full(n, np.inf)])
