"""The traffic layer's rules on synthetic odometry and plans (no DWA, no simulator)."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest

from messages.motion import Odometry
from messages.navigation import Path
from services.core.lanes import cell_ids, footprint_cells, lane_cells, route_cells
from services.global_planner import load_map
from services.traffic import TrafficCore

DATA = FsPath(__file__).resolve().parents[2] / "data"
R = 0.3


def corridor():
    return load_map(str(DATA / "corridor.map"))


def _plan(robot: str, wp: list[tuple[float, float]], seq: int = 1) -> Path:
    a = np.asarray(wp, dtype=float)
    return Path(stamp_ns=seq, robot_id=robot, algorithm="improved", waypoints=wp, seq=seq,
                length=float(np.hypot(*np.diff(a, axis=0).T).sum()), turning_points=len(wp) - 2,
                planning_time_ms=0.0)  # fmt: skip


def _odom(
    robot: str, x: float, y: float, step: int, v: float = 0.0, seq: int = 1, fleet: int = 2
) -> Odometry:
    return Odometry(stamp_ns=step * 100_000_000, robot_id=robot, x=x, y=y, theta=0.0, v=v, w=0.0,
                    step=step, plan_seq=seq, radius=R, fleet=fleet)  # fmt: skip


def _cells(grant) -> set[tuple[int, int]]:
    return {tuple(c) for c in grant.cells}


def _grants(tc: TrafficCore, odoms: list[Odometry], t: float) -> dict:
    """Each robot's grant after one step, by robot id."""
    return {gr.robot_id: gr for gr in tc.update(odoms, t)}


def test_lanes_are_the_one_robot_passages_and_their_mouths_are_controlled() -> None:
    g = corridor()
    lane, ctl = lane_cells(g, R)
    assert [i for i in range(22) if lane[3, i]] == list(range(6, 16))  # the corridor
    assert ctl[3, 5] and ctl[3, 16] and not lane[3, 5] and not lane[3, 16]  # its two mouths
    assert not ctl[2, 3] and not ctl[5, 18]  # the rooms are left to local avoidance
    assert not (lane | ctl)[g.blocked].any()


def test_route_cells_come_in_driving_order_and_a_cell_visited_twice_is_listed_twice() -> None:
    g = corridor()
    rc = route_cells(g, np.array([[2.5, 3.5], [8.5, 3.5]]), R + 0.1)
    ids = cell_ids(rc.cells, g.width)
    row = [int(i) for i, j in rc.cells if j == 3]
    assert row == sorted(row) and row[0] == 2 and row[-1] == 8
    assert (np.diff(rc.s_in) >= 0).all() and (rc.s_out >= rc.s_in).all()
    assert not g.blocked[rc.cells[:, 1], rc.cells[:, 0]].any()  # walls are nobody's
    there_and_back = route_cells(g, np.array([[2.5, 3.5], [8.5, 3.5], [2.5, 3.5]]), R + 0.1)
    twice = cell_ids(there_and_back.cells, g.width)
    assert (twice == ids[ids == 5 + 3 * g.width][0]).sum() == 2
    assert footprint_cells(g, 2.5, 3.5, R).tolist() == [[2, 3]]
    assert sorted(footprint_cells(g, 3.0, 3.5, R).tolist()) == [[2, 3], [3, 3]]


def test_a_footprint_is_the_swept_cells_of_a_single_point_and_keeps_off_the_map_edge() -> None:
    # footprint_cells is a scalar loop (it runs every step for every robot); it must give the
    # cells, and their order, of the vectorised sweep that route_cells uses
    from services.core.lanes import _near_cells

    rng = np.random.default_rng(7)
    for g in (corridor(), load_map("warehouse")):
        w, h = g.width * g.resolution, g.height * g.resolution
        for _ in range(3000):
            x = g.origin_x + rng.uniform(-1.0, w + 1.0)
            y = g.origin_y + rng.uniform(-1.0, h + 1.0)
            r = float(rng.choice([0.05, 0.3, 0.4, 0.5, 1.3]))
            _, want = _near_cells(g, np.array([[x, y]]), r)
            got = footprint_cells(g, x, y, r)
            assert got.dtype == np.int64 and got.shape == want.shape and (got == want).all(), (x, y, r)
    assert footprint_cells(corridor(), -5.0, -5.0, R).shape == (0, 2)  # off the map: no cells


def _progress_reference(samples, sample_s, s_prev, x, y) -> int:
    """The nearest-sample rule of RouteTrack.progress written with numpy (its first version)."""
    lo, hi = np.searchsorted(sample_s, [s_prev - 0.5, s_prev + 2.0])
    hi = max(hi, lo + 1)
    p = samples[lo:hi]
    d = (p[:, 0] - x) ** 2 + (p[:, 1] - y) ** 2
    k = int(np.argmin(d))
    if d[k] > 1.5**2:
        return int(np.argmin((samples[:, 0] - x) ** 2 + (samples[:, 1] - y) ** 2))
    return k + int(lo)


