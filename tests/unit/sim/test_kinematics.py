import math

import msgspec
import pytest

from sim.kinematics import clamp_command, integrate, wrap_angle
from sim.params import SensorParams, SimParams


def test_defaults_are_the_papers_table_2_and_3():
    p = SimParams()
    assert (p.v_max, p.a_v, p.dt) == (1.0, 0.2, 0.1)
    assert math.degrees(p.w_max) == pytest.approx(20.0)
    assert math.degrees(p.a_w) == pytest.approx(50.0)
    assert p.v_min == 0.0 and p.cmd_timeout == 0.5
    assert SensorParams().max_range > 2.5  # sees past the braking distance from v_max


def test_params_are_validated_when_decoded():
    with pytest.raises(msgspec.ValidationError, match=r"\$.v_max"):
        msgspec.json.decode(b'{"v_max": -1}', type=SimParams)
    with pytest.raises(ValueError, match="v_min"):
        SimParams(v_min=2.0)


@pytest.mark.parametrize(
    "cmd, state, expected",
    [
        ((100.0, 0.0), (0.0, 0.0), (0.02, 0.0)),  # acceleration over one step: 0.2 * 0.1
        ((100.0, 0.0), (0.99, 0.0), (1.0, 0.0)),  # then the hard limit
        ((-5.0, 0.0), (0.5, 0.0), (0.48, 0.0)),  # deceleration limit
        ((-5.0, 0.0), (0.01, 0.0), (0.0, 0.0)),  # no reverse by default
        ((0.0, 1e9), (0.0, 0.0), (0.0, math.radians(5.0))),  # 50 deg/s^2 * 0.1 s
        ((0.0, -1e9), (0.0, math.radians(-18.0)), (0.0, math.radians(-20.0))),
        ((float("nan"), float("inf")), (0.3, 0.0), (0.28, math.radians(5.0))),
    ],
)
def test_absurd_commands_are_clamped_to_the_limits(cmd, state, expected):
    v, w = clamp_command(*cmd, *state, SimParams())
    assert v == pytest.approx(expected[0])
    assert w == pytest.approx(expected[1])


def test_integrate_is_eq_4_with_the_heading_at_the_start_of_the_step():
    x, y, th = integrate(1.0, 2.0, math.pi / 2, 0.5, 1.0, 0.1)
    assert (x, y, th) == pytest.approx((1.0, 2.05, math.pi / 2 + 0.1))
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(math.pi) == pytest.approx(math.pi)


@pytest.mark.parametrize("field", ["dt", "v_max", "a_v", "robot_radius", "cmd_timeout", "collision_step"])
def test_direct_construction_checks_ranges_too(field):
    with pytest.raises(ValueError, match=rf"SimParams\.{field} must be a finite number > 0"):
        SimParams(**{field: 0.0})
    with pytest.raises(ValueError, match="SensorParams.beams"):
        SensorParams(beams=0)
    with pytest.raises(ValueError, match="odom_noise_xy"):
        SimParams(odom_noise_xy=float("nan"))
