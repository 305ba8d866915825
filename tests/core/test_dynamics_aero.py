"""Aerodynamic coupling: added mass in the mass matrix is a consistent fixed point (no lag)."""
from __future__ import annotations

import math

import numpy as np

from flap_ros.core import cdam, frames
from flap_ros.core.dynamics import SL, evaluate, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.hinges import HingeJoint, WingHinges
from flap_ros.core.loads import affine_wing_loads


def _state(par, rng):
    return initial_state(par, 0.0013, v_B=rng.normal(size=3) * 0.3, w_WB_B=rng.normal(size=3) * 10,
                         angles=[0.3, 0.05, 1.2, -0.2, -0.05, 1.9], rates=[0, 0, 400, 0, 0, -300])


def _params(**kw):
    # A_1 and A_2 raised above the fitted values so that added mass matters; passive feathering and
    # elevation so that the unknown accelerations include wing angles
    co = cdam.WingCoefficients(C_T=1.5, C_R=2.2, C_D=2.5, C_rd=4.5, A_1=1.5, A_2=1.2)
    hinges = WingHinges(theta=HingeJoint.spring(4.96e-4, 1e-9, 0.0), eta=HingeJoint.spring(2.61e-6, 1e-9, math.pi / 2))
    return params_from_insect(n_elements=20, wing_coefficients=co, hinges=hinges, wind=[0.2, -0.1, 0.05], **kw)


def _wing_accelerations(par, x, ev, k, side):
    """Hinge acceleration and wing angular acceleration (wing frame) from the solved nudot, recomputed
    from frames.py: a_H = v' + w x v + w' x h + w x (w x h); Omega'_W = R^T w' + omega_rel' - omega_rel x R^T w."""
    v, w = x[SL.v], x[SL.w]
    vd, wd = ev.nudot[0:3], ev.nudot[3:6]
    h = frames.hinge_B(side, par.morphology.hinge_left_B_m)
    sl = slice(3 * k, 3 * k + 3)
    R = par.morphology.R_BS @ frames.R_SW(side, *ev.q[sl])
    w_rel, wd_rel = frames.wing_angular_velocity_W(side, ev.q[sl], ev.qd[sl], ev.qdd[sl])
    a_H = vd + np.cross(w, v) + np.cross(wd, h) + np.cross(w, np.cross(w, h))
    wW = R.T @ w
    Om = wW + w_rel
    Omd = R.T @ wd + wd_rel - np.cross(w_rel, wW)
    v_air = R.T @ (v + np.cross(w, h) - frames.quat_to_R(x[SL.q]).T @ par.wind)
    return v_air, R.T @ a_H, Om, Omd


def test_loads_at_solved_accelerations_are_the_loads_used():
    par = _params()
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = _state(par, rng)
        ev = evaluate(0.0013, x, None, par)
        for k, side in enumerate(frames.SIDES):
            v_air, aW, Om, Omd = _wing_accelerations(par, x, ev, k, side)
            ld = cdam.wing_loads(par.aero.geometry, par.aero.coeffs(side), v_air[None], aW[None], Om[None],
                                 Omd[None], par.aero.rho_kg_m3)
            np.testing.assert_allclose(ev.F_aero_W[k], ld.F_W[0], rtol=1e-10, atol=1e-12 * np.abs(ld.F_W).max())
            np.testing.assert_allclose(ev.M_aero_W[k], ld.M_hinge_W[0], rtol=1e-10,
                                       atol=1e-12 * np.abs(ld.M_hinge_W).max())


class _FrozenAccelerationAero:
    """The same CDAM with the accelerations taken from a previous iterate (a 'lagged' added mass)."""

    def __init__(self, base, acc):
        self.base = base
        self.acc = acc

    def wing_loads(self, side, t, v, a, w, wd):
        n = np.asarray(v).shape[0]
        aW, Omd = self.acc.get(side, (np.zeros(3), np.zeros(3)))
        return self.base.wing_loads(side, t, v, np.repeat(aW[None], n, 0), w, np.repeat(Omd[None], n, 0))

    def body_loads(self, t, v):
        return self.base.body_loads(t, v)


def test_lagged_added_mass_iteration_converges_to_the_mass_matrix_solution():
    par = _params()
    rng = np.random.default_rng(11)
    x = _state(par, rng)
    direct = evaluate(0.0013, x, None, par)
    acc = {}
    frozen = par.replace(aero=_FrozenAccelerationAero(par.aero, acc), check_contracts=False)
    hist = []
    for _ in range(60):
        ev = evaluate(0.0013, x, None, frozen)
        for k, side in enumerate(frames.SIDES):
            _, aW, _, Omd = _wing_accelerations(par, x, ev, k, side)
            acc[side] = (aW, Omd)
        hist.append(np.abs(ev.nudot - direct.nudot).max() / np.abs(direct.nudot).max())
    assert hist[-1] < 1e-9, hist[-5:]
    assert hist[0] > 1e-4          # the added mass is not negligible at the first (unlagged-free) iterate
    # the affine extraction is exact for the CDAM (linear in the accelerations)
    W0, A = affine_wing_loads(par.aero, "left", 0.0, np.array([1.0, 0.2, -0.5]), np.array([300.0, -50.0, 800.0]))
    a = np.array([100.0, -20.0, 300.0, 1e4, -3e4, 2e4])
    F, M = par.aero.wing_loads("left", 0.0, np.array([[1.0, 0.2, -0.5]]), a[None, :3], np.array([[300.0, -50.0, 800.0]]),
                               a[None, 3:])
    np.testing.assert_allclose(np.concatenate([F[0], M[0]]), W0 + A @ a, rtol=1e-10, atol=1e-16)
