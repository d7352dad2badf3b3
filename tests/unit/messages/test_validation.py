"""Every rejection class gives one MessageError with a kind and a readable reason."""

from __future__ import annotations

import random

import msgpack
import pytest

from messages import (
    DWADebug,
    Goal,
    MapUpdate,
    MessageError,
    NavStatus,
    OccupancyGrid,
    Odometry,
    Path,
    PlanReply,
    PlanRequest,
    Scan,
    Twist,
    decode,
    encode,
)

from .samples import CONTRACT, SAMPLES


def packed(cls, **changes):
    d = dict(CONTRACT[cls])
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return msgpack.packb(d, use_bin_type=True)


def rejected(payload, cls) -> MessageError:
    with pytest.raises(MessageError) as e:
        decode(payload, cls)
    assert e.value.reason and cls.__name__ in str(e.value)
    return e.value


def test_random_bytes_are_rejected_never_crash():
    rng = random.Random(5)
    kinds = set()
    for _ in range(300):
        blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 64)))
        for cls in (Odometry, OccupancyGrid, PlanRequest):
            try:
                decode(blob, cls)
            except MessageError as err:
                kinds.add(err.kind)
    assert kinds <= {
        "malformed",
        "truncated",
        "wrong_type",
        "missing_field",
        "out_of_range",
        "not_finite",
        "too_large",
        "invalid",
    }
    assert {"truncated", "wrong_type"} <= kinds


def test_garbage_and_empty_payloads():
    assert rejected(b"\xc1\x00", Odometry).kind == "malformed"
    err = rejected(b"", Odometry)
    assert err.kind == "truncated" and "empty" in err.reason


@pytest.mark.parametrize("cls", list(CONTRACT), ids=lambda c: c.__name__)
def test_truncated_msgpack(cls):
    payload = encode(SAMPLES[cls])
    err = rejected(payload[: len(payload) // 2], cls)
    assert err.kind == "truncated"


def test_wrong_types_name_the_field():
    err = rejected(packed(Odometry, x="1.0"), Odometry)
    assert err.kind == "wrong_type" and "$.x" in err.reason
    err = rejected(packed(Goal, stamp_ns=1.5), Goal)
    assert err.kind == "wrong_type" and "$.stamp_ns" in err.reason
    assert rejected(msgpack.packb([1, 2, 3]), Twist).kind == "wrong_type"
    err = rejected(packed(OccupancyGrid, data="\x00\x64"), OccupancyGrid)  # str instead of bin
    assert err.kind == "wrong_type" and "$.data" in err.reason


def test_missing_fields():
    err = rejected(packed(Odometry, robot_id=None), Odometry)
    assert err.kind == "missing_field" and "robot_id" in err.reason


@pytest.mark.parametrize("value", [float("nan"), float("inf"), float("-inf"), 1e300])
@pytest.mark.parametrize(
    "cls,field",
    [(Odometry, "x"), (Twist, "v"), (Goal, "y"), (OccupancyGrid, "origin_x"), (Scan, "angle_min")],
)
def test_nan_and_infinities(cls, field, value):
    err = rejected(packed(cls, **{field: value}), cls)
    assert err.kind == "not_finite" and f"$.{field}" in err.reason and "finite" in err.reason


@pytest.mark.parametrize("value", [float("nan"), float("-inf")])
def test_nan_in_a_non_negative_field_is_out_of_range(value):
    err = rejected(packed(Path, length=value), Path)
    assert err.kind == "out_of_range" and "$.length" in err.reason


def test_nan_inside_lists():
    err = rejected(packed(Path, waypoints=[[0.5, 0.5], [float("nan"), 1.0]]), Path)
    assert err.kind == "not_finite" and "$.waypoints[1]" in err.reason
    assert rejected(packed(Scan, ranges=[1.0, float("inf")]), Scan).kind == "not_finite"


@pytest.mark.parametrize("resolution", [0.0, -1.0])
def test_zero_and_negative_resolution(resolution):
    err = rejected(packed(OccupancyGrid, resolution=resolution), OccupancyGrid)
    assert err.kind == "out_of_range" and "$.resolution" in err.reason


def test_absurd_grid_header_is_rejected_cheaply():
    err = rejected(packed(OccupancyGrid, width=10**6, height=10**6), OccupancyGrid)
    assert err.kind == "too_large" and "$.width" in err.reason
    err = rejected(packed(OccupancyGrid, width=60_000, height=60_000), OccupancyGrid)
    assert err.kind == "too_large" and "exceeds the limit" in err.reason


def test_grid_data_must_match_its_header_and_hold_valid_values():
    err = rejected(packed(OccupancyGrid, width=3), OccupancyGrid)
    assert err.kind == "invalid" and "expected width * height = 3 * 1 = 3" in err.reason
    err = rejected(packed(OccupancyGrid, data=b"\x00\x96"), OccupancyGrid)
    assert err.kind == "invalid" and "0..100 and 255" in err.reason


def test_million_point_path_is_rejected():
    err = rejected(packed(Path, waypoints=[[0.5, 0.5]] * 1_000_000), Path)
    assert err.kind == "too_large" and "$.waypoints" in err.reason


def test_oversized_lists_and_strings():
    assert rejected(packed(MapUpdate, blocked=[[1, 1]] * (1 << 20 | 1)), MapUpdate).kind == "too_large"
    assert rejected(packed(Scan, ranges=[1.0] * 10_000), Scan).kind == "too_large"
    assert rejected(packed(NavStatus, reason="x" * 1000), NavStatus).kind == "too_large"


def test_out_of_range_values():
    assert rejected(packed(Odometry, stamp_ns=-1), Odometry).kind == "out_of_range"
    assert rejected(packed(Scan, ranges=[1.0, -0.5]), Scan).kind == "out_of_range"
    err = rejected(packed(NavStatus, state="dancing"), NavStatus)
    assert err.kind == "out_of_range" and "$.state" in err.reason


def test_robot_id_must_be_one_plain_key_chunk():
    for bad in ["", "a/b", "agv*", "x" * 65, "a b", "$agv"]:
        err = rejected(packed(Goal, robot_id=bad), Goal)
        assert "$.robot_id" in err.reason


def test_cross_field_rules():
    err = rejected(packed(PlanReply, ok=True, code=None, reason=None), PlanReply)
    assert err.kind == "invalid" and "needs a path" in err.reason
    err = rejected(packed(PlanReply, code="weird"), PlanReply)
    assert "error code" in err.reason
    err = rejected(packed(Path, turning_points=5), Path)
    assert "turning points" in err.reason
    err = rejected(packed(DWADebug, n_candidates=2, n_points=3), DWADebug)
    assert "candidates block has 0 bytes" in err.reason


def test_cross_field_rules_also_guard_construction():
    with pytest.raises(ValueError, match="expected width"):
        OccupancyGrid(stamp_ns=0, resolution=1.0, origin_x=0, origin_y=0, width=2, height=2, data=b"\x00")
    with pytest.raises(ValueError, match="error code"):
        PlanReply(ok=False)


def test_payload_size_limit_before_parsing():
    from messages.codec import MAX_PAYLOAD

    err = rejected(b"\x00" * (MAX_PAYLOAD + 1), Twist)
    assert err.kind == "too_large"
