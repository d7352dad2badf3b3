"""Zenoh configuration from the command line, the environment and a JSON5 file.

Precedence, lowest first: zenoh's defaults, our defaults (client mode to
``tcp/127.0.0.1:7447``, no multicast scouting), the JSON5 file (``--config`` or
``$ZENOH_CONFIG``; when a file is given our defaults are not applied), then explicit flags
(``--mode``, ``--connect``, ``--listen``, ``--user``/``--password``, ``--tls-*``).
Credentials may also come from ``$AGV_NAV_USER`` / ``$AGV_NAV_PASSWORD``.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field
from typing import Any

from messages.keys import DEFAULT_PREFIX, PREFIX_ENV

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
CONFIG_ENV = "ZENOH_CONFIG"
USER_ENV = "AGV_NAV_USER"
PASSWORD_ENV = "AGV_NAV_PASSWORD"
MODES = ("client", "peer", "router")

__all__ = [
    "ZenohSettings",
    "add_zenoh_arguments",
    "settings_from_args",
    "build_config",
    "zenoh_config_from_args",
    "zenoh_config",
    "ConfigError",
    "DEFAULT_ENDPOINT",
]


class ConfigError(ValueError):
    """A configuration that zenoh refuses, with the file or flag that caused it."""


@dataclass(frozen=True)
class ZenohSettings:
    """Everything a node needs to open its session, resolved from flags, env and file."""

    mode: str | None = None  # None: the file's mode, else client
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    prefix: str = DEFAULT_PREFIX
    user: str | None = None
    password: str | None = None
    tls_root_ca: str | None = None  # CA that signed the router's certificate (tls/ endpoints)
    tls_cert: str | None = None  # client certificate for mutual TLS
    tls_key: str | None = None
    connect_timeout: float | None = None  # [s] give up waiting for the router; None = wait forever
    extra: dict[str, Any] = field(default_factory=dict)  # json5 key path -> value, applied last

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise ConfigError(f"--mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if (self.user is None) != (self.password is None):
            raise ConfigError("--user and --password go together (or AGV_NAV_USER and AGV_NAV_PASSWORD)")
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ConfigError("--tls-cert and --tls-key go together")


def add_zenoh_arguments(parser: argparse.ArgumentParser, *, default_mode: str | None = None) -> None:
    """Add ``--mode/--connect/--listen/--config/--prefix`` and the credential flags."""
    g = parser.add_argument_group("zenoh")
    g.add_argument(
        "--mode",
        choices=MODES,
        default=default_mode,
        help="zenoh session mode (default: the config file's, else client)",
    )
    g.add_argument(
        "--connect",
        "-e",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to connect to, repeatable (default {DEFAULT_ENDPOINT} in client mode)",
    )
    g.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, repeatable",
    )
    g.add_argument("--config", "-c", metavar="FILE", help=f"zenoh JSON5 config file (default ${CONFIG_ENV})")
    g.add_argument("--prefix", metavar="PREFIX", help=f"key-expression prefix (default ${PREFIX_ENV} or agv)")
    g.add_argument("--user", metavar="NAME", help=f"user/password authentication (or ${USER_ENV})")
    g.add_argument("--password", metavar="PASSWORD", help=f"(or ${PASSWORD_ENV})")
    g.add_argument("--tls-root-ca", metavar="PEM", help="CA certificate to trust for tls/ endpoints")
    g.add_argument("--tls-cert", metavar="PEM", help="client certificate (mutual TLS)")
    g.add_argument("--tls-key", metavar="PEM", help="client private key (mutual TLS)")
    g.add_argument(
        "--connect-timeout",
        type=float,
        metavar="SECONDS",
        help="give up when no router answers within SECONDS (default: wait forever)",
    )


def settings_from_args(args: argparse.Namespace, env: dict[str, str] | None = None) -> ZenohSettings:
    """Resolve flags and environment into ``ZenohSettings`` (flags win over env)."""
    env = os.environ if env is None else env
    g = lambda name: getattr(args, name, None)  # noqa: E731 - commands may add only some flags
    config_file = g("config") or env.get(CONFIG_ENV) or None
    return ZenohSettings(
        mode=g("mode"),
        connect=tuple(g("connect") or ()),
        listen=tuple(g("listen") or ()),
        config_file=config_file,
        prefix=g("prefix") or env.get(PREFIX_ENV) or DEFAULT_PREFIX,
        user=g("user") if g("user") is not None else env.get(USER_ENV),
        password=g("password") if g("password") is not None else env.get(PASSWORD_ENV),
        tls_root_ca=g("tls_root_ca"),
        tls_cert=g("tls_cert"),
        tls_key=g("tls_key"),
        connect_timeout=g("connect_timeout"),
    )


def _insert(conf: Any, key: str, value: Any, origin: str) -> None:
    import zenoh

    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"{origin}: zenoh rejects {key} = {json.dumps(value)}: {exc}") from exc


def build_config(s: ZenohSettings, *, attempt_timeout_ms: int | None = 500) -> Any:
    """A ``zenoh.Config`` for these settings.

    ``attempt_timeout_ms`` bounds one ``zenoh.open`` attempt; ``open_session`` retries, so a
    node waits for its router without blocking signal handling (a -1 timeout would block
    SIGTERM inside zenoh). ``None`` keeps the file's or zenoh's value.
    """
    import zenoh

    if s.config_file:
        if not os.path.isfile(s.config_file):
            raise ConfigError(f"zenoh config file not found: {s.config_file}")
        try:
            conf = zenoh.Config.from_file(s.config_file)
        except zenoh.ZError as exc:
            raise ConfigError(f"{s.config_file}: invalid zenoh config: {exc}") from exc
    else:
        conf = zenoh.Config()
        _insert(conf, "scouting/multicast/enabled", False, "default")
    file_mode = json.loads(conf.get_json("mode") or "null")
    mode = s.mode or file_mode or "client"
    _insert(conf, "mode", mode, "--mode")
    if not s.config_file:
        # peers (and routers) learn other peers from the router by gossip and connect to them
        # directly; a client only ever talks to its router
        _insert(conf, "scouting/gossip/enabled", mode != "client", "default")
    if mode == "router":
        _insert(conf, "scouting/delay", 0, "default")  # else opening a router takes 0.5 s
    connect = list(s.connect)
    if not connect and mode == "client" and not json.loads(conf.get_json("connect/endpoints") or "[]"):
        connect = [DEFAULT_ENDPOINT]
    if connect:
        _insert(conf, "connect/endpoints", connect, "--connect")
    if s.listen:
        _insert(conf, "listen/endpoints", list(s.listen), "--listen")
    if mode != "router":
        if attempt_timeout_ms is not None:
            _insert(conf, "connect/timeout_ms", attempt_timeout_ms, "default")
        _insert(conf, "connect/exit_on_failure", False, "default")
        _insert(
            conf,
            "connect/retry",
            {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2},
            "default",
        )
    if s.user is not None:
        _insert(conf, "transport/auth/usrpwd/user", s.user, "--user")
        _insert(conf, "transport/auth/usrpwd/password", s.password, "--password")
    for path, key in (
        (s.tls_root_ca, "root_ca_certificate"),
        (s.tls_cert, "connect_certificate"),
        (s.tls_key, "connect_private_key"),
    ):
        if path is not None:
            if not os.path.isfile(path):
                raise ConfigError(f"TLS file not found: {path}")
            _insert(conf, f"transport/link/tls/{key}", path, f"--tls-{key}")
    if s.tls_cert is not None:
        _insert(conf, "transport/link/tls/enable_mtls", True, "--tls-cert")
    for key, value in s.extra.items():
        _insert(conf, key, value, "extra")
    return conf


def zenoh_config_from_args(args: argparse.Namespace, **kw: Any) -> Any:
    """``build_config(settings_from_args(args))``."""
    return build_config(settings_from_args(args), **kw)


zenoh_config = zenoh_config_from_args
