"""Tethered mode (eq. 2.43-2.44) reproduces the stand-alone CDAM exactly.

The stand-alone loads come from :func:`flap_ros.core.aero.insect_loads` (the whole-insect CDAM of the
aerodynamics engineer), fed with the kinematics evaluated directly; the dynamics computes its loads
through its own wing frames, velocity transformation and added-mass handling.
"""
from __future__ import annotations

import numpy as np
import pytest

from flap_ros.core import aero as insect_aero
from flap_ros.core import frames
from flap_ros.core.dynamics import SL, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.integrator import integrate


def _standalone(par, tr, wind_W):
    a = par.aero
    model = insect_aero.InsectAeroModel(a.geometry, a.coeffs("left"), a.body_coeffs,
                                        tuple(par.morphology.hinge_left_B_m), a.rho_kg_m3, a.length_m)
    motion = {side: par.kinematics[k].evaluate(tr.t) for k, side in enumerate(frames.SIDES)}
    R_WB = frames.quat_to_R(tr.x[0, SL.q])
    wind_B = R_WB.T @ np.asarray(wind_W, float)
    v_B = tr.x[0, SL.v]
    return insect_aero.insect_loads(model, par.morphology.R_BS, motion, v_B=v_B, wind_B=wind_B)


@pytest.mark.parametrize("variant", ["thesis", "extended"])
@pytest.mark.parametrize("integrator", [integrate, integrate_fast], ids=["reference", "fast"])
def test_tethered_loads_equal_standalone_cdam(variant, integrator):
    wind_W = np.array([-1.2, 0.3, 0.1])          # the tethered insect in a wind tunnel
    par = params_from_insect(variant=variant, n_elements=20, tethered=True, wind=wind_W)
    x0 = initial_state(par, v_B=(0.1, 0.0, 0.0), body_pitch_rad=np.radians(30.0))
    n = par.steps_per_stroke if integrator is integrate else 3 * par.steps_per_stroke
    tr = integrator(par, x0, 0.0, n)
    # the body does not move: constant body-frame velocity and no rotation (eq. 2.43-2.44)
    assert np.all(tr.x[:, SL.v] == x0[SL.v]) and np.all(tr.x[:, SL.w] == 0.0)
    ref = _standalone(par, tr, wind_W)
    F, M = tr.aero_wrench_B[:, :3], tr.aero_wrench_B[:, 3:]
    assert np.abs(F - ref.F_B).max() <= 1e-12 * np.abs(ref.F_B).max()
    assert np.abs(M - ref.M_B).max() <= 1e-12 * np.abs(ref.M_B).max()
    for k, side in enumerate(frames.SIDES):
        p_ref = ref.power_W[side]
        assert np.abs(tr.power["aero"][:, k] - p_ref).max() <= 1e-12 * np.abs(p_ref).max()
        np.testing.assert_allclose(tr.F_aero_W[:, k], ref.wings[side].F_W, rtol=0,
                                   atol=1e-12 * np.abs(ref.wings[side].F_W).max())
    # the tether holds the insect: tether + aerodynamic + gravity + wing inertia forces balance,
    # so over a stroke the mean tether force is minus (mean aerodynamic force + weight)
    nT = par.steps_per_stroke
    W_B = frames.quat_to_R(x0[SL.q]).T @ np.array([0, 0, -par.gravity_m_s2 * par.morphology.total_mass_kg])
    mean_tether = tr.tether_wrench_B[:nT, :3].mean(axis=0)
    mean_aero = F[:nT].mean(axis=0)
    scale = np.abs(F).max()
    np.testing.assert_allclose(mean_tether, -(mean_aero + W_B), rtol=0, atol=1e-6 * scale)