def test_progress_follows_the_route_near_the_last_progress_and_jumps_only_when_far_off() -> None:
    from services.core.lanes import RouteTrack, _nearest_sample

    g = load_map("warehouse")
    # out along a row and back the same way: the far end is passed twice
    wp = np.array([[2.5, 1.5], [12.5, 1.5], [12.5, 6.5], [2.5, 6.5], [2.5, 1.5]])
    tr = RouteTrack(g, wp, R + 0.1)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        s_prev = float(rng.uniform(0.0, tr.length))
        x, y = rng.uniform(0.0, 15.0), rng.uniform(0.0, 9.0)
        want = _progress_reference(tr.samples, tr.sample_s, s_prev, x, y)
        assert _nearest_sample(tr.samples, tr.sample_s, s_prev, x, y) == want
    tr.s = 0.0
    assert tr.progress(3.0, 1.6) == pytest.approx(0.5, abs=1e-9)
    tr.s = 29.0  # on the way back, near the start: the route's end, not its beginning
    assert tr.progress(2.5, 2.0) == pytest.approx(29.5, abs=1e-9)
    tr.s = 0.0  # far from the stretch near the last progress: the whole route
    assert tr.progress(12.5, 4.0) == pytest.approx(12.5, abs=1e-9)


def test_a_route_off_a_lanes_centre_line_is_taken_on_it_and_junctions_stay_places_to_stop() -> None:
    # a one-cell aisle along row 2 (x 1 .. 20) with a crossing aisle going up from the junction
    # at x = 10 (cells (10, 3), (10, 4)); a key-point line from the aisle's mouth corner runs off
    # the centre line (y 2.95 at the mouth down to 2.5 at the far end)
    from services.core.grid import Grid

    b = np.ones((7, 22), dtype=bool)
    b[2, 1:21] = False
    b[3:6, 10] = False
    b[5, 5:16] = False
    g = Grid(b, 1.0)
    lane, ctl = lane_cells(g, R)
    assert lane[2, 5] and lane[3, 10] and not lane[2, 10]  # the junction is no lane cell
    line = np.array([[19.5, 2.95], [1.5, 2.5]])
    raw = {tuple(c) for c in route_cells(g, line, R + 0.1).cells.tolist()}
    assert (10, 3) in raw  # the grown disc off the centre touches the crossing aisle
    on = route_cells(g, line, R + 0.1, controlled=ctl)
    cells = {tuple(c) for c in on.cells.tolist()}
    assert (10, 3) not in cells and cells == {(i, 2) for i in range(1, 20)}
    assert on.length == pytest.approx(float(np.hypot(*(line[1] - line[0]))))  # lengths of the plan
    # the traffic layer reserves the aisle stretch by stretch: a robot at the mouth gets the
    # stretch up to the junction, not the whole aisle
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", line.tolist()))
    out = tc.update([_odom("agv1", 19.5, 2.9, 1, fleet=1)], 0.1)[0]
    held = _cells(out)
    assert (10, 2) in held and (9, 2) not in held


