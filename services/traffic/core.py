"""The traffic layer's decisions: cell reservations along routes, waiting, deadlocks, giving way.

Pure (no transport). ``TrafficCore.update`` takes every robot's odometry of one step and the
plan each step runs under, and returns one ``Grant`` per robot. The rules (docs/fleet.md):

1. **Only lanes are reserved.** Controlled cells (``services.core.lanes``: one-robot-wide
   lanes, the junctions and mouths next to them) are reserved; open space is left to each DWA's
   local avoidance of the other robots.
2. **Reservations run ahead along the route, first come first served.** A robot holds the
   controlled cells under its footprint, plus the cells of its route up to ``horizon`` metres
   ahead, as far as no other robot holds them; cells behind it are given back, and so is every
   held cell beyond the first controlled cell ahead it does not hold (a replanned route keeps
   no cell it reaches only later). Robots are
   served longest waiting first, then in id order, so two robots that reach a free cell in one
   step get it by id. A robot that has waited ``claim_time`` at its stop line *claims* the
   stretch it waits for (to the stretch's next place to stop): no robot that came later is
   granted a cell of it, so robots that need less of a junction do not get in first again and
   again.
3. **Nobody stops in a lane.** A stretch of lane cells is granted whole, together with every
   cell the footprint touches until it has left the stretch (the junction, mouth or open space
   at its end), or not at all; a lane's mouth onto open space is no place to stop either. A
   robot therefore waits only where another can get by or is not on its way: two robots never
   meet head-on inside a one-cell aisle, and nobody waiting at a lane's end closes it. One
   robot fills a lane's width and a small junction of several cells
   (``services.core.junctions``): a cell of either is taken with the rest of it.
4. **Deadlocks are found and broken.** A robot waits for another when its next cell is held by
   it, or when it stopped with a standing robot on its route within ``_BLOCK_REACH``. A cycle
   of waiting robots that lasts ``deadlock_time`` is broken by one of them: one in open space
   before one in a lane, then the lowest priority (the largest id) first. It
   *detours* (replans keeping out of the route of the robot waiting for it, and of the cells
   held or claimed by every robot whose waits lead to it, when such a way exists and is not
   much longer), or it drives into a *bay* (the nearest free cell off that
   route, and off every other robot's route where there is one, its neighbours too) and waits
   there until the other's route no longer runs through a cell the two routes shared near the
   bay (within 2.5 m); then it plans on to its goal, behind the other where both go the same
   way. The same cycle gets another directive, for the next robot in it, after ``retry_time``.
5. **Standing robots are driven around.** A robot that waits for ``standing_time`` on one that
   stands still and waits for nothing (failed, dead) is told to detour around it.
6. **Idle robots make way.** A robot without a mission (parked at its goal, done) that another
   waits on for ``standing_time`` is told to *move* to the nearest bay off the waiting robot's
   route (a ``move`` directive, which whoever gives that robot its missions carries out: a
   mission of its own); once the other robot, and every other robot's route, has left the cells
   around the place it stood, it is told to move back there. Where no bay is found, the waiting
   robot detours (rule 5).

Every decision is a function of the step's odometry and plans, so a fleet run is the same in
process and through Zenoh.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import msgspec
import numpy as np
from scipy import ndimage

from messages.motion import Odometry
from messages.navigation import Path
from messages.traffic import Grant, move_mission_id
from services.core.grid import inflate
from services.core.junctions import junction_groups, lane_sections, traffic_cells
from services.core.lanes import ROUTE_MARGIN, RouteTrack, cell_ids, footprint_cells

__all__ = ["TrafficParams", "TrafficCore", "TrafficCounters"]

# [m] a robot in a bay goes on once the other's route has left the shared cells this near it
_BAY_NEAR = 2.5
# detours around one standing robot, for one goal: where a third would lead back to it (no way
# around it after all), the robot waits for it to move on
_DETOURS = 2
# [m] a robot stopped with a standing robot's cell this far ahead on its route waits for it
_BLOCK_REACH = 1.5
# [m] a robot this close to its route's end stands there: it holds its footprint only (the
# DWA stops within its goal tolerance, short of the end)
_AT_END = 0.3
# times an idle robot is asked to move out of one robot's way for one goal of that robot: after
# that (nobody carried the moves out, say) the waiting robot detours around it (rule 5)
_MOVES = 2


class TrafficParams(msgspec.Struct, frozen=True, kw_only=True):
    """The traffic layer's settings."""

    horizon: float = 5.0  # [m] of route reserved ahead of a robot (>= its braking distance + a cell)
    margin: float = ROUTE_MARGIN  # [m] added to the robot radius for a route's cells (as the DWA)
    deadlock_time: float = 1.0  # [s] a cycle of waiting robots lasts this long before it is broken
    retry_time: float = 6.0  # [s] before the same cycle gets a directive for its next robot
    standing_time: float = 3.0  # [s] waiting on a robot that stands still before driving around it
    wait_distance: float = 1.0  # [m] a robot this close to its stop line ...
    still_speed: float = 0.05  # [m/s] ... and this slow is waiting
    yield_timeout: float = 90.0  # [s] longest wait in a bay (and before an idle robot moves back)
    move_start: float = 3.0  # [s] a move directive whose mission has not begun by then is dropped
    detour_factor: float = 1.5  # a detour is taken when not longer than this x the bay's way + detour_slack
    detour_slack: float = 6.0  # [m]
    # [s] a robot stopped waiting this long claims the lane stretch it waits for, to its next
    # place to stop: no robot that came later is granted a cell of it (robots that needed less
    # of a junction got in first, again and again)
    claim_time: float = 10.0


