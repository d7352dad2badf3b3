"""A fresh clone's first ``agv-nav demo``: numba's cache is empty, so every kernel compiles.

The demo compiles them once, up front, with progress, and the services then only load them
(no service saves a kernel to the cache: numba's cache log says so). No timing assertions.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from services.warmup import PROGRESS

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def test_first_demo_on_an_empty_kernel_cache_compiles_once_with_progress_and_succeeds(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    logs = tmp_path / "logs"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), NUMBA_DEBUG_CACHE="1", NO_COLOR="1")
    env.pop("ZENOH_CONFIG", None)
    p = subprocess.Popen(
        [sys.executable, "-m", "services.cli", "demo", "--json", "--logs", str(logs)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        out, err = p.communicate(timeout=900)
    finally:
        if p.poll() is None:  # SIGINT: the demo stops its warm-up and services on the way out
            p.send_signal(signal.SIGINT)
            try:
                p.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()
    assert p.returncode == 0, err[-4000:]
    summary = json.loads(out.strip().splitlines()[-1])["summary"]
    assert summary["reached"] and summary["collisions"] == 0
    progress = [line for line in err.splitlines() if line.startswith(f"{PROGRESS}: ")]
    assert progress and progress[0].startswith(f"{PROGRESS}: 1/")
    assert any(line.startswith("kernels compiled in ") for line in err.splitlines())
    assert any(cache.rglob("*.nbi")), "nothing was saved to the kernel cache"
    # the warm-up compiled what the services use: none of them compiled (saved) a kernel itself
    for name in ("planner", "dwa", "sim"):
        log = (logs / f"{name}.log").read_text(errors="replace")
        saved = [line for line in log.splitlines() if line.startswith("[cache] data saved")]
        assert not saved, f"{name} compiled kernels the warm-up missed: {saved[:5]}"
        assert "[cache] data loaded" in log, f"{name} loaded no kernel from the cache"
