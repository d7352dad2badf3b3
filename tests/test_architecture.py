"""The layering of docs/design.md, checked on the source: the algorithm libraries import neither
the transport (zenoh, services.common) nor the viewer (rerun); only node, recorder and plumbing
modules do. ``messages`` is the wire layer: its codec may name zenoh's encoding, nothing more.

The layer order (lowest first, each importing only those below it): services/core, messages,
{global planner, local DWA, simulator, traffic layer} (siblings: none imports another; their
node.py may use services.common), services/common, apps."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_PACKAGES = ("services/global_planner", "services/local_dwa", "services/traffic", "sim")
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


# -- the layer order of docs/design.md ----------------------------------------------------------
# (layer, rank, path prefixes) lowest first; equal ranks are siblings, which may not import each other
LAYERS: tuple[tuple[str, int, tuple[str, ...]], ...] = (
    ("core", 0, ("services/core/",)),
    ("messages", 1, ("messages/",)),
    ("planner", 2, ("services/global_planner/",)),
    ("dwa", 2, ("services/local_dwa/",)),
    ("sim", 2, ("sim/",)),
    ("traffic", 2, ("services/traffic/",)),
    ("common", 3, ("services/common/",)),
    ("apps", 4, ("services/cli.py", "services/demo.py", "services/fleet.py", "services/bench/",
                 "services/runner.py", "services/fuzz.py", "services/scenario.py", "services/sim_service.py",
                 "services/bus.py",
                 "services/ros2_gateway/", "services/warmup.py", "services/__init__.py")),
)  # fmt: skip
# the siblings' transport modules: they may also import services.common (and messages, below anyway)
NODE_MODULES = {"node.py", "recorder.py"}


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _layer_of_path(rel: str) -> tuple[str, int] | None:
    for name, rank, prefixes in LAYERS:
        if any(rel == p or (p.endswith("/") and rel.startswith(p)) for p in prefixes):
            return name, rank
    return None


def _module_path(module: str) -> str | None:
    """The repository path of a project module (``a.b`` -> ``a/b.py`` or ``a/b/__init__.py``)."""
    base = ROOT.joinpath(*module.split("."))
    for cand in (base.with_suffix(".py"), base / "__init__.py"):
        if cand.is_file():
            return _rel(cand)
    return None


def _project_imports(path: Path) -> set[str]:
    """Repository paths of the project modules ``path`` imports, relative imports resolved and
    ``from pkg import submodule`` counted as the submodule."""
    rel = _rel(path)
    package = rel[: -len(".py")].split("/")[:-1]  # the package a relative import starts from
    mods: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            mods.add(mod)
            mods.update(f"{mod}.{a.name}" for a in node.names)  # submodules; other names find no file
    out = set()
    for m in mods:
        if m.split(".")[0] in ("services", "messages", "sim"):
            target = _module_path(m)
            if target is not None and target != rel:
                out.add(target)
    return out


def _project_files() -> list[Path]:
    return sorted(p for pkg in ("services", "messages", "sim") for p in ROOT.joinpath(pkg).rglob("*.py"))


def _violations(path: Path, here: tuple[str, int] | None = None) -> list[str]:
    """The imports of ``path`` that break the layer order (``here``: as if it were in that layer)."""
    rel = _rel(path)
    here = here or _layer_of_path(rel)
    assert here is not None, f"{rel} is in no layer: add it to LAYERS (and to docs/design.md)"
    name, rank = here
    bad = []
    for target in sorted(_project_imports(path)):
        there = _layer_of_path(target)
        assert there is not None, f"{target} is in no layer"
        t_name, t_rank = there
        if t_name == name or t_rank < rank:
            continue
        if t_name == "common" and rank == 2 and path.name in NODE_MODULES:
            continue  # a sibling's node imports the transport
        bad.append(f"{target} ({t_name})")
    return bad


def test_every_module_has_a_layer():
    assert [_rel(p) for p in _project_files() if _layer_of_path(_rel(p)) is None] == []


def test_the_layer_order_holds():
    bad = {_rel(p): v for p in _project_files() if (v := _violations(p))}
    assert not bad, f"imports against the layer order of docs/design.md: {bad}"


def test_the_core_imports_nothing_of_the_project_and_no_transport():
    for p in sorted(ROOT.joinpath("services/core").rglob("*.py")):
        assert _project_imports(p) <= {_rel(q) for q in ROOT.joinpath("services/core").rglob("*.py")}, p
        assert not any(m.split(".")[0] in ("zenoh", "rerun", "msgspec") for m in _imports(p)), p


def test_the_layer_check_sees_violations():
    # the walker must resolve relative and function-level imports, or the order would pass vacuously
    assert "services/core/_line_kernels.py" in _project_imports(ROOT / "services/core/geometry.py")
    assert "services/local_dwa/params.py" in _project_imports(ROOT / "services/local_dwa/critics.py")
    assert "services/common/session.py" in _project_imports(ROOT / "services/global_planner/node.py")
    assert "sim/core.py" in _project_imports(ROOT / "sim/node.py")
    # the world builder plans routes: fine for an app, a violation were it in the simulator
    assert _violations(ROOT / "services/scenario.py") == []
    as_sim = _violations(ROOT / "services/scenario.py", ("sim", 2))
    assert "services/global_planner/__init__.py (planner)" in as_sim
    assert _violations(ROOT / "services/local_dwa/node.py", ("core", 0))  # the core may import nothing
    assert "services/global_planner/node.py" in _project_imports(ROOT / "services/runner.py")
    assert "services/global_planner/registry.py" in _project_imports(ROOT / "services/global_planner/cli.py")


def test_ros2_mapping_is_pure():
    """The ROS 2 gateway's translation module imports neither zenoh nor services.common."""
    path = ROOT / "services/ros2_gateway/mapping.py"
    bad = sorted(
        m for m in _imports(path)
        if m.split(".")[0] in ("zenoh", "rerun") or m == "services.common" or m.startswith("services.common.")
    )  # fmt: skip
    assert not bad, bad