@dataclass
class TrafficCounters:
    """What the traffic layer did, over its life."""

    deadlocks: int = 0  # cycles of waiting robots that lasted deadlock_time
    resolved: int = 0  # directives given to break one
    detours: int = 0
    bays: int = 0
    standing: int = 0  # detours around a robot that stood still
    moves: int = 0  # idle robots sent out of another's way (rule 6)
    returns: int = 0  # ... and back to where they stood
    waits: int = 0  # times a robot began to wait for another


@dataclass
class _Robot:
    rid: str
    radius: float
    odom: Odometry | None = None
    plans: list[Path] = field(default_factory=list)
    track: RouteTrack | None = None  # the route of the plan in force, and the progress along it
    route_key: tuple = ()
    goal_cell: int = -1
    held: set[int] = field(default_factory=set)
    under: set[int] = field(default_factory=set)  # every cell under its footprint (this step)
    footprint: set[int] = field(default_factory=set)  # ... the controlled ones of them
    waiting_for: str = ""
    wait_s: float = math.inf  # [m] to the cell it may not enter
    wait_since: float | None = None
    still_since: float | None = None
    # the directive to give way
    yield_seq: int = 0
    yield_kind: str = ""
    yield_avoid: list[tuple[int, int]] = field(default_factory=list)
    yield_via: list[tuple[float, float]] = field(default_factory=list)
    yield_to: str = ""
    yield_since: float = 0.0
    bay: int = -1  # the bay it was sent to, until the other robot has passed it
    conflict: set = field(default_factory=set)  # the cells its route shared with the other's
    detoured: dict = field(default_factory=dict)  # (goal cell, robot) -> detours around that robot
    idle: bool = True  # no mission (its odometry runs under no plan)
    mission: str = ""  # the mission id of the plan in force
    moved: _Move | None = None  # it was moved out of another's way (rule 6) and may go back
    move_tries: dict = field(default_factory=dict)  # (robot, its goal cell) -> moves asked for it


@dataclass
class _Move:
    """An idle robot moved out of another's way (rule 6)."""

    to: str  # the robot it makes way for
    home: tuple[float, float]  # [m] where it stood
    cells: set[int]  # the cells around where it stood: the other has left them, it goes back
    seq: int  # the directive's yield_seq (its mission id: move_mission_id(seq))
    since: float  # [s]
    started: bool = False  # its mission has begun


