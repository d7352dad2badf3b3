"""Malformed and hostile payloads for every message type (issue 5), used by ``agv-nav fuzz``.

Each ``Case`` is one payload for one key with the rejection it should provoke. Only
payloads that a correct service must drop are produced: a message that would decode as a
valid command or odometry for the real robot is never generated, so fuzzing a running
fleet cannot steer it. Semantically invalid but well-formed messages (goals outside the map
or inside an obstacle, goals for unknown robots) carry the kind the node should count.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field
from typing import Any

import msgspec

from messages import (
    DWADebug,
    Goal,
    Keys,
    MapUpdate,
    NavStatus,
    OccupancyGrid,
    Odometry,
    Path,
    PlanRequest,
    Scan,
    Twist,
    encoding_for,
)

GHOST = "fuzz-ghost"  # a robot id no deployment uses
KINDS = (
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
)
BIG_KINDS_MAX = 1  # at most this many multi-megabyte payloads per key and run

__all__ = ["Case", "MapInfo", "targets", "make_cases", "base_dict", "KINDS", "GHOST"]


@dataclass(frozen=True)
class Case:
    key: str
    kind: str
    payload: bytes
    encoding: str
    query: bool = False  # a query to a queryable (expects an error reply) rather than a put
    note: str = ""


@dataclass(frozen=True)
class MapInfo:
    """What the fuzzer knows of the map, for goals outside it or inside an obstacle."""

    width_m: float
    height_m: float
    origin: tuple[float, float]
    blocked_xy: tuple[tuple[float, float], ...] = ()  # centres of some blocked cells
    free_xy: tuple[tuple[float, float], ...] = ()  # centres of some free cells

    @classmethod
    def from_grid(cls, msg: OccupancyGrid, rng: random.Random, n: int = 16) -> MapInfo:
        blocked = msg.blocked()
        res, ox, oy = msg.resolution, msg.origin_x, msg.origin_y
        js, is_ = blocked.nonzero()
        fj, fi = (~blocked).nonzero()

        def pick(ii, jj) -> tuple[tuple[float, float], ...]:
            idx = rng.sample(range(len(ii)), min(n, len(ii)))
            return tuple((float(ox + (ii[k] + 0.5) * res), float(oy + (jj[k] + 0.5) * res)) for k in idx)

        return cls(msg.width * res, msg.height * res, (ox, oy), pick(is_, js), pick(fi, fj))


@dataclass
class _Target:
    key: str
    cls: type
    query: bool = False
    extra: list[str] = field(default_factory=list)  # type-specific kinds


def targets(keys: Keys, robot: str) -> list[_Target]:
    """Every key a service of agv-nav subscribes to or serves."""
    return [
        _Target(keys.map(), OccupancyGrid, extra=["bad_resolution", "absurd_size"]),
        _Target(keys.map_updates(), MapUpdate, extra=["absurd_size"]),
        _Target(keys.goal(robot), Goal, extra=["robot_mismatch", "goal_out_of_bounds", "goal_in_obstacle"]),
        _Target(keys.goal(GHOST), Goal, extra=["unknown_robot"]),
        _Target(keys.plan(robot), Path, extra=["robot_mismatch", "absurd_size"]),
        _Target(keys.odom(robot), Odometry, extra=["robot_mismatch"]),
        _Target(keys.scan(robot), Scan, extra=["robot_mismatch", "absurd_size"]),
        _Target(keys.cmd_vel(robot), Twist, extra=["robot_mismatch"]),
        _Target(keys.status(robot), NavStatus, extra=["robot_mismatch"]),
        _Target(keys.dwa_debug(robot), DWADebug, extra=["robot_mismatch"]),
        _Target(
            keys.planner_plan(),
            PlanRequest,
            query=True,
            extra=["start_occupied", "goal_occupied", "out_of_bounds"],
        ),
    ]


def base_dict(cls: type, robot: str) -> dict[str, Any]:
    """A harmless template of ``cls`` as a plain dict (zero speeds, a tiny map)."""
    base: dict[type, dict[str, Any]] = {
        OccupancyGrid: {
            "stamp_ns": 0,
            "resolution": 1.0,
            "origin_x": 0.0,
            "origin_y": 0.0,
            "width": 2,
            "height": 2,
            "data": bytes(4),
        },
        MapUpdate: {"stamp_ns": 0, "blocked": [], "freed": [], "source": "fuzz"},
        Goal: {"stamp_ns": 0, "robot_id": robot, "x": 1.5, "y": 1.5},
        Path: {
            "stamp_ns": 0,
            "robot_id": robot,
            "algorithm": "fuzz",
            "waypoints": [[0.5, 0.5], [1.5, 0.5]],
            "length": 1.0,
            "turning_points": 0,
            "planning_time_ms": 0.0,
        },
        Odometry: {"stamp_ns": 0, "robot_id": robot, "x": 0.5, "y": 0.5, "theta": 0.0, "v": 0.0, "w": 0.0},
        Scan: {
            "stamp_ns": 0,
            "robot_id": robot,
            "angle_min": 0.0,
            "angle_increment": 0.1,
            "range_max": 5.0,
            "ranges": [5.0, 5.0],
        },
        Twist: {"stamp_ns": 0, "robot_id": robot, "v": 0.0, "w": 0.0},
        NavStatus: {"stamp_ns": 0, "robot_id": robot, "state": "idle", "reason": ""},
        DWADebug: {
            "stamp_ns": 0,
            "robot_id": robot,
            "n_candidates": 0,
            "n_points": 0,
            "candidates": b"",
            "totals": [],
        },
        PlanRequest: {"robot_id": robot, "start": [1.5, 1.5], "goal": [2.5, 1.5]},
    }
    return dict(base[cls])


_ENC = msgspec.msgpack.Encoder()
_WRONG = ["text", 1.5, [1, 2], {"a": 1}, None, True, b"\x00"]


def _required(cls: type) -> list[str]:
    return [f.name for f in msgspec.structs.fields(cls) if f.required]


def _float_fields(d: dict[str, Any]) -> list[str]:
    return [k for k, v in d.items() if isinstance(v, float)]


def _absurd(cls: type, d: dict[str, Any]) -> tuple[dict[str, Any], str]:
    if cls is OccupancyGrid:
        return dict(d, width=10**6, height=10**6, data=b"\x00" * 16), "header claims 10^6 x 10^6 cells"
    if cls is Path:
        return dict(d, waypoints=[[0.5, 0.5]] * 10**6), "a 10^6-point path"
    if cls is Scan:
        return dict(d, ranges=[1.0] * 10**6), "10^6 rays"
    if cls is MapUpdate:
        return dict(d, blocked=[[0, 0]] * (1 << 21)), "2^21 cells"
    return dict(d, robot_id="x" * 100_000), "a 100 kB robot id"


def _one(t: _Target, kind: str, robot: str, rng: random.Random, info: MapInfo | None) -> Case | None:
    d = base_dict(t.cls, robot)
    enc = str(encoding_for(t.cls))
    note = ""
    if kind == "random_bytes":
        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 128)))
    elif kind == "truncated":
        full = _ENC.encode(d)
        payload = full[: rng.randrange(1, len(full))]
    elif kind == "wrong_type":
        name = rng.choice(list(d))
        wrong = rng.choice(
            [
                w
                for w in _WRONG
                if type(w) is not type(d[name])
                and not (isinstance(d[name], float) and isinstance(w, bool) is False and isinstance(w, int))
            ]
        )
        payload, note = _ENC.encode(dict(d, **{name: wrong})), f"{name}={wrong!r}"
    elif kind == "missing_field":
        name = rng.choice(_required(t.cls))
        payload, note = _ENC.encode({k: v for k, v in d.items() if k != name}), f"without {name}"
    elif kind == "not_finite":
        value = rng.choice([float("nan"), float("inf"), float("-inf")])
        if t.cls is PlanRequest:
            d["goal"], name = [value, 1.5], "goal"
        elif t.cls is DWADebug:
            d["v"], name = value, "v"
        elif t.cls is MapUpdate:
            d["blocked"], name = [[0, 0]], "blocked"  # cells are ints: a float there is a wrong type
            payload = _ENC.encode(d).replace(
                b"\x91\x92\x00\x00", b"\x91\x92\xcb" + _ENC.encode(value)[1:] + b"\x00"
            )
            return Case(t.key, kind, payload, enc, t.query, f"cell [{value}, 0]")
        elif _float_fields(d):
            name = rng.choice(_float_fields(d))
            d[name] = value
        else:
            return None  # no float field in this type (NavStatus)
        payload, note = _ENC.encode(d), f"{name}={value}"
    elif kind == "absurd_size":
        big, note = _absurd(t.cls, d)
        payload = _ENC.encode(big)
    elif kind == "wrong_encoding":
        payload, enc, note = (
            json.dumps({k: v for k, v in d.items() if not isinstance(v, bytes)}).encode(),
            "application/json",
            "JSON text",
        )
    elif kind == "robot_mismatch":
        payload, note = _ENC.encode(dict(d, robot_id=GHOST)), f"robot_id {GHOST} on {robot}'s key"
    elif kind == "bad_resolution":
        res = rng.choice([0.0, -1.0, -0.05])
        payload, note = _ENC.encode(dict(d, resolution=res)), f"resolution={res}"
    elif kind == "unknown_robot":
        payload, note = _ENC.encode(dict(d, robot_id=GHOST)), "goal for a robot nobody drives"
    elif kind in ("goal_out_of_bounds", "out_of_bounds"):
        if info is None:
            return None
        x, y = info.origin[0] + info.width_m + 50.0, info.origin[1] - 50.0
        if t.cls is PlanRequest:
            start = info.free_xy[0] if info.free_xy else (0.0, 0.0)
            payload = _ENC.encode(dict(d, start=list(start), goal=[x, y]))
        else:
            payload = _ENC.encode(dict(d, x=x, y=y))
        note = f"goal ({x:g}, {y:g}) outside the map"
    elif kind in ("goal_in_obstacle", "goal_occupied", "start_occupied"):
        if info is None or not info.blocked_xy or (t.cls is PlanRequest and not info.free_xy):
            return None
        bx, by = rng.choice(info.blocked_xy)
        if t.cls is PlanRequest:
            free = list(rng.choice(info.free_xy))
            pair = ([bx, by], free) if kind == "start_occupied" else (free, [bx, by])
            payload = _ENC.encode(dict(d, start=pair[0], goal=pair[1]))
        else:
            payload = _ENC.encode(dict(d, x=bx, y=by))
        note = f"({bx:g}, {by:g}) is inside an obstacle"
    else:
        raise ValueError(f"unknown fuzz kind {kind!r}")
    return Case(t.key, kind, payload, enc, t.query, note)


GENERIC = ("random_bytes", "truncated", "wrong_type", "missing_field", "not_finite", "wrong_encoding")


def make_cases(
    keys: Keys, robot: str, count: int, rng: random.Random, info: MapInfo | None = None
) -> list[Case]:
    """``count`` cases spread over every target and kind, big payloads at most once per key."""
    plan: list[tuple[_Target, str]] = [
        (t, k)
        for t in targets(keys, robot)
        for k in (*GENERIC, *t.extra)
        if not (k in GENERIC and t.key.endswith(GHOST + "/goal"))
    ]
    cases: list[Case] = []
    big: dict[str, int] = {}
    i = 0
    while len(cases) < count and i < 50 * max(count, 1):
        t, kind = plan[i % len(plan)]
        i += 1
        if kind == "absurd_size" and t.cls in (Path, Scan, MapUpdate):
            if big.get(t.key, 0) >= BIG_KINDS_MAX:
                continue
            big[t.key] = big.get(t.key, 0) + 1
        case = _one(t, kind, robot, rng, info)
        if case is not None:
            cases.append(case)
    return cases