def test_the_first_robot_gets_the_whole_corridor_and_the_other_waits_outside_it() -> None:
    g = corridor()
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(2.5, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv2", [(19.5, 3.5), (2.5, 3.5)]))
    grants = _grants(tc, [_odom("agv1", 2.5, 3.5, 1), _odom("agv2", 19.5, 3.5, 1)], 0.1)
    lane, _ = lane_cells(g, R)
    corridor_cells = {(i, 3) for i in range(6, 16)}
    assert corridor_cells <= _cells(grants["agv1"])  # granted whole, and the mouth beyond it
    assert (16, 3) in _cells(grants["agv1"])
    assert not (corridor_cells & _cells(grants["agv2"]))
    assert grants["agv2"].waiting_for == "agv1" and grants["agv1"].waiting_for == ""
    # nobody is left a stop inside the corridor: agv2 has no lane cell at all
    assert not any(lane[j, i] for i, j in grants["agv2"].cells)


def test_cells_behind_a_robot_are_given_back_and_the_other_gets_them() -> None:
    g = corridor()
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(2.5, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv2", [(19.5, 2.5), (2.5, 3.5)]))
    tc.update([_odom("agv1", 2.5, 3.5, 1), _odom("agv2", 19.5, 2.5, 1)], 0.1)
    # agv1 has crossed and stands in the east room; agv2 may now have the corridor
    grants = _grants(tc, [_odom("agv1", 18.5, 4.5, 2), _odom("agv2", 19.5, 2.5, 2)], 0.2)
    assert not any(i < 16 for i, _ in grants["agv1"].cells)
    assert {(i, 3) for i in range(6, 16)} <= _cells(grants["agv2"])


def test_a_cycle_of_waiting_robots_is_broken_by_the_later_id_going_to_a_bay_off_the_others_route() -> None:
    g = load_map(str(DATA / "crossing.map"))
    tc = TrafficCore(g, R)
    # agv3 waits in the junction for the north corridor; agv4 at its north mouth for the south one
    tc.on_plan(_plan("agv3", [(12.5, 12.5), (12.5, 21.5), (11.5, 22.5)]))
    tc.on_plan(_plan("agv4", [(12.5, 20.4), (12.5, 3.5), (13.5, 2.5)]))
    t, grants = 0.0, {}
    for k in range(1, 30):
        t = k * 0.1
        out = tc.update([_odom("agv3", 12.5, 12.5, k), _odom("agv4", 12.5, 20.4, k)], t)
        grants = {gr.robot_id: gr for gr in out}
        if grants["agv4"].yield_seq:
            break
    assert tc.counters.deadlocks == 1
    assert t >= tc.p.deadlock_time  # it waited for the cycle to last, then broke it
    y = grants["agv4"]
    assert (y.yield_kind, y.yield_to) == ("bay", "agv3") and len(y.yield_via) == 1
    assert grants["agv3"].yield_seq == 0  # the smaller id keeps its way
    bx, by = y.yield_via[0]
    bay = g.world_to_cell(bx, by)
    route3 = {
        tuple(c) for c in route_cells(g, np.array([[12.5, 12.5], [12.5, 21.5], [11.5, 22.5]]), R + 0.1).cells
    }
    assert bay not in route3 and not g.blocked[bay[1], bay[0]]
    # it stays in the bay until agv3 has passed it
    assert tc.robots["agv4"].bay >= 0
    tc.update([_odom("agv3", 12.5, 16.5, 40), _odom("agv4", bx, by, 40)], 4.0)
    assert tc.robots["agv4"].bay >= 0
    tc.on_plan(_plan("agv3", [(12.5, 23.0), (11.5, 22.5)], seq=2))
    out = _grants(tc, [_odom("agv3", 12.5, 23.0, 41, seq=2), _odom("agv4", bx, by, 41)], 4.1)
    assert tc.robots["agv4"].bay < 0 and out["agv4"].yield_via == []


def test_a_robot_waiting_on_one_that_stands_is_sent_around_it_when_there_is_a_way() -> None:
    # two parallel corridors: the lower one holds a robot that stopped for good
    b = np.zeros((9, 22), dtype=bool)
    b[:, 6:16] = True
    b[2, 6:16] = b[6, 6:16] = False
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    from services.core.grid import Grid

    g = Grid(b, 1.0)
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(2.5, 2.5), (19.5, 2.5)]))
    tc.on_plan(_plan("agv2", [(10.5, 2.5), (19.5, 2.5)]))  # on a mission, and it stopped (failed, dead)
    out = {}
    for k in range(1, 60):
        out = _grants(tc, [_odom("agv1", 5.0, 2.5, k), _odom("agv2", 10.5, 2.5, k)], k * 0.1)
        if out["agv1"].yield_seq:
            break
    d = out["agv1"]
    assert d.waiting_for == "agv2" and d.yield_kind == "detour"
    assert k * 0.1 >= tc.p.standing_time
    assert (10, 2) in {tuple(c) for c in d.yield_avoid}
    assert tc.counters.standing == 1


def _two_corridors():
    from services.core.grid import Grid

    b = np.zeros((9, 22), dtype=bool)
    b[:, 6:16] = True
    b[2, 6:16] = b[6, 6:16] = False
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return Grid(b, 1.0)


_HOME = (10.5, 2.5)  # where agv2 stands idle, in the upper corridor of _two_corridors
_EAST = [(2.5, 2.5), (19.5, 2.5)]  # agv1's route through that corridor


def _idle_robot_told_to_move(tc: TrafficCore, fleet: int = 2) -> tuple[dict, int]:
    """agv1 bound east through the corridor, agv2 standing in it without a mission (plan_seq
    0): steps until agv2 is told to move; the last grants and step."""
    tc.on_plan(_plan("agv1", _EAST))
    out, k = {}, 0
    for k in range(1, 60):
        odoms = [_odom("agv1", 5.0, 2.5, k, fleet=fleet), _odom("agv2", *_HOME, k, seq=0, fleet=fleet)]
        out = _grants(tc, odoms, k * 0.1)
        if out["agv2"].yield_seq:
            break
    return out, k


def _start_move(tc: TrafficCore, d, k: int, fleet: int = 2) -> int:
    """agv2 takes up the move mission of directive ``d``: its plan, one step under it; the step."""
    from messages.traffic import move_mission_id

    move = _plan("agv2", [_HOME, tuple(d.yield_via[0])], seq=2)
    tc.on_plan(msgspec_replace(move, mission_id=move_mission_id(d.yield_seq)))
    k += 1
    tc.update(
        [_odom("agv1", 5.0, 2.5, k, fleet=fleet), _odom("agv2", *_HOME, k, seq=2, fleet=fleet)], k * 0.1
    )
    return k


