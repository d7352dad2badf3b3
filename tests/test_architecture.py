"""The layering of docs/design.md, checked on the source: the algorithm libraries import neither
the transport (zenoh, services.common) nor the viewer (rerun); only node, recorder and plumbing
modules do. ``messages`` is the wire layer: its codec may name zenoh's encoding, nothing more."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_PACKAGES = ("services/global_planner", "services/local_dwa", "sim")
# modules of those packages that are allowed to do I/O
IO_MODULES = {"node.py", "recorder.py"}
FORBIDDEN = ("zenoh", "rerun", "services.common")


def _imports(path: Path) -> set[str]:
    """Every module imported anywhere in the file (top level or inside functions)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _pure_modules() -> list[Path]:
    files = [p for pkg in PURE_PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))]
    return [p for p in files if p.name not in IO_MODULES]


def test_pure_modules_import_no_transport_or_viewer():
    offenders = {
        str(p.relative_to(ROOT)): sorted(m for m in _imports(p) if m.split(".")[0] in ("zenoh", "rerun")
                                          or m == "services.common" or m.startswith("services.common."))
        for p in _pure_modules()
    }  # fmt: skip
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, f"pure modules importing {FORBIDDEN}: {offenders}"


def test_messages_stay_below_the_services():
    # the one model they convert to and from (OccupancyGrid <-> Grid) is the pure grid module
    allowed = {"services.core.grid"}
    upper = ("rerun", "services", "sim")
    bad = {
        str(p.relative_to(ROOT)): sorted(
            m for m in _imports(p) if m.split(".")[0] in upper and m not in allowed
        )
        for p in sorted(ROOT.joinpath("messages").rglob("*.py"))
    }
    assert not {k: v for k, v in bad.items() if v}, bad


def test_only_the_recorder_imports_rerun():
    users = sorted(
        str(p.relative_to(ROOT))
        for p in ROOT.joinpath("services").rglob("*.py")
        if any(m.split(".")[0] == "rerun" for m in _imports(p))
    ) + sorted(
        str(p.relative_to(ROOT))
        for pkg in ("sim", "messages")
        for p in ROOT.joinpath(pkg).rglob("*.py")
        if any(m.split(".")[0] == "rerun" for m in _imports(p))
    )
    assert users == ["sim/recorder.py"], users


def test_the_check_sees_real_imports():
    # the walker must find imports inside functions too, or the tests above would pass vacuously
    assert "services.common.session" in _imports(ROOT / "services/global_planner/node.py")
    assert "zenoh" in _imports(ROOT / "services/common/pubsub.py")
    assert "rerun" in _imports(ROOT / "sim/recorder.py")
    assert len(_pure_modules()) > 20
