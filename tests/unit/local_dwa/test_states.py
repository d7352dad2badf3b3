"""Navigation states have one source (messages.navigation.NavState): the DWA derives from it."""

from __future__ import annotations

from typing import get_args

from messages.navigation import NAV_STATES, NavState
from services.local_dwa import STATES
from services.local_dwa.node import nav_state


def test_the_controller_states_are_the_wire_states_but_planning() -> None:
    assert NAV_STATES == get_args(NavState)
    assert set(STATES) == set(NAV_STATES) - {"planning"}


def test_every_controller_state_maps_to_a_wire_state() -> None:
    for s in (*STATES, "blocked"):
        assert nav_state(s) in NAV_STATES
    assert nav_state("blocked") == "recovering"  # the wire has no "blocked": recovering, reason blocked
    assert [nav_state(s) for s in NAV_STATES] == list(NAV_STATES)
