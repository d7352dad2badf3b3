from __future__ import annotations

import logging

from messages import MessageError, Odometry, decode
from services.common.rejections import Rejections


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_counts_by_kind_and_logs_one_line_per_kind_per_interval(caplog):
    clock = Clock()
    r = Rejections("dwa", interval=5.0, clock=clock)
    with caplog.at_level(logging.WARNING, logger="agv_nav.dwa"):
        for _ in range(100):
            r.reject("malformed", "garbage", "agv/agv1/odom")
        r.reject("not_finite", "NaN at $.x")
        clock.t = 6.0
        r.reject("malformed", "garbage again")
    assert r.counts() == {"malformed": 101, "not_finite": 1} and r.total == 102
    lines = [rec.getMessage() for rec in caplog.records]
    assert len(lines) == 3
    assert "rejected malformed message on agv/agv1/odom: garbage [1 so far]" in lines[0]
    assert "+99 more of this kind" in lines[2] and "[101 so far]" in lines[2]


def test_message_errors_and_exceptions_as_reasons(caplog):
    r = Rejections("planner")
    try:
        decode(b"\xc1", Odometry, key="agv/agv1/odom")
    except MessageError as err:
        with caplog.at_level(logging.WARNING, logger="agv_nav.planner"):
            r.reject_error(err)
            r.reject("handler_error", KeyError("x"))
    assert r.counts() == {"malformed": 1, "handler_error": 1}
    text = caplog.records[0].getMessage()
    assert "on agv/agv1/odom" in text and "Odometry: MessagePack data is malformed" in text
    assert "KeyError" in caplog.records[1].getMessage()
