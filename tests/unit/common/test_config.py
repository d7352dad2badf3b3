from __future__ import annotations

import argparse
import json

import pytest

from services.common.config import (
    ConfigError,
    ZenohSettings,
    add_zenoh_arguments,
    build_config,
    settings_from_args,
)


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    return p.parse_args(list(argv))


def get(conf, key):
    return json.loads(conf.get_json(key))


def test_defaults_are_a_client_of_the_local_router_without_scouting():
    conf = build_config(settings_from_args(parse(), env={}))
    assert get(conf, "mode") == "client"
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "connect/timeout_ms") == 500  # one bounded attempt; open_session retries
    assert get(conf, "connect/exit_on_failure") is False
    assert get(conf, "scouting/gossip/enabled") is False  # a client only talks to its router


def test_peers_gossip_so_that_peers_of_one_router_link_up():
    args = parse("--mode", "peer", "--connect", "tcp/127.0.0.1:7447")
    conf = build_config(settings_from_args(args, env={}))
    assert get(conf, "mode") == "peer"
    assert get(conf, "scouting/gossip/enabled") is True
    assert get(conf, "scouting/multicast/enabled") is False


def test_cli_flags():
    a = parse(
        "--mode",
        "peer",
        "--connect",
        "tcp/10.0.0.2:7447",
        "-e",
        "tcp/10.0.0.3:7447",
        "--listen",
        "tcp/127.0.0.1:0",
        "--user",
        "dwa",
        "--password",
        "s3cret",
        "--prefix",
        "site",
    )
    s = settings_from_args(a, env={})
    assert s.prefix == "site" and s.mode == "peer"
    conf = build_config(s)
    assert get(conf, "mode") == "peer"
    assert get(conf, "connect/endpoints") == ["tcp/10.0.0.2:7447", "tcp/10.0.0.3:7447"]
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    assert get(conf, "transport/auth/usrpwd/user") == "dwa"
    assert get(conf, "transport/auth/usrpwd/password") == "s3cret"


def test_environment_gives_file_credentials_and_prefix(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('// a comment\n{ mode: "peer", connect: { endpoints: ["tcp/192.0.2.1:7447"] } }\n')
    env = {"ZENOH_CONFIG": str(f), "AGV_NAV_USER": "sim", "AGV_NAV_PASSWORD": "pw", "AGV_NAV_PREFIX": "f1"}
    s = settings_from_args(parse(), env=env)
    assert (s.config_file, s.user, s.password, s.prefix) == (str(f), "sim", "pw", "f1")
    conf = build_config(s)
    assert get(conf, "mode") == "peer"
    assert get(conf, "connect/endpoints") == ["tcp/192.0.2.1:7447"]
    assert get(conf, "transport/auth/usrpwd/user") == "sim"


def test_flags_override_the_file(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", connect: { endpoints: ["tcp/192.0.2.1:7447"] } }')
    conf = build_config(
        settings_from_args(
            parse("--config", str(f), "--mode", "client", "-e", "tcp/127.0.0.1:9"),
            env={"ZENOH_CONFIG": "/nonexistent"},
        )
    )
    assert get(conf, "mode") == "client"
    assert get(conf, "connect/endpoints") == ["tcp/127.0.0.1:9"]


def test_bad_input_names_its_origin(tmp_path):
    with pytest.raises(ConfigError, match="not found: .*missing.json5"):
        build_config(ZenohSettings(config_file=str(tmp_path / "missing.json5")))
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "routr" }')
    with pytest.raises(ConfigError, match="bad.json5: invalid zenoh config"):
        build_config(ZenohSettings(config_file=str(bad)))
    with pytest.raises(ConfigError, match="--connect"):
        build_config(ZenohSettings(connect=("not an endpoint",)))
    with pytest.raises(ConfigError, match="go together"):
        ZenohSettings(user="x")
    with pytest.raises(ConfigError, match="--mode"):
        ZenohSettings(mode="routr")
    with pytest.raises(ConfigError, match="TLS file not found"):
        build_config(ZenohSettings(tls_root_ca=str(tmp_path / "ca.pem")))


def test_router_mode_opens_fast():
    conf = build_config(ZenohSettings(mode="router", listen=("tcp/127.0.0.1:0",)))
    assert get(conf, "scouting/delay") == 0
    assert get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
