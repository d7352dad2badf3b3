"""``agv-nav router`` as a real subprocess: locator line, pub/sub through it, signals, restarts."""

from __future__ import annotations

import signal
import socket
import time

import pytest
import zenoh

from messages import Goal, NavStatus, Odometry
from services.common import (
    LATEST,
    RELIABLE,
    HealthMonitor,
    Service,
    declare_latched_publisher,
    declare_publisher,
    subscribe,
    subscribe_latched,
    subscribe_latest,
)
from services.common.config import ZenohSettings
from services.common.slots import LatestSlot

pytestmark = pytest.mark.integration


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def service(name: str, endpoint: str, **kw) -> Service:
    return Service(name, settings=ZenohSettings(connect=(endpoint,), **kw), signals=False)


def test_router_prints_its_real_locator_and_carries_pub_sub(launcher):
    proc = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    endpoint = proc.locator()
    assert endpoint.startswith("tcp/127.0.0.1:") and not endpoint.endswith(":0")
    with service("sim", endpoint) as a, service("dwa", endpoint) as b:
        _, slot = subscribe_latest(b.session, b.keys.odom("agv1"), Odometry, b.rejections, keys=b.keys)
        pub = declare_publisher(a.session, a.keys.odom("agv1"), Odometry, LATEST)
        got = None
        for k in range(50):  # until the subscription has propagated through the router
            pub.put(Odometry(stamp_ns=k, robot_id="agv1", x=1.0, y=2.0, theta=0.0, v=0.0, w=0.0, step=k))
            got = slot.wait_for(lambda o: o.step >= 0, timeout=0.1)
            if got is not None:
                break
        assert got is not None and got.x == 1.0 and got.robot_id == "agv1"
        # BLOCK: a session put defaults to DROP, which a loaded router may apply to this one sample
        a.session.put(
            a.keys.odom("agv1"), b"\x00\x01garbage", congestion_control=zenoh.CongestionControl.BLOCK
        )
        deadline = time.monotonic() + 5
        while not b.rejections.counts() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sum(b.rejections.counts().values()) == 1


def test_sigterm_stops_the_router_cleanly(launcher):
    proc = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    proc.locator()
    proc.signal(signal.SIGTERM)
    assert proc.wait(timeout=10.0) == 0  # a hang fails; how fast is not a test matter


def test_a_late_subscriber_gets_the_latched_map_and_health_is_tracked(launcher):
    from messages import OccupancyGrid

    proc = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    endpoint = proc.locator()
    grid = OccupancyGrid(
        stamp_ns=1, resolution=1.0, origin_x=0, origin_y=0, width=2, height=1, data=b"\x00\x64"
    )
    with service("watcher", endpoint) as w:
        health = HealthMonitor(w.session, w.keys)
        with service("sim", endpoint) as a:
            declare_latched_publisher(a.session, a.keys.map(), OccupancyGrid).put(grid)
            assert health.wait_for(["sim"], timeout=10.0)
            with service("planner", endpoint) as b:  # joins after the map was published
                got: LatestSlot[OccupancyGrid] = LatestSlot()
                subscribe_latched(b.session, b.keys.map(), OccupancyGrid, got.put, b.rejections)
                assert got.wait_for(lambda g: True, timeout=10.0) == grid
        assert health.wait_gone("sim", timeout=10.0)


