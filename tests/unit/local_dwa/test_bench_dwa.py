import argparse
import json

from services.bench import dwa


def test_bench_dwa_runs_and_both_agree(capsys):
    parser = argparse.ArgumentParser()
    dwa.add_arguments(parser)
    rc = dwa.main(parser.parse_args(["--states", "6", "--json"]))
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["states"] == 6 and out["same_command"] == "6/6"
    assert out["vectorised_median_ms"] > 0 and out["baseline_median_ms"] > 0


def test_recorded_states_are_reproducible():
    a, _ = dwa.record_states(5, seed=3)
    b, _ = dwa.record_states(5, seed=3)
    assert [(s.x, s.y, s.v) for s in a] == [(s.x, s.y, s.v) for s in b]
