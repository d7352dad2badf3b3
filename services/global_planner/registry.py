"""The planner registry: every global planner by name, with its default heuristic and tolerance rule.

``GlobalPlanner``, ``agv-nav plan``, the planner service, ``agv-nav run`` and the planner
benchmark read their choices and defaults from here, so adding a planner is one entry in
``PLANNERS``: a name, a help line, the heuristic it uses when none is given, whether it takes a
key-point mode and a tolerance, and a factory that builds its search on an inflated grid.

Light on purpose (no numba): command lines import it to build their ``--help``; each factory
imports its search module only when it is called.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .keypoints import MODES as KEYPOINT_MODES

__all__ = [
    "DEFAULT_ALGORITHM",
    "DEFAULT_KEYPOINTS",
    "DEFAULT_TOLERANCE",
    "HEURISTICS",
    "HYBRID_HEURISTIC",
    "KEYPOINT_MODES",
    "PLANNERS",
    "PlannerSpec",
    "Search",
    "add_tolerance_argument",
    "algorithms",
    "default_heuristic",
    "default_tolerance",
    "get",
    "tolerance_arg",
]

# heuristic names; their order is the numbering the compiled kernels use (0: Manhattan, eq. 3)
HEURISTICS: tuple[str, ...] = ("manhattan", "euclidean", "octile")
# the heuristic of the hybrid A*-DWA (planner service, agv-nav run, the paper suite): the paper's eq. 3
HYBRID_HEURISTIC = "manhattan"
DEFAULT_ALGORITHM = "improved"
# key points at the inflated obstacles' corners: exact with tolerance 0, and faster than "cells"
# on every 512 x 512 map of docs/bench-planners.md
DEFAULT_KEYPOINTS = "corners"
# the improved A* with the Euclidean heuristic inflates H by (1 + tolerance) (weighted A*), so a
# path is at most 0.1 % longer than the shortest through the key points, for 1.2-2x fewer
# expansions on cluttered and room maps. With Manhattan or octile (inadmissible: already a
# weighted search) the default is 0: the paper's improved A* runs as written
DEFAULT_TOLERANCE = 0.001


class Search(Protocol):
    """A planner's search on one inflated grid; ``GlobalPlanner`` owns the arrays it reads."""

    def search(
        self, s: tuple[float, float], g: tuple[float, float], sij: tuple[int, int], gij: tuple[int, int],
        heuristic: str, weight: float,
    ) -> tuple[np.ndarray, int]:
        """Polyline ``(N, 2)`` [cells] from the exact start ``s`` to the exact goal ``g`` and the
        number of nodes expanded; raises ``NoPath``."""

    def update(self, changed: np.ndarray, inflated: np.ndarray) -> None:
        """Inflated cells ``(K, 2)`` that flipped (``inflated`` already holds their new state)."""


# (inflated bool grid, free uint8 grid, key-point mode) -> Search; both grids are updated in place
Factory = Callable[[np.ndarray, np.ndarray, str], Search]


@dataclass(frozen=True)
class PlannerSpec:
    """One registry entry: what ``GlobalPlanner`` and every command line need to know of a planner."""

    name: str
    help: str
    heuristic: str  # used when the caller gives none
    factory: Factory
    keypoints: bool = False  # takes a key-point mode (KEYPOINT_MODES)
    weighted: bool = False  # takes a tolerance (a weighted search bound)

    def default_tolerance(self, heuristic: str) -> float:
        """The tolerance rule: ``DEFAULT_TOLERANCE`` for a weighted planner with the Euclidean
        heuristic (admissible, so the bound means something), else 0 (the search as written)."""
        return DEFAULT_TOLERANCE if self.weighted and heuristic == "euclidean" else 0.0


class _AStar:
    """Traditional A* over cells (paper 1.2) on the planner's free grid."""

    def __init__(self, inflated: np.ndarray, free: np.ndarray, keypoints: str) -> None:
        self._free = free

    def search(self, s, g, sij, gij, heuristic, weight):  # noqa: D102 - Search
        from .astar import HEURISTICS as KINDS
        from .astar import astar_free

        cells, expanded = astar_free(self._free, sij, gij, KINDS[heuristic])
        # exact start -> its cell centre -> ... -> goal cell centre -> exact goal: each end
        # segment stays inside its own (free) cell
        return np.vstack([s, np.asarray(cells, dtype=float).reshape(-1, 2) + 0.5, g]), expanded

    def update(self, changed: np.ndarray, inflated: np.ndarray) -> None:  # noqa: D102 - reads free
        return None


