"""The DWA service's logic (DWACore) on an in-memory bus."""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from messages.map import OccupancyGrid
from messages.motion import Odometry, Scan
from messages.navigation import Goal, NavStatus, Path, PlanReply, PlanRequest
from services.core.grid import Grid
from services.local_dwa.node import DWACore, nav_state, scan_points


class Bus:
    def __init__(self) -> None:
        self.cmds: list = []
        self.statuses: list[NavStatus] = []
        self.debug: list = []
        self.updates: list = []
        self.requests: list[PlanRequest] = []


@pytest.fixture
def core():
    bus = Bus()
    t = [0.0]
    c = DWACore(
        "r1",
        bus.cmds.append,
        bus.statuses.append,
        bus.debug.append,
        bus.updates.append,
        bus.requests.append,
        debug_every=2,
        plan_wait=0.5,
        clock=lambda: t[0],
    )
    c.bus, c.t = bus, t  # type: ignore[attr-defined]
    return c


def _open_grid() -> OccupancyGrid:
    b = np.zeros((20, 20), dtype=bool)
    b[0, :] = b[-1, :] = b[:, 0] = b[:, -1] = True
    return OccupancyGrid.from_grid(Grid(b, 0.5), stamp_ns=1)


def _odom(k: int, x: float = 1.5, y: float = 1.5, v: float = 0.0, plan_seq: int = 1) -> Odometry:
    """Lockstep odometry of step ``k`` under plan ``plan_seq`` (the simulator's mission plan)."""
    return Odometry(
        stamp_ns=k * 100_000_000, robot_id="r1", x=x, y=y, theta=0.0, v=v, w=0.0, step=k, plan_seq=plan_seq
    )


def _path(seq: int = 1) -> Path:
    return Path(
        stamp_ns=seq,
        robot_id="r1",
        algorithm="improved",
        waypoints=[(1.5, 1.5), (8.0, 1.5)],
        length=6.5,
        turning_points=0,
        planning_time_ms=0.1,
        seq=seq,
        mission_id="m",
    )


def test_scan_points_places_only_hits_in_the_world() -> None:
    s = Scan(
        stamp_ns=0,
        robot_id="r1",
        angle_min=0.0,
        angle_increment=math.pi / 2,
        range_max=5.0,
        ranges=[1.0, 5.0, 2.0, 5.0],
        x=1.0,
        y=2.0,
        theta=math.pi / 2,
    )
    pts = scan_points(s)
    assert pts == pytest.approx(np.array([[1.0, 3.0], [1.0, 0.0]]))


def test_nav_state_maps_blocked_to_recovering() -> None:
    assert nav_state("blocked") == "recovering" and nav_state("following") == "following"


def test_zero_velocity_and_step_echo_without_map_or_path(core) -> None:
    tw = core.step(_odom(7), None)
    assert (tw.v, tw.w, tw.step, tw.stamp_ns) == (0.0, 0.0, 7, 700_000_000)
    assert core.bus.statuses[-1].state == "idle" and core.bus.statuses[-1].reason == "no_map"
    core.on_map(_open_grid())
    tw = core.step(_odom(8), None)
    assert (tw.v, tw.w) == (0.0, 0.0)  # a map but no plan: still idle, still zero


def test_follows_a_plan_and_echoes_every_step(core) -> None:
    core.on_map(_open_grid())
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5, mission_id="m"))
    assert core.holding()
    core.on_plan(_path())
    assert not core.holding()
    v = 0.0
    for k in range(1, 30):
        tw = core.step(_odom(k, v=v), None)
        assert tw.step == k
        v = tw.v
    assert v > 0.0  # it accelerates along the path
    assert core.bus.statuses[-1].state == "following" and core.bus.statuses[-1].mission_id == "m"
    assert core.bus.debug and core.bus.debug[-1].n_candidates > 0  # throttled debug, with rollouts


def test_no_debug_is_built_while_nobody_listens_and_the_commands_stay_the_same() -> None:
    # the node passes Zenoh's matching status as debug_wanted: without a subscriber the cycle's
    # rollouts are neither kept nor sent, and that must not change a single command
    def run(wanted) -> tuple[list, list]:
        bus = Bus()
        c = DWACore("r1", bus.cmds.append, bus.statuses.append, bus.debug.append, bus.updates.append,
                    bus.requests.append, debug_every=2, debug_wanted=wanted)  # fmt: skip
        c.on_map(_open_grid())
        c.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5, mission_id="m"))
        c.on_plan(_path())
        v = 0.0
        for k in range(1, 30):
            tw = c.step(_odom(k, v=v), None)
            v = tw.v
        return [(t.v, t.w) for t in bus.cmds], bus.debug

    cmds_off, debug_off = run(lambda: False)
    cmds_on, debug_on = run(lambda: True)
    assert debug_off == [] and len(debug_on) >= 10
    assert cmds_off == cmds_on


