"""``agv-nav router``: the embedded Zenoh router (zenoh-python in router mode).

When it is ready it prints one JSON line on stdout, ``{"zid": ..., "locators": [...]}``,
with the real listening locators, so a caller may listen on port 0 and read the port.
Zenoh's own logs stay at error level without colours (``NO_COLOR``), on stdout too.

Security (docs/deploy.md): TLS with ``--tls-cert/--tls-key`` (and ``--tls-root-ca`` +
``--mtls`` for client certificates), user/password authentication with ``--users FILE``
(one ``user:password`` per line), and an access-control list in the ``--config`` file
(see ``services/common/config/router-acl.json5``). Relative file paths inside a config file
are resolved against the file's directory.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from typing import Any

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
_PATH_KEYS = (
    "transport/auth/usrpwd/dictionary_file",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/root_ca_certificate",
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        "-l",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN}; "
        "tcp/127.0.0.1:0 picks a free port)",
    )
    parser.add_argument(
        "--config", "-c", metavar="FILE", help="zenoh JSON5 config file (default $ZENOH_CONFIG)"
    )
    parser.add_argument(
        "--connect",
        "-e",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another router to connect to, repeatable",
    )
    parser.add_argument("--tls-cert", metavar="PEM", help="router certificate for tls/ endpoints")
    parser.add_argument("--tls-key", metavar="PEM", help="router private key for tls/ endpoints")
    parser.add_argument(
        "--tls-root-ca", metavar="PEM", help="CA that signs client certificates (with --mtls)"
    )
    parser.add_argument("--mtls", action="store_true", help="require client certificates (mutual TLS)")
    parser.add_argument(
        "--users", metavar="FILE", help="user/password dictionary, one user:password per line"
    )


def _check_file(path: str, what: str) -> str:
    if not os.path.isfile(path):
        raise SystemExit(f"agv-nav router: {what} not found: {path}")
    return path


def build_router_config(args: argparse.Namespace, env: dict[str, str] | None = None) -> Any:
    """The router's ``zenoh.Config``: the file (if any), then the flags."""
    import zenoh

    from .config import CONFIG_ENV, ConfigError, _insert

    env = os.environ if env is None else env
    path = args.config or env.get(CONFIG_ENV)
    try:
        if path:
            _check_file(path, "config file")
            try:
                conf = zenoh.Config.from_file(path)
            except zenoh.ZError as exc:
                raise SystemExit(f"agv-nav router: {path}: invalid zenoh config: {exc}") from exc
            base = os.path.dirname(os.path.abspath(path))
            for key in _PATH_KEYS:  # relative paths in the file: relative to the file
                value = json.loads(conf.get_json(key) or "null")
                if isinstance(value, str) and value and not os.path.isabs(value):
                    _insert(conf, key, os.path.join(base, value), path)
        else:
            conf = zenoh.Config()
            _insert(conf, "scouting/multicast/enabled", False, "default")
            # gossip on: peers connected to this router learn about each other and link up
            # directly (without it two peers of the same router cannot reach each other)
            _insert(conf, "scouting/gossip/enabled", True, "default")
        _insert(conf, "mode", "router", "router")
        _insert(conf, "scouting/delay", 0, "default")
        listen = list(args.listen)
        file_listen = json.loads(conf.get_json("listen/endpoints") or "null") if path else None
        if not listen and not file_listen:  # zenoh's own default would listen on every interface
            listen = [DEFAULT_LISTEN]
        if listen:
            _insert(conf, "listen/endpoints", listen, "--listen")
        if args.connect:
            _insert(conf, "connect/endpoints", list(args.connect), "--connect")
        # read access to our own admin space, to print the real locators
        _insert(
            conf, "adminspace", {"enabled": True, "permissions": {"read": True, "write": False}}, "router"
        )
        if (args.tls_cert is None) != (args.tls_key is None):
            raise SystemExit("agv-nav router: --tls-cert and --tls-key go together")
        if args.tls_cert:
            _insert(
                conf,
                "transport/link/tls/listen_certificate",
                _check_file(args.tls_cert, "--tls-cert"),
                "--tls-cert",
            )
            _insert(
                conf,
                "transport/link/tls/listen_private_key",
                _check_file(args.tls_key, "--tls-key"),
                "--tls-key",
            )
        if args.tls_root_ca:
            _insert(
                conf,
                "transport/link/tls/root_ca_certificate",
                _check_file(args.tls_root_ca, "--tls-root-ca"),
                "--tls-root-ca",
            )
        if args.mtls:
            if (
                not args.tls_root_ca
                and json.loads(conf.get_json("transport/link/tls/root_ca_certificate") or "null") is None
            ):
                raise SystemExit(
                    "agv-nav router: --mtls needs --tls-root-ca (the CA of the client certificates)"
                )
            _insert(conf, "transport/link/tls/enable_mtls", True, "--mtls")
        if args.users:
            _insert(
                conf,
                "transport/auth/usrpwd/dictionary_file",
                os.path.abspath(_check_file(args.users, "--users")),
                "--users",
            )
    except ConfigError as exc:
        raise SystemExit(f"agv-nav router: {exc}") from exc
    return conf


def router_locators(session: Any) -> list[str]:
    """The locators the router really listens on (from its admin space)."""
    for reply in session.get(f"@/{session.zid()}/router", timeout=2.0):
        if reply.ok is not None:
            return list(json.loads(reply.ok.payload.to_string()).get("locators", []))
    return []


def main(args: argparse.Namespace) -> int:
    from .session import install_signal_handlers, setup_logging

    setup_logging("router", "WARNING")
    import zenoh

    stop = threading.Event()
    install_signal_handlers(stop, raise_exit=False)
    conf = build_router_config(args)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"agv-nav router: cannot start: {str(exc).split(' at ', 1)[0]}", file=sys.stderr)
        return 1
    try:
        info = {"zid": str(session.zid()), "locators": router_locators(session)}
        sys.stdout.write(json.dumps(info) + "\n")
        sys.stdout.flush()
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    return 0
