"""The first-run kernel warm-up: what numba's cache holds, the progress lines, the planner's parts."""

from __future__ import annotations

import importlib
import io
import itertools

import numba
import numpy as np
import pytest

from services import warmup
from services.core.jitcache import CompileWatch, kernels_cached
from services.global_planner import improved

_n = itertools.count()


def fresh_kernel(tmp_path, monkeypatch):
    """A new ``njit(cache=True)`` kernel in its own source file: not in any cache yet."""
    name = f"agv_test_kernel_{next(_n)}"
    (tmp_path / f"{name}.py").write_text(
        "import numba\n\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return importlib.import_module(name).twice


def test_a_kernel_is_cached_after_its_first_call_and_then_loads_without_compiling(tmp_path, monkeypatch):
    twice = fresh_kernel(tmp_path, monkeypatch)
    assert not kernels_cached(twice)
    seen: list[str] = []
    with CompileWatch(on_first=seen.append) as w:
        assert twice(3) == 6
    assert w.count == 1 and seen == ["twice"] and w.seconds > 0
    assert kernels_cached(twice) and kernels_cached(twice, None)
    again = numba.njit(cache=True)(twice.py_func)  # a new process would see the same cache
    with CompileWatch() as w:
        assert again(4) == 8
    assert w.count == 0


def test_progress_names_the_steps_that_compile_and_is_silent_on_a_warm_cache(tmp_path, monkeypatch):
    twice = fresh_kernel(tmp_path, monkeypatch)
    steps = [("nothing to compile", lambda: None), ("the kernel", lambda: twice(1))]
    out = io.StringIO()
    res = warmup.precompile(steps, out)
    lines = out.getvalue().splitlines()
    assert lines[0] == f"{warmup.PROGRESS}: 2/2 the kernel"
    assert lines[-1].startswith("kernels compiled in ") and len(lines) == 2
    assert res.compiled == 1
    again = numba.njit(cache=True)(twice.py_func)
    out = io.StringIO()
    res = warmup.precompile([("the kernel", lambda: again(2))], out)
    assert out.getvalue() == "" and res.compiled == 0


def test_the_demo_steps_cover_each_planner_and_the_optional_parts():
    labels = [label for label, _ in warmup.steps("improved")]
    assert labels[:2] == ["simulator: world and range sensor", "DWA: controller"]
    assert "planner: key-point graph" in labels and "planner: map updates" not in labels
    labels = [label for label, _ in warmup.steps("improved", updates=True, landmarks=True)]
    assert {"planner: map updates", "planner: landmarks"} <= set(labels)
    assert [label for label, _ in warmup.steps("astar")][-1] == "planner: astar paths"


@pytest.mark.parametrize("cached, expected", [(False, []), (True, ["update"])])
def test_the_planner_warm_up_compiles_map_updates_only_when_asked_or_cached(monkeypatch, cached, expected):
    calls: list[str] = []
    monkeypatch.setattr(improved, "_WARMED", set())  # a process that has not warmed up yet
    monkeypatch.setattr(improved, "_part_cached", lambda part: cached and part == "update")
    monkeypatch.setattr(improved.KeyPointGraph, "update", lambda self, *a: calls.append("update"))
    improved.warm_up()
    assert ("update" in improved._WARMED) == cached and sorted(set(calls)) == expected
    improved.warm_up(("update",))  # asked for by name: warm from now on, whether cached or not
    assert calls == ["update"] * len(improved.MODES) and "update" in improved._WARMED


def test_unknown_warm_up_parts_are_refused(monkeypatch):
    monkeypatch.setattr(improved, "_WARMED", set())
    with pytest.raises(ValueError, match="unknown warm-up parts"):
        improved.warm_up(("bulid",))


def test_the_planner_kernels_run_as_python_only_inside_the_block():
    from numba.core.dispatcher import Dispatcher

    kk = improved.kp_search  # one of the key-point kernel modules (services/global_planner/_kp)
    kernels = {n: o for n, o in vars(kk).items() if isinstance(o, Dispatcher)}
    assert kernels
    with pytest.raises(RuntimeError), warmup._planner_kernels_as_python():
        assert all(getattr(kk, n) is d.py_func for n, d in kernels.items())
        raise RuntimeError("put back even so")
    assert all(getattr(kk, n) is d for n, d in kernels.items())


def test_a_graph_built_as_python_equals_the_compiled_one():
    grid = improved._WARM_GRID
    compiled = improved.KeyPointGraph(grid.copy(), "cells", landmarks=0)
    with warmup._planner_kernels_as_python():
        python = improved.KeyPointGraph(grid.copy(), "cells", landmarks=0)
    assert python.n_edges == compiled.n_edges > 0
    assert np.array_equal(python.keypoints, compiled.keypoints)
    s, t = (0.5, 1.5), (4.5, 2.5)
    assert np.array_equal(python.search(s, t)[0], compiled.search(s, t)[0])
