import math

import numpy as np
import pytest

from services.core.motion import propagate, rollout, wrap_angle


@pytest.mark.parametrize("v,w", [(1.0, 0.349), (0.5, -0.2), (0.8, 0.0)])
def test_eq4_converges_to_the_closed_form_arc(v, w):
    x, y, th = 1.0, -2.0, 0.3
    t_end, n = 4.0, 4000
    for _ in range(n):
        x, y, th = propagate(x, y, th, v, w, t_end / n)
    if abs(w) > 1e-12:
        r = v / w
        xe = 1.0 + r * (math.sin(0.3 + w * t_end) - math.sin(0.3))
        ye = -2.0 - r * (math.cos(0.3 + w * t_end) - math.cos(0.3))
    else:
        xe, ye = 1.0 + v * t_end * math.cos(0.3), -2.0 + v * t_end * math.sin(0.3)
    assert math.hypot(x - xe, y - ye) < 2e-3
    assert th == pytest.approx(0.3 + w * t_end)


def test_eq4_error_shrinks_with_the_step():
    def err(n):
        x, y, th = 0.0, 0.0, 0.0
        for _ in range(n):
            x, y, th = propagate(x, y, th, 1.0, 0.3, 3.0 / n)
        r = 1.0 / 0.3
        return math.hypot(x - r * math.sin(0.9), y - r * (1 - math.cos(0.9)))

    assert err(300) < err(30) / 5


def test_lateral_velocity_follows_eq4():
    x, y, th = propagate(0.0, 0.0, math.pi / 2, 0.0, 0.0, 1.0, vy=0.5)
    assert (x, y) == pytest.approx((-0.5, 0.0))


def test_propagate_broadcasts():
    x, y, th = propagate(0.0, 0.0, 0.0, np.array([0.1, 0.2]), np.array([0.0, 1.0]), 0.1)
    assert x.shape == (2,) and th[1] == pytest.approx(0.1)


def test_rollout_equals_iterated_propagate():
    v = np.array([0.3, 1.0, 0.0])
    w = np.array([0.2, -0.3, 0.35])
    xs, ys, ths = rollout(2.0, 3.0, 1.0, v, w, 0.1, 30)
    assert xs.shape == (3, 30)
    x, y, th = np.full(3, 2.0), np.full(3, 3.0), np.full(3, 1.0)
    for k in range(30):
        x, y, th = propagate(x, y, th, v, w, 0.1)
        np.testing.assert_allclose(xs[:, k], x, atol=1e-12)
        np.testing.assert_allclose(ys[:, k], y, atol=1e-12)
        np.testing.assert_allclose(ths[:, k], th, atol=1e-12)


def test_wrap_angle():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-0.5) == pytest.approx(-0.5)


@pytest.mark.parametrize("seed", range(4))
def test_compiled_rollout_equals_the_numpy_reading(seed):
    from services.core.motion import rollout_numpy

    rng = np.random.default_rng(seed)
    v, w = rng.uniform(-0.5, 1.5, 37), rng.uniform(-1.2, 1.2, 37)
    vy = rng.uniform(-0.3, 0.3, 37) if seed % 2 else 0.0
    args = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4), v, w, 0.1, 30, vy)
    for a, b in zip(rollout(*args), rollout_numpy(*args), strict=True):
        # the same operations in the same order; only cos/sin may differ in the last bit
        # where numpy uses its own SIMD versions
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
