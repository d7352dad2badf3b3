"""docker-compose.yml: valid against the Compose Specification, and every reference resolves.

No Docker engine runs here: check-jsonschema validates the schema, and ``cross_references``
checks what the schema cannot (services, volumes, networks, files, agv-nav sub-commands).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from ruamel.yaml import YAML

from services.cli import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"


def load(path: Path) -> dict[str, Any]:
    return YAML(typ="safe").load(path.read_text())


def _host_path(source: str, base: Path) -> Path:
    return (base / source).resolve()


def cross_references(doc: dict[str, Any], base: Path) -> list[str]:
    """Problems the schema does not catch; an empty list means every reference resolves."""
    problems: list[str] = []
    services = doc.get("services") or {}
    volumes = set((doc.get("volumes") or {}).keys())
    networks = set((doc.get("networks") or {}).keys())
    for name, svc in services.items():
        deps = svc.get("depends_on") or []
        for dep in deps if isinstance(deps, list) else list(deps):
            if dep not in services:
                problems.append(f"{name}: depends_on undefined service {dep!r}")
        nets = svc.get("networks") or []
        for net in nets if isinstance(nets, list) else list(nets):
            if net not in networks:
                problems.append(f"{name}: network {net!r} is not declared")
        mounts: dict[str, Path] = {}
        for vol in svc.get("volumes") or []:
            source, target = (
                vol.split(":")[:2] if isinstance(vol, str) else (vol.get("source"), vol.get("target"))
            )
            if source.startswith((".", "/")):
                host = _host_path(source, base)
                if not host.exists():
                    problems.append(f"{name}: mounted path {source} does not exist")
                mounts[target] = host
            elif source not in volumes:
                problems.append(f"{name}: named volume {source!r} is not declared")
        build = svc.get("build")
        if build is not None:
            context = base / (build if isinstance(build, str) else build.get("context", "."))
            dockerfile = context / (
                "Dockerfile" if isinstance(build, str) else build.get("dockerfile", "Dockerfile")
            )
            if not context.is_dir():
                problems.append(f"{name}: build context {context} does not exist")
            elif not dockerfile.is_file():
                problems.append(f"{name}: Dockerfile {dockerfile} does not exist")
            else:
                problems += [f"{name}: {p}" for p in dockerfile_problems(dockerfile, context)]
            cmd = svc.get("command") or []
            cmd = cmd.split() if isinstance(cmd, str) else cmd
            if not cmd or cmd[0] not in COMMANDS:
                problems.append(f"{name}: command {cmd!r} does not start with an agv-nav sub-command")
        for arg in _args(svc.get("command")):  # files named in a command must be mounted and exist
            if arg.startswith("/") and re.search(r"\.(json5|json|yaml|yml|toml)$", arg):
                host = next(
                    (h / Path(arg).relative_to(t) for t, h in mounts.items() if Path(arg).is_relative_to(t)),
                    None,
                )
                if host is None or not host.is_file():
                    problems.append(f"{name}: {arg} is not a file mounted from the repo")
    return problems


def _args(cmd: Any) -> list[str]:
    if cmd is None:
        return []
    return cmd.split() if isinstance(cmd, str) else [str(c) for c in cmd]


def dockerfile_problems(dockerfile: Path, context: Path) -> list[str]:
    problems = []
    text = dockerfile.read_text()
    if not re.search(r"^FROM python:3\.11-slim\b", text, re.M):
        problems.append("Dockerfile is not based on python:3.11-slim")
    for line in re.findall(r"^COPY\s+(?!--from)(.+)$", text, re.M):
        for src in line.split()[:-1]:
            if not (context / src).exists():
                problems.append(f"Dockerfile copies missing {src}")
    if not re.search(r'^ENTRYPOINT \["agv-nav"\]', text, re.M):
        problems.append("Dockerfile entry point is not agv-nav")
    return problems


def check_jsonschema() -> str:
    exe = Path(sys.executable).parent / "check-jsonschema"
    found = str(exe) if exe.exists() else shutil.which("check-jsonschema")
    assert found, "check-jsonschema is not installed (pip install -e '.[test]')"
    return found


def test_compose_file_validates_against_the_compose_spec():
    r = subprocess.run(
        [check_jsonschema(), "--builtin-schema", "vendor.compose-spec", str(COMPOSE)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env=dict(os.environ, NO_COLOR="1"),
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_schema_check_rejects_a_broken_file(tmp_path):
    bad = tmp_path / "docker-compose.yml"
    bad.write_text("services:\n  router:\n    image: eclipse/zenoh:1.10.1\n    ports: '7447:7447'\n")
    r = subprocess.run(
        [check_jsonschema(), "--builtin-schema", "vendor.compose-spec", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode != 0 and "ports" in r.stdout + r.stderr


def test_every_reference_of_the_compose_file_resolves():
    doc = load(COMPOSE)
    assert cross_references(doc, ROOT) == []
    assert {"router", "planner", "dwa", "sim"} <= set(doc["services"])


def test_cross_reference_check_catches_broken_references():
    doc = load(COMPOSE)
    doc["services"]["dwa"]["depends_on"] = ["ghost"]
    doc["services"]["sim"]["volumes"] = ["elsewhere:/recordings"]
    doc["services"]["planner"]["networks"] = ["nowhere"]
    doc["services"]["planner"]["command"] = ["plannr"]
    doc["services"]["router"]["command"] = ["-c", "/etc/zenoh/missing.json5"]
    problems = "\n".join(cross_references(doc, ROOT))
    for needle in [
        "undefined service 'ghost'",
        "named volume 'elsewhere'",
        "network 'nowhere'",
        "'plannr'",
        "missing.json5",
    ]:
        assert needle in problems


def test_router_runs_the_shipped_access_control_config_and_nodes_use_its_identities():
    doc = load(COMPOSE)
    router = doc["services"]["router"]
    assert re.fullmatch(r"eclipse/zenoh:1\.\d+\.\d+", router["image"])
    assert "/etc/zenoh/router-acl.json5" in _args(router["command"])
    users = dict(
        line.split(":", 1) for line in (ROOT / "services/common/config/users.txt").read_text().split()
    )
    for name in ("planner", "dwa", "sim"):
        svc = doc["services"][name]
        assert svc["init"] is True
        assert "tcp/router:7447" in _args(svc["command"])
        env = svc["environment"]
        assert env["AGV_NAV_USER"] == name
        default = re.fullmatch(r"\$\{\w+:-(.*)\}", env["AGV_NAV_PASSWORD"]).group(1)
        assert users[name] == default
    assert any(str(v).endswith(":/recordings") for v in doc["services"]["sim"]["volumes"])
    assert "/recordings/" in " ".join(_args(doc["services"]["sim"]["command"]))


@pytest.mark.parametrize("name", ["planner", "dwa", "sim"])
def test_node_commands_parse_with_the_cli(name):
    from services.cli import build_parser

    args = _args(load(COMPOSE)["services"][name]["command"])
    ns = build_parser().parse_args(args)
    assert ns.command == args[0] and ns.connect == ["tcp/router:7447"]
