"""The traffic layer with real processes: one-cell lanes, a crossing, a robot dead in an aisle.

The same scenarios as ``tests/unit/apps/test_traffic_missions.py``, but each service is its own
OS process over a real router: ``agv-nav planner``, ``agv-nav traffic``, ``agv-nav dwa`` and
``agv-nav sim --map tests/data/<map>``. Besides every robot reaching its goal without a collision,
each test checks, from the test's own client session, that the traffic layer really decided the
run (its ``agv/traffic/state``), not local avoidance alone.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

DATA = Path(__file__).resolve().parents[1] / "data"
SUMMARY_TIMEOUT = 180.0  # [s] wall clock per mission: generous, the machine is shared


def _traffic_stack(stack, map_name: str, dwa: tuple[tuple[str, ...], ...], sim: tuple[str, ...]) -> dict:
    """Planner, traffic layer, one DWA process per group of robots in ``dwa``, and the simulator
    on ``tests/data/<map_name>`` with the robots ``sim`` (``ID:X,Y[,THETA]``); waits until every
    service is up. Returns the DWA processes by robot (to kill one)."""
    stack.start("planner", "planner")
    stack.start("traffic", "traffic")
    procs = {}
    for n, group in enumerate(dwa, 1):
        p = stack.start(f"dwa-{n}", "dwa", *(a for r in group for a in ("--robot", r)))
        procs.update(dict.fromkeys(group, p))
    stack.start("sim", "sim", "--map", str(DATA / map_name), *(a for r in sim for a in ("--robot", r)))
    robots = [r for group in dwa for r in group]
    stack.wait_ready("planner", "traffic", *(f"dwa.{r}" for r in robots), "simulator")
    return procs


class TrafficLog:
    """What the test's client session sees of the traffic layer and the robots.

    Not every ``TrafficState`` is kept (one per step), only what the tests ask about: how many
    states came, the latest one, each (robot, waited-for robot) pair, the directives
    to give way, and per robot its odometry by lockstep step.
    """

    def __init__(self, stack, robots: tuple[str, ...]) -> None:
        from messages.motion import Odometry
        from messages.traffic import TrafficState
        from services.common.pubsub import subscribe

        self._lock = threading.Lock()
        self.states = 0
        self.last = None
        self.waits: set[tuple[str, str]] = set()  # (robot, the robot it waited for)
        self.yields: dict[str, set[tuple[int, str]]] = {}  # robot -> {(yield_seq, yield_kind)}
        self.trace: dict[str, dict[int, tuple[float, float]]] = {r: {} for r in robots}
        s, k, rej = stack.session, stack.keys, stack.rej
        self._subs = [subscribe(s, k.traffic(), TrafficState, self._on_state, rej)]
        for r in robots:
            self._subs.append(subscribe(s, k.odom(r), Odometry, self._on_odom, rej, keys=k))
        time.sleep(0.2)  # the subscriptions reach the router before the first goal

    def _on_state(self, msg) -> None:
        with self._lock:
            self.states += 1
            self.last = msg
            for g in msg.grants:
                if g.waiting_for:
                    self.waits.add((g.robot_id, g.waiting_for))
                if g.yield_seq:
                    self.yields.setdefault(g.robot_id, set()).add((g.yield_seq, g.yield_kind))

    def _on_odom(self, o) -> None:
        with self._lock:
            self.trace[o.robot_id].setdefault(o.step, (o.x, o.y))


def _assert_reached(stack, missions: dict[str, str]) -> dict:
    """Every mission's summary: reached, no collision. Returns the summaries by robot."""
    out = {}
    for rid, m in missions.items():
        s = stack.summary(m, timeout=SUMMARY_TIMEOUT)
        assert s.reached, (rid, s.reason, s.events[-5:])
        assert s.collisions == 0, (rid, s.collisions)
        out[rid] = s
    return out


def _in_corridor(x: float, y: float, x0: float, x1: float, cy: float) -> bool:
    """Is the centre (x, y) inside the one-cell corridor from x0 to x1 [m] along the row cy?"""
    return x0 < x < x1 and abs(y - cy) < 0.5


