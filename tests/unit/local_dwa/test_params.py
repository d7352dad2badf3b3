import math

import msgspec
import pytest

from services.local_dwa import DWAParams, ParamsError, paper_params
from services.local_dwa.params import load_params


def test_defaults_equal_tables_2_and_3():
    p = DWAParams()
    # Table 2
    assert p.v_max == 1.0
    assert p.w_max == pytest.approx(math.radians(20.0))
    assert p.acc_v == 0.2 and p.dec_v == 0.2
    assert p.acc_w == pytest.approx(math.radians(50.0)) and p.dec_w == pytest.approx(math.radians(50.0))
    assert p.v_res == 0.01
    assert p.w_res == pytest.approx(math.radians(1.0))
    # Table 3
    assert (p.alpha, p.beta, p.gamma, p.sigma) == (0.05, 0.2, 0.1, 3.0)
    assert p.dt == 0.1
    assert p.goal_tolerance == 0.5


def test_horizon_covers_the_braking_distance():
    p = DWAParams()
    assert p.horizon >= p.v_max / (2 * p.dec_v)
    assert p.steps == 30
    with pytest.raises(ParamsError, match="horizon .* must be >= v_max / \\(2 dec_v\\) = 2.5 s"):
        DWAParams(horizon=2.0)


def test_range_checks_run_on_construction():
    with pytest.raises(ParamsError, match="Expected `float` > 0.0 - at `\\$.v_max`"):
        DWAParams(v_max=-1.0)
    with pytest.raises(ParamsError, match="v_res"):
        DWAParams(v_res=0.05)
    with pytest.raises(ParamsError, match="profile_decel"):
        DWAParams(profile_decel=0.3)


def test_decode_runs_the_checks():
    p = msgspec.convert({"v_max": 0.8, "alpha": 0.1}, DWAParams)
    assert p.v_max == 0.8 and p.alpha == 0.1
    with pytest.raises(msgspec.ValidationError, match="beta"):
        msgspec.convert({"beta": -1.0}, DWAParams)
    with pytest.raises(msgspec.ValidationError, match="unknown field"):
        msgspec.convert({"betta": 1.0}, DWAParams)


def test_paper_preset_keeps_only_eq8_terms():
    p = paper_params()
    assert p.progress_weight == 0.0 and p.path_weight == 0.0
    assert not p.pass_switch and p.lookahead == 0.0 and p.path_clearance == 0.0
    assert (p.alpha, p.beta, p.gamma, p.sigma) == (0.05, 0.2, 0.1, 3.0)
    assert paper_params(alpha=0.1).alpha == 0.1


def test_load_params_from_toml_and_json(tmp_path):
    t = tmp_path / "dwa.toml"
    t.write_text("[dwa]\nv_max = 0.8\nhorizon = 3.0\n")
    assert load_params(t).v_max == 0.8
    j = tmp_path / "dwa.json"
    j.write_text('{"alpha": 0.1}')
    assert load_params(j).alpha == 0.1
    bad = tmp_path / "bad.toml"
    bad.write_text("beta = -1.0\n")
    with pytest.raises(ParamsError, match=r"bad.toml: .*beta"):
        load_params(bad)
    with pytest.raises(ParamsError, match=r"nope.toml: cannot read"):
        load_params(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("v_max = = 1\n")
    with pytest.raises(ParamsError, match="broken.toml: not valid TOML"):
        load_params(broken)
