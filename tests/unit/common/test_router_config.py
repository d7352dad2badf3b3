"""``agv-nav router`` configuration: flags, file, relative paths, clear errors (no network)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from services.common.router import add_arguments, build_router_config

CONFIG_DIR = Path(__file__).resolve().parents[3] / "services" / "common" / "config"


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def get(conf, key):
    return json.loads(conf.get_json(key))


def test_defaults():
    conf = build_router_config(parse(), env={})
    assert get(conf, "mode") == "router"
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(conf, "scouting/delay") == 0
    assert get(conf, "adminspace/permissions/read") is True


def test_shipped_acl_config_resolves_its_users_file_next_to_it():
    conf = build_router_config(parse("--config", str(CONFIG_DIR / "router-acl.json5")), env={})
    assert get(conf, "transport/auth/usrpwd/dictionary_file") == str(CONFIG_DIR / "users.txt")
    assert get(conf, "access_control/enabled") is True
    assert get(conf, "access_control/default_permission") == "deny"
    assert get(conf, "listen/endpoints") == ["tcp/0.0.0.0:7447"]  # the file's, no flag given


def test_plain_config_and_listen_override():
    conf = build_router_config(
        parse("--config", str(CONFIG_DIR / "router.json5"), "-l", "tcp/127.0.0.1:0"), env={}
    )
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert get(conf, "access_control/enabled") is False


def test_acl_policy_matches_the_documented_rules():
    conf = build_router_config(parse("--config", str(CONFIG_DIR / "router-acl.json5")), env={})
    acl = get(conf, "access_control")
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["no_cmd_vel"]["permission"] == "deny" and rules["no_cmd_vel"]["key_exprs"] == [
        "agv/*/cmd_vel"
    ]
    policies = {p["id"]: p for p in acl["policies"]}
    assert "dwa" not in policies["cmd_vel_only_from_dwa"]["subjects"]
    assert "planner" not in policies["plan_only_from_planner"]["subjects"]
    users = {line.split(":")[0] for line in (CONFIG_DIR / "users.txt").read_text().split()}
    subjects = {s["id"]: s["usernames"] for s in acl["subjects"]}
    assert {u for names in subjects.values() for u in names} == users
    # every identity but one is under each deny policy
    assert set(policies["cmd_vel_only_from_dwa"]["subjects"]) == set(subjects) - {"dwa"}
    assert set(policies["plan_only_from_planner"]["subjects"]) == set(subjects) - {"planner"}


def test_clear_errors(tmp_path):
    with pytest.raises(SystemExit, match="config file not found: .*nope.json5"):
        build_router_config(parse("--config", str(tmp_path / "nope.json5")), env={})
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 3 }")
    with pytest.raises(SystemExit, match="bad.json5: invalid zenoh config"):
        build_router_config(parse("--config", str(bad)), env={})
    cert = tmp_path / "c.pem"
    cert.write_text("x")
    with pytest.raises(SystemExit, match="go together"):
        build_router_config(parse("--tls-cert", str(cert)), env={})
    with pytest.raises(SystemExit, match="--tls-key not found"):
        build_router_config(parse("--tls-cert", str(cert), "--tls-key", str(tmp_path / "k.pem")), env={})
    with pytest.raises(SystemExit, match="--mtls needs --tls-root-ca"):
        build_router_config(parse("--mtls"), env={})
    with pytest.raises(SystemExit, match="--listen"):
        build_router_config(parse("--listen", "bogus"), env={})
