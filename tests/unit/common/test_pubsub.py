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
