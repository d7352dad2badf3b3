"""One mission through the multi-process stack, for the benchmarks that run the product.

``run_scenario`` saves a scenario file and runs ``agv-nav demo --scenario`` on it in lockstep
(router, planner, DWA and simulator as separate processes over Zenoh), then reads the
simulator's trace back: the same metrics and per-step trace as the in-process runner's.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sim.metrics import TRACE_FIELDS, Trace, load_trace
from sim.obstacles import Scenario, save_scenario

__all__ = ["run_scenario", "error_record", "wall_clock_warnings"]


def error_record(reason: str, **base) -> dict:
    """The record of a mission that produced no metrics (a crash, a stack that did not start)."""
    return {"reached": False, "status": "error", "reason": reason, "collisions": 0, "goal_reachable": None,
            **base}  # fmt: skip


def run_scenario(
    scenario: Scenario, folder: Path, name: str, options: Sequence[str], timeout: float = 900.0
) -> tuple[dict | None, Trace | None, str]:
    """Run ``scenario`` through ``agv-nav demo`` with ``options`` (planner, limits, ...).

    Returns ``(metrics, trace, note)``: the simulator's metrics as a dict (with the stack's
    ``sim_speed``) and its trace, or ``(None, None, why)`` when the stack gave no trace; the
    logs stay in ``folder/<name>.logs``.
    """
    from services import demo

    sc_file, tr_file = folder / f"{name}.json", folder / f"{name}.trace.json"
    save_scenario(sc_file, scenario)
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    args = parser.parse_args(
        ["--scenario", str(sc_file), *options, "--timeout", f"{timeout:g}", "--trace", str(tr_file)]
    )
    logdir = folder / f"{name}.logs"
    logdir.mkdir(parents=True, exist_ok=True)
    with open(logdir / "demo.log", "w") as out:
        code, summary, _ = demo.run_demo(args, logdir, out)
    if not tr_file.exists():
        return None, None, f"stack exit {code}, logs in {logdir}"
    warnings = wall_clock_warnings(logdir)
    doc = load_trace(tr_file)
    tr = Trace()
    for f in TRACE_FIELDS:
        getattr(tr, f)[:] = doc["trace"].get(f, [])
    tr.paths[:] = [np.asarray(p, dtype=float) for p in doc["paths"]]
    out_m = dict(doc["metrics"])
    if summary is not None:
        out_m["sim_speed"] = summary.metrics.get("sim_speed")
    if warnings:
        out_m["_stack_warnings"] = warnings
    return out_m, tr, ""


# what the nodes log when a wall-clock limit made a lockstep run leave its virtual clock
_WALL_CLOCK = ("no longer reproducible", "replan request failed", "no scan of step")


def wall_clock_warnings(logdir: Path, limit: int = 5) -> list[str]:
    """The log lines of a stack run in which a wall-clock limit decided (a node waited too long
    for another): such a run may differ from the in-process one, and these lines say why."""
    out: list[str] = []
    for f in sorted(Path(logdir).glob("*.log")):
        try:
            lines = f.read_text(errors="replace").splitlines()
        except OSError:
            continue
        out += [f"{f.stem}: {ln.strip()}" for ln in lines if any(w in ln for w in _WALL_CLOCK)]
    return out[:limit]
