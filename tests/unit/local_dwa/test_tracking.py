"""Obstacle tracking against the simulator's truth: walkers, walls, a still box, crossings."""

import math

import msgspec
import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa.tracking import Track, Tracker, TrackerParams, fit_clusters, segment_points
from sim.obstacles import CellObstacle, DiscObstacle, MovingDisc
from sim.params import SensorParams
from sim.sensors import RangeSensor
from sim.world import World

DT = 0.1  # [s] scan period
NO_ROBOTS = np.zeros((0, 3))


def _world(*obstacles) -> World:
    """A 20 m x 20 m room (0.5 m cells, walled) with a 4 m wall segment at y = 6."""
    b = np.zeros((40, 40), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    wall = [CellObstacle(i=i, j=12, size=1) for i in range(12, 20)]  # x in [6, 10), y in [6, 6.5)
    return World(Grid(b, resolution=0.5), [*wall, *obstacles])


def _run(world, sensor_at, seconds=1.0, noise=0.0, seed=0):
    """Scan every DT for ``seconds`` (inclusive), feeding every hit; tracks and the truth at the end."""
    sensor = RangeSensor(SensorParams(max_range=6.0, range_noise=noise))
    rng = np.random.default_rng(seed)
    tracker = Tracker()
    steps = round(seconds / DT)
    history = []
    for k in range(steps + 1):
        t = k * DT
        x, y = sensor_at(t)
        scan = sensor.scan(world, x, y, 0.0, rng=rng)
        tracks = tracker.update(scan.points_xy, t, (x, y))
        history.append((tracks, world.movers.copy()))
        if k < steps:
            world.move_obstacles(DT, NO_ROBOTS)
    return history


def _nearest(tracks, x, y):
    return min((t for t in tracks if not t.structure), key=lambda t: math.hypot(t.x - x, t.y - y))


FIXED = lambda t: (8.0, 8.5)  # noqa: E731  [m] 2 m above the wall segment
DRIVING = lambda t: (7.0 + 0.5 * t, 8.5 - 0.2 * t)  # noqa: E731  0.54 m/s


@pytest.mark.parametrize("sensor", [FIXED, DRIVING], ids=["fixed", "moving"])
@pytest.mark.parametrize("heading", [0.3, 2.0, 4.2])
@pytest.mark.parametrize("speed", [0.3, 0.6, 1.0])
def test_a_walker_at_constant_speed_after_one_second(speed, heading, sensor):
    vx, vy = speed * math.cos(heading), speed * math.sin(heading)
    # the walker passes (9.5, 10.5) at t = 0.5 s, 2-3 m from the sensor
    world = _world(MovingDisc(x=9.5 - 0.5 * vx, y=10.5 - 0.5 * vy, r=0.3, vx=vx, vy=vy))
    history = _run(world, sensor, noise=0.01, seed=round(10 * heading + speed))
    tracks, truth = history[-1]
    x, y, _, tvx, tvy = truth[0]
    walker = _nearest(tracks, x, y)
    assert math.hypot(walker.vx - tvx, walker.vy - tvy) < 0.1  # [m/s] issue 11's target
    assert math.hypot(walker.x - x, walker.y - y) < 0.15  # [m]
    assert abs(walker.radius - 0.3) < 0.05
    assert not walker.static and walker.confirmed
    walls = [t for t in tracks if t.structure]
    assert walls and all(t.static and t.speed == 0.0 for t in walls)


def test_without_noise_the_walker_is_exact():
    world = _world(MovingDisc(x=9.0, y=10.0, r=0.3, vx=0.6, vy=0.3))
    tracks, truth = _run(world, FIXED)[-1]
    x, y, _, tvx, tvy = truth[0]
    w = _nearest(tracks, x, y)
    assert math.hypot(w.x - x, w.y - y) < 1e-3 and math.hypot(w.vx - tvx, w.vy - tvy) < 1e-2


def test_the_arc_centre_is_not_the_centroid():
    """Hits on a disc's near side: the centroid is ~0.2 m short; the fit finds the centre."""
    world = World(Grid(np.zeros((40, 40), dtype=bool), resolution=0.5), [DiscObstacle(x=12.0, y=10.0, r=0.3)])
    scan = RangeSensor(SensorParams(beams=720, max_range=6.0)).scan(world, 10.0, 10.0, 0.0)
    labels = segment_points(scan.points_xy, (10.0, 10.0), TrackerParams(beam_spacing=2 * math.pi / 720))
    assert labels.max() == 0
    fit = fit_clusters(scan.points_xy, labels, (10.0, 10.0), TrackerParams())
    assert scan.points_xy[:, 0].mean() < 11.85
    assert fit[0, :3] == pytest.approx([12.0, 10.0, 0.3], abs=1e-3) and fit[0, 4] == 1.0


def test_a_still_box_becomes_static_and_the_walls_are_static():
    world = _world(DiscObstacle(x=10.0, y=9.5, r=0.3))
    tracks, _ = _run(world, DRIVING, seconds=1.5, noise=0.01)[-1]
    box = _nearest(tracks, 10.0, 9.5)
    assert box.static and not box.structure and box.speed < 0.1
    assert math.hypot(box.x - 10.0, box.y - 9.5) < 0.05


def test_a_walker_that_stops_being_seen_is_deleted():
    tracker = Tracker()
    pts = np.array([[2.0, 0.0], [1.98, 0.1], [1.98, -0.1]])
    for k in range(4):
        tracker.update(pts, 0.1 * k)
    assert len(tracker.tracks()) == 1
    for k in range(4, 12):
        tracker.update(np.zeros((0, 2)), 0.1 * k)
    assert len(tracker) == 0


@pytest.mark.parametrize("lanes", ["opposite", "crossing"])
def test_two_crossing_walkers_are_kept_apart(lanes):
    """Each walker keeps its track id from before the meeting to after it (the near one hides
    the far one for a few scans while they pass: its track coasts on its velocity)."""
    if lanes == "opposite":  # head-on on lanes 0.9 m apart, passing at t = 1 s
        a = MovingDisc(x=8.0, y=10.0, r=0.3, vx=0.8, vy=0.0)
        b = MovingDisc(x=11.2, y=10.9, r=0.3, vx=-0.8, vy=0.0)
    else:  # paths crossing at (10, 10.5); a is there at t = 0.8 s, b at t = 1.8 s
        a = MovingDisc(x=9.2, y=10.5, r=0.3, vx=1.0, vy=0.0)
        b = MovingDisc(x=10.0, y=10.5 - 1.8 * 0.8, r=0.3, vx=0.0, vy=0.8)
    world = _world(a, b)
    history = _run(world, FIXED, seconds=2.5, noise=0.01)
    ids = []
    for tracks, truth in (history[5], history[-1]):  # t = 0.5 s and 2.5 s
        near = [_nearest(tracks, truth[m, 0], truth[m, 1]) for m in range(2)]
        for m, t in enumerate(near):
            assert math.hypot(t.x - truth[m, 0], t.y - truth[m, 1]) < 0.15
            assert math.hypot(t.vx - truth[m, 3], t.vy - truth[m, 4]) < 0.15
        ids.append([t.id for t in near])
    assert ids[0] == ids[1] and ids[0][0] != ids[0][1]


def test_track_predicts_at_constant_velocity():
    t = Track(id=1, x=1.0, y=2.0, vx=0.5, vy=-1.0, radius=0.3, static=False, confidence=0.9, t=3.0)
    assert t.predict(2.0) == pytest.approx((2.0, 0.0)) and t.speed == pytest.approx(math.hypot(0.5, 1.0))


def test_params_defaults_and_checks():
    p = TrackerParams()
    assert (p.static_speed, p.default_radius) == (0.1, 0.3)
    with pytest.raises(ValueError, match="moving_speed .* must be >= static_speed"):
        TrackerParams(static_speed=0.3, moving_speed=0.2)
    with pytest.raises(msgspec.ValidationError):
        msgspec.convert({"gate": -1.0}, TrackerParams)


def _arc(cx, cy, r=0.3, sensor=(0.0, 0.0), n=7):
    """Hits on the near side of a disc seen from ``sensor``."""
    a0 = math.atan2(sensor[1] - cy, sensor[0] - cx)
    a = a0 + np.linspace(-1.0, 1.0, n)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def test_static_needs_a_sustained_low_speed_and_moving_clears_it():
    tracker = Tracker()
    flags = []
    for k in range(25):  # still for 1.2 s, then walking at 0.6 m/s along +y
        t = 0.1 * k
        y = 0.0 if k <= 12 else 0.6 * (t - 1.2)
        (track,) = tracker.update(_arc(3.0, y), t) or (None,)
        flags.append(None if track is None else track.static)
    assert flags[2] is False and flags[4] is False  # confirmed at the 3rd scan, not yet static
    assert flags[12] is True  # 0.5 s below 0.1 m/s
    assert flags[-1] is False and tracker.tracks()[0].speed == pytest.approx(0.6, abs=0.1)
