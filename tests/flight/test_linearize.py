"""Linearization at the trimmed hover (eq. 5.6, 5.21-5.23)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from flap_ros.flight import linearize as L
from flap_ros.core.insect_model import cycle_aero_model as aero_model
from flap_ros.flight.cycle import CycleAverager, commanded_kinematics
from flap_ros.core import aero
from flap_ros.core import frames as F


@pytest.fixture(scope="module")
def lin():
    return L.linearize(CycleAverager.from_insect(n_samples=128))


def test_step_study_converges(lin):
    st = lin["step_study"]
    assert st["converged"]
    for name in ("longitudinal", "six_dof"):
        assert min(st[name]["rel_change_D"]) < 1e-3 and min(st[name]["rel_change_W"]) < 1e-3


def test_symmetry_decouples_longitudinal_and_lateral(lin):
    D = np.array(lin["six_dof"]["D"])
    W = np.array(lin["six_dof"]["W"])
    scale_D, scale_W = np.abs(D).max(), np.abs(W).max()
    # z and pitch (rows 0, 2) do not respond to roll/yaw rates nor to right-left differences
    for r in (0, 2):
        assert np.abs(D[r, [1, 3]]).max() < 1e-9 * scale_D
        assert np.abs(W[r, [2, 3]]).max() < 1e-9 * scale_W
    for r in (1, 3):   # roll/yaw do not respond to z, pitch, or symmetric commands
        assert np.abs(D[r, [0, 2]]).max() < 1e-9 * scale_D
        assert np.abs(W[r, [0, 1]]).max() < 1e-9 * scale_W


def test_physical_signs(lin):
    D = np.array(lin["six_dof"]["D"])
    W = np.array(lin["six_dof"]["W"])
    assert np.all(np.diag(D) < 0)               # damping in z, roll, pitch, yaw (flapping counter-torque)
    assert W[0, 0] > 0                          # more amplitude, more lift
    assert W[1, 2] < 0                          # larger right amplitude lifts the right side: negative roll
    assert W[2, 1] < 0                          # stroke moved toward the head: nose up (negative w_y)
    Dl = np.array(lin["longitudinal"]["D"])
    assert Dl[0, 0] < 0                         # forward motion is damped
    # the thesis' matrices, mapped to its frames, have the same diagonal signs
    th = np.array(L.THESIS_EQ_5_7["D"])
    ours = np.array(lin["thesis_signs"]["longitudinal"]["D"])
    assert np.all(np.sign(np.diag(ours)) == np.sign(np.diag(th)))


def test_derivatives_match_the_numpy_reference_independently(lin):
    """dF_z/dPhi and d(M_x)/d(dPhi_RL) by finite differences of aero.insect_loads (numpy, not the kernel)."""
    av = CycleAverager.from_insect(n_samples=128)
    ins = av.insect
    model = aero_model(ins, n_elements=ins.planform.n_elements)
    hover = ins.hover()
    hk = ins.hover_kinematics
    chi = np.radians(hk.body_pitch_deg)
    R_BS = F.R_BS(chi, np.radians(hk.stroke_plane_deg))
    t = np.arange(128) / (128 * hover.frequency_hz)
    m = ins.morphology
    scale_a = m.mean_chord_m / m.reference_velocity_m_s ** 2

    def mean_loads(u):
        kl, kr = commanded_kinematics(hover, u)
        ld = aero.insect_loads(model, R_BS, {F.LEFT: kl.evaluate(t), F.RIGHT: kr.evaluate(t)})
        return F.R_WB_pitch(chi) @ ld.F_B.mean(axis=0), ld.M_B.mean(axis=0)

    h = 1e-3
    Fp, _ = mean_loads([h, 0, 0, 0, 0])
    Fm, _ = mean_loads([-h, 0, 0, 0, 0])
    daz = (Fp[2] - Fm[2]) / (2 * h) / m.total_mass_kg * scale_a
    assert np.isclose(daz, lin["six_dof"]["W"][0][0], rtol=1e-4)
    _, Mp = mean_loads([0, 0, h, 0, 0])
    _, Mm = mean_loads([0, 0, -h, 0, 0])
    dalpha_x = (Mp[0] - Mm[0]) / (2 * h) / m.body_inertia_B_kg_m2[0] * m.mean_chord_m * scale_a
    assert np.isclose(dalpha_x, lin["six_dof"]["W"][1][2], rtol=1e-4)


def test_cli_json_blocks():
    exe = [sys.executable, "-m", "flap_ros.cli.main", "linearize", "--samples", "64", "--json"]
    d = json.loads(subprocess.run(exe + ["--longitudinal"], capture_output=True, text=True, timeout=120).stdout)
    assert np.array(d["longitudinal"]["D"]).shape == (3, 3) and "six_dof" not in d
    d = json.loads(subprocess.run(exe + ["--six-dof"], capture_output=True, text=True, timeout=120).stdout)
    assert np.array(d["six_dof"]["W"]).shape == (4, 4) and set(d["xy"]) == {"dax_dvx", "dax_dpitch", "day_dvy",
                                                                           "day_droll"}
