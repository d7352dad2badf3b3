"""Markdown, target checks and JSON of ``agv-nav bench planners`` (see ``planners.py``)."""

from __future__ import annotations

import math
from typing import Any

from .planners import EXACT, TRADITIONAL


def _f(v: float, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)


def _pct(v: float) -> str:
    return "n/a" if v is None or math.isnan(v) else f"{v * 100:.0f}%"


def markdown(report: dict[str, Any]) -> str:
    lines = [
        "| map | planner | prep ms | median ms | p95 ms | success | length / octile opt (mean, max) "
        "| collision-free | turning pts | expanded | update ms |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for m in report["maps"]:
        for label, s in m["planners"].items():
            note = f" ({s['queries']} q)" if s["queries"] != m["queries"] else ""
            if s["error"]:
                note += " **error**"
            lines.append(
                f"| {m['map']} | {label}{note} | {_f(s['preprocessing_ms'], '.1f')} "
                f"| {_f(s['median_ms'], '.2f')} "
                f"| {_f(s['p95_ms'], '.2f')} | {_pct(s['success'])} "
                f"| {_f(s['length_ratio_mean'], '.4f')}, {_f(s['length_ratio_max'], '.4f')} "
                f"| {_pct(s['collision_free'])} | {_f(s['turning_points_mean'], '.1f')} "
                f"| {_f(s['expanded_mean'], '.0f')} | {_f(s['update_ms'], '.2f')} |"
            )
    cols = [
        "time / pyastar2d",
        "time / traditional A*",
        "turning points vs traditional A*",
        "length / exact Euclidean",
        "length / exact Euclidean, max",
    ]
    lines += [
        "",
        f"Same-run ratios (median query times, n/a for a planner that failed some queries; "
        f"traditional A* = {TRADITIONAL}; exact Euclidean = {EXACT}, per query: mean and maximum; "
        "@T: tolerance T, without it the default 0.001):",
        "",
    ]
    lines += ["| map | planner | " + " | ".join(cols) + " |", "| --- | --- |" + " ---: |" * len(cols)]
    for m in report["maps"]:
        for k, row in m["ratios"].items():
            cells = [
                _f(row.get(c, math.nan), "+.1%" if "turning" in c else ".4f" if "max" in c else ".3f")
                for c in cols
            ]
            lines.append(f"| {m['map']} | {k} | " + " | ".join(cells) + " |")
    errors = [
        (m["map"], k, s["error"]) for m in report["maps"] for k, s in m["planners"].items() if s["error"]
    ]
    if errors:
        lines += ["", "Errors:", ""] + [f"- {m} {k}: {e}" for m, k, e in errors]
    if report["notes"]:
        lines += ["", "Notes:", ""] + [f"- {n}" for n in report["notes"]]
    return "\n".join(lines) + "\n"


TARGET_PLANNERS = ("improved-cells:euclidean", "improved-corners:euclidean")


def _check(ok: bool, value: str) -> str:
    return f"{value} ok" if ok else f"{value} **no**"


def targets(report: dict[str, Any]) -> str:
    """The issue's targets, checked on this run (speed targets on 512 x 512 maps only)."""
    lines = [
        "| map | planner | complete | collision-free | max length / octile | length / exact "
        "| time / pyastar2d | prep ms | update ms | turning pts vs trad. A* | time / trad. A* |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    octile_rows = []
    for m in report["maps"]:
        big = m["size"][0] * m["size"][1] >= 512 * 512
        oc = m["planners"].get("astar:octile")
        if oc:
            exact = abs(oc["length_ratio_max"] - 1) <= 1e-6 and abs(oc["length_ratio_mean"] - 1) <= 1e-6
            octile_rows.append(f"{m['map']}: {'ok' if exact else '**no**'}")
        for k in TARGET_PLANNERS:
            v, r = m["planners"].get(k), m["ratios"].get(k, {})
            if not v:
                continue
            exact_r = r.get("length / exact Euclidean", math.nan)
            exact_max = r.get("length / exact Euclidean, max", math.nan)
            tp = r.get("turning points vs traditional A*", math.nan)
            cells = [
                _check(v["success"] == 1.0, _pct(v["success"])),
                _check(v["collision_free"] == 1.0, _pct(v["collision_free"])),
                _check(v["length_ratio_max"] <= 1 + 1e-9, _f(v["length_ratio_max"], ".4f")),
                _check(exact_max <= 1.001 + 1e-12, _f(exact_max, ".4f") + " max")
                if "corners" in k
                else _check(exact_r <= 1.05, _f(exact_r, ".3f")),
                _check(
                    r.get("time / pyastar2d", math.nan) <= 0.5, _f(r.get("time / pyastar2d", math.nan), ".2f")
                )
                if big
                else "-",
                _check(v["preprocessing_ms"] < 2000, _f(v["preprocessing_ms"], ".0f")) if big else "-",
                _check(v["update_ms"] < 50, _f(v["update_ms"], ".1f")),
                _check(tp <= -0.8, _f(tp, "+.0%")),
                _check(
                    r.get("time / traditional A*", math.nan) < 1,
                    _f(r.get("time / traditional A*", math.nan), ".2f"),
                ),
            ]
            lines.append(f"| {m['map']} | {k} | " + " | ".join(cells) + " |")
    head = [
        "Targets of issue 2 on this run: improved A* complete, 100 % collision-free, never longer than the "
        "octile optimum, corners mode within 0.1 % of the exact Euclidean optimum on every query "
        "(its default tolerance) and cells mode within 5 % on average; on 512 x 512 maps a median "
        "at most half of pyastar2d's and preprocessing under 2 s; updates of a few cells under 50 ms; at "
        "least 80 % fewer turning points than traditional A* and faster than it.",
        "",
        "Traditional A* (octile) equals the optimum on every query: " + ", ".join(octile_rows) + ".",
        "",
    ]
    return "\n".join(head + lines) + "\n"


def jsonable(v: Any) -> Any:
    """NaN/inf -> None so ``--json`` is strict JSON."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    return v


def document(report: dict[str, Any], table: str) -> str:
    """The Markdown file of ``--markdown-out``: command, date, machine, the tables."""
    import os

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return (
        "# Global planner benchmark: latest results\n\n"
        f"Date: {report['date']}. Command: `{report['command']}`\n\n"
        f"Machine: {os.cpu_count()} cores, load average {load:.1f} at the end of the run (shared "
        "machine: absolute times are noisy; ratios compare planners measured in the same run).\n"
        "Maps: `paper25` (bundled; the paper's query (1.5, 1.5) -> (23.5, 23.5) plus random free "
        "pairs, optimum from our octile A*) and each Moving AI map with its `.scen` (half "
        "hardest-bucket, half middle-bucket queries). Columns: see "
        "[planners.md](planners.md#agv-nav-bench-planners).\n\n"
        + table
        + "\n## Targets\n\n"
        + targets(report)
    )
