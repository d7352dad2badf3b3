"""The critic registry: name -> critic, weights as a name -> weight table, one entry per critic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.core.grid import Grid
from services.local_dwa import DWAController, DWAParams, ParamsError
from services.local_dwa import critics as C
from services.local_dwa.params import NAMED_WEIGHTS, load_params


def _ctx() -> C.Context:
    ends = np.array([[1.0, 0.0], [1.0, 0.5]])
    leg = C.Leg((0.0, 0.0), (10.0, 0.0), None, 0.0, 0.0)
    return C.make_context(np.array([0.2, 0.6]), np.array([0.0, 0.3]), ends[:, :1], ends[:, 1:],
                          np.array([[0.0], [0.3]]), np.array([0.1, 0.05]), 0.0, 0.0, leg, DWAParams())


def test_the_registry_holds_eq8_and_ours_in_scoring_order() -> None:
    assert list(C.CRITICS) == ["heading", "clearance", "velocity", "progress", "path"]
    assert set(NAMED_WEIGHTS) <= set(C.CRITICS)
    assert C.weights(DWAParams()) == {  # Table 3 (alpha, beta, gamma) and our two terms
        "heading": 0.05, "clearance": 0.2, "velocity": 0.1, "progress": 0.1, "path": 0.05
    }  # fmt: skip
    assert [c.name for c in C.critics(DWAParams())] == list(C.CRITICS)


def test_a_named_critic_is_weighted_through_its_field_not_the_table() -> None:
    with pytest.raises(ParamsError, match=r"weights\['heading'\]: that critic's weight is the field alpha"):
        DWAParams(weights={"heading": 1.0})


def test_a_weight_for_an_unknown_critic_fails_at_construction() -> None:
    p = DWAParams(weights={"spin": 0.3})
    with pytest.raises(ParamsError, match="unknown critic\\(s\\) 'spin'"):
        DWAController(Grid(np.zeros((4, 4), dtype=bool)), p)


def test_adding_a_critic_is_one_registry_entry(monkeypatch: pytest.MonkeyPatch) -> None:
    def spin_term(c: C.Context, p: DWAParams) -> np.ndarray:
        return math.pi - np.abs(c.w)

    monkeypatch.setitem(C.CRITICS, "spin", C.CriticSpec(spin_term))  # default weight 0: off
    c, adm = _ctx(), np.array([True, True])
    base_total, base_terms = C.score(c, adm, DWAParams())
    assert "spin" not in base_terms
    total, terms = C.score(c, adm, DWAParams(weights={"spin": 0.3}))
    raw = math.pi - np.abs(c.w)
    assert terms["spin"] == pytest.approx(3.0 * 0.3 * raw / raw.sum())
    assert total == pytest.approx(base_total + terms["spin"])
    monkeypatch.setitem(C.CRITICS, "spin", C.CriticSpec(spin_term, weight=0.3))  # or a default in the entry
    assert C.score(c, adm, DWAParams())[1]["spin"] == pytest.approx(terms["spin"])


def test_a_params_file_may_carry_the_weight_table(tmp_path) -> None:
    f = tmp_path / "dwa.toml"
    f.write_text("alpha = 0.1\n[weights]\nspin = 0.25\n")
    p = load_params(f)
    assert p.alpha == 0.1 and p.weights == {"spin": 0.25}
    assert p.weight_table()["heading"] == 0.1 and p.weight_table()["spin"] == 0.25
    f.write_text("[weights]\nspin = -1.0\n")
    with pytest.raises(ParamsError, match="dwa.toml: .*weights"):
        load_params(f)


def test_one_params_object_scores_with_a_critic_registered_after_its_first_cycle(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # the critics of a params object are kept between cycles; a registry change must show
    p = DWAParams()
    c, adm = _ctx(), np.array([True, True])
    assert "spin" not in C.score(c, adm, p)[1]
    monkeypatch.setitem(C.CRITICS, "spin", C.CriticSpec(lambda c, p: np.abs(c.w) + 1.0, weight=0.5))
    assert "spin" in C.score(c, adm, p)[1]
    monkeypatch.delitem(C.CRITICS, "spin")
    assert [cr.name for cr in C.critics(p)] == list(C.CRITICS)
