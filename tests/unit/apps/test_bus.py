"""The in-memory bus of the in-process runner: Zenoh's key matching, latching, codec round trip."""

from __future__ import annotations

import pytest

from messages.codec import MessageError
from messages.motion import Twist
from messages.navigation import PlanReply, PlanRequest
from services.bus import InMemoryBus, key_matches


@pytest.mark.parametrize(
    ("expr", "key", "ok"),
    [("agv/*/odom", "agv/agv1/odom", True), ("agv/*/odom", "agv/agv1/scan", False),
     ("agv/**", "agv/agv1/dwa/debug", True), ("agv/*/debug", "agv/agv1/dwa/debug", False),
     ("agv/map", "agv/map/updates", False), ("agv/**/updates", "agv/map/updates", True)],
)  # fmt: skip
def test_key_matching(expr: str, key: str, ok: bool) -> None:
    assert key_matches(expr, key) is ok


def test_delivery_in_subscription_order_with_a_codec_round_trip() -> None:
    bus = InMemoryBus()
    seen: list[tuple[str, Twist]] = []
    bus.subscribe("agv/*/cmd_vel", Twist, lambda t: seen.append(("first", t)))
    bus.subscribe("agv/agv1/cmd_vel", Twist, lambda t: seen.append(("second", t)))
    t = Twist(stamp_ns=1, robot_id="agv1", v=0.1 + 0.2, w=-1e-300, step=3, plan_seq=2)
    bus.publish("agv/agv1/cmd_vel", t)
    assert [n for n, _ in seen] == ["first", "second"]
    assert seen[0][1] == t and seen[0][1] is not t  # decoded again: what Zenoh would deliver


def test_latched_messages_reach_late_subscribers_and_the_codec_refuses_bad_ones() -> None:
    bus = InMemoryBus()
    bus.publish("agv/agv1/cmd_vel", Twist(stamp_ns=1, robot_id="agv1", v=0.5, w=0.0), latched=True)
    late: list[Twist] = []
    bus.subscribe("agv/*/cmd_vel", Twist, late.append, latched=True)
    assert len(late) == 1 and late[0].v == 0.5
    with pytest.raises(MessageError):
        bus.publish("agv/agv1/cmd_vel", Twist(stamp_ns=-5, robot_id="agv1", v=0.0, w=0.0))


def test_queries_reach_the_one_queryable() -> None:
    bus = InMemoryBus()
    assert bus.query("agv/planner/plan", PlanRequest(robot_id="agv1", start=(0, 0), goal=(1, 1))) is None
    bus.serve("agv/planner/plan", PlanRequest, lambda req: PlanReply(ok=False, code="no_map"), PlanReply)
    reply = bus.query("agv/planner/plan", PlanRequest(robot_id="agv1", start=(0, 0), goal=(1, 1)))
    assert reply == PlanReply(ok=False, code="no_map")
