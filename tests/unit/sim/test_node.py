"""``agv-nav sim``'s recording options: parsed, checked with a readable error, handed to the Recorder."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from services import cli
from sim import node, recorder
from tests.unit.sim.ports import free_port, wait_port_free

ROOT = Path(__file__).resolve().parents[3]


def parse(*argv: str) -> argparse.Namespace:
    return cli.build_parser(list(argv)).parse_args(list(argv))


def _sim(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "services.cli", "sim", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--serve", "--memory-limit", "2gb"],
            "argument --memory-limit: memory limit '2gb': expected a size",
        ),
        (["--spawn", "--viewer-memory-limit", "150%"], "argument --viewer-memory-limit: memory limit '150%'"),
        (["--connect-viewer", "http://127.0.0.1:9876"], "argument --connect-viewer: viewer URL"),
        (["--serve", "--serve-port", "0"], "argument --serve-port: expected a TCP port 1..65535, got '0'"),
    ],
)
def test_a_bad_recording_option_is_a_usage_error_not_a_traceback(argv: list[str], message: str) -> None:
    res = _sim(*argv)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr
    assert "Traceback" not in res.stderr


def test_help_shows_the_recording_options_and_their_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        parse("sim", "--help")
    assert exit_.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    for text in ("--serve-port PORT", "--connect-viewer URL", "(default 1GiB", "(default 25% of the RAM"):
        assert text in out, text


def test_the_node_defaults_are_the_recorders() -> None:
    a = parse("sim", "--serve")
    opts = node._recording_options(a)
    assert opts is not None
    assert opts["serve_port"] == recorder.DEFAULT_SERVE_PORT
    assert opts["memory_limit"] == recorder.DEFAULT_MEMORY_LIMIT
    assert opts["viewer_memory_limit"] == recorder.DEFAULT_VIEWER_MEMORY_LIMIT
    assert opts["serve_bind"] == "127.0.0.1"


def test_no_sink_no_recorder() -> None:
    assert node._recording_options(parse("sim")) is None


def test_a_limit_that_bounds_nothing_is_refused() -> None:
    with pytest.raises(SystemExit, match="--memory-limit bounds the buffer of --serve or of a --spawn'ed"):
        node._recording_options(parse("sim", "--record", "run.rrd", "--memory-limit", "1GiB"))
    url = "rerun+http://127.0.0.1:9876/proxy"
    with pytest.raises(SystemExit, match="bounded by its own --memory-limit"):
        node._recording_options(parse("sim", "--connect-viewer", url, "--memory-limit", "1GiB"))
    with pytest.raises(SystemExit, match="--viewer-memory-limit bounds a --spawn'ed viewer only"):
        node._recording_options(parse("sim", "--serve", "--viewer-memory-limit", "25%"))


def test_serve_from_the_command_line_opens_and_closes_a_loopback_server(tmp_path: Path) -> None:
    port = free_port()
    rrd = str(tmp_path / "run.rrd")
    a = parse("sim", "--serve", "--serve-port", str(port), "--memory-limit", "50MB", "--record", rrd)
    opts = node._recording_options(a)
    assert opts == {
        "path": rrd,
        "spawn": False,
        "serve": True,
        "serve_port": port,
        "serve_bind": "127.0.0.1",
        "connect": None,
        "memory_limit": "50MB",
        "viewer_memory_limit": recorder.DEFAULT_VIEWER_MEMORY_LIMIT,
    }
    rec = recorder.Recorder(["agv1"], **opts)
    try:
        assert rec.url == f"rerun+http://127.0.0.1:{port}/proxy"
        socket.create_connection(("127.0.0.1", port), timeout=10).close()
    finally:
        rec.close()
    wait_port_free(port)  # released again
    assert Path(rrd).exists()
