"""Bad states stop the integration with an error naming the time and the quantity; bad input is refused."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core.dynamics import SL, DynamicsParams, MassProperties, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.hinges import HingeJoint, WingHinges
from flap_ros.core.integrator import IntegrationError, integrate

BOTH = pytest.mark.parametrize("integrator", [integrate, integrate_fast], ids=["reference", "fast"])


@BOTH
def test_non_finite_initial_state(integrator):
    par = params_from_insect(n_elements=8)
    x0 = initial_state(par)
    x0[8] = np.nan
    with pytest.raises(IntegrationError) as ei:
        integrator(par, x0, 0.01, 10)
    e = ei.value
    assert e.quantity == "v_B[y]" and e.t == 0.01
    assert "t = 0.01 s" in str(e) and "v_B[y]" in str(e) and "non-finite" in str(e)
    assert e.trajectory.t.size == 0


@BOTH
def test_body_rate_above_limit(integrator):
    par = params_from_insect(n_elements=8, max_body_rate_rad_s=1000.0)
    x0 = initial_state(par, w_WB_B=(0.0, 0.0, 1500.0))
    with pytest.raises(IntegrationError, match=r"\|w_WB_B\| = 1500 .*max_body_rate_rad_s = 1000"):
        integrator(par, x0, 0.0, 5)


def _unstable_elevation_params(**kw):
    # a minimal-elevation hinge (eq. 3.4) with negative damping in both phases: the elevation grows
    # exponentially until its rate leaves the configured bound
    bad = HingeJoint.minimal_elevation(190 * 2.61e-6, -2e-8, -2e-8, 0.0, 0.0, 0.4, 0.9)
    return params_from_insect(aerodynamics=False, hinges=WingHinges(theta=bad), max_wing_rate_rad_s=3000.0,
                              tethered=True, **kw)


def test_diverging_state_names_time_and_quantity_same_in_both_integrators():
    par = _unstable_elevation_params()
    x0 = initial_state(par, angles=[0.0, 0.01, 1.5, 0.0, 0.01, 1.5])
    errs = []
    for integrator in (integrate, integrate_fast):
        with pytest.raises(IntegrationError) as ei:
            integrator(par, x0, 0.0, 20 * par.steps_per_stroke)
        errs.append(ei.value)
    a, b = errs
    assert a.quantity == b.quantity == "theta_L_dot"
    assert a.t == b.t and a.t > 0
    assert abs(a.value) > 3000 and "max_wing_rate_rad_s = 3000" in str(a)
    assert str(a) == str(b)
    # nothing after the failure is reported: the attached trajectory ends before it, and is finite
    tr = a.trajectory
    assert tr.t.size > 0 and tr.t[-1] < a.t and np.all(np.isfinite(tr.x))
    assert np.all(np.abs(tr.x[:, SL.rates]) <= 3000)
    from tests.core.test_dynamics_fast import _rel_state_diff
    assert max(_rel_state_diff(tr.x, b.trajectory.x).values()) < 1e-10


@BOTH
def test_nan_from_a_model_is_caught(integrator):
    """A hinge model that produces a non-finite torque makes the state non-finite: stopped, named."""
    par = params_from_insect(aerodynamics=False, hinges=WingHinges(eta=HingeJoint.spring(1e300, 0.0, 0.0)),
                             n_elements=8)
    x0 = initial_state(par, angles=[0, 0, 1e10, 0, 0, 1e10])
    with np.errstate(all="ignore"), pytest.raises(IntegrationError) as ei:
        integrator(par, x0, 0.0, 10)
    from flap_ros.core.dynamics import STATE_NAMES
    assert ei.value.quantity in STATE_NAMES + ("dx/dt", "|w_WB_B|", "|v_B|")
    assert ei.value.t < 10 * par.step_s


def test_bad_commands_are_refused():
    par = params_from_insect(aerodynamics=False)
    x0 = initial_state(par)
    with pytest.raises(ValueError, match=r"stroke 1: .*non-finite components: amplitude_rl"):
        integrate(par, x0, 0.0, 150, [[0, 0, 0, 0, 0], [0, 0, np.inf, 0, 0]])
    with pytest.raises(ValueError, match="commands cover 1 strokes"):
        integrate_fast(par, x0, 0.0, 250, [[0, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match="shape"):
        integrate(par, x0, 0.0, 10, [0.0, 0.0])


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="not positive definite"):
        MassProperties.from_table(3.9e-4, [2.2e-9, 7.5e-9, 7.7e-9], 7.6e-7, [4.1e-11, 1.3e-12, 4.2e-11, -2e-12],
                              [9e-4, 8e-3, 0], [6.8e-3, 2.6e-3, 2.6e-3], inertia_about="hinge")
    with pytest.raises(ValueError, match="hinge mode"):
        HingeJoint("floppy")
    with pytest.raises(ValueError, match="stiffness"):
        HingeJoint.spring(-1.0)
    with pytest.raises(ValueError, match="t_s <= t_p"):
        HingeJoint.minimal_elevation(1e-4, 0, 0, 0, 0, 0.8, 0.2)
    from tests.core.test_dynamics_support import hover_kinematics
    kin = hover_kinematics().wing_kinematics()
    with pytest.raises(ValueError, match=r"wind\(t, p_W\) must return shape \(3,\)"):
        DynamicsParams(MassProperties.bumblebee(), kin, wind=lambda t, p: np.zeros(2))
    with pytest.raises(ValueError, match="non-finite"):
        DynamicsParams(MassProperties.bumblebee(), kin, wind=lambda t, p: np.array([math.nan, 0, 0]))
    with pytest.raises(ValueError, match=r"external_wrench_B\(t=0.0\) must return a finite \(6,\) vector"):
        DynamicsParams(MassProperties.bumblebee(), kin, external_wrench_B=lambda t: np.zeros(5))
    with pytest.raises(ValueError, match="steps_per_stroke"):
        DynamicsParams(MassProperties.bumblebee(), kin, steps_per_stroke=0)

    class NotAffine:
        def wing_loads(self, side, t, v, a, w, wd):
            a = np.asarray(a)
            return a ** 2, np.zeros_like(a)

        def body_loads(self, t, v):
            v = np.asarray(v)
            return np.zeros_like(v), np.zeros_like(v)

    with pytest.raises(ValueError, match="not affine"):
        DynamicsParams(MassProperties.bumblebee(), kin, aero=NotAffine())


def test_replace_checks_what_it_changes_and_not_the_checked_aero_model_again():
    """``DynamicsParams.replace`` checks a new wind, wrench or aerodynamic model as a new params does, and does not
    evaluate the aerodynamic model it already checked again (every stepper replaces the wind and the wrench)."""
    from flap_ros.core.loads import Vacuum
    from tests.core.test_dynamics_support import hover_kinematics

    class Counting(Vacuum):
        calls = 0

        def wing_loads(self, side, t, v, a, w, wd):
            Counting.calls += 1
            return super().wing_loads(side, t, v, a, w, wd)

    class NotAffine(Vacuum):
        def wing_loads(self, side, t, v, a, w, wd):
            a = np.asarray(a)
            return a ** 2, np.zeros_like(a)

    kin = hover_kinematics().wing_kinematics()
    aero = Counting()
    par = DynamicsParams(MassProperties.bumblebee(), kin, aero=aero)
    checked = Counting.calls
    assert checked > 0
    par2 = par.replace(wind=np.array([0.1, 0.0, 0.0]), external_wrench_B=np.zeros(6), aero=aero)
    assert Counting.calls == checked and par2.aero is aero and par2.check_contracts
    assert np.array_equal(par2.wind, [0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        par.replace(wind=lambda t, p: np.array([math.nan, 0, 0]))
    with pytest.raises(ValueError, match="not affine"):
        par.replace(aero=NotAffine())
    unchecked = DynamicsParams(MassProperties.bumblebee(), kin, aero=NotAffine(), check_contracts=False)
    with pytest.raises(ValueError, match="not affine"):          # never checked: checked once contracts are on
        unchecked.replace(check_contracts=True)
    with pytest.raises(TypeError, match="_aero_checked"):
        par.replace(_aero_checked=True)
