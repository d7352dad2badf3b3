"""Latched keys (map, plans) across start orders and a router restart."""

from __future__ import annotations

import socket
import time

import pytest

from messages import Path
from services.common import Service, declare_latched_publisher, get_latest, subscribe_latched
from services.common.config import ZenohSettings
from services.common.slots import LatestSlot

pytestmark = pytest.mark.integration


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def plan(seq: int) -> Path:
    wp = [(0.5, 0.5), (float(seq), 0.5)]
    return Path(stamp_ns=seq, robot_id="agv1", algorithm="improved", waypoints=wp, length=float(seq),
                turning_points=0, planning_time_ms=0.1, seq=seq)  # fmt: skip


def test_latched_plan_survives_start_order_and_a_router_restart(launcher):
    endpoint = free_endpoint()
    launcher.start("router", "router", "--listen", endpoint, stdout_pipe=True).locator()
    st = ZenohSettings(connect=(endpoint,))
    with Service("dwa", settings=st, signals=False) as dwa:
        got: LatestSlot[Path] = LatestSlot()
        subscribe_latched(dwa.session, dwa.keys.plan("agv1"), Path, got.put, dwa.rejections, keys=dwa.keys)
        with Service("planner", settings=st, signals=False) as planner:  # the publisher comes second
            pub = declare_latched_publisher(planner.session, planner.keys.plan("agv1"), Path)
            pub.put(plan(1))
            assert got.wait_for(lambda p: p.seq == 1, timeout=10.0) is not None
            launcher.procs[0].stop()  # the router goes away ...
            launcher.start("router2", "router", "--listen", endpoint, stdout_pipe=True).locator()
            deadline = time.monotonic() + 20.0
            while got.get().seq != 2 and time.monotonic() < deadline:  # ... and comes back: both reconnect
                pub.put(plan(2))
                got.wait_for(lambda p: p.seq == 2, timeout=0.5)
            assert got.get().seq == 2
            with Service("dwa2", settings=st, signals=False) as late:  # a restarted DWA gets the current plan
                again: LatestSlot[Path] = LatestSlot()
                subscribe_latched(late.session, late.keys.plan("agv1"), Path, again.put, late.rejections)
                assert again.wait_for(lambda p: p.seq == 2, timeout=10.0) is not None
                assert get_latest(late.session, late.keys.plan("agv1"), Path, timeout=5.0) == plan(2)
