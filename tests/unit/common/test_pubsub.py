"""The boundary of every subscriber: decode, check, count, drop (no network needed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from messages import KEYS, Odometry, Twist, encode, encoding_for
from services.common.pubsub import _checked_callback
from services.common.rejections import Rejections


@dataclass
class FakeSample:
    key_expr: str
    payload: bytes
    encoding: Any = None


def odom(robot="agv1", **kw):
    return encode(Odometry(stamp_ns=1, robot_id=robot, x=1, y=2, theta=0, v=0, w=0, **kw))


def test_only_valid_messages_reach_the_handler():
    got: list[Odometry] = []
    r = Rejections("dwa")
    cb = _checked_callback(Odometry, got.append, r, KEYS)
    cb(FakeSample("agv/agv1/odom", odom(), encoding_for(Odometry)))
    cb(FakeSample("agv/agv1/odom", b"\xc1"))
    cb(FakeSample("agv/agv1/odom", odom("agv2")))  # a message for another robot on agv1's key
    cb(FakeSample("agv/agv1/odom", odom(), encoding_for(Twist)))  # tagged as another type
    cb(FakeSample("agv/agv1/odom", encode(Twist(stamp_ns=0, robot_id="agv1", v=0, w=0))))
    assert [m.robot_id for m in got] == ["agv1"]
    assert r.counts() == {"malformed": 1, "robot_mismatch": 1, "wrong_encoding": 1, "missing_field": 1}


def test_a_failing_handler_is_counted_not_raised():
    def boom(msg):
        raise RuntimeError("bug")

    r = Rejections("dwa")
    _checked_callback(Odometry, boom, r, None)(FakeSample("agv/agv1/odom", odom()))
    assert r.counts() == {"handler_error": 1}


def test_a_failing_handler_is_logged_at_warning_with_its_traceback_rate_limited(caplog):
    import logging

    def boom(msg):
        raise RuntimeError("bug in the handler")

    r = Rejections("dwa", interval=60.0)
    cb = _checked_callback(Odometry, boom, r, None)
    with caplog.at_level(logging.WARNING, logger="agv_nav.dwa"):
        for _ in range(50):  # a handler failing on every sample
            cb(FakeSample("agv/agv1/odom", odom()))
    assert r.counts() == {"handler_error": 50}
    assert len(caplog.records) == 1  # one line per interval, not fifty
    rec = caplog.records[0]
    assert rec.levelno == logging.WARNING and "RuntimeError: bug in the handler" in rec.getMessage()
    assert rec.exc_info is not None and rec.exc_info[0] is RuntimeError
    assert "in boom" in caplog.text  # the traceback itself is in the output


def test_a_failing_service_handler_answers_internal_and_logs_its_traceback(caplog):
    import logging

    from messages import PlanReply, PlanRequest
    from services.common.pubsub import declare_service

    class FakeSession:
        def declare_queryable(self, key, answer, complete):
            self.answer = answer

    @dataclass
    class FakeQuery:
        key_expr: str
        payload: bytes
        encoding: Any = None
        replies: list = None

        def reply(self, key, payload, encoding=None):
            self.replies = (self.replies or []) + [payload]

    def handle(req):
        raise ValueError("planner bug")

    s = FakeSession()
    r = Rejections("planner")
    declare_service(s, "agv/planner/plan", PlanRequest, handle, r,
                    lambda code, reason: PlanReply(ok=False, code=code, reason=reason))  # fmt: skip
    q = FakeQuery("agv/planner/plan", encode(PlanRequest(robot_id="agv1", start=(1, 1), goal=(2, 2))))
    with caplog.at_level(logging.WARNING, logger="agv_nav.planner"):
        s.answer(q)
    from messages import decode

    reply = decode(q.replies[0], PlanReply)
    assert not reply.ok and reply.code == "internal" and "ValueError: planner bug" in reply.reason
    rec = caplog.records[0]
    assert rec.levelno == logging.WARNING and rec.exc_info is not None and rec.exc_info[0] is ValueError