def test_an_idle_robot_in_the_way_is_moved_to_a_bay_off_the_route_and_back_once_the_other_passed() -> None:
    from services.core.lanes import route_cells

    g = _two_corridors()
    tc = TrafficCore(g, R)
    out, k = _idle_robot_told_to_move(tc)
    d = out["agv2"]
    assert d.yield_kind == "move" and d.yield_to == "agv1" and len(d.yield_via) == 1
    assert out["agv1"].yield_seq == 0  # the waiting robot keeps its way
    assert k * 0.1 >= tc.p.standing_time
    bay = g.world_to_cell(*d.yield_via[0])
    on_route = {tuple(c) for c in route_cells(g, np.asarray(_EAST), R + tc.p.margin).cells.tolist()}
    assert tuple(bay) not in on_route
    assert tc.counters.moves == 1
    # agv2 drives its move mission to the bay and stands there; nothing more is asked of it while
    # agv1 still needs the cells around where agv2 stood
    bx, by = d.yield_via[0]
    k = _start_move(tc, d, k)
    for k in range(k + 1, k + 20):  # noqa: B020
        out = _grants(tc, [_odom("agv1", 6.0, 2.5, k, v=0.5), _odom("agv2", bx, by, k, seq=0)], k * 0.1)
    assert out["agv2"].yield_seq == d.yield_seq
    # agv1 has passed: agv2 is told to move back
    k += 1
    out = _grants(tc, [_odom("agv1", 17.5, 2.5, k, v=0.5), _odom("agv2", bx, by, k, seq=0)], k * 0.1)
    back = out["agv2"]
    assert back.yield_seq == d.yield_seq + 1 and back.yield_kind == "move"
    assert tuple(back.yield_via[0]) == _HOME
    assert tc.counters.returns == 1


def msgspec_replace(path: Path, **kw) -> Path:
    import msgspec

    return msgspec.structs.replace(path, **kw)


def test_the_same_odometry_gives_the_same_grants() -> None:
    def run() -> list:
        tc = TrafficCore(load_map(str(DATA / "crossing.map")), R)
        tc.on_plan(_plan("agv3", [(12.5, 4.6), (12.5, 21.5)]))
        tc.on_plan(_plan("agv4", [(12.5, 20.4), (12.5, 3.5)]))
        return [
            tc.update([_odom("agv4", 12.5, 20.4, k), _odom("agv3", 12.5, 4.6, k)], k * 0.1) for k in range(30)
        ]

    assert run() == run()


def test_the_service_decides_a_step_once_it_has_every_robot_and_starts_afresh_on_a_new_run() -> None:
    from messages.map import OccupancyGrid
    from services.traffic.node import TrafficService

    out = []
    svc = TrafficService(out.append, robot_radius=R)
    svc.on_map(OccupancyGrid.from_grid(corridor(), stamp_ns=1))
    svc.on_plan(_plan("agv1", [(2.5, 3.5), (19.5, 3.5)]))
    svc.on_plan(_plan("agv2", [(19.5, 3.5), (2.5, 3.5)]))
    svc.on_odom(_odom("agv1", 2.5, 3.5, 1))
    assert out == []  # agv2's odometry of the step is missing
    svc.on_odom(_odom("agv2", 19.5, 3.5, 1))
    assert [m.step for m in out] == [1]
    svc.on_odom(_odom("agv2", 19.0, 3.5, 1))  # the same step again: decided already
    assert len(out) == 1
    for k in range(2, 100):
        svc.on_odom(_odom("agv1", 2.5, 3.5, k))
        svc.on_odom(_odom("agv2", 19.5, 3.5, k))
    assert out[-1].step == 99
    # the simulator starts a new run: its clock goes back, the service follows it
    svc.on_odom(_odom("agv1", 2.5, 3.5, 0))
    svc.on_odom(_odom("agv2", 19.5, 3.5, 0))
    assert out[-1].step == 0 and out[-1].grant("agv1") is not None


def test_the_latched_map_again_keeps_every_reservation() -> None:
    # a latched map reaches a subscriber twice at times (history and live): rebuilding the core's
    # map then dropped every robot's held cells at a moment set by the machine's load
    from messages.map import OccupancyGrid
    from services.traffic.node import TrafficService

    def run(again: OccupancyGrid | None) -> list:
        out = []
        svc = TrafficService(out.append, robot_radius=R)
        svc.on_map(OccupancyGrid.from_grid(corridor(), stamp_ns=1))
        svc.on_plan(_plan("agv1", [(2.5, 3.5), (19.5, 3.5)]))
        svc.on_plan(_plan("agv2", [(19.5, 3.5), (2.5, 3.5)]))
        for k in range(1, 40):
            if k == 20 and again is not None:
                before = {r: set(s.held) for r, s in svc.core.robots.items()}
                svc.on_map(again)
                assert {r: set(s.held) for r, s in svc.core.robots.items()} == before
            svc.on_odom(_odom("agv1", min(2.5 + 0.1 * k, 8.0), 3.5, k, v=0.5))
            svc.on_odom(_odom("agv2", 19.5, 3.5, k))
        return out

    plain = run(None)
    held = {tuple(c) for c in plain[18].grant("agv1").cells}
    assert held and any(i >= 6 for i, _ in held)  # agv1 holds corridor cells before the map comes again
    assert run(OccupancyGrid.from_grid(corridor(), stamp_ns=1)) == plain  # the same message again
    assert run(OccupancyGrid.from_grid(corridor(), stamp_ns=7)) == plain  # a republication