class _Theta:
    """Theta* (any-angle baseline) on the planner's inflated grid."""

    def __init__(self, inflated: np.ndarray, free: np.ndarray, keypoints: str) -> None:
        self._infl = inflated

    def search(self, s, g, sij, gij, heuristic, weight):  # noqa: D102 - Search
        from .theta import theta_star  # returns cell-centre points already

        centres, expanded = theta_star(self._infl, sij, gij, heuristic)
        return np.vstack([s, np.asarray(centres, dtype=float).reshape(-1, 2), g]), expanded

    def update(self, changed: np.ndarray, inflated: np.ndarray) -> None:  # noqa: D102 - reads infl
        return None


class _Improved:
    """The improved key-point A* (paper 2.1-2.3): the key-point graph is built once per map."""

    def __init__(self, inflated: np.ndarray, free: np.ndarray, keypoints: str) -> None:
        from .improved import KeyPointGraph

        self._graph = KeyPointGraph(inflated, mode=keypoints)

    def search(self, s, g, sij, gij, heuristic, weight):  # noqa: D102 - Search
        pts, expanded = self._graph.search(s, g, heuristic, weight)  # a fresh array
        pts[0], pts[-1] = s, g
        return pts, expanded

    def update(self, changed: np.ndarray, inflated: np.ndarray) -> None:  # noqa: D102 - Search
        self._graph.update(changed, inflated)


# heuristic defaults: the paper's Manhattan (eq. 3) for the traditional A* it compares against;
# Euclidean for the any-angle searches, where it is admissible and consistent, so their paths
# never exceed the octile optimum (Manhattan does: up to 10 % over it on random512-10-0)
PLANNERS: dict[str, PlannerSpec] = {
    spec.name: spec
    for spec in (
        PlannerSpec("improved", "improved key-point A* (paper 2.1-2.3)", "euclidean", _Improved,
                    keypoints=True, weighted=True),
        PlannerSpec("astar", "traditional 8-connected A* (paper 1.2)", "manhattan", _AStar),
        PlannerSpec("theta", "Theta*, any-angle baseline", "euclidean", _Theta),
    )
}  # fmt: skip


def algorithms() -> tuple[str, ...]:
    """Every registered planner name (the ``choices`` of each ``--algorithm``/``--planner``)."""
    return tuple(PLANNERS)


def get(name: str) -> PlannerSpec:
    """The entry of ``name``; ``KeyError`` naming the known planners when there is none."""
    try:
        return PLANNERS[name]
    except KeyError:
        raise KeyError(f"unknown algorithm {name!r}; expected one of {', '.join(PLANNERS)}") from None


def default_heuristic(name: str) -> str:
    """The heuristic ``name`` uses when none is given."""
    return get(name).heuristic


def default_tolerance(name: str, heuristic: str) -> float:
    """The tolerance ``name`` uses with ``heuristic`` when none is given."""
    return get(name).default_tolerance(heuristic)


def tolerance_arg(text: str) -> float:
    """``--tolerance`` of the services and ``agv-nav run``: a finite number >= 0 (an argparse
    type, so a bad value is a usage error before anything starts)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {text!r}") from None
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def add_planner_argument(parser: argparse.ArgumentParser) -> None:
    """``--planner NAME``: the global planner of a command that starts the stack (``demo``,
    ``fleet``), any registry name, the paper's key-point A* by default."""
    parser.add_argument(
        "--planner",
        choices=algorithms(),
        default=DEFAULT_ALGORITHM,
        help="global planner (default: %(default)s)",
    )


def add_keypoints_argument(parser: argparse.ArgumentParser) -> None:
    """``--keypoints MODE``: the improved planner's key-point rule (the one definition every
    command uses: ``agv-nav plan``, ``planner``, ``run``, ``sim``, ``demo``)."""
    parser.add_argument(
        "--keypoints",
        choices=KEYPOINT_MODES,
        default=DEFAULT_KEYPOINTS,
        help="key-point rule of the improved planner (default: %(default)s)",
    )


def add_tolerance_argument(
    parser: argparse.ArgumentParser, type_: Callable[[str], float] = tolerance_arg
) -> None:
    """``--tolerance T`` of ``agv-nav plan``, ``planner`` and ``run`` (default None: the tolerance
    rule above). ``type_``: ``tolerance_arg`` makes a bad value a usage error; ``agv-nav plan``
    passes ``float`` and reports it as a ``bad_request`` result instead."""
    parser.add_argument(
        "--tolerance",
        type=type_,
        default=None,
        metavar="T",
        help="improved planner: paths at most (1 + T) times the shortest through the key points, for a "
        f"faster search (weighted A*; default {DEFAULT_TOLERANCE:g} with the euclidean heuristic, else 0; "
        "0 for the exact optimum)",
    )
