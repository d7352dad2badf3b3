"""Per-cycle cost of the DWA's perception: ``Tracker.update`` + ``SensedMemory.observe``.

``python -m services.bench.perception [--walkers 15] [--cycles 300]``: a walled 20 m room with
a wall segment and ``walkers`` discs (r 0.3 m, 0.3-1.0 m/s, random headings), scanned every
0.1 s from a sensor driving through it (180 beams, ``--range`` 8 m). Each cycle the hits go to the tracker,
the off-map hits to the memory with the moving tracks' discs, as the DWA would call them.
Prints the hit count and the median / 95th percentile time of each call.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from services.core.grid import Grid
from services.local_dwa.clearing import Beams, SensedMemory
from services.local_dwa.sensing import classify_hits
from services.local_dwa.tracking import Tracker
from sim.obstacles import CellObstacle, MovingDisc
from sim.params import SensorParams
from sim.sensors import RangeSensor
from sim.world import World

DT = 0.1  # [s] scan period of the simulator


def _world(walkers: int, seed: int) -> World:
    b = np.zeros((40, 40), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    rng = np.random.default_rng(seed)
    wall = [CellObstacle(i=i, j=12, size=1) for i in range(12, 20)]
    movers = []
    for k in range(walkers):
        a, s = rng.uniform(0, 2 * math.pi), rng.uniform(0.3, 1.0)
        ang = 2 * math.pi * k / walkers
        movers.append(MovingDisc(x=10 + 3.0 * math.cos(ang), y=10 + 3.0 * math.sin(ang), r=0.3,
                                 vx=s * math.cos(a), vy=s * math.sin(a)))
    return World(Grid(b, resolution=0.5), [*wall, *movers])


def measure(walkers: int = 15, cycles: int = 300, seed: int = 1, reach: float = 8.0) -> dict[str, float]:
    """Median and 95th percentile [ms] of each call, and the mean number of hits per scan."""
    world = _world(walkers, seed)
    g = world.grid
    sensor = RangeSensor(SensorParams(max_range=reach))
    tracker, memory = Tracker(), SensedMemory(g)
    t_track, t_mem, hits = [], [], []
    for k in range(cycles):
        t = k * DT
        x, y = 10.0 + 1.0 * math.cos(0.2 * t), 10.0 + 1.0 * math.sin(0.2 * t)
        scan = sensor.scan(world, x, y, 0.0)
        keep, ij = classify_hits(scan.points_xy, x, y, reach, g.blocked, g.origin_x, g.origin_y, g.resolution)
        t0 = time.perf_counter()
        tracks = tracker.update(scan.points_xy, t, (x, y))
        t1 = time.perf_counter()
        discs = np.array([(tr.x, tr.y, tr.radius) for tr in tracks if not tr.static]).reshape(-1, 3)
        memory.observe(Beams.from_scan(scan, x, y, reach), t, points=scan.points_xy[keep], cells=ij,
                       moving_discs=discs)
        t2 = time.perf_counter()
        if k >= 10:  # after the compiled kernels are loaded and the tracks exist
            t_track.append(1e3 * (t1 - t0))
            t_mem.append(1e3 * (t2 - t1))
            hits.append(len(scan.points_xy))
        world.move_obstacles(DT, np.array([[x, y, 0.3]]))
    tt, tm = np.array(t_track), np.array(t_mem)
    return {
        "hits": float(np.mean(hits)),
        "tracks": float(len(tracker.tracks())),
        "memory_points": float(len(memory)),
        "tracker_median_ms": float(np.median(tt)),
        "tracker_p95_ms": float(np.percentile(tt, 95)),
        "memory_median_ms": float(np.median(tm)),
        "memory_p95_ms": float(np.percentile(tm, 95)),
        "total_median_ms": float(np.median(tt + tm)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--walkers", type=int, default=15)
    parser.add_argument("--cycles", type=int, default=300)
    parser.add_argument("--range", type=float, default=8.0, help="sensor reach [m] (12 sees the room walls)")
    args = parser.parse_args(argv)
    for name, value in measure(args.walkers, args.cycles, reach=args.range).items():
        print(f"{name:>20}: {value:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