def test_a_plan_that_comes_before_its_goal_is_not_awaited_again(core) -> None:
    """Goal and plan travel on different keys and callback threads: either may come first."""
    core.on_map(_open_grid())
    core.on_plan(_path())  # mission "m"
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5, mission_id="m"))
    assert not core.holding()
    assert core.step(_odom(1), None).v > 0.0 or core.bus.statuses[-1].state == "following"
    core.on_goal(Goal(stamp_ns=2, robot_id="r1", x=8.0, y=1.5, mission_id="m2"))  # a new mission
    assert core.holding()


def _quiet_core() -> DWACore:
    """A core on a fresh ``Bus`` (``c.bus``), with no debug messages and the wall clock."""
    bus = Bus()
    c = DWACore("r1", bus.cmds.append, bus.statuses.append, bus.debug.append, bus.updates.append,
                bus.requests.append, debug_every=0)  # fmt: skip
    c.bus = bus  # type: ignore[attr-defined]
    return c


def _drive(c: DWACore, steps: int, at: dict | None = None) -> list[tuple[float, float, int]]:
    """Lockstep cycles of ``c`` on the unicycle it commands; ``at``: step -> call made before it.
    Returns each step's command and the sub-target index of the status it published."""
    x, y, th, v, w = 1.5, 1.5, 0.0, 0.0, 0.0
    out = []
    for k in range(1, steps):
        if at and k in at:
            at[k]()
        odom = Odometry(stamp_ns=k * 100_000_000, robot_id="r1", x=x, y=y, theta=th, v=v, w=w,
                        step=k, plan_seq=1)  # fmt: skip
        tw = c.step(odom, None)
        v, w = tw.v, tw.w
        th += w * 0.1
        x, y = x + v * math.cos(th) * 0.1, y + v * math.sin(th) * 0.1
        out.append((tw.v, tw.w, c.bus.statuses[-1].subtarget_index))
    return out


@pytest.mark.parametrize("stamp", [1, 9], ids=["the-same-message", "republished"])
def test_the_latched_map_again_mid_mission_changes_no_command(stamp: int) -> None:
    # a latched map reaches a subscriber twice at times (history and live): the controller was
    # rebuilt and its path set anew, back to the first sub-target, at a moment set by the load
    def run(again: bool) -> list:
        c = _quiet_core()
        c.on_map(_open_grid())
        c.on_goal(Goal(stamp_ns=1, robot_id="r1", x=7.0, y=7.0, mission_id="m"))
        bent = [(1.5, 1.5), (6.0, 1.5), (7.0, 7.0)]
        c.on_plan(msgspec.structs.replace(_path(), waypoints=bent, length=10.1, turning_points=1))

        def again_now() -> None:
            kept = (c.ctrl, c.ctrl.sub, c.ctrl.monitor.__dict__.copy())
            c.on_map(_open_grid_at(stamp))
            # its progress (sub-target, the no-progress monitor that starts a recovery) is kept
            assert (c.ctrl, c.ctrl.sub, c.ctrl.monitor.__dict__) == kept

        return _drive(c, 160, {110: again_now} if again else None)

    plain = run(False)
    assert plain[108][2] >= 2  # past the turning point when the map comes again
    assert run(True) == plain


def _open_grid_at(stamp: int) -> OccupancyGrid:
    return msgspec.structs.replace(_open_grid(), stamp_ns=stamp)


def test_a_goal_that_comes_after_its_plan_and_first_cycles_changes_no_command() -> None:
    # goal and plan travel on different keys: when the plan came first and the controller ran
    # on it, the goal arriving later started the mission over (replan guard, avoided robots)
    def run(goal_at: int | None) -> list:
        c = _quiet_core()
        c.on_map(_open_grid())
        goal = Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5, mission_id="m")
        if goal_at is None:
            c.on_goal(goal)
        c.on_plan(_path())
        c.guard.observe(np.array([[1.5, 1.5], [8.0, 1.5]]), 6.5)  # a replan that returned the same way
        repeats = c.guard.repeats
        _drive(c, 20, {goal_at: lambda: c.on_goal(goal)} if goal_at else None)
        return [repeats, c.guard.repeats, len(c.guard._recent)]

    first = run(None)
    assert first[0] == 1
    assert run(10) == first