def test_a_node_waits_for_the_router_and_survives_its_restart(launcher):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    goal = launcher.start("goal", "goal", "--robot", "agv1", "3", "4", "--wait", "--connect", endpoint)
    deadline = time.monotonic() + 20.0
    while "waiting for the router" not in goal.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert goal.alive()  # and retrying to connect
    router = launcher.start("router", "router", "--listen", endpoint, stdout_pipe=True)
    router.locator()
    with service("dwa", endpoint) as d:
        goals: LatestSlot[Goal] = LatestSlot()
        subscribe(d.session, d.keys.goal("agv1"), Goal, goals.put, d.rejections, keys=d.keys)
        g = goals.wait_for(lambda g: True, timeout=10.0)
        status = declare_publisher(d.session, d.keys.status("agv1"), NavStatus, RELIABLE)
        assert g is not None and (g.x, g.y) == (3.0, 4.0)  # it waited for our subscriber before sending
        mission = g.mission_id
        router.stop()
        router2 = launcher.start("router2", "router", "--listen", endpoint, stdout_pipe=True)
        router2.locator()
        deadline = time.monotonic() + 20.0
        while goal.alive() and time.monotonic() < deadline:
            # after the restart both sessions reconnect by themselves; "reached" ends the command
            status.put(NavStatus(stamp_ns=1, robot_id="agv1", state="following", mission_id=mission))
            status.put(NavStatus(stamp_ns=2, robot_id="agv1", state="reached", mission_id=mission))
            time.sleep(0.2)
        assert goal.wait(timeout=5.0) == 0, goal.output()
        assert "agv1: reached" in goal.output() or "reached" in goal.output()


def test_sigterm_stops_a_node_that_is_still_waiting_for_its_router(launcher):
    goal = launcher.start("goal", "goal", "1", "1", "--wait", "--connect", f"tcp/127.0.0.1:{free_port()}")
    deadline = time.monotonic() + 20.0
    while "waiting for the router" not in goal.output() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert goal.alive() and "waiting for the router" in goal.output()
    goal.signal(signal.SIGTERM)
    assert goal.wait(timeout=10.0) == 0


def test_every_service_answers_its_stats_with_rejection_counters(launcher):
    from messages import ServiceStats, decode_sample

    proc = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    endpoint = proc.locator()
    with service("planner", endpoint) as p, service("watcher", endpoint) as w:
        p.rejections.reject("malformed", "test")
        stats = {}
        for _ in range(50):
            stats = {
                s.service: s
                for s in (
                    decode_sample(r.ok, ServiceStats)
                    for r in w.session.get(w.keys.stats("*"), timeout=2.0)
                    if r.ok
                )
            }
            if "planner" in stats:
                break
            time.sleep(0.05)
        assert stats["planner"].rejected == {"malformed": 1} and stats["planner"].rejected_total == 1
        assert stats["watcher"].rejected_total == 0


def test_two_peers_of_the_router_reach_each_other_and_link_up_directly(launcher):
    """``--mode peer`` services connected to the router: the router gossips them to each other
    (before, with gossip off, a peer's samples never reached another peer)."""
    proc = launcher.start("router", "router", "--listen", "tcp/127.0.0.1:0", stdout_pipe=True)
    endpoint = proc.locator()
    listen = ("tcp/127.0.0.1:0",)
    with service("sim", endpoint, mode="peer", listen=listen) as a, service(
        "dwa", endpoint, mode="peer", listen=listen
    ) as b, service("planner", endpoint) as c:
        _, slot_b = subscribe_latest(b.session, b.keys.odom("agv1"), Odometry, b.rejections, keys=b.keys)
        _, slot_c = subscribe_latest(c.session, c.keys.odom("agv1"), Odometry, c.rejections, keys=c.keys)
        pub = declare_publisher(a.session, a.keys.odom("agv1"), Odometry, LATEST)
        got_b = got_c = None
        for k in range(100):  # until the subscriptions have propagated
            pub.put(Odometry(stamp_ns=k, robot_id="agv1", x=1.0, y=2.0, theta=0.0, v=0.0, w=0.0, step=k))
            got_b = got_b or slot_b.wait_for(lambda o: o.step >= 0, timeout=0.05)
            got_c = got_c or slot_c.wait_for(lambda o: o.step >= 0, timeout=0.05)
            if got_b is not None and got_c is not None:
                break
        assert got_b is not None, "a peer's sample did not reach the other peer"
        assert got_c is not None, "a peer's sample did not reach a client of the router"
        deadline = time.monotonic() + 5
        while str(b.session.zid()) not in {str(z) for z in a.session.info.peers_zid()}:
            assert time.monotonic() < deadline, "the two peers never linked up"
            time.sleep(0.05)
