"""``agv-nav``: one console script, one sub-command per module.

Each command lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``; heavy imports (zenoh, rerun, numba kernels) stay inside
``main`` so that ``agv-nav --help`` and light commands start fast.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys

# command -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("services.global_planner.cli", "plan a global path on a map"),
    "run": ("services.runner", "run the hybrid A*-DWA in one process and print its metrics"),
    "router": ("services.common.router", "run the embedded Zenoh router"),
    "planner": ("services.global_planner.node", "run the global-planner service"),
    "dwa": ("services.local_dwa.node", "run the local DWA service"),
    "sim": ("services.sim_service", "run the AGV simulator service"),
    "traffic": ("services.traffic.node", "run the traffic layer (lane reservations, deadlocks) for a fleet"),
    "goal": ("services.common.goal", "publish a goal for a robot"),
    "demo": ("services.demo", "start router, planner, DWA and simulator; drive one mission"),
    "fleet": ("services.fleet", "start a fleet working a stream of pick-and-drop tasks; report throughput"),
    "warm-up": ("services.warmup", "compile the numba kernels once (first run only), with progress"),
    "schema": ("messages.schema", "print the JSON Schema of every message"),
    "fuzz": ("services.fuzz", "send malformed messages to running services"),
    "ros2": ("services.ros2_gateway.node", "bridge agv-nav to ROS 2 nodes over rmw_zenoh"),
}

# agv-nav bench <name>
BENCHES: dict[str, tuple[str, str]] = {
    "planners": ("services.bench.planners", "global planners and peers on the benchmark maps"),
    "paper": ("services.bench.paper", "the paper's Tables 4 and 5, with figures"),
    "dwa": ("services.bench.dwa", "DWA control-cycle time against a plain-loop baseline"),
    "e2e": ("services.bench.e2e", "multi-process lockstep speed and real-time latency"),
    "dynamic": ("services.bench.dynamic", "the hybrid among walkers, in process and through the stack"),
    "fleet": ("services.bench.fleet", "fleets with the traffic layer: paper25 swaps, warehouse task streams"),
}


# a value that starts with "-": a number or comma-separated numbers, the first negative
# ("-1.2,-5.0", "-1,2,0.5", "-3", "-2.5e-1"); what argparse reads as a negative number
_NUM = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?"
NEGATIVE_VALUE = re.compile(rf"^-{_NUM}(?:,[-+]?{_NUM})*$")


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` that takes negative coordinates as values.

    argparse reads a token that starts with ``-`` as an option unless it looks like a negative
    number (its ``_negative_number_matcher``: ``-1`` or ``-1.5`` only), so ``--start -1.2,-5.0``
    failed with "expected one argument" and only ``--start=-1.2,-5.0`` worked; every ROS map
    has a negative origin. Here comma-separated numbers count as that number too. argparse
    keeps this only while no option of the parser itself looks like a negative number (none
    does here; ``test_cli`` checks it). Sub-parsers are made of this class as well.
    """

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE


def _load(module: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:  # a command whose module is not there yet
        if exc.name and module.startswith(exc.name):
            return None
        raise


def _add(sub, name: str, module: str, help_: str, wanted: str | None) -> None:
    """Register a sub-command; import its module only when it is the one being run."""
    p = sub.add_parser(name, help=help_, description=help_)
    if wanted is not _ALL and name != wanted:
        return
    mod = _load(module)
    if mod is None:
        p.set_defaults(_missing=module)
        return
    mod.add_arguments(p)
    p.set_defaults(_main=mod.main)


_ALL = "*"  # build_parser() without argv: import every command (tests, docs)


def _positionals(argv: list[str]) -> list[str]:
    return [a for a in argv if not a.startswith("-")]


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole command tree; with ``argv``, only the module of the command it names is imported."""
    pos = [_ALL, _ALL] if argv is None else _positionals(argv)
    wanted = pos[0] if pos else None
    parser = ArgumentParser(prog="agv-nav", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        _add(sub, name, module, help_, wanted)
    bench = sub.add_parser("bench", help="benchmarks (print figures, never assert timings)")
    bsub = bench.add_subparsers(dest="bench", metavar="BENCH")
    wanted_bench = pos[1] if wanted in ("bench", _ALL) and len(pos) > 1 else None
    for name, (module, help_) in BENCHES.items():
        _add(bsub, name, module, help_, wanted_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if getattr(args, "_missing", None):
        parser.error(f"this installation lacks the module {args._missing}")
    fn = getattr(args, "_main", None)
    if fn is None:
        parser.print_help()
        return 2
    try:
        return int(fn(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