def test_the_same_plan_twice_is_applied_once(core) -> None:
    core.on_map(_open_grid())
    core.on_plan(_path())
    first = core.path
    core.on_plan(_path())
    assert core.path is first


def test_hold_runs_out(core) -> None:
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5))
    assert core.holding()
    core.t[0] = 0.6
    assert not core.holding()


def test_planner_failure_stops_and_reports_failed(core) -> None:
    core.on_map(_open_grid())
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5))
    core.on_plan(_path())
    core.step(_odom(1), None)
    core.on_planner_status(
        NavStatus(stamp_ns=2, robot_id="r1", state="failed", reason="no_path", source="planner")
    )
    tw = core.step(_odom(2), None)
    assert (tw.v, tw.w) == (0.0, 0.0)
    assert (core.bus.statuses[-1].state, core.bus.statuses[-1].reason) == ("failed", "no_path")


def test_failed_replan_reply_fails_the_mission(core) -> None:
    core.on_map(_open_grid())
    core.on_plan(_path())
    core.on_reply(PlanReply(ok=False, code="no_path", reason="no way"))
    core.step(_odom(1), None)
    assert core.bus.statuses[-1].state == "failed"


def test_goal_inside_an_obstacle_is_rejected_and_the_plan_kept(core) -> None:
    kinds: list[str] = []
    core.reject_error = lambda err: kinds.append(err.kind)
    core.on_map(_open_grid())
    core.on_plan(_path())
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=0.25, y=0.25))  # the wall cell (0, 0)
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=50.0, y=0.25))
    assert kinds == ["goal_in_obstacle", "goal_out_of_bounds"]
    assert not core.holding() and core.goal is None


# -- the lockstep protocol (docs/services.md) --------------------------------------------------
def test_a_step_is_held_until_the_plan_it_names_arrives(core) -> None:
    core.on_map(_open_grid())
    assert not core.holding(_odom(1, plan_seq=0))  # no mission at the simulator: nothing to await
    assert core.holding(_odom(1, plan_seq=1))  # plan 1 runs at the simulator, not here yet
    core.on_plan(_path(1))
    assert not core.holding(_odom(1, plan_seq=1))
    assert core.holding(_odom(2, plan_seq=2))


def test_without_a_mission_at_the_simulator_the_controller_clock_stands_still(core) -> None:
    core.on_map(_open_grid())
    core.on_plan(_path())
    tw = core.step(_odom(1, plan_seq=0), None)  # the simulator runs no mission: idle
    assert (tw.v, tw.w) == (0.0, 0.0) and core.ctrl.t == 0.0
    core.step(_odom(1), None)
    assert core.ctrl.t == pytest.approx(0.1)


def test_the_same_step_twice_gets_the_same_answer_without_a_second_cycle(core) -> None:
    core.on_map(_open_grid())
    core.on_plan(_path())
    first = core.step(_odom(1), None)
    again = core.step(_odom(1), None)
    assert again == first and core.ctrl.t == pytest.approx(0.1) and len(core.bus.cmds) == 2


def _wall_scan(k: int, x: float) -> Scan:
    """A scan from (x, 1.5) heading +x that sees a wall 2 m ahead (rays -0.4..0.4 rad)."""
    ang = np.linspace(-0.4, 0.4, 9)
    return Scan(
        stamp_ns=k, robot_id="r1", angle_min=-0.4, angle_increment=0.1, range_max=6.0,
        ranges=list(2.0 / np.cos(ang)), x=x, y=1.5, theta=0.0, step=k,
    )  # fmt: skip


def test_sensed_cells_of_every_cycle_go_with_the_next_replan_and_a_lockstep_replan_is_awaited(core) -> None:
    asked: list[PlanRequest] = []
    order: list[str] = []

    def ask(req: PlanRequest) -> PlanReply:
        asked.append(req)
        order.append("ask")
        wp = [(1.5, 1.5), (1.5, 6.0), (8.0, 6.0), (8.0, 1.5)]
        return PlanReply(ok=True, path=Path(
            stamp_ns=9, robot_id="r1", algorithm="improved", waypoints=wp, length=15.5, turning_points=2,
            planning_time_ms=0.1, seq=2, mission_id="m",
        ))  # fmt: skip

    core.ask_plan = ask
    sent = core.publish_cmd
    core.publish_cmd = lambda tw: (order.append("cmd"), sent(tw))
    core.on_map(_open_grid())
    core.on_goal(Goal(stamp_ns=1, robot_id="r1", x=8.0, y=1.5, mission_id="m"))
    core.on_plan(_path())
    reported: set = set()
    tw = None
    for k in range(1, 40):
        order.clear()
        tw = core.step(_odom(k, plan_seq=1 if not asked else 2), _wall_scan(k, 1.5))
        if asked:
            break
        for u in core.bus.updates:
            reported.update(map(tuple, u.blocked))
    assert asked, "the wall across the path never asked for a replan"
    req = asked[0]
    assert req.replan and len(req.blocked) > 0
    # every cell the controller reported since the start went with the request
    assert {tuple(c) for c in core.bus.updates[-1].blocked} == {tuple(c) for c in req.blocked}
    assert order == ["ask", "cmd"]  # the answer is in force before the step's command goes out
    assert tw.plan_seq == 2 and core.path.seq == 2 and not core.pending_cells


