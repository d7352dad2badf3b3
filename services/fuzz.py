"""``agv-nav fuzz``: send malformed and hostile payloads to every subscriber and queryable.

It discovers the running services (liveliness), reads their rejection counters
(``agv/stats/<service>``), sends ``--count`` payloads (``services/common/malformed.py``: random
bytes, truncated msgpack, wrong types, missing fields, NaN and infinities, absurd sizes, zero
or negative resolution, wrong encodings, robot-id mismatches, goals outside the map or inside
obstacles, goals for unknown robots; invalid plan queries), then prints what was sent, what
each service counted as rejected, and whether every service survived: its liveliness token
still up, its stats still answered, and every invalid plan query answered with an error code
(never a timeout). Exit 0 when everything survived, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from collections import Counter
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.common.config import add_zenoh_arguments

    parser.add_argument("--count", "-n", type=int, default=200, help="payloads to send (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--robot", default="agv1", help="robot whose keys are targeted (default agv1)")
    parser.add_argument(
        "--rate",
        type=float,
        default=500.0,
        metavar="HZ",
        help="payloads per second, so a running mission keeps its share of the CPU (default 500)",
    )
    parser.add_argument(
        "--wait",
        type=float,
        default=5.0,
        metavar="SECONDS",
        help="how long to wait for services to show up (default 5)",
    )
    parser.add_argument(
        "--expect",
        action="append",
        default=[],
        metavar="SERVICE",
        help="service that must be up (liveliness name), repeatable",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="wait before reading the counters again (default 1)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON report instead of text")
    add_zenoh_arguments(parser)


def _stats(session: Any, keys: Any) -> dict[str, Any]:
    from messages import MessageError, ServiceStats, decode_sample

    out: dict[str, Any] = {}
    for reply in session.get(keys.stats("*"), timeout=2.0):
        if reply.ok is None:
            continue
        try:
            s = decode_sample(reply.ok, ServiceStats)
        except MessageError:
            continue
        out[s.service] = s
    return out


def _plan_query(session: Any, case: Any) -> str:
    """Outcome of one invalid plan query: ``error:<code>``, ``accepted``, ``timeout``, ``no_reply``..."""
    import zenoh

    from messages import MessageError, PlanReply, decode_sample

    replies = list(
        session.get(case.key, payload=case.payload, encoding=zenoh.Encoding(case.encoding), timeout=3.0)
    )
    if not replies:
        return "no_queryable"
    r = replies[0]
    if r.ok is None:
        text = r.err.payload.to_string() if r.err is not None else ""
        return "timeout" if "Timeout" in text else "error_reply_without_code"
    try:
        reply = decode_sample(r.ok, PlanReply)
    except MessageError:
        return "undecodable_reply"
    return f"error:{reply.code}" if not reply.ok else "accepted"


def run(session: Any, keys: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Drive the fuzz campaign on an open session; returns the report (see ``print_report``)."""
    import zenoh

    from messages import OccupancyGrid
    from services.common.health import HealthMonitor
    from services.common.malformed import MapInfo, make_cases
    from services.common.pubsub import get_latest
    from services.common.rejections import Rejections

    rng = random.Random(args.seed)
    health = HealthMonitor(session, keys)
    deadline = time.monotonic() + args.wait
    if args.expect:
        health.wait_for(args.expect, timeout=args.wait)
    while not health.alive() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)  # let the history of tokens arrive
    alive_before = sorted(health.alive())
    before = _stats(session, keys)
    grid = get_latest(session, keys.map(), OccupancyGrid, timeout=2.0, rejections=Rejections("fuzz"))
    info = MapInfo.from_grid(grid, rng) if grid is not None else None
    cases = make_cases(keys, args.robot, args.count, rng, info)

    sent_kind: Counter[str] = Counter()
    sent_key: Counter[str] = Counter()
    queries: Counter[str] = Counter()
    bad_queries: list[dict[str, str]] = []
    period = 1.0 / args.rate if args.rate > 0 else 0.0
    t0 = time.monotonic()
    for n, case in enumerate(cases):
        if case.query:
            outcome = _plan_query(session, case)
            queries[outcome] += 1
            if not outcome.startswith("error:"):
                bad_queries.append({"kind": case.kind, "outcome": outcome, "note": case.note})
        else:
            session.put(
                case.key,
                case.payload,
                encoding=zenoh.Encoding(case.encoding),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
        sent_kind[case.kind] += 1
        sent_key[case.key] += 1
        if period:
            sleep = t0 + (n + 1) * period - time.monotonic()
            if sleep > 0:
                time.sleep(sleep)
    time.sleep(args.settle)
    after = _stats(session, keys)
    alive_after = sorted(health.alive())
    health.undeclare()

    services = {}
    for name in sorted(set(alive_before) | set(before) | set(after)):
        b, a = before.get(name), after.get(name)
        delta = Counter(a.rejected if a else {})
        delta.subtract(b.rejected if b else {})
        services[name] = {
            "rejected": {k: v for k, v in sorted(delta.items()) if v},
            "rejected_total": sum(v for v in delta.values() if v > 0),
            "alive_before": name in alive_before,
            "alive_after": name in alive_after,
            "stats_answered": a is not None,
        }
    lost = [
        n for n, s in services.items() if s["alive_before"] and not (s["alive_after"] and s["stats_answered"])
    ]
    report = {
        "seed": args.seed,
        "robot": args.robot,
        "sent": len(cases),
        "map_known": info is not None,
        "sent_by_kind": dict(sorted(sent_kind.items())),
        "sent_by_key": dict(sorted(sent_key.items())),
        "plan_queries": dict(sorted(queries.items())),
        "bad_plan_queries": bad_queries,
        "services": services,
        "lost": lost,
        "survived": bool(alive_before) and not lost and not bad_queries,
    }
    return report


def print_report(r: dict[str, Any], out: Any = sys.stdout) -> None:
    w = out.write
    w(
        f"agv-nav fuzz: seed {r['seed']}, {r['sent']} payloads aimed at robot {r['robot']}"
        f"{'' if r['map_known'] else ' (no map found: no goals inside obstacles)'}\n"
    )
    w("sent by kind:\n")
    for k, v in r["sent_by_kind"].items():
        w(f"  {k:<22} {v:>6}\n")
    w("sent by key:\n")
    for k, v in r["sent_by_key"].items():
        w(f"  {k:<30} {v:>6}\n")
    if r["plan_queries"]:
        w(
            "plan queries (agv/planner/plan): "
            + ", ".join(f"{k} {v}" for k, v in r["plan_queries"].items())
            + "\n"
        )
    w("rejected and survived, per service:\n")
    for name, s in r["services"].items():
        state = (
            "up"
            if s["alive_after"] and s["stats_answered"]
            else ("DOWN" if s["alive_before"] else "not seen")
        )
        kinds = ", ".join(f"{k} {v}" for k, v in s["rejected"].items())
        w(f"  {name:<16} rejected {s['rejected_total']:>6}  {state:<8} {kinds}\n")
    for q in r["bad_plan_queries"]:
        w(f"  plan query {q['kind']} ({q['note']}): {q['outcome']}\n")
    if not r["services"]:
        w("  no service answered: is anything running?\n")
    w(f"result: {'PASS: every service survived' if r['survived'] else 'FAIL'}\n")


def main(args: argparse.Namespace) -> int:
    from services.common.session import Service

    if args.count < 0 or args.rate < 0:
        print("agv-nav fuzz: --count and --rate must be >= 0", file=sys.stderr)
        return 2
    with Service("fuzz", args, health=False) as svc:
        report = run(svc.session, svc.keys, args)
    if args.json:
        print(json.dumps(report))
    else:
        print_report(report)
    return 0 if report["survived"] else 1
