"""The fuzz payloads: every one is dropped by a correct boundary, none can steer the robot."""

from __future__ import annotations

import io
import random
from collections import Counter

import numpy as np

from messages import KEYS, MessageError, OccupancyGrid, decode
from messages.codec import check_encoding
from services.common.malformed import GHOST, MapInfo, make_cases, targets
from services.fuzz import print_report

TYPE_OF = {t.key: t.cls for t in targets(KEYS, "agv1")}


def grid() -> OccupancyGrid:
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[4:6, 4:6] = True
    return OccupancyGrid.from_grid(
        type("G", (), {"blocked": blocked, "resolution": 1.0, "origin_x": 0.0, "origin_y": 0.0})(), stamp_ns=0
    )


def test_cases_cover_every_target_and_kind():
    rng = random.Random(3)
    cases = make_cases(KEYS, "agv1", 400, rng, MapInfo.from_grid(grid(), rng))
    assert len(cases) == 400
    assert {c.key for c in cases} == set(TYPE_OF)
    kinds = Counter(c.kind for c in cases)
    for k in (
        "random_bytes",
        "truncated",
        "wrong_type",
        "missing_field",
        "not_finite",
        "absurd_size",
        "wrong_encoding",
        "robot_mismatch",
        "bad_resolution",
        "goal_out_of_bounds",
        "goal_in_obstacle",
        "unknown_robot",
        "start_occupied",
        "goal_occupied",
        "out_of_bounds",
    ):
        assert kinds[k] > 0, k
    assert sum(len(c.payload) > 5_000_000 for c in cases) <= 3  # the big ones only once per key


def test_every_payload_is_rejected_by_the_codec_or_is_flagged_semantic():
    rng = random.Random(4)
    info = MapInfo.from_grid(grid(), rng)
    for c in make_cases(KEYS, "agv1", 300, rng, info):
        cls = TYPE_OF[c.key]
        try:
            check_encoding(c.encoding, cls)
            msg = decode(c.payload, cls)
        except MessageError:
            continue
        # well-formed: must be a kind a node rejects on content, and never addressed to agv1 itself
        assert c.kind in (
            "robot_mismatch",
            "unknown_robot",
            "goal_out_of_bounds",
            "goal_in_obstacle",
            "start_occupied",
            "goal_occupied",
            "out_of_bounds",
        ), c
        if c.kind in ("robot_mismatch", "unknown_robot"):
            assert msg.robot_id == GHOST
        if c.kind == "goal_in_obstacle":
            assert grid().to_grid().is_blocked_at(msg.x, msg.y)
        if c.kind == "goal_out_of_bounds":
            assert not grid().to_grid().contains(msg.x, msg.y)
        if c.kind == "start_occupied":
            assert grid().to_grid().is_blocked_at(*msg.start) and not grid().to_grid().is_blocked_at(
                *msg.goal
            )


def test_same_seed_same_cases():
    a = make_cases(KEYS, "agv1", 50, random.Random(9))
    b = make_cases(KEYS, "agv1", 50, random.Random(9))
    assert a == b


def test_report_lists_sent_rejected_and_survival():
    report = {
        "seed": 0,
        "robot": "agv1",
        "sent": 3,
        "map_known": True,
        "sent_by_kind": {"truncated": 3},
        "sent_by_key": {"agv/agv1/odom": 3},
        "plan_queries": {"error:bad_request": 1},
        "bad_plan_queries": [],
        "services": {
            "dwa": {
                "rejected": {"truncated": 3},
                "rejected_total": 3,
                "alive_before": True,
                "alive_after": False,
                "stats_answered": False,
            }
        },
        "lost": ["dwa"],
        "survived": False,
    }
    out = io.StringIO()
    print_report(report, out)
    text = out.getvalue()
    assert "truncated" in text and "rejected      3  DOWN" in text and "result: FAIL" in text