# -- other robots (issue #12's first step): announced states, not sensed obstacles ------------
def _scan_ahead(k: int, dist: float) -> Scan:
    """A scan from (1.5, 1.5) heading +x whose three middle rays hit something ``dist`` ahead."""
    ranges = [6.0] * 9
    for i in (3, 4, 5):
        ranges[i] = dist
    return Scan(stamp_ns=k, robot_id="r1", angle_min=-0.4, angle_increment=0.1, range_max=6.0,
                ranges=ranges, x=1.5, y=1.5, theta=0.0, step=k)  # fmt: skip


def test_a_sensed_robot_is_a_predicted_mover_not_a_map_obstacle(core) -> None:
    core.on_map(_open_grid())
    core.on_plan(_path())
    core.step(_odom(1), _scan_ahead(1, 1.2))  # an unknown thing 1.2 m ahead: a new obstacle
    assert core.pending_cells or (core.bus.requests and core.bus.requests[-1].blocked)

    sent: list = []
    other = DWACore("r1", *(lambda m: None,) * 4, sent.append, debug_every=0)
    other.on_map(_open_grid())
    other.on_plan(_path())
    peer = Odometry(stamp_ns=0, robot_id="r2", x=3.0, y=1.5, theta=math.pi, v=0.5, w=0.0, step=0, radius=0.3)
    other.on_peer_odom(peer)
    other.on_peer_odom(Odometry(stamp_ns=0, robot_id="r1", x=9.0, y=9.0, theta=0.0, v=0.0, w=0.0, step=0))
    other.step(_odom(1), _scan_ahead(1, 1.2))  # the same hits, on the announced robot r2
    assert not other.pending_cells and not any(r.blocked for r in sent)  # never reported to the planner
    movers = other._peer_movers(_odom(1))
    assert movers.shape == (1, 5)  # our own odometry is not a peer
    assert movers[0, 0] == pytest.approx(3.0 - 0.5 * 0.1)  # its state of step 0, moved on one step
    assert movers[0, 4] == 0.3


def _corridor_core():
    from pathlib import Path as FsPath

    from services.global_planner import load_map

    grid = load_map(str(FsPath(__file__).resolve().parents[2] / "data" / "corridor.map"))
    bus = Bus()
    def answer(req: PlanRequest) -> PlanReply:  # a planner: the straight line
        bus.requests.append(req)
        wp = [tuple(req.start), tuple(req.goal)]
        n = len(bus.requests) + 1
        return PlanReply(ok=True, path=Path(stamp_ns=n, robot_id="agv2", algorithm="improved", waypoints=wp,
                                            length=math.dist(*wp), turning_points=0, planning_time_ms=0.1,
                                            seq=n, mission_id="m"))  # fmt: skip

    c = DWACore("agv2", bus.cmds.append, bus.statuses.append, bus.debug.append, bus.updates.append,
                bus.requests.append, debug_every=0, ask_plan=answer)  # fmt: skip
    c.on_map(OccupancyGrid.from_grid(grid, stamp_ns=1))
    path = Path(stamp_ns=1, robot_id="agv2", algorithm="improved", waypoints=[(19.5, 3.5), (2.5, 3.5)],
                length=17.0, turning_points=0, planning_time_ms=0.1, seq=1, mission_id="m")  # fmt: skip
    c.on_goal(Goal(stamp_ns=1, robot_id="agv2", x=2.5, y=3.5, mission_id="m"))
    c.on_plan(path)
    return c, bus


def _traffic(step: int, cells, waiting_for: str = "agv1", **kw):
    from messages.traffic import Grant, TrafficState

    return TrafficState(stamp_ns=step, step=step,
                        grants=[Grant(robot_id="agv2", cells=cells, waiting_for=waiting_for,
                                      **kw)])  # fmt: skip


def _west(k: int, x: float, v: float = 0.0) -> Odometry:
    return Odometry(stamp_ns=k * 100_000_000, robot_id="agv2", x=x, y=3.5, theta=math.pi, v=v, w=0.0,
                    step=k, plan_seq=1, fleet=2)  # fmt: skip