def test_two_agvs_head_on_in_a_one_cell_corridor_take_turns(stack) -> None:
    # corridor.map: rooms at both ends joined by one corridor (row y = 3.5, x = 6 .. 16) that
    # only one robot fits in. Each robot's goal is in the other's room, so both routes run
    # through the whole corridor in opposite directions: without reservations they meet
    # head-on inside it, where neither can give way.
    robots = ("agv1", "agv2")
    _traffic_stack(stack, "corridor.map", (robots,), ("agv1:2.5,3.5,0", f"agv2:19.5,3.5,{math.pi}"))
    log = TrafficLog(stack, robots)
    missions = {"agv1": stack.goal(19.5, 2.5, robot="agv1"), "agv2": stack.goal(2.5, 4.5, robot="agv2")}
    _assert_reached(stack, missions)
    # the traffic layer ran (its states came) and made one of them wait for the other
    assert log.states > 0
    assert log.waits & {("agv1", "agv2"), ("agv2", "agv1")}, log.waits
    # ... outside the corridor: at no step were both centres inside it (the odometry of a
    # step this client missed simply is not compared)
    t1, t2 = log.trace["agv1"], log.trace["agv2"]
    inside = [k for k in sorted(t1.keys() & t2.keys())
              if _in_corridor(*t1[k], 6.5, 15.5, 3.5) and _in_corridor(*t2[k], 6.5, 15.5, 3.5)]  # fmt: skip
    assert not inside, f"both robots inside the corridor at steps {inside[:5]}"
    # both did drive through it
    assert any(_in_corridor(x, y, 6.5, 15.5, 3.5) for x, y in t1.values())
    assert any(_in_corridor(x, y, 6.5, 15.5, 3.5) for x, y in t2.values())


def test_four_agvs_at_a_four_way_crossing_of_one_cell_corridors_all_get_through(stack) -> None:
    # crossing.map: two one-cell corridors crossing at (12.5, 12.5), a room at each of the four
    # ends. Each robot crosses to the opposite room, so all four routes meet at the crossing and
    # each corridor is wanted from both ends at once: waits, and cycles of waiting robots, that
    # the traffic layer has to break. One DWA process serves all four robots.
    robots = ("agv1", "agv2", "agv3", "agv4")
    sim = (
        "agv1:2.5,12.5,0",
        f"agv2:22.5,12.5,{math.pi}",
        f"agv3:12.5,2.5,{math.pi / 2}",
        f"agv4:12.5,22.5,{-math.pi / 2}",
    )
    _traffic_stack(stack, "crossing.map", (robots,), sim)
    log = TrafficLog(stack, robots)
    goals = {"agv1": (22.5, 11.5), "agv2": (2.5, 13.5), "agv3": (11.5, 22.5), "agv4": (13.5, 2.5)}
    missions = {rid: stack.goal(x, y, robot=rid) for rid, (x, y) in goals.items()}
    _assert_reached(stack, missions)
    # the traffic layer ran and held robots back; every cycle of waiting robots it found was
    # broken by a directive to give way (as in process)
    assert log.states > 0 and log.last is not None
    assert log.waits, "no robot ever waited for another"
    assert log.last.resolved >= log.last.deadlocks, (log.last.deadlocks, log.last.resolved)


