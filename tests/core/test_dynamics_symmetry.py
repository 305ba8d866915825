"""Symmetric wing kinematics in still air: no lateral drift, roll or yaw beyond round-off.

And the converse, which pins the sign: a larger right-wing amplitude rolls the insect to the left
(right side up, negative roll rate about body x) and pushes it sideways.
"""
from __future__ import annotations

import numpy as np
import pytest

from flap_ros.core import frames
from flap_ros.core.dynamics import SL, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import integrate_fast
from flap_ros.core.integrator import integrate


def _lateral(tr):
    x = tr.x
    rpy = frames.quat_to_euler_rpy(x[:, SL.q])
    return dict(y=np.abs(x[:, 1]).max(), v_y=np.abs(x[:, 8]).max(), w_x=np.abs(x[:, 10]).max(),
                w_z=np.abs(x[:, 12]).max(), roll=np.abs(rpy[:, 0]).max(), yaw=np.abs(rpy[:, 2]).max(),
                asym=np.abs(x[:, SL.angles][:, :3] - x[:, SL.angles][:, 3:]).max())


def _longitudinal_scale(tr):
    x = tr.x
    return dict(p=np.abs(x[:, [0, 2]]).max(), v=np.abs(x[:, [7, 9]]).max(), w=np.abs(x[:, 11]).max())


@pytest.mark.parametrize("variant", ["thesis", "extended"])
def test_symmetric_flapping_stays_in_the_symmetry_plane(variant):
    par = params_from_insect(variant=variant, n_elements=20)
    x0 = initial_state(par, v_B=(0.05, 0.0, 0.02), w_WB_B=(0.0, 3.0, 0.0))
    cmds = np.array([[0.05, 0.02, 0.0, 0.0, 0.03], [-0.05, -0.02, 0.0, 0.0, -0.03]] * 5)  # symmetric, blended
    tr = integrate_fast(par, x0, 0.0, 10 * par.steps_per_stroke, cmds)
    lat, lon = _lateral(tr), _longitudinal_scale(tr)
    assert lon["w"] > 1.0 and lon["v"] > 1e-2                 # the body does move in its symmetry plane
    assert lat["asym"] == 0.0                                  # identical wing angles
    assert lat["y"] < 1e-12 * lon["p"] and lat["v_y"] < 1e-12 * lon["v"], lat
    assert lat["w_x"] < 1e-12 * lon["w"] and lat["w_z"] < 1e-12 * lon["w"], lat
    assert lat["roll"] < 1e-12 and lat["yaw"] < 1e-12, lat
    # the aerodynamic wrench has no lateral force, rolling or yawing moment either
    aw = tr.aero_wrench_B
    assert np.abs(aw[:, [1, 3, 5]]).max() < 1e-12 * np.abs(aw[:, [0, 2, 4]]).max()


def test_symmetry_reference_integrator():
    par = params_from_insect(n_elements=10, steps_per_stroke=100)
    x0 = initial_state(par, v_B=(0.05, 0.0, 0.02))
    tr = integrate(par, x0, 0.0, 100)
    lat, lon = _lateral(tr), _longitudinal_scale(tr)
    assert lat["v_y"] < 1e-12 * lon["v"] and lat["w_x"] < 1e-12 * lon["w"] and lat["w_z"] < 1e-12 * lon["w"], lat


def test_right_left_amplitude_difference_rolls_left():
    par = params_from_insect(n_elements=20)
    x0 = initial_state(par)
    tr = integrate_fast(par, x0, 0.0, 3 * par.steps_per_stroke, [0.0, 0.0, np.radians(10.0), 0.0, 0.0])
    lat, lon = _lateral(tr), _longitudinal_scale(tr)
    assert lat["w_x"] > 1e-3 * lon["w"]                        # the symmetry test above could fail
    n = par.steps_per_stroke
    mean_Mx = tr.aero_wrench_B[:n, 3].mean()                   # stroke-averaged aerodynamic rolling moment
    assert mean_Mx < 0, mean_Mx                                # right wing lifts more: right side up
    assert tr.x[-1, 10] < 0
