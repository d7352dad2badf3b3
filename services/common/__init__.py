"""Zenoh plumbing shared by every node: config, session lifecycle, liveliness, typed pub/sub.

The zenoh-importing parts are loaded on first use, so ``import services.common`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "add_zenoh_arguments": "config",
    "settings_from_args": "config",
    "build_config": "config",
    "zenoh_config_from_args": "config",
    "zenoh_config": "config",
    "ZenohSettings": "config",
    "ConfigError": "config",
    "DEFAULT_ENDPOINT": "config",
    "Service": "session",
    "open_session": "session",
    "install_signal_handlers": "session",
    "setup_logging": "session",
    "SessionTimeout": "session",
    "check_goal": "boundary",
    "check_point": "boundary",
    "LatestSlot": "slots",
    "Rejections": "rejections",
    "declare_health_token": "health",
    "HealthMonitor": "health",
    "alive_services": "health",
    "QoS": "pubsub",
    "RELIABLE": "pubsub",
    "LATEST": "pubsub",
    "BEST_EFFORT": "pubsub",
    "TypedPublisher": "pubsub",
    "declare_publisher": "pubsub",
    "subscribe": "pubsub",
    "subscribe_latest": "pubsub",
    "LatchedPublisher": "pubsub",
    "declare_latched_publisher": "pubsub",
    "subscribe_latched": "pubsub",
    "get_latest": "pubsub",
    "declare_service": "pubsub",
    "query": "pubsub",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'services.common' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value
