"""The replan-loop guard: a loop of replans is escalated, progress is not."""

from __future__ import annotations

import numpy as np

from services.local_dwa.replan_guard import ReplanGuard, same_route

A = np.array([[8.51, 10.63], [12.5, 14.5], [23.5, 23.5]])
B = np.array([[9.62, 10.63], [14.5, 12.5], [23.5, 23.5]])


def test_same_route_ignores_where_the_agv_stood() -> None:
    assert same_route(A, A + [[1.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    assert not same_route(A, B) and not same_route(A, None) and not same_route(A, A[:2])


def test_alternating_plans_recover_then_fail() -> None:
    g = ReplanGuard(recover_after=3, fail_after=6)
    g.reset(A, 23.49)
    verdicts = [g.observe(B if k % 2 == 0 else A, 21.04 if k % 2 == 0 else 23.49) for k in range(8)]
    assert verdicts[:2] == ["ok", "ok"] and "recover" in verdicts
    assert verdicts.index("recover") < verdicts.index("fail")
    assert g.repeats >= 6


def test_the_same_plan_again_counts_but_a_shorter_one_resets() -> None:
    g = ReplanGuard(recover_after=2, fail_after=4, progress=1.0)
    g.reset(A, 20.0)
    assert g.observe(A, 20.0) == "ok" and g.repeats == 1
    assert g.observe(A, 18.5) == "ok" and g.repeats == 0  # 1.5 m closer: progress, not a loop
    assert g.observe(A, 18.4) == "ok" and g.observe(A, 18.4) == "recover"


def test_new_routes_never_escalate() -> None:
    g = ReplanGuard(recover_after=1, fail_after=2)
    g.reset(A, 30.0)
    rng = np.random.default_rng(0)
    for k in range(20):
        wp = np.vstack([A[:1], rng.uniform(0, 25, (2, 2)), A[-1:]])
        assert g.observe(wp, 30.0 - k) == "ok"