def test_a_robot_in_the_pocket_between_three_lane_mouths_holds_it_and_is_waited_for() -> None:
    # paper25's junction where the lanes from the north (x 11-12), the south-west (x 9-10) and
    # the east (y 14-15) meet: agv2, coming from the east, stands with its footprint on the one
    # free cell between the mouths, (11, 14); agv1 comes down the north lane and turns south-west
    # through that cell. The cell was open space, nobody's: agv1 was granted the way on past
    # agv2 and drove into it, three robots ended nose to nose there (the 4- and 6-robot swap
    # stalls). Now agv2 holds the cell, and agv1 waits for it before the pocket.
    g = load_map("paper25")
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(11.5, 18.5), (11.5, 14.5), (10.0, 14.5), (10.0, 10.5)]))
    tc.on_plan(_plan("agv2", [(16.5, 14.5), (11.5, 14.5), (10.0, 14.5), (10.0, 10.5)]))
    grants = _grants(tc, [_odom("agv1", 11.5, 18.0, 1, v=0.5), _odom("agv2", 11.5, 14.5, 1, v=0.3)], 0.1)
    assert (11, 14) in _cells(grants["agv2"]) and (11, 14) not in _cells(grants["agv1"])
    assert grants["agv1"].waiting_for == "agv2"
    assert not ({(9, 14), (10, 14), (9, 13), (10, 13)} & _cells(grants["agv1"]))  # nothing past agv2


# paper25's lane from the north (x 11-12, y 16-18): a passage two cells wide, mouths at y 15, 19
_NORTH_LANE = {(i, j) for i in (11, 12) for j in (16, 17, 18)}


def test_a_lane_two_cells_wide_is_granted_across_its_width_to_one_robot() -> None:
    # paper25's lane along the west edge (x 0-1, y 16-17), mouths at y 15 and 18: agv1 goes
    # down its west column, agv2 up its east column. Each disc touches its own column only, and
    # each was granted its column: they met in the lane, side by side or nose to nose (the
    # 4-robot swap, seed 12, in the lane from the north)
    g = load_map("paper25")
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(0.5, 19.5), (0.5, 13.5)]))
    tc.on_plan(_plan("agv2", [(1.5, 13.5), (1.5, 19.5)]))
    grants = _grants(tc, [_odom("agv1", 0.5, 19.5, 1, v=0.5), _odom("agv2", 1.5, 13.5, 1, v=0.5)], 0.1)
    lane = {(i, j) for i in (0, 1) for j in (16, 17)}
    assert lane | {(0, 15), (1, 15)} <= _cells(grants["agv1"])  # the lane and its mouth, whole
    assert not (lane & _cells(grants["agv2"])) and grants["agv2"].waiting_for == "agv1"


def test_one_robot_at_a_time_in_a_small_junction_of_several_lanes() -> None:
    # agv1 comes up the south-west lane (x 9-10) and turns east through the junction (x 9-12,
    # y 14-15) to the east passage; agv2 comes down the lane from the north (x 11-12), whose
    # mouth (11, 15) is off agv1's route. Each was granted its lane up to its own mouth cells:
    # both stood in the junction, nose to nose (the 4-robot swap, seed 1). The junction is one
    # robot's: agv2 waits above its lane.
    g = load_map("paper25")
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(10.0, 11.5), (10.0, 14.5), (16.5, 14.5)]))
    tc.on_plan(_plan("agv2", [(11.5, 20.0), (11.5, 14.5), (10.0, 14.5), (10.0, 10.5)]))
    grants = _grants(tc, [_odom("agv1", 10.0, 12.0, 1, v=0.5), _odom("agv2", 11.5, 19.8, 1, v=0.5)], 0.1)
    junction = {(9, 14), (10, 14), (11, 14), (12, 14), (11, 15), (12, 15)}
    assert junction <= _cells(grants["agv1"])
    assert not (junction & _cells(grants["agv2"])) and grants["agv2"].waiting_for == "agv1"
    assert not (_NORTH_LANE & _cells(grants["agv2"]))