def test_the_stop_line_comes_before_the_pocket_between_lane_mouths_when_it_is_not_granted() -> None:
    # paper25: down the north lane (x 11-12) and south-west through the free cell (11, 14)
    # between the three mouths there; granted the lane and its mouth (11, 15), not the pocket.
    # The traffic layer controls that cell (services.core.junctions): the DWA stops before it.
    from services.global_planner import load_map

    grid = load_map("paper25")
    bus = Bus()
    c = DWACore("agv2", bus.cmds.append, bus.statuses.append, bus.debug.append, bus.updates.append,
                bus.requests.append, debug_every=0)  # fmt: skip
    c.on_map(OccupancyGrid.from_grid(grid, stamp_ns=1))
    wp = [(11.5, 18.5), (11.5, 14.5), (10.0, 14.5), (10.0, 10.5)]
    c.on_goal(Goal(stamp_ns=1, robot_id="agv2", x=10.0, y=10.5, mission_id="m"))
    c.on_plan(Path(stamp_ns=1, robot_id="agv2", algorithm="improved", waypoints=wp, length=9.5,
                   turning_points=2, planning_time_ms=0.1, seq=1, mission_id="m"))  # fmt: skip
    c.on_traffic(_traffic(0, [(11, 18), (12, 18), (11, 17), (12, 17), (11, 16), (12, 16), (11, 15)]))
    odom = Odometry(stamp_ns=100_000_000, robot_id="agv2", x=11.5, y=18.5, theta=-math.pi / 2, v=0.5,
                    w=0.0, step=1, plan_seq=1, fleet=2)  # fmt: skip
    stop = c._traffic_stop(odom, c._grant(odom))
    # the footprint grown by 0.1 m touches row 14 (y < 15) 3.1 m ahead
    assert stop == pytest.approx(18.5 - 15.0 - 0.4, abs=0.11)


def test_a_robot_stops_before_the_first_cell_it_was_not_granted_and_waits_without_replanning() -> None:
    c, bus = _corridor_core()
    # granted its own cell and the room's; the corridor's mouth (16, 3) and the lane are not
    c.on_traffic(_traffic(0, [(19, 3)]))
    stop = c._traffic_stop(_west(1, 19.5), c._grant(_west(1, 19.5)))
    # the footprint grown by 0.1 m touches the mouth's cell (x < 17) 2.1 m ahead
    assert stop == pytest.approx(19.5 - 17.0 - 0.4, abs=0.11)
    # standing at the stop line for 30 s: commands at rest, no replan, no recovery, status says why
    x_stop = 17.0 + 0.4 + 0.04  # its grown footprint 4 cm short of the mouth: inside the stop margin
    for k in range(1, 300):
        x = max(x_stop, 19.5 - 0.1 * k)  # it comes up to the line, then stands there
        c.on_traffic(_traffic(k - 1, [(17, 3), (18, 3)]))
        t = c.step(_west(k, x), None)
        if k > 25:
            assert t.v == 0.0
    assert bus.requests == []
    assert bus.statuses[-1].state == "following" and bus.statuses[-1].reason == "waiting for agv1"
    # the grant comes: the way is open again
    lane = [(i, 3) for i in range(5, 18)]
    c.on_traffic(_traffic(299, lane, waiting_for=""))
    assert c._traffic_stop(_west(300, x), c._grant(_west(300, x))) is None


def test_a_bay_directive_is_a_plan_to_the_bay_then_one_on_to_the_goal() -> None:
    c, bus = _corridor_core()
    bay = {"yield_seq": 1, "yield_kind": "bay", "yield_via": [(19.5, 5.5)], "yield_to": "agv1"}
    c.on_traffic(_traffic(0, [(19, 3)], **bay))
    c.step(_west(1, 19.5), None)
    assert len(bus.requests) == 1 and tuple(bus.requests[0].goal) == (19.5, 5.5)  # to the bay
    # still in the bay directive (the other has not passed): nothing new
    c.on_traffic(_traffic(1, [(19, 3)], **bay))
    c.step(_west(2, 19.5), None)
    assert len(bus.requests) == 1
    # the traffic layer lets it go (no bay any more): a plan on to the mission's goal
    c.on_traffic(_traffic(2, [(19, 3)], yield_seq=1, yield_kind="bay", yield_via=[], yield_to=""))
    c.step(_west(3, 19.5), None)
    assert len(bus.requests) == 2 and tuple(bus.requests[1].goal) == (2.5, 3.5)
