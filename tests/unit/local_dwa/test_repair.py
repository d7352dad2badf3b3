"""Path clearance repair: the batched line-of-sight test answers as the one-segment test does."""

import numpy as np

from services.global_planner.maps import load_map
from services.local_dwa.repair import _visible, _visible_from, densify, repair_path
from services.local_dwa.rollout import ObstacleModel


def _model() -> ObstacleModel:
    model = ObstacleModel(load_map("paper25"))
    rng = np.random.default_rng(3)
    model.add_points(rng.uniform(2.0, 23.0, (40, 2)))  # sensed points as well as the static map
    return model


def test_the_batched_visibility_is_the_one_segment_visibility_for_every_end() -> None:
    model = _model()
    rng = np.random.default_rng(7)
    for _ in range(20):
        a = rng.uniform(1.0, 24.0, 2)
        ends = np.vstack([a + rng.uniform(-8.0, 8.0, (30, 2)), a, a + 1e-4])  # with no length and tiny
        got = _visible_from(model, a, ends, 0.5, 0.1)
        assert got.tolist() == [_visible(model, a, b, 0.5, 0.1) for b in ends]


def _greedy(model: ObstacleModel, wp: np.ndarray, need: float, step: float = 0.1) -> np.ndarray:
    """The key points of ``repair_path`` by one segment test at a time (its reference)."""
    out, k, last = [wp[0]], 0, len(wp) - 1
    while k < last:
        j = k + 1
        while j < last and _visible(model, wp[k], wp[j + 1], need - 0.02, step):
            j += 1
        out.append(wp[j])
        k = j
    return np.array(out)


def test_repair_keeps_the_farthest_visible_point_as_one_segment_tests_do() -> None:
    model = _model()
    rng = np.random.default_rng(11)
    for _ in range(10):
        wp = np.vstack([[1.5, 1.5], rng.uniform(2.0, 23.0, (4, 2)), [23.5, 23.5]])
        got = repair_path(wp, model, 0.6, iterations=0)  # no push: only the line-of-sight pass
        dense, _ = densify(wp, 0.1)
        if (model.clearance(dense[:, 0], dense[:, 1]) >= 0.6).all():
            assert np.array_equal(got, wp)  # nothing to repair: the path comes back unchanged
        else:
            assert np.array_equal(got, _greedy(model, dense, 0.6))
