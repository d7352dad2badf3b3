import io
import json

import numpy as np
import pytest

from services import cli as top
from services.bench import planners as bench
from services.bench import planners_report
from services.bench.progress import Progress
from services.global_planner.maps import Scenario


def _scen(bucket, k):
    return Scenario(bucket, "m.map", 10, 10, (k, 0), (k, 9), 9.0)


def test_pick_scenarios_takes_half_hardest_half_middle():
    scen = [_scen(b, k) for b in range(5) for k in range(4)]
    picked = bench.pick_scenarios(scen, 6)
    assert [s.bucket for s in picked[:3]] == [4, 4, 4]
    assert all(s.bucket == 2 for s in picked[3:]) and len(picked) == 6
    assert len({(s.bucket, s.start) for s in picked}) == 6
    assert bench.pick_scenarios(scen, 0) == [] and bench.pick_scenarios([], 4) == []


def test_make_runners_labels_and_unknown_names():
    runners, notes = bench.make_runners("astar:octile,improved-corners:euclidean,theta", None, 3)
    assert [r.label for r in runners][:2] == ["astar:octile", "improved-corners:euclidean"]
    assert runners[2].label.startswith("theta:")
    with pytest.raises(SystemExit, match="unknown planner 'dijkstra'"):
        bench.make_runners("dijkstra", None, 3)
    with pytest.raises(SystemExit, match="unknown planner 'astar-corners'"):
        bench.make_runners("astar-corners", None, 3)
    runners, _ = bench.make_runners("improved-corners@0,improved-cells:manhattan@0.02,improved", None, 3)
    assert [r.label for r in runners] == [
        "improved-corners:euclidean@0",
        "improved-cells:manhattan@0.02",
        "improved-corners:euclidean",  # a bare name takes the registry's default key-point mode
    ]
    assert [r.tolerance for r in runners] == [0.0, 0.02, None]
    defaults, _ = bench.make_runners(",".join(bench.DEFAULT_PLANNERS), None, 3)
    assert bench.EXACT in [r.label for r in defaults]  # the ratios' exact reference runs by default
    for bad in ("improved-corners@-1", "improved-corners@x", "astar@0.1"):
        with pytest.raises(SystemExit, match="bad planner"):
            bench.make_runners(bad, None, 3)


def test_run_case_measures_success_ratio_and_turning_points():
    case = bench.paper25_case(3, seed=1)
    assert case.queries[0][:2] == ((1.5, 1.5), (23.5, 23.5))
    runners, _ = bench.make_runners("astar:octile,astar:manhattan", None, 3)

    def never_free(blocked, pts):
        return False

    class Bar:
        n = 0

        def advance(self, n=1, note=""):
            self.n += n

    bar = Bar()
    res = bench.run_case(case, runners, bar, never_free)
    assert bar.n == 6
    octile = res["astar:octile"]
    assert octile["success"] == 1.0 and octile["queries"] == 3
    assert octile["length_ratio_max"] == pytest.approx(1.0)  # the reference optimum is octile A*
    assert res["astar:manhattan"]["length_ratio_mean"] >= 1.0 - 1e-12
    assert octile["collision_free"] == 0.0  # it really calls the check it is given
    ratios = bench._ratios(res)
    assert ratios == {}  # no improved or theta planner in this run


def test_peers_on_a_small_case():
    pytest.importorskip("pyastar2d")
    pytest.importorskip("pathfinding")
    case = bench.paper25_case(2, seed=0)
    runners, notes = bench.make_runners("pyastar2d,pathfinding", None, 1)
    res = bench.run_case(case, runners, Progress(0, enabled=False), None)
    assert res["pathfinding"]["queries"] == 1  # the peer limit applies
    assert res["pathfinding"]["length_ratio_max"] == pytest.approx(1.0)  # optimal, no corner cutting
    assert res["pyastar2d"]["success"] == 1.0


def test_command_runs_end_to_end_and_writes_markdown(tmp_path, capsys):
    out = tmp_path / "b.md"
    pytest.importorskip("pyastar2d")  # its "expanded" is unknown: NaN must become null
    code = top.main(
        [
            "bench",
            "planners",
            "--queries",
            "2",
            "--planners",
            "astar:octile,astar:manhattan,pyastar2d",
            "--maps",
            str(tmp_path),
            "--no-progress",
            "--json",
            "--markdown-out",
            str(out),
        ]
    )
    assert code == 0
    report = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert [m["map"] for m in report["maps"]] == ["paper25"]  # the empty folder has no .scen
    assert report["command"].startswith("agv-nav bench planners --maps")
    assert report["maps"][0]["planners"]["pyastar2d"]["expanded_mean"] is None
    text = out.read_text()
    assert "| paper25 | astar:octile |" in text and report["date"] in text
    assert f"Command: `{report['command']}`" in text
    assert "## Targets" in text and "equals the optimum on every query: paper25: ok" in text


def test_progress_bar_plain_stream_prints_deciles():
    buf = io.StringIO()
    with Progress(20, label="x", stream=buf) as bar:
        for _ in range(20):
            bar.advance(note="q")
    lines = buf.getvalue().splitlines()
    assert lines[-1].startswith("x [") and "20/20 100%" in lines[-1]
    assert 5 <= len(lines) <= 11
    with pytest.raises(ValueError):
        Progress(-1)
    quiet = io.StringIO()
    with Progress(3, stream=quiet, enabled=False) as bar:
        bar.advance(3)
    assert quiet.getvalue() == ""


def test_progress_bar_on_a_terminal_redraws_one_line():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    buf = Tty()
    bar = Progress(4, stream=buf, min_interval_s=0.0)
    for _ in range(4):
        bar.advance()
    bar.close()
    text = buf.getvalue()
    assert text.count("\r") >= 4 and text.endswith("\n") and text.count("\n") == 1
    assert np.isclose(bar.done, 4)


def test_targets_flag_what_misses():
    planners = {
        "astar:octile": {"length_ratio_max": 1.0, "length_ratio_mean": 1.0},
        "improved-cells:euclidean": {
            "success": 0.5,
            "collision_free": 1.0,
            "length_ratio_max": 1.2,
            "preprocessing_ms": 3000.0,
            "update_ms": 10.0,
        },
    }
    ratios = {
        "improved-cells:euclidean": {
            "time / pyastar2d": 0.4,
            "turning points vs traditional A*": -0.9,
            "time / traditional A*": 0.5,
            "length / exact Euclidean": 1.01,
        },
        "improved-corners:euclidean": {
            "length / exact Euclidean": 1.0002,
            "length / exact Euclidean, max": 1.002,
        },
    }
    planners["improved-corners:euclidean"] = dict(planners["improved-cells:euclidean"])
    report = {"maps": [{"map": "big", "size": [512, 512], "planners": planners, "ratios": ratios}]}
    row = next(line for line in planners_report.targets(report).splitlines() if line.startswith("| big |"))
    cells = [c.strip() for c in row.split("|")[3:-1]]
    assert cells == [
        "50% **no**",
        "100% ok",
        "1.2000 **no**",
        "1.010 ok",
        "0.40 ok",
        "3000 **no**",
        "10.0 ok",
        "-90% ok",
        "0.50 ok",
    ]
    corners = next(
        line
        for line in planners_report.targets(report).splitlines()
        if line.startswith("| big | improved-corners")
    )
    assert "1.0020 max **no**" in corners  # corners mode is held to 0.1 % on its worst query
