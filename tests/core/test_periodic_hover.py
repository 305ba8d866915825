"""Runs start on the periodic hover (core/periodic_hover.py): the solved state is a fixed point of the
closed-loop one-stroke map, the nodes' loop stays on it, and `start: rest` keeps the start at rest."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flap_ros.core.closed_loop import run_closed_loop
from flap_ros.core.dynamics import SL
from flap_ros.core.laws import load_gains
from flap_ros.core.params import load_insect
from flap_ros.core.periodic_hover import nominal_pose, periodic_hover
from flap_ros.core.physics_stepper import PhysicsStepper
from flap_ros.core.sensor import quat_conj, quat_log, quat_mul

REPO = Path(__file__).resolve().parents[2]
LAWS = {"thesis_pd": None, "predictive": REPO / "config" / "controller_gains_predictive.yaml"}


@pytest.fixture(scope="module")
def insect():
    return load_insect(None)


@pytest.mark.parametrize("law", list(LAWS))
def test_the_periodic_hover_returns_to_itself_after_a_stroke(insect, law):
    """One stroke of the physics node's integrator from x0, the command held and blended from itself, ends
    where it began (position to 1e-12 m, attitude to 1e-10 rad, velocity and rate to 1e-10 of hover scale),
    and the command is the law's own for that reading (the controller holds it there)."""
    g = load_gains(LAWS[law])
    ph = periodic_hover(insect, g)
    st = PhysicsStepper.from_insect(insect)
    st.x, st.u_prev = ph.x0.copy(), ph.command.copy()
    x1 = st.integrate_stroke(ph.command).x[-1]
    assert np.abs(x1[SL.p] - ph.x0[SL.p]).max() < 1e-12
    assert np.linalg.norm(quat_log(quat_mul(quat_conj(ph.x0[SL.q]), x1[SL.q]))) < 1e-10
    assert np.abs(x1[SL.v] - ph.x0[SL.v]).max() < 1e-10 * insect.morphology.reference_velocity_m_s
    assert np.abs(x1[SL.w] - ph.x0[SL.w]).max() < 1e-8
    p0, q0 = nominal_pose(insect)
    np.testing.assert_array_equal(ph.reference_p_W_m, p0)
    r = run_closed_loop("hover", strokes=3, gains=g, insect=insect)
    np.testing.assert_array_equal(r.x[0], ph.x0)
    # (the predictive law's efference copy starts at its hover command: the command of the PD's hover it was
    # identified at, read at whole-nanosecond stamps as below, ~1e-8 rad from the exact orbit's)
    np.testing.assert_allclose(r.commands[0], ph.command, rtol=0, atol=1e-6)
    # later readings are taken at whole-nanosecond stamps, up to 0.5 ns off the exact delayed time: the
    # flapping body rate moves by ~1e-6 rad/s in that time, the command by ~1e-8 rad
    np.testing.assert_allclose(r.commands, np.tile(ph.command, (3, 1)), atol=1e-6)


@pytest.mark.parametrize("law", list(LAWS))
def test_the_linearised_solve_finds_the_same_orbit_in_a_few_strokes(insect, law, monkeypatch):
    """periodic_hover(solver='linearised') (the tuning's: the physics' Jacobian kept per insect, the law's by
    differences, Broyden's updates): the chord method's orbit to its tolerance, in a few strokes once the
    physics' part is known (gains it has not seen: the shipped ones scaled), and a run starts on it."""
    import dataclasses

    import flap_ros.core.periodic_hover as ph_mod

    g = load_gains(LAWS[law])
    flown = [0]
    stroke = PhysicsStepper.integrate_stroke

    def counted(self, command):
        flown[0] += 1
        return stroke(self, command)

    monkeypatch.setattr(PhysicsStepper, "integrate_stroke", counted)
    monkeypatch.setattr(ph_mod, "_CACHE", {})
    chord = periodic_hover(insect, g)
    assert flown[0] > 40
    lin = periodic_hover(insect, g, solver="linearised")
    assert lin.residual <= 1e-13 and np.abs(lin.x0 - chord.x0).max() < 1e-10
    assert np.abs(lin.command - chord.command).max() < 1e-10
    if law == "thesis_pd":                       # other gains: the physics' part reused
        d = g.direct
        g2 = dataclasses.replace(g, direct=dataclasses.replace(d, K_position=tuple(tuple(1.2 * v for v in row) for row in d.K_position)))
        flown[0] = 0
        other = periodic_hover(insect, g2, solver="linearised")
        assert flown[0] <= 12 and other.residual <= 1e-13, (flown[0], other.residual)
        assert np.abs(other.x0 - periodic_hover(insect, g2).x0).max() < 1e-10
    r = run_closed_loop("hover", strokes=3, gains=g, periodic_solver="linearised")
    assert np.array_equal(r.x[0], lin.x0)
    with pytest.raises(ValueError, match="solver must be one of"):
        periodic_hover(insect, g, solver="newton")


def test_the_pd_hover_sits_off_its_reference_and_the_predictive_hover_on_it(insect):
    """The thesis PD holds its hover by a steady-state error (x a few mm behind the reference, from the rest
    start's settling: the same orbit), the predictive law at its own hover with zero deviation."""
    pd = periodic_hover(insect, load_gains(None))
    rest = run_closed_loop("hover", strokes=200, insect=insect, start="rest")
    x_rest = rest.x[-1]
    assert abs(pd.x0[SL.p][0]) > 1e-3
    np.testing.assert_allclose(pd.x0[SL.p], x_rest[SL.p], atol=2e-8)     # the rest start settles onto it
    pr = periodic_hover(insect, load_gains(LAWS["predictive"]))
    assert np.abs(pr.x0[SL.p] - pr.reference_p_W_m).max() < 1e-7        # (its hover command is ~1e-8 rad off)


def test_start_rest_keeps_the_start_at_rest_and_periodic_does_not_move(insect):
    rest = run_closed_loop("hover", strokes=2, insect=insect, start="rest")
    st = PhysicsStepper.from_insect(insect)
    np.testing.assert_array_equal(rest.x[0], st.x)
    per = run_closed_loop("hover", strokes=300, insect=insect)
    b = per.x[::10]                              # the stroke boundaries (10 samples per stroke, no kicks)
    assert np.abs(b[:, SL.p] - b[0, SL.p]).max() < 1e-8
    assert np.abs(rest.x[-1][SL.p] - rest.x[0][SL.p]).max() > 0 and per.divergence is None


def test_an_uncontrolled_run_starts_at_rest_and_cannot_start_periodic(insect, tmp_path):
    """Without a controller nothing holds the hover (no periodic orbit): such a scenario starts at rest unless it
    asks otherwise, and asking for the periodic start is an error that says why."""
    from flap_ros.core.scenario import load_scenario

    sc = tmp_path / "open.yaml"
    sc.write_text("name: open\ndescription: d\nsource: s\nstrokes: 3\ncontroller: {enabled: false}\n")
    r = run_closed_loop(str(sc), insect=insect)
    np.testing.assert_array_equal(r.x[0], PhysicsStepper.from_insect(insect).x)
    with pytest.raises(ValueError, match="uncontrolled.*no periodic hover.*start: rest"):
        run_closed_loop(str(sc), insect=insect, start="periodic")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\ndescription: d\nsource: s\nstrokes: 3\nstart: hovering\n")
    from flap_ros.core.config import ConfigError
    with pytest.raises(ConfigError, match="start"):
        load_scenario(bad)
