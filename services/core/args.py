"""Command-line argument types shared by every layer's command line (points in metres)."""

from __future__ import annotations

import argparse
import math

__all__ = ["xy_arg"]


def xy_arg(text: str) -> tuple[float, float]:
    """argparse type for a point ``X,Y`` in metres (finite numbers)."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres (e.g. 1.5,1.5), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected finite X,Y, got {text!r}")
    return x, y
