"""Parameters of the local DWA: the AGV of the paper's Table 2, the DWA of Table 3, and ours.

One frozen Struct; every default carries its unit and its source. Construct directly
(``DWAParams(v_max=0.8)``: ``__post_init__`` runs the range and cross-field checks) or
decode a TOML/JSON table with ``msgspec.convert(table, DWAParams)``.

Angles are stored in radians; the paper's Table 2 gives degrees, noted in each comment.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path
from typing import Annotated

import msgspec

from services.core.limits import ACC_V, ACC_W, V_MAX, W_MAX

__all__ = ["NAMED_WEIGHTS", "DWAParams", "ParamsError", "load_params", "paper_params"]

Pos = Annotated[float, msgspec.Meta(gt=0.0)]
NonNeg = Annotated[float, msgspec.Meta(ge=0.0)]
Weight = Annotated[float, msgspec.Meta(ge=0.0, le=1000.0)]


class ParamsError(ValueError):
    """A parameter is out of range or inconsistent with another one."""


# critic name -> the DWAParams field that holds its weight: eq. 8's symbols (Table 3) and our two
# terms keep their named fields, so parameter files stay as they are; a critic not listed here
# takes its weight from ``DWAParams.weights`` (critic name -> weight) or its registry default
NAMED_WEIGHTS: dict[str, str] = {
    "heading": "alpha",
    "clearance": "beta",
    "velocity": "gamma",
    "progress": "progress_weight",
    "path": "path_weight",
}


class DWAParams(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Limits, sampling, evaluation weights, sub-target rules and recovery of the DWA."""

    # -- AGV limits (paper Table 2) -------------------------------------------------------------
    v_max: Pos = V_MAX  # [m/s] Table 2, max linear velocity (services.core.limits)
    v_min: Annotated[float, msgspec.Meta(le=0.0)] = 0.0  # [m/s] Table 2 gives none: no reverse by default
    w_max: Pos = W_MAX  # [rad/s] Table 2: 20 deg/s
    acc_v: Pos = ACC_V  # [m/s^2] Table 2 linear acceleration (v_a, eq. 6)
    dec_v: Pos = ACC_V  # [m/s^2] deceleration v_b (eqs. 6-7); Table 2 gives one value for both
    acc_w: Pos = ACC_W  # [rad/s^2] Table 2: 50 deg/s^2 (w_a, eq. 6)
    dec_w: Pos = ACC_W  # [rad/s^2] w_b (eqs. 6-7), same value as acc_w
    v_res: Pos = 0.01  # [m/s] Table 2 linear velocity resolution
    w_res: Pos = math.radians(1.0)  # [rad/s] Table 2: 1 deg/s
    # holonomic option of eq. 4: sample a lateral velocity v_y too (0 = differential drive)
    vy_max: NonNeg = 0.0  # [m/s] ours; 0 keeps eq. 4 with v_y = 0

    # -- DWA (paper Table 3) --------------------------------------------------------------------
    alpha: Weight = 0.05  # [-] Table 3 heading weight (eq. 8)
    beta: Weight = 0.2  # [-] Table 3 obstacle-distance weight (eq. 8)
    gamma: Weight = 0.1  # [-] Table 3 velocity weight (eq. 8)
    sigma: Pos = 3.0  # [-] Table 3 smoothing coefficient (eq. 8)
    dt: Pos = 0.1  # [s] Table 3 sampling time: control period and rollout step
    goal_tolerance: Pos = 0.5  # [m] Table 3 distance threshold (sub-target switch and goal)

    # -- choices the paper leaves open (ours; see docs/dwa.md) ----------------------------------
    horizon: Pos = 3.0  # [s] rollout length; >= v_max / (2 dec_v) = 2.5 s so it sees the braking distance
    # True: a rollout that collides anywhere within the horizon is never chosen (stricter than
    # eq. 7, and it makes the AGV crawl toward every wall it will turn away from); False: eq. 7,
    # the classic admissible set: the AGV can still stop before the first collision on the rollout
    strict_horizon: bool = False
    safety_margin: NonNeg = 0.05  # [m] added to the footprint radius for the collision test
    clearance_cap: Pos = 0.1  # [m] free margin above this scores as this (= path_clearance)
    # extra evaluation terms beyond eq. 8 (0 disables; paper_params() sets them to 0)
    progress_weight: Weight = 0.1  # [-] reward for the path length a rollout eats (critics.progress_term)
    path_weight: Weight = 0.05  # [-] reward for ending near the current path segment
    path_cap: Pos = 1.0  # [m] rollouts ending farther than this from the path score 0 on the path term
    # [-] critic name -> weight for critics without a named field above (critics.CRITICS; 0 disables)
    weights: Annotated[dict[str, Weight], msgspec.Meta(max_length=64)] = {}

    # -- hybrid sub-targets (Fig. 9) and speed profile ------------------------------------------
    # [m] extra clearance (beyond footprint + margin) the followed path must keep; where the
    # planner's path comes closer it is pushed off the obstacles (repair.py); 0 disables
    path_clearance: NonNeg = 0.1
    # [m] within this path distance of the sub-target the heading aim slides on along the next
    # segment (critics.Context); 0 = always aim at the sub-target itself (the paper)
    lookahead: NonNeg = 1.5
    pass_switch: bool = True  # also switch when the sub-target is passed along the path direction
    corner_tolerance: Pos = 0.5  # [m] allowed overshoot of a turn: sets the approach speed of a corner
    turn_speed_min: Pos = 0.1  # [m/s] never plan a corner slower than this
    profile_decel: Pos = 0.15  # [m/s^2] deceleration planned ahead of corners and goal (< dec_v)
    stop_speed: Pos = 0.03  # [m/s] goal "reached" needs |v| below this (and within goal_tolerance)

    # -- no-progress detection and recovery (ours) ----------------------------------------------
    progress_distance: Pos = 0.5  # [m] the remaining path must shrink by this ...
    progress_time: Pos = 12.0  # [s] ... within this time, or the robot is stuck (> 9.4 s of a U-turn)
    blocked_cycles: Annotated[int, msgspec.Meta(ge=1)] = 5  # stopped with no admissible command this long
    recovery_heading: Pos = math.radians(15.0)  # [rad] rotate in place until facing the escape within this
    escape_distance: Pos = 0.6  # [m] straight escape driven by the recovery manoeuvre
    escape_speed: Pos = 0.15  # [m/s] creep speed of that escape
    recovery_time: Pos = 20.0  # [s] give up one recovery manoeuvre after this and ask again for a plan
    replan_period: Pos = 1.0  # [s] at most one path-blocked replan request per period (Nav2: 1 Hz)
    sensed_spacing: Pos = 0.05  # [m] sensed points closer than this are merged in the obstacle memory
    sensed_range: Pos = 8.0  # [m] sensed points farther than this from the robot are ignored
    # issue 11, a world that moves (docs/dwa.md, "Clearing and tracking"): off by default, on for
    # worlds with moving obstacles (agv-nav run/demo turn it on then; agv-nav dwa --moving-world).
    # In static worlds it still costs reached missions (paper suite: 297/303 with it, 303/303
    # without), so it waits for its suite (issue 11) before it becomes the default
    moving_world: bool = False  # clear and expire sensed points, track movers (needs the beams)
    sensed_decay: Pos = 5.0  # [s] a sensed point no beam hit again for this long is forgotten
    track_movers: bool = True  # with moving_world: cluster and track the new sensed points
    # with moving_world: a sensed cell goes to the planner (and counts as blocking the path) once
    # it stayed blocked this long; the rollouts avoid its points at once. A walker coming into
    # view is a tentative, then unclassified track for its first few cycles: without the wait
    # its points reached the planner's map as a wall, and every new walker cost a detour
    report_delay: NonNeg = 1.0  # [s]
    # a replan that finds no way while what blocks it was sensed (it may move on): stand and ask
    # again every no_path_wait seconds, at most no_path_retries times, then fail
    no_path_wait: Pos = 2.0  # [s]
    no_path_retries: Annotated[int, msgspec.Meta(ge=0, le=1000)] = 15  # [-] 30 s in all

    def __post_init__(self) -> None:
        _check_ranges(self)
        for name in self.weights:
            if name in NAMED_WEIGHTS:
                field = NAMED_WEIGHTS[name]
                raise ParamsError(f"DWAParams.weights[{name!r}]: that critic's weight is the field {field}")
        if self.v_min < -self.v_max:
            raise ParamsError(f"DWAParams.v_min ({self.v_min}) must be >= -v_max ({-self.v_max})")
        if self.acc_v * self.dt < self.v_res - 1e-12:
            raise ParamsError(
                f"DWAParams.v_res ({self.v_res} m/s) exceeds the window half-width acc_v*dt "
                f"({self.acc_v * self.dt:g} m/s): the window would hold one speed"
            )
        if self.acc_w * self.dt < self.w_res - 1e-12:
            raise ParamsError(
                f"DWAParams.w_res ({self.w_res} rad/s) exceeds the window half-width acc_w*dt "
                f"({self.acc_w * self.dt:g} rad/s)"
            )
        if self.horizon < self.dt:
            raise ParamsError(f"DWAParams.horizon ({self.horizon} s) is shorter than dt ({self.dt} s)")
        t_brake = self.v_max / (2.0 * self.dec_v)
        if self.horizon < t_brake - 1e-9:
            raise ParamsError(
                f"DWAParams.horizon ({self.horizon} s) must be >= v_max / (2 dec_v) = {t_brake:g} s "
                "so that a collision-free rollout covers the braking distance (eq. 7)"
            )
        if self.profile_decel > self.dec_v:
            raise ParamsError(
                f"DWAParams.profile_decel ({self.profile_decel}) must not exceed dec_v ({self.dec_v})"
            )
        if self.turn_speed_min > self.v_max:
            raise ParamsError("DWAParams.turn_speed_min must not exceed v_max")

    def weight_table(self) -> dict[str, float]:
        """Critic name -> weight as set here: the named fields, then the ``weights`` table."""
        return {name: float(getattr(self, f)) for name, f in NAMED_WEIGHTS.items()} | dict(self.weights)

    @property
    def steps(self) -> int:
        """Number of rollout steps of ``dt`` in the horizon."""
        return max(1, int(round(self.horizon / self.dt)))