def test_a_robot_whose_controller_died_in_an_aisle_is_driven_around(stack) -> None:
    # two_corridors.map: rooms at both ends joined by two one-cell corridors (y = 2.5 and 6.5,
    # x = 6 .. 16). agv2, with its own DWA process, drives into the lower corridor; there its
    # DWA is killed (a crash): the simulator steps it without commands, its watchdog brakes it,
    # and it stands in the aisle for good. agv1's shortest way to its goal is that corridor:
    # it must not wait behind the dead robot forever, but be sent around by the upper one.
    robots = ("agv1", "agv2")
    # one DWA process each: killing agv2's leaves agv1's controller running
    sim = ("agv1:1.5,2.5,0", "agv2:4.5,2.5,0")
    dwas = _traffic_stack(stack, "two_corridors.map", (("agv1",), ("agv2",)), sim)
    log = TrafficLog(stack, robots)
    stack.watch("agv1")
    stack.watch("agv2")
    stack.goal(19.5, 2.5, robot="agv2")  # its mission never ends: not waited for
    deadline = time.monotonic() + SUMMARY_TIMEOUT
    while True:
        o = stack.odoms.get("agv2")
        if o is not None and _in_corridor(o.x, o.y, 8.0, 12.0, 2.5):
            break
        assert time.monotonic() < deadline, f"agv2 never entered the lower corridor: {o}\n{stack.lau.dump()}"
        time.sleep(0.02)
    dwas["agv2"].kill9()
    # it brakes and stands inside the corridor (the lockstep clock goes on without its
    # controller: agv1's DWA still answers every step)
    while True:
        o = stack.odoms["agv2"]
        if abs(o.v) < 1e-3 and abs(o.w) < 1e-3:
            break
        assert time.monotonic() < deadline, f"agv2 never came to rest: {o}\n{stack.lau.dump()}"
        time.sleep(0.05)
    assert _in_corridor(o.x, o.y, 6.5, 15.5, 2.5), o
    stood = (o.x, o.y)

    s = _assert_reached(stack, {"agv1": stack.goal(19.5, 1.5, robot="agv1")})["agv1"]
    assert s.metrics["replans"] >= 1
    # the traffic layer sent it around the standing robot (a detour directive) ...
    assert any(kind == "detour" for _, kind in log.yields.get("agv1", ())), log.yields
    # ... by the upper corridor, never down the lower one (its centre may reach into the
    # lower corridor's first cell while it turns away from the mouth it waited at)
    t1 = log.trace["agv1"].values()
    assert any(_in_corridor(x, y, 8.0, 14.0, 6.5) for x, y in t1)
    assert not any(_in_corridor(x, y, 7.5, 15.5, 2.5) for x, y in t1)
    # agv2 still stands where it died
    o = stack.odoms["agv2"]
    assert math.hypot(o.x - stood[0], o.y - stood[1]) < 0.05, (o, stood)


def test_an_agv_parked_in_the_only_aisle_moves_out_of_the_way_and_comes_back(stack) -> None:
    # corridor.map again: agv1 parks in the middle of the corridor, the only way between the
    # rooms, and its mission ends there. Then agv2 crosses to the other room. The traffic layer
    # sends the idle agv1 to a bay off agv2's route (a "move" directive; the simulator starts
    # the mission) and back once agv2 has passed.
    robots = ("agv1", "agv2")
    _traffic_stack(stack, "corridor.map", (robots,), (f"agv1:19.5,4.5,{math.pi}", "agv2:2.5,2.5,0"))
    log = TrafficLog(stack, robots)
    home = (10.5, 3.5)
    _assert_reached(stack, {"agv1": stack.goal(*home, robot="agv1")})
    _assert_reached(stack, {"agv2": stack.goal(19.5, 2.5, robot="agv2")})
    moves = sorted(seq for seq, kind in log.yields.get("agv1", ()) if kind == "move")
    assert len(moves) >= 1, log.yields
    # while agv2 was inside the corridor, agv1 was not
    t1, t2 = log.trace["agv1"], log.trace["agv2"]
    inside = [k for k in sorted(t1.keys() & t2.keys())
              if _in_corridor(*t1[k], 6.5, 15.5, 3.5) and _in_corridor(*t2[k], 6.5, 15.5, 3.5)]  # fmt: skip
    assert not inside, f"both robots inside the corridor at steps {inside[:5]}"
    assert any(_in_corridor(x, y, 6.5, 15.5, 3.5) for x, y in t2.values())
    # agv1 comes back to where it was parked, and stands there
    stack.watch("agv1")
    deadline = time.monotonic() + SUMMARY_TIMEOUT
    while True:
        o = stack.odoms.get("agv1")
        if o is not None and math.hypot(o.x - home[0], o.y - home[1]) < 0.5 and abs(o.v) < 1e-3:
            break
        assert time.monotonic() < deadline, f"agv1 never came back: {o}, {log.yields}\n{stack.lau.dump()}"
        time.sleep(0.05)
    assert len({seq for seq, kind in log.yields.get("agv1", ()) if kind == "move"}) >= 2  # out, and back
