"""Service statistics (``agv/stats/<service>``, a queryable every service answers)."""

from __future__ import annotations

import msgspec

from .types import Count, Counters, NonNegative, StampNs, Text

__all__ = ["ServiceStats"]


class ServiceStats(msgspec.Struct, frozen=True, kw_only=True):
    """Who a service is and what it dropped: ``rejected`` counts malformed input by kind."""

    stamp_ns: StampNs
    service: Text
    pid: Count = 0
    uptime_s: NonNegative = 0.0  # [s]
    rejected: Counters = {}  # kind -> count since start (see messages.codec.KINDS)
    rejected_total: Count = 0
    zid: Text = ""