def test_a_route_crossing_from_one_column_of_a_lane_to_the_other_gets_no_stop_inside_it() -> None:
    # down the east column, over to the west one halfway (the plan's line, taken on each cell's
    # centre line, jumps from x 12.5 to 11.5 there); the mouth below is agv2's: agv1 must wait
    # above the lane, not be granted its upper half and stop inside
    g = load_map("paper25")
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(12.5, 19.6), (12.5, 17.2), (11.5, 16.6), (11.5, 14.5), (9.5, 14.5)]))
    tc.on_plan(_plan("agv2", [(11.5, 15.4), (11.5, 15.3)]))
    grants = _grants(tc, [_odom("agv1", 12.5, 19.6, 1, v=0.5), _odom("agv2", 11.5, 15.4, 1)], 0.1)
    assert grants["agv1"].waiting_for == "agv2"
    assert not (_NORTH_LANE & _cells(grants["agv1"]))


def test_nobody_stops_on_a_lane_mouth_that_opens_onto_open_space() -> None:
    # agv2 stands on the corridor's east mouth, bound west; agv1 comes from the west room, bound
    # east. The west mouth was a place to stop: agv1 took it and waited there, and agv2 could
    # not leave the corridor past it (the head-on at paper25's lane x 9-10, 4-robot swap seed
    # 10). A mouth onto open space is granted with the lane now: agv2 gets the corridor and the
    # mouth at its end, agv1 waits in the room.
    g = corridor()
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(3.0, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv2", [(16.5, 3.5), (2.5, 3.5)]))
    grants = _grants(tc, [_odom("agv1", 3.0, 3.5, 1, v=0.5), _odom("agv2", 16.5, 3.5, 1, v=0.5)], 0.1)
    assert {(i, 3) for i in range(5, 16)} <= _cells(grants["agv2"])
    assert grants["agv2"].waiting_for == ""
    assert grants["agv1"].waiting_for == "agv2" and not _cells(grants["agv1"])


def _head_on_at_the_mouth(tc: TrafficCore, extra=(), plans=()) -> dict:
    """agv1 stands on the corridor's west mouth bound east, agv2 in the corridor bound west:
    each waits for the other. Steps until someone is told to give way."""
    tc.on_plan(_plan("agv1", [(5.5, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv2", [(9.5, 3.5), (2.5, 3.5)]))
    for p in plans:
        tc.on_plan(p)
    out: dict = {}
    for k in range(1, 40):
        odoms = [_odom("agv1", 5.5, 3.5, k), _odom("agv2", 9.5, 3.5, k)]
        odoms += [_odom(rid, x, y, k, v=0.5, fleet=3) for rid, x, y in extra]
        out = _grants(tc, odoms, k * 0.1)
        if any(gr.yield_seq for gr in out.values()):
            break
    return out


def test_of_two_waiting_for_each_other_the_one_in_open_space_gives_way_before_the_one_in_a_lane() -> None:
    # by id, agv2 would back out through the corridor; agv1, on the mouth, steps into the room
    tc = TrafficCore(corridor(), R)
    out = _head_on_at_the_mouth(tc)
    assert tc.counters.deadlocks == 1
    assert out["agv1"].yield_kind == "bay" and out["agv1"].yield_to == "agv2"
    assert out["agv2"].yield_seq == 0


def test_a_bay_is_taken_off_every_other_robots_route_where_there_is_one() -> None:
    g = corridor()
    tc = TrafficCore(g, R)
    first = g.world_to_cell(*_head_on_at_the_mouth(tc)["agv1"].yield_via[0])
    # agv3 crosses the west room through that bay: the bay is another cell, off agv3's way
    bx, by = g.cell_center(*first)
    way = [(1.5, 1.5), (float(bx), float(by)), (1.5, 5.5)]
    tc = TrafficCore(g, R)
    out = _head_on_at_the_mouth(tc, extra=[("agv3", 1.5, 1.5)], plans=[_plan("agv3", way)])
    bay = g.world_to_cell(*out["agv1"].yield_via[0])
    on_way = {tuple(c) for c in route_cells(g, np.asarray(way), R + tc.p.margin).cells.tolist()}
    assert out["agv1"].yield_kind == "bay" and tuple(first) in on_way
    assert tuple(bay) not in on_way


def test_a_robot_moved_out_of_the_way_goes_back_only_when_no_route_runs_through_its_place() -> None:
    tc = TrafficCore(_two_corridors(), R)
    out, k = _idle_robot_told_to_move(tc, fleet=3)
    d = out["agv2"]
    assert d.yield_kind == "move" and d.yield_to == "agv1"
    bx, by = d.yield_via[0]
    k = _start_move(tc, d, k, fleet=3)
    # agv3 comes along the same corridor behind agv1
    tc.on_plan(_plan("agv3", [(2.5, 4.5), (2.5, 2.5), (19.5, 2.5)]))

    def step(a1, a3):
        nonlocal k
        k += 1
        odoms = [_odom("agv1", *a1, k, v=0.5, fleet=3), _odom("agv2", bx, by, k, seq=0, fleet=3),
                 _odom("agv3", *a3, k, v=0.5, fleet=3)]  # fmt: skip
        return _grants(tc, odoms, k * 0.1)

    step((6.0, 2.5), (2.5, 4.0))
    # agv1 has passed, agv3 has not: agv2 would stand in agv3's way again, it stays in the bay
    out = step((18.5, 4.5), (3.0, 2.5))
    assert out["agv2"].yield_seq == d.yield_seq
    out = step((18.5, 4.5), (17.5, 2.5))  # both have passed: back home
    back = out["agv2"]
    assert back.yield_seq == d.yield_seq + 1 and back.yield_kind == "move"
    assert tuple(back.yield_via[0]) == _HOME


def _late_arrival(params=None) -> dict:
    """agv3 drives east through the corridor; agv1 waits at its west mouth, bound east (the
    corridor is one stretch: it waits until agv3 is out); 11 s later agv2 comes to the same
    mouth, bound for a goal in the corridor's free west end, short of agv3."""
    from services.traffic.core import TrafficParams

    tc = TrafficCore(corridor(), R, params or TrafficParams())
    tc.on_plan(_plan("agv3", [(9.5, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv1", [(4.0, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv2", [(3.5, 1.5), (5.0, 3.5), (8.5, 3.5)]))
    out: dict = {}
    for k in range(1, 122):
        odoms = [_odom("agv1", 4.0, 3.5, k, fleet=3), _odom("agv3", 12.5 + 0.002 * k, 3.5, k, v=0.1, fleet=3)]
        if k > 110:
            odoms.append(_odom("agv2", 3.5, 1.5, k, v=0.5, fleet=3))
        out = _grants(tc, odoms, k * 0.1)
    return out


def test_a_robot_that_waited_long_at_a_lane_is_not_passed_by_one_that_came_later() -> None:
    from services.traffic.core import TrafficParams

    # without the claim, agv2 gets the free cells agv1 waits for and drives in ahead of it
    first_come = _late_arrival(TrafficParams(claim_time=float("inf")))
    assert {(6, 3), (7, 3)} <= _cells(first_come["agv2"])
    assert first_come["agv1"].waiting_for == "agv2"
    # agv1 has waited over claim_time: the stretch is its own, agv2 waits behind it
    out = _late_arrival()
    assert out["agv1"].waiting_for == "agv3"
    assert out["agv2"].waiting_for == "agv1" and not ({(6, 3), (7, 3)} & _cells(out["agv2"]))


def test_a_robot_in_a_bay_goes_on_once_the_other_has_passed_it_not_once_it_has_left_the_aisle() -> None:
    # a corridor 24 m long with a niche above it at x 12; agv2 waits in the niche (a bay) for
    # agv1, and both go east the whole corridor. It went on only once agv1 had left every cell
    # the two routes shared, the whole corridor: more than 60 s on a warehouse aisle (10
    # robots, one hour). Now it follows agv1 as soon as agv1 has passed the niche.
    from services.core.grid import Grid

    b = np.ones((5, 32), dtype=bool)
    b[1:4, 1:6] = False  # a room at the west end
    b[2, 6:31] = False  # the corridor
    b[3, 12] = False  # the niche
    g = Grid(b, 1.0)
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(2.5, 2.5), (29.5, 2.5)]))
    tc.on_plan(_plan("agv2", [(12.5, 3.5), (12.5, 2.5), (29.5, 2.5)]))
    niche = (12.5, 3.5)

    def step(k: int, x1: float) -> dict:
        odoms = [_odom("agv1", x1, 2.5, k, v=0.5), _odom("agv2", *niche, k)]
        return _grants(tc, odoms, k * 0.1)

    step(1, 8.0)
    a1, a2 = tc.robots["agv1"], tc.robots["agv2"]
    # agv2 is in the bay for agv1, as _give_way leaves it
    a2.bay = tc._cell_at(*niche)
    a2.yield_to, a2.yield_kind, a2.yield_via, a2.yield_since = "agv1", "bay", [niche], 0.1
    a2.conflict = tc._route_ahead(a1) & tc._route_ahead(a2)
    assert step(2, 11.0)["agv2"].yield_via  # agv1 is about to pass: it stays
    out = step(3, 16.0)  # 3.5 m past it, with most of the shared corridor still ahead of it
    assert a2.conflict & tc._route_ahead(a1)
    assert out["agv2"].yield_via == []


def test_a_replanned_robot_gives_back_the_cells_its_new_route_reaches_only_later() -> None:
    tc = TrafficCore(_two_corridors(), R)
    tc.on_plan(_plan("agv1", [(3.5, 2.5), (19.5, 2.5)]))
    upper = {(i, 2) for i in range(7, 15)}
    out = _grants(tc, [_odom("agv1", 3.5, 2.5, 1, fleet=1)], 0.1)
    assert upper <= _cells(out["agv1"])
    # a new route by the lower corridor, back into the upper one from its east end: the upper
    # corridor's cells are on it, but only after the lower corridor and the east room
    tc.on_plan(_plan("agv1", [(3.5, 2.5), (3.5, 6.5), (18.5, 6.5), (18.5, 2.5), (12.5, 2.5)], seq=2))
    out = _grants(tc, [_odom("agv1", 3.5, 2.5, 2, seq=2, fleet=1)], 0.2)
    assert not upper & _cells(out["agv1"])
    out = _grants(tc, [_odom("agv1", 3.5, 6.0, 3, seq=2, fleet=1)], 0.3)
    mine = _cells(out["agv1"])
    assert {(i, 6) for i in range(7, 15)} <= mine and not upper & mine


def test_a_detour_keeps_out_of_the_cells_of_robots_that_wait_for_the_one_giving_way() -> None:
    # paper25, 4 robots, seed 16: agv3, sent round agv2 by a detour, took a way through the
    # stretch agv1 held (agv1 waited for agv3): agv3 then waited for agv1, a new cycle, broken
    # only by a bay 20 s later, and agv1 made no progress for a minute
    g = _two_corridors()
    tc = TrafficCore(g, R)
    tc.on_plan(_plan("agv1", [(17.5, 6.5), (2.5, 6.5)]))  # in the east room, bound west
    tc.on_plan(_plan("agv2", [(10.5, 2.5), (2.5, 2.5)]))  # in the upper one, bound west
    tc.on_plan(_plan("agv3", [(3.5, 4.5), (5.5, 2.5), (16.5, 2.5), (19.5, 4.5)]))  # in the west room
    odoms = [_odom("agv1", 17.5, 6.5, 1, fleet=3), _odom("agv2", 10.5, 2.5, 1, fleet=3),
             _odom("agv3", 3.5, 4.5, 1, fleet=3)]  # fmt: skip
    tc.update(odoms, 0.1)
    a1, a2, a3 = (tc.robots[r] for r in ("agv1", "agv2", "agv3"))
    lower = {c for c in a1.held if c // g.width == 6}
    assert len(lower) >= 10  # agv1 holds the lower corridor ahead of it, all of it
    by_id = {r.rid: r for r in (a1, a2, a3)}
    # agv2 and agv3 wait for each other; agv1 waits for agv3
    tc._wait = {"agv1": "agv3", "agv2": "agv3", "agv3": "agv2"}
    assert tc._upstream("agv3") == {"agv1", "agv2"} and tc._upstream("agv1") == set()
    assert tc._give_way(a3, a2, by_id, 0.2)
    if a3.yield_kind == "detour":  # a way round, if any, keeps out of agv1's corridor
        assert lower <= {c[0] + c[1] * g.width for c in a3.yield_avoid}
    else:
        assert a3.yield_kind == "bay"
    # without agv1 waiting for agv3, the lower corridor is a way round agv2
    b3 = TrafficCore(g, R)
    for r in ("agv1", "agv2", "agv3"):
        b3.on_plan(tc.robots[r].plans[-1])
    b3.update(odoms, 0.1)
    b3._wait = {"agv2": "agv3", "agv3": "agv2"}
    y = b3.robots["agv3"]
    assert b3._give_way(y, b3.robots["agv2"], dict(b3.robots), 0.2)
    assert y.yield_kind == "detour" and not lower & {c[0] + c[1] * g.width for c in y.yield_avoid}


def test_a_claim_covers_the_whole_stretch_not_only_its_first_metres() -> None:
    # warehouse, 20 robots: a robot waiting to go west along a row that is one stretch for 55 m
    # claimed 5 m of it; robots entering the row far beyond, one after the other, kept it
    # waiting for a minute. The claim now runs to the stretch's next place to stop
    from services.traffic.core import TrafficParams

    g = corridor()
    tc = TrafficCore(g, R, TrafficParams(horizon=2.0))  # a short horizon: the corridor is 10 m
    tc.on_plan(_plan("agv3", [(9.5, 3.5), (19.5, 3.5)]))
    tc.on_plan(_plan("agv1", [(4.0, 3.5), (19.5, 3.5)]))
    for k in range(1, 112):
        odoms = [_odom("agv1", 4.0, 3.5, k), _odom("agv3", 12.5 + 0.002 * k, 3.5, k, v=0.1)]
        tc.update(odoms, k * 0.1)
    assert tc.robots["agv1"].waiting_for == "agv3"
    mine = {(c % g.width, c // g.width) for c, rid in tc._claims.items() if rid == "agv1"}
    lane, _ = lane_cells(g, R)
    corridor_cells = {(int(i), 3) for i in np.flatnonzero(lane[3])}
    assert corridor_cells <= mine  # to the far end of the corridor, 10 m, beyond the 2 m horizon
