"""The lockstep policy of the physics (LockstepGate) and of the controller (StrokePairer), on their own."""
from __future__ import annotations

import numpy as np
import pytest

from flap_ros.core.lockstep import LockstepGate, StrokePairer, stroke_stamp_ns

T = 1.0 / 139.0


def stamp(n: int) -> int:
    return stroke_stamp_ns(n, T)


def test_a_stroke_waits_for_its_command_and_the_injector_horizon():
    g = LockstepGate(T, 5)
    assert g.missing(0) == ["wing_command", "horizon"]
    assert g.offer_command(stamp(0), np.ones(5)) is None
    assert g.missing(0) == ["horizon"] and not g.ready(0)
    g.offer_horizon(stamp(2) - 1)
    assert not g.ready(0)                          # the horizon must reach (n + 2) T
    g.offer_horizon(stamp(2))
    g.offer_horizon(stamp(1))                      # a horizon never goes back
    assert g.ready(0) and g.horizon_ns == stamp(2)
    u, missing = g.take(0)
    assert missing == [] and np.array_equal(u, np.ones(5)) and g.timeouts == 0
    assert LockstepGate(T, 5, wait_for_injector=False).missing(0) == ["wing_command"]


def test_a_timeout_keeps_the_last_command_or_uses_the_one_that_came_without_the_horizon():
    g = LockstepGate(T, 5, wait_for_injector=False)
    g.offer_command(stamp(0), np.full(5, 2.0))
    g.take(0)
    u, missing = g.take(1)                         # nothing came for stroke 1
    assert missing == ["wing_command"] and np.array_equal(u, np.full(5, 2.0)) and g.timeouts == 1
    h = LockstepGate(T, 5)
    h.offer_command(stamp(0), np.full(5, 3.0))
    u, missing = h.take(0)                         # the command came, the horizon did not
    assert missing == ["horizon"] and np.array_equal(u, np.full(5, 3.0)) and h.timeouts == 1
    u, missing = LockstepGate(T, 5).take(0)        # nothing at all before the first stroke: zeros
    assert np.array_equal(u, np.zeros(5))


def test_late_and_off_boundary_commands_are_refused_with_the_reason():
    g = LockstepGate(T, 5, wait_for_injector=False)
    g.offer_command(stamp(0), np.zeros(5))
    g.offer_command(stamp(3), np.ones(5))          # early commands wait for their stroke
    g.take(0)
    assert "not a stroke boundary" in g.offer_command(stamp(1) + 1, np.ones(5))
    assert "late command for stroke 0" in g.offer_command(stamp(0), np.ones(5))
    assert g.late_commands == 1
    g.take(1)
    g.take(2)
    u, missing = g.take(3)
    assert missing == [] and np.array_equal(u, np.ones(5))
    assert g.statistics() == {"strokes": 4, "timeouts": 2, "late_commands": 1, "diverged": False}
    g.stop(RuntimeError("diverged"))
    assert g.statistics()["diverged"] is True


def test_the_pairer_pairs_one_boundary_in_any_order_and_drops_the_rest():
    p = StrokePairer(T, ("haltere", "vision"))
    assert p.offer("haltere", stamp(0), "h0") is None
    assert p.offer("vision", stamp(0) + 5, "v-off") is None        # between boundaries: dropped
    assert p.offer("vision", stamp(0), "v0") == (0, stamp(0), {"haltere": "h0", "vision": "v0"})
    assert p.offer("haltere", stamp(0), "again") is None and p.pending["haltere"] == {}   # already paired
    assert p.offer("vision", stamp(2), "v2") is None               # out of order: stroke 2 first
    assert p.offer("haltere", stamp(1), "h1") is None
    assert p.offer("haltere", stamp(2), "h2") == (2, stamp(2), {"haltere": "h2", "vision": "v2"})
    assert p.pending == {"haltere": {}, "vision": {}}              # stroke 1's half forgotten
    assert p.offer("vision", stamp(1), "v1") is None               # too late for stroke 1
    assert p.last_stroke == 2


@pytest.mark.parametrize("n", [0, 1, 7, 1000, 123456])
def test_stamps_the_gate_accepts_are_the_stroke_boundaries(n):
    g = LockstepGate(T, 5, wait_for_injector=False)
    assert g.offer_command(stamp(n), np.zeros(5)) is None and n in g.commands