def _check_ranges(p: DWAParams) -> None:
    """Run the ``msgspec.Meta`` checks on a directly constructed Struct (msgspec only checks on decode)."""
    try:
        msgspec.convert(msgspec.to_builtins(p), type=_Unchecked)
    except msgspec.ValidationError as exc:
        raise ParamsError(f"DWAParams: {exc}") from exc


def paper_params(**overrides: object) -> DWAParams:
    """The paper-only configuration: eq. 8's three terms with Table 2/3 values, no extra terms.

    Sub-target switching stays the paper's (within the distance threshold only), the heading
    aims at the sub-target itself, the followed path is the planner's (no clearance repair)
    and the corner speed profile is off (corners planned at v_max); recovery remains available.
    """
    base: dict[str, object] = dict(progress_weight=0.0, path_weight=0.0, pass_switch=False, lookahead=0.0,
                                   path_clearance=0.0,
                                   corner_tolerance=1e6, turn_speed_min=1.0)
    base.update(overrides)
    return DWAParams(**base)  # type: ignore[arg-type]


def load_params(path: str | Path) -> DWAParams:
    """``DWAParams`` from a TOML or JSON file (a flat table; a ``[dwa]`` table in TOML also works).

    Raises ``ParamsError`` naming the file and the offending field; unknown keys are errors.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParamsError(f"{path}: cannot read DWA parameters: {exc.strerror or exc}") from exc
    kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
    try:
        if kind == "JSON":
            table = json.loads(text)
        else:
            table = tomllib.loads(text)
            table = table.get("dwa", table) if isinstance(table.get("dwa"), dict) else table
    except (ValueError, tomllib.TOMLDecodeError) as exc:
        raise ParamsError(f"{path}: not valid {kind}: {exc}") from exc
    if not isinstance(table, dict):
        raise ParamsError(f"{path}: DWA parameters must be a table of name = value")
    try:
        return msgspec.convert(table, DWAParams)
    except (msgspec.ValidationError, ParamsError) as exc:
        raise ParamsError(f"{path}: {exc}") from exc


# A field-for-field copy of DWAParams without __post_init__, used only to run the Meta checks.
_Unchecked = msgspec.defstruct(
    "_Unchecked",
    [(f.name, f.type, f.default) for f in msgspec.structs.fields(DWAParams)],
    kw_only=True,
)