class TrafficCore:
    """Reservations and directives for a fleet on one static map; see the module docstring."""

    def __init__(self, grid: Any, robot_radius: float, params: TrafficParams | None = None) -> None:
        self.p = params or TrafficParams()
        self.radius = float(robot_radius)
        self.robots: dict[str, _Robot] = {}
        self.counters = TrafficCounters()
        self._cycles: dict[frozenset, dict] = {}  # live cycles: since, attempts, last directive time
        self._claims: dict[int, str] = {}  # cell -> the robot that claims it, this step (rule 2)
        self._wait: dict[str, str] = {}  # robot -> the robot it waits for, this step (rule 4)
        self.set_map(grid)

    # -- inputs -------------------------------------------------------------------------------
    def set_map(self, grid: Any) -> None:
        """The static map: lanes, controlled cells and where a robot fits."""
        self.grid = grid
        self.lane, self.controlled = traffic_cells(grid, self.radius)
        self._lane_f = self.lane.ravel()
        self._ctl_f = self.controlled.ravel()
        free = ~inflate(grid.blocked, self.radius, grid.resolution)
        self._free_f = free.ravel()
        # a lane's mouth onto open space: a controlled cell next to free cells nobody reserves.
        # A robot stopped on it would close the lane to the robot coming out (rule 3)
        near_open = ndimage.binary_dilation(free & ~self.controlled, structure=np.ones((3, 3), dtype=bool))
        self._mouth_f = (self.controlled & ~self.lane & near_open).ravel()
        self._nostop_f = self._lane_f | self._mouth_f  # no place to stop on these
        # the cells one robot fills with any of them, taken together: the lane cells across a
        # passage wider than one cell, the cells of a small junction of several
        self._across = lane_sections(grid, self.radius)
        for c, more in junction_groups(grid, self.radius).items():
            self._across[c] = tuple(sorted({*self._across.get(c, ()), *more}))
        # a place to stop needs a sample of the route (route_cells: every min(0.1, res / 4) m)
        # between the footprint leaving the lane and touching the next cell; without one the
        # disc only jumped from one cell's centre line to the next (centre_in_lanes, in a lane
        # two cells wide), inside the lane
        self._stop_gap = 1.5 * min(0.1, 0.25 * grid.resolution)
        for r in self.robots.values():
            r.track, r.route_key, r.held = None, (), set()

    def on_plan(self, path: Path) -> None:
        r = self._robot(path.robot_id, 0.0)
        if any(p.seq == path.seq and p.stamp_ns == path.stamp_ns for p in r.plans):
            return
        r.plans.append(path)
        r.plans.sort(key=lambda p: p.seq)
        del r.plans[:-6]

    def has_plan(self, odom: Odometry) -> bool:
        """Does the core hold the plan ``odom``'s step runs under (needed before ``update``)?"""
        if odom.plan_seq == 0:
            return True
        r = self.robots.get(odom.robot_id)
        return r is not None and any(p.seq >= odom.plan_seq for p in r.plans)

    def _robot(self, rid: str, radius: float) -> _Robot:
        r = self.robots.get(rid)
        if r is None:
            r = self.robots[rid] = _Robot(rid, radius or self.radius)
        elif radius:
            r.radius = radius
        return r

    # -- one step -----------------------------------------------------------------------------
    def update(self, odoms: list[Odometry], t: float) -> list[Grant]:
        """Every robot's grant after the odometry ``odoms`` of one step at time ``t`` [s]."""
        W = self.grid.width
        live: list[_Robot] = []
        for o in sorted(odoms, key=lambda o: o.robot_id):
            r = self._robot(o.robot_id, o.radius)
            r.odom = o
            r.idle = o.plan_seq == 0
            self._follow(r)
            ids = cell_ids(footprint_cells(self.grid, o.x, o.y, r.radius), W)
            # the cells it stands on, with the rest of a lane's width or small junction it fills
            r.under = self._with_across(set(ids.tolist()))
            r.footprint = {c for c in r.under if self._ctl_f[c]}
            moving = abs(o.v) > self.p.still_speed or abs(o.w) > 2 * self.p.still_speed
            r.still_since = None if moving else (r.still_since if r.still_since is not None else t)
            live.append(r)
        for r in live:
            self._release(r)
        self._end_yields(live, t)
        self._end_moves(live, t)
        holder: dict[int, str] = {}
        for r in live:
            for c in r.footprint:
                holder.setdefault(c, r.rid)
        for r in live:
            for c in r.held:
                holder.setdefault(c, r.rid)
        # every cell under a robot that stands, controlled or not (open space too)
        standing: dict[int, str] = {}
        for r in live:
            if r.still_since is not None:
                for c in r.under:
                    standing.setdefault(c, r.rid)

        # robots backing into a bay first: the robot they make way for must not close it; then
        # the robots stopped waiting, the longest first (rule 2: first come, first served)
        def turn(r: _Robot) -> tuple:
            return (r.bay < 0, math.inf if r.wait_since is None else r.wait_since, r.rid)

        claims: dict[int, str] = {}
        for r in sorted(live, key=turn):
            self._extend(r, holder, t, standing, claims)
        self._claims = claims
        self._deadlocks(live, t)
        return [self._grant(r) for r in live]

    def _follow(self, r: _Robot) -> None:
        """The route of the plan this step runs under, and the robot's progress along it."""
        o = r.odom
        plan = None
        if o.plan_seq > 0:
            under = [p for p in r.plans if p.seq <= o.plan_seq]
            plan = under[-1] if under else None
        r.mission = plan.mission_id if plan is not None else ""
        if plan is None or len(plan.waypoints) < 2:
            r.track, r.route_key = None, ()
            return
        key = (plan.stamp_ns, plan.seq)
        if key != r.route_key:
            r.track = RouteTrack(self.grid, plan.waypoints_array(), r.radius + self.p.margin, self.controlled)
            r.route_key = key
            r.goal_cell = self._cell_at(*plan.waypoints[-1])
        r.track.progress(o.x, o.y)

    def _ahead(self, r: _Robot) -> np.ndarray:
        """Indices of the route cells still ahead of (or under) the robot."""
        return np.zeros(0, dtype=np.int64) if r.track is None else r.track.ahead()

    def _ahead_ids(self, r: _Robot) -> set[int]:
        """The cells (ids) of the route still ahead of (or under) the robot."""
        return set() if r.track is None else set(r.track.ids[r.track.ahead()].tolist())

    def _with_across(self, cells: set[int]) -> set[int]:
        """``cells`` and the cells one robot fills with them: the rest of a lane's width, of a
        small junction (``services.core.junctions``)."""
        out = set(cells)
        for c in cells:
            out.update(self._across.get(c, ()))
        return out

    def _release(self, r: _Robot) -> None:
        """Keep the controlled cells under the footprint and the held cells of the route ahead
        up to the first controlled cell ahead it does not hold; the rest is given back. (A robot
        that replanned kept cells its new route reached only much later, on another aisle,
        and closed that aisle to the others meanwhile.)"""
        keep = set(r.footprint)
        if r.track is not None and r.held and r.track.length - r.track.s > _AT_END:
            idx = self._ahead(r)
            ids = r.track.ids[idx]
            held = np.isin(ids, np.fromiter(r.held, dtype=np.int64, count=len(r.held)))
            gap = self._ctl_f[ids] & ~held & (r.track.cells.s_in[idx] > r.track.s + 1e-9)
            if r.footprint:
                gap &= ~np.isin(ids, np.fromiter(r.footprint, dtype=np.int64, count=len(r.footprint)))
            k = int(np.argmax(gap)) if gap.any() else len(ids)
            keep |= self._with_across(set(ids[:k][held[:k]].tolist())) & r.held
        r.held = keep

    def _extend(
        self, r: _Robot, holder: dict[int, str], t: float, standing: dict[int, str], claims: dict[int, str]
    ) -> None:
        """Reserve ahead along the route (rules 2 and 3); note what the robot waits for. A robot
        that has waited ``claim_time`` at its stop line claims the stretch it waits for."""
        was = r.waiting_for
        r.waiting_for, r.wait_s = "", math.inf
        if r.track is None:
            r.wait_since = None
            return
        idx = self._ahead(r)
        cells, s_in = r.track.ids[idx], r.track.cells.s_in[idx]
        tentative: list[int] = []
        first = 0.0  # [m] where the first cell of the tentative stretch is entered: the stop line
        last = len(cells) - 1
        s_out = r.track.cells.s_out[idx]
        pos = r.track.s
        behind = 0.3 * self.grid.resolution
        need = -math.inf  # [m] the footprint leaves the lane stretch being granted only here
        for n, (c, si) in enumerate(zip(cells.tolist(), s_in.tolist(), strict=True)):
            if not tentative and si > pos + self.p.horizon:
                break  # the horizon, at a place where the robot may stop
            if si <= pos + 1e-9 and s_out[n] <= pos + behind and c not in r.footprint:
                continue  # touched only where the robot is now: behind it, not on its way
            if self._ctl_f[c] and c not in r.held:
                take = self._take(r, c)
                other = next(
                    (o for k in take if (o := holder.get(k, claims.get(k))) is not None and o != r.rid), None
                )
                if other is not None:
                    r.waiting_for, r.wait_s = other, (first if tentative else si) - pos
                    if r.wait_since is not None and t - r.wait_since >= self.p.claim_time - 1e-9:
                        # the whole stretch, to its next place to stop: a 5 m claim of a 55 m
                        # stretch let robots enter it far beyond, one after the other, for a
                        # minute and more (warehouse, 20 robots, row 10)
                        for k in tentative + self._rest_of_stretch(r, cells, s_in, s_out, n, need):
                            claims.setdefault(k, r.rid)
                    break
                if not tentative:
                    first = si
                tentative.extend(take)
            need = self._need(c, float(s_out[n]), need)
            if self._stop_after(n, last, s_in, need):
                for k in tentative:
                    r.held.add(k)
                    holder[k] = r.rid
                tentative = []
        o = r.odom
        if not r.waiting_for and abs(o.v) <= self.p.still_speed:
            # stopped in front of a robot that stands on the way, in open space too: local
            # avoidance found no way past it, so it is waited for (a cycle through it is a deadlock)
            near = np.flatnonzero((s_in >= pos - 1e-9) & (s_in <= pos + _BLOCK_REACH))
            for n in near.tolist():
                other = standing.get(int(cells[n]))
                if other is not None and other != r.rid:
                    r.waiting_for, r.wait_s = other, 0.0
                    break
        if r.waiting_for and r.waiting_for != was:
            self.counters.waits += 1
        waiting = bool(r.waiting_for) and r.wait_s < self.p.wait_distance and abs(o.v) <= self.p.still_speed
        if not waiting:
            r.wait_since = None
        elif r.wait_since is None:
            r.wait_since = t

    def _rest_of_stretch(
        self,
        r: _Robot,
        cells: np.ndarray,
        s_in: np.ndarray,
        s_out: np.ndarray,
        n: int,
        need: float,
    ) -> list[int]:
        """The controlled cells of the stretch from route index ``n`` on, to the next place to
        stop (as ``_extend`` finds it), with the cells one robot fills with them."""
        out: list[int] = []
        last = len(cells) - 1
        for m in range(n, last + 1):
            c = int(cells[m])
            if self._ctl_f[c] and c not in r.held:
                out.extend(self._take(r, c))
            need = self._need(c, float(s_out[m]), need)
            if self._stop_after(m, last, s_in, need):
                break
        return out

    def _take(self, r: _Robot, c: int) -> list[int]:
        """Controlled cell ``c``, not ``r``'s yet, with the others of its passage's width or its
        small junction that are not ``r``'s: a cell comes with them."""
        return [c, *(m for m in self._across.get(c, ()) if m not in r.held)]

    def _need(self, c: int, s_out: float, need: float) -> float:
        """[m] where the footprint has left the stretch being granted, with route cell ``c``
        (left at ``s_out``) in it: no stop on a lane cell or a lane's mouth."""
        return max(need, s_out) if self._nostop_f[c] else need

    def _stop_after(self, n: int, last: int, s_in: np.ndarray, need: float) -> bool:
        """A place to stop after route index ``n``: every cell touched until the footprint has
        left the lane is in (the route's end, or the next cell entered only beyond ``need``)."""
        return n == last or float(s_in[n + 1]) > need + self._stop_gap

    def _route_ahead(self, r: _Robot) -> set[int]:
        """Every cell (controlled or not) of ``r``'s route still ahead, and its footprint."""
        return r.footprint | self._with_across(self._ahead_ids(r))

    # -- giving way ---------------------------------------------------------------------------
    def _end_yields(self, live: list[_Robot], t: float) -> None:
        """A robot in a bay goes on once the other has passed it (or has no route, or after
        ``yield_timeout``): the other's route no longer runs through a cell the two routes
        shared near the bay (every shared cell, where none is near). Going the same way, it
        follows the other by the reservations (it waited for the other to leave a whole aisle)."""
        for r in live:
            if r.bay < 0:
                continue
            other = self.robots.get(r.yield_to)
            done = other is None or other.track is None or t - r.yield_since > self.p.yield_timeout
            if not done:
                near = self._near(r.conflict, r.bay, _BAY_NEAR) or r.conflict
                done = not (near & (self._route_ahead(other) | other.under))
            if done:
                r.yield_to, r.bay, r.yield_via = "", -1, []

    def _near(self, cells: set[int], c: int, reach: float) -> set[int]:
        """The cells of ``cells`` whose centres lie within ``reach`` [m] of cell ``c``'s."""
        W, res = self.grid.width, self.grid.resolution
        ci, cj = c % W, c // W
        lim = (reach / res) ** 2
        return {k for k in cells if (k % W - ci) ** 2 + (k // W - cj) ** 2 <= lim}

    def _end_moves(self, live: list[_Robot], t: float) -> None:
        """Rule 6's second half: a robot moved out of another's way goes back to where it stood
        once that robot's route, and every other robot's, has left the cells around that place
        (or after ``yield_timeout``). A move whose mission never began (nobody carried it out), or a robot
        given another mission meanwhile, is forgotten."""
        for r in live:
            mv = r.moved
            if mv is None:
                continue
            if r.mission == move_mission_id(mv.seq):
                mv.started = True
            elif not r.idle:
                r.moved = None  # another mission (a client's, the task stream's): no way back
                continue
            if not mv.started:
                if t - mv.since > self.p.move_start:
                    r.moved = None
                continue
            if not r.idle:
                continue  # on its way to the bay
            # the robot it made way for, and every other: back in the way of the next robot, it
            # would be moved again
            routed = [q for q in live if q is not r and q.track is not None]
            other = self.robots.get(mv.to)
            if other is not None and other.track is not None and all(q is not other for q in routed):
                routed.append(other)
            done = t - mv.since > self.p.yield_timeout or not any(
                mv.cells & (self._route_ahead(q) | q.under) for q in routed
            )
            if done:
                r.moved = None
                self._direct(r, "move", [], [mv.home], "", t)
                self.counters.returns += 1

    def _make_way(self, o: _Robot, r: _Robot, live: list[_Robot], t: float) -> bool:
        """Rule 6: send idle ``o`` to the nearest bay off waiting ``r``'s route (off every
        route, where there is one), around the other robots and what they hold."""
        key = (r.rid, r.goal_cell)
        old = o.moved
        if (old is not None and not (old.started and o.idle)) or o.move_tries.get(key, 0) >= _MOVES:
            return False  # on its way already, or moved for this goal twice
        blocked: set[int] = set()
        routes: set[int] = set()
        for q in live:
            if q.rid != o.rid:
                blocked |= q.under | q.held
                routes |= self._route_ahead(q)
        blocked -= o.under | o.held
        w_route = self._route_ahead(r) | r.under
        bay, _ = self._bay(o, blocked, w_route | routes)
        if bay is None:
            bay, _ = self._bay(o, blocked, w_route)
        if bay is None:
            return False
        W = self.grid.width
        x, y = self.grid.cell_center(bay % W, bay // W)
        self._direct(o, "move", sorted(blocked), [(float(x), float(y))], r.rid, t)
        around = self._grown(o.under)
        # moved again from a bay: it goes back to where it first stood, once both have passed
        home = old.home if old is not None else (float(o.odom.x), float(o.odom.y))
        o.moved = _Move(r.rid, home, around | (old.cells if old is not None else set()), o.yield_seq, t)
        o.move_tries[key] = o.move_tries.get(key, 0) + 1
        self.counters.moves += 1
        return True

    def _deadlocks(self, live: list[_Robot], t: float) -> None:
        by_id = {r.rid: r for r in live}
        wait = {r.rid: r.waiting_for for r in live if r.wait_since is not None and r.waiting_for in by_id}
        self._wait = wait
        seen: set[frozenset] = set()
        for start in sorted(wait):
            path, node = [], start
            while node in wait and node not in path:
                path.append(node)
                node = wait[node]
            if node in path:
                cyc = path[path.index(node) :]
                key = frozenset(cyc)
                if key in seen:
                    continue
                seen.add(key)
                self._cycle(key, cyc, by_id, wait, t)
        for key in [k for k in self._cycles if k not in seen]:
            del self._cycles[key]
        # rule 5: waiting on a robot that stands still and waits for nothing
        for rid, other in sorted(wait.items()):
            r, o = by_id[rid], by_id[other]
            if other in wait or o.still_since is None or r.bay >= 0 or o.bay >= 0:
                continue
            if (
                t - r.wait_since >= self.p.standing_time - 1e-9
                and t - o.still_since >= self.p.standing_time - 1e-9
            ):
                if o.idle and self._make_way(o, r, live, t):
                    r.wait_since = t  # judged again only after another standing_time
                    continue
                # its footprint and the cells around it: a way past it at a hand's breadth would
                # reserve its cells again
                avoid = sorted(self._grown(o.under))
                key = (r.goal_cell, other)
                if r.detoured.get(key, 0) >= _DETOURS:
                    continue  # sent around it twice for this goal and back again: wait for it to go
                if self._reachable(r, set(avoid)) is not None:
                    r.detoured[key] = r.detoured.get(key, 0) + 1
                    self._direct(r, "detour", avoid, [], other, t)
                    self.counters.standing += 1
                    r.wait_since = t  # judged again only after another standing_time

    def _grown(self, cells: set[int]) -> set[int]:
        """``cells`` and their eight neighbours (ids on the map)."""
        W, n = self.grid.width, self.grid.width * self.grid.height
        offsets = tuple(a + b * W for a in (-1, 0, 1) for b in (-1, 0, 1))
        return {c + d for c in cells for d in offsets if 0 <= c + d < n}

    def _cycle(self, key: frozenset, cyc: list[str], by_id: dict, wait: dict, t: float) -> None:
        st = self._cycles.get(key)
        if st is None:
            st = self._cycles[key] = {"since": t, "attempts": 0, "last": -math.inf, "counted": False}
        if t - st["since"] < self.p.deadlock_time - 1e-9:
            return  # it may still dissolve by itself (one of them was about to move on)
        if not st["counted"]:
            st["counted"] = True
            self.counters.deadlocks += 1  # a deadlock: a cycle that lasted deadlock_time
        if t - st["last"] < self.p.retry_time - 1e-9:
            return
        # a robot in open space gives way before one in a lane (that one would back out through
        # it, past the robots waiting at its mouth); then the lowest priority (the largest id)
        order = sorted(sorted(cyc, reverse=True), key=lambda rid: self._in_lane(by_id[rid]))
        n = len(order)
        for k in range(n):
            y = by_id[order[(st["attempts"] + k) % n]]
            w = by_id[next(a for a in cyc if wait[a] == y.rid)]
            if self._give_way(y, w, by_id, t):
                st["attempts"] += k + 1
                st["last"] = t
                self.counters.resolved += 1
                return
        st["last"] = t  # nobody can give way now: try again after retry_time

    def _in_lane(self, r: _Robot) -> bool:
        """Does ``r`` stand on a lane cell?"""
        return any(self._lane_f[c] for c in r.under)

    def _give_way(self, y: _Robot, w: _Robot, by_id: dict, t: float) -> bool:
        """Direct ``y`` out of ``w``'s way: a detour or a bay, whichever is shorter."""
        if y.track is None:
            return False
        # the cells under the other robots; their routes ahead: a bay off every one where there is
        # one (a robot waiting in a lane another comes through later closes it), else off ``w``'s
        others: set[int] = set()
        routes: set[int] = set()
        for r in by_id.values():
            if r.rid != y.rid:
                others |= r.under
                routes |= self._route_ahead(r)
        w_route = self._route_ahead(w) | w.under
        mine = y.under
        goal = y.goal_cell
        # a detour through cells held or claimed by a robot that waits (in the end) for ``y``
        # would have ``y`` wait for it there: a new cycle (paper25, 4 robots, seed 16)
        up = self._upstream(y.rid)  # robots of this step's waits: all of them in ``by_id``
        taken = {c for c, rid in self._claims.items() if rid in up}.union(*(by_id[rid].held for rid in up))
        keep_out = (w_route | others | taken) - mine
        detour = self._reachable(y, keep_out, goal)
        bay, to_bay = self._bay(y, others - mine, w_route | routes) if routes else (None, math.inf)
        if bay is None:
            bay, to_bay = self._bay(y, others - mine, w_route)
        via_cost = math.inf
        if bay is not None:
            back = self._bfs(bay, set()).get(goal)  # the others move on: the static map
            via_cost = to_bay + back if back is not None else math.inf
        if detour is not None and detour <= self.p.detour_factor * via_cost + self.p.detour_slack:
            avoid = sorted(keep_out)
            self._direct(y, "detour", avoid, [], w.rid, t)
            self.counters.detours += 1
            return True
        if bay is not None and math.isfinite(via_cost):
            i, j = bay % self.grid.width, bay // self.grid.width
            x, yy = self.grid.cell_center(i, j)
            self._direct(y, "bay", sorted(others - mine), [(float(x), float(yy))], w.rid, t)
            y.bay = bay
            y.conflict = (self._route_ahead(y) & w_route) or set(mine)
            self.counters.bays += 1
            # the cells it held ahead (towards the other robot) are given back at once
            y.held = set(y.footprint)
            return True
        return False

    def _upstream(self, rid: str) -> set[str]:
        """The robots whose chain of waits (this step) leads to ``rid``."""
        up: set[str] = set()
        for start in self._wait:
            chain, node = [], start
            while node in self._wait and node not in chain and node != rid:
                chain.append(node)
                node = self._wait[node]
            if node == rid:
                up.update(chain)  # never ``rid`` itself: the walk stops before it
        return up

    def _direct(self, r: _Robot, kind: str, avoid: Any, via: list, to: str, t: float) -> None:
        W = self.grid.width
        r.yield_seq += 1
        r.yield_kind, r.yield_to, r.yield_since = kind, to, t
        r.yield_avoid = [(int(c) % W, int(c) // W) for c in avoid]
        r.yield_via = via
        if kind == "detour":
            r.yield_to = ""  # a detour needs no waiting afterwards

    def _cell_at(self, x: float, y: float) -> int:
        """The id of the cell holding the point (x, y) [m]."""
        i, j = self.grid.world_to_cell(x, y)
        return int(i) + int(j) * self.grid.width

    def _neighbours(self, c: int):
        W, H = self.grid.width, self.grid.height
        i, j = c % W, c // W
        if i > 0:
            yield c - 1
        if i < W - 1:
            yield c + 1
        if j > 0:
            yield c - W
        if j < H - 1:
            yield c + W

    def _bfs(self, start: int, blocked: set[int]) -> dict[int, float]:
        """4-connected distances [m] over cells a robot fits in, around ``blocked``."""
        res = self.grid.resolution
        dist = {start: 0.0}
        q = deque([start])
        while q:
            c = q.popleft()
            for n in self._neighbours(c):
                if n not in dist and self._free_f[n] and n not in blocked:
                    dist[n] = dist[c] + res
                    q.append(n)
        return dist

    def _reachable(self, r: _Robot, blocked: set[int], goal: int | None = None) -> float | None:
        """Length [m] of a way from ``r`` to ``goal`` (its route's end) around ``blocked``."""
        if r.track is None:
            return None
        start = self._cell_at(r.odom.x, r.odom.y)
        goal = r.goal_cell if goal is None else goal
        if goal in blocked:
            return None
        return self._bfs(start, blocked - {start}).get(goal)

    def _bay(self, y: _Robot, blocked: set[int], w_route: set[int]) -> tuple[int | None, float]:
        """The nearest cell ``y`` can reach, around ``blocked``, that is off ``w_route``."""
        start = self._cell_at(y.odom.x, y.odom.y)
        dist = self._bfs(start, blocked - {start})
        best = None
        for c, d in dist.items():
            # the robot stops within its goal tolerance of the bay's centre: the cells next to
            # the bay must be off the other's route too
            if c == start or c in w_route or self._with_across({c, *self._neighbours(c)}) & w_route:
                continue
            if best is None or (d, c) < best:
                best = (d, c)
        return (best[1], best[0]) if best is not None else (None, math.inf)

    # -- output -------------------------------------------------------------------------------
    def _grant(self, r: _Robot) -> Grant:
        W = self.grid.width
        return Grant(
            robot_id=r.rid,
            cells=[(c % W, c // W) for c in sorted(r.held)],
            waiting_for=r.waiting_for,
            yield_seq=r.yield_seq,
            yield_kind=r.yield_kind if r.yield_seq else "",
            yield_avoid=r.yield_avoid,
            yield_via=r.yield_via,
            yield_to=r.yield_to,
        )
