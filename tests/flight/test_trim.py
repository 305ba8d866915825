"""Trim (section 2.5.2, eq. 2.36) and hover system identification (section 5.2.3)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flap_ros.flight import trim
from flap_ros.core.insect_model import cycle_aero_model as aero_model
from flap_ros.flight.cycle import CycleAverager, commanded_kinematics
from flap_ros.core import aero
from flap_ros.core import frames as F
from flap_ros.core.config import ConfigError
from flap_ros.core.params import load_insect

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def averager():
    return CycleAverager.from_insect(n_samples=128)


def test_hover_trim_meets_targets_and_matches_shipped_file(averager):
    res = trim.trim_hover(averager, averager.insect.hover(trimmed=False))
    assert res.converged
    assert res.residual["force_rel"] <= 5e-3 and res.residual["moment_rel"] < 1e-3
    shipped = averager.insect.hover_trim.offsets
    assert np.isclose(np.degrees(res.offsets_rad[0]), shipped.amplitude_deg, atol=1e-6)
    assert np.isclose(np.degrees(res.offsets_rad[1]), shipped.mean_positional_deg, atol=1e-6)
    assert np.isclose(np.degrees(res.offsets_rad[2]), shipped.mean_feathering_deg, atol=1e-6)


def test_trimmed_hover_balances_weight_with_the_numpy_reference():
    """Independent check: the default (trimmed) hover, evaluated by aero.insect_loads (not the kernel
    the trim used) at a different sampling, gives mean force = weight and no pitching moment."""
    insect = load_insect()
    model = aero_model(insect, n_elements=60)
    hover = insect.hover()
    hk = insect.hover_kinematics
    chi, sp = np.radians(hk.body_pitch_deg), np.radians(hk.stroke_plane_deg)
    t = np.arange(400) / (400 * hover.frequency_hz)
    m = hover.evaluate(t)
    loads = aero.insect_loads(model, F.R_BS(chi, sp), {F.LEFT: m, F.RIGHT: m})
    F_W = F.R_WB_pitch(chi) @ loads.F_B.mean(axis=0)
    W = insect.morphology.weight_N
    R = insect.morphology.wing_length_m
    assert abs(F_W[0]) / W < 5e-3 and abs(F_W[2] / W - 1) < 5e-3 and abs(F_W[1]) / W < 1e-12
    assert abs(loads.M_B.mean(axis=0)[1]) / (W * R) < 1e-3
    # the untrimmed kinematics do not balance (the trim did something)
    m0 = insect.hover(trimmed=False).evaluate(t)
    l0 = aero.insect_loads(model, F.R_BS(chi, sp), {F.LEFT: m0, F.RIGHT: m0})
    assert abs(l0.M_B.mean(axis=0)[1]) / (W * R) > 1e-3


def test_forward_trim_converges_and_is_reproducible(averager):
    base = averager.insect.hover(trimmed=False)
    a = trim.trim_forward(averager, 1.005, 40.0, 5.0, hover=base, seed=3)
    b = trim.trim_forward(averager, 1.005, 40.0, 5.0, hover=base, seed=3)
    assert a.converged, a.residual
    assert a.residual["force_rel"] <= 5e-3 and a.residual["moment_rel"] <= 1e-3
    assert (a.frequency_hz, a.phi_amplitude_deg, a.eta_amplitude_deg) == (b.frequency_hz, b.phi_amplitude_deg,
                                                                          b.eta_amplitude_deg)
    assert 120 <= a.frequency_hz <= 175 and 90 <= a.phi_amplitude_deg <= 140 and 100 <= a.eta_amplitude_deg <= 140
    # physical trend of Table 2.6: flatter body -> higher frequency, smaller amplitude
    c = trim.trim_forward(averager, 1.005, 35.0, 5.0, hover=base, seed=3)
    assert c.converged and c.frequency_hz > a.frequency_hz and c.phi_amplitude_deg < a.phi_amplitude_deg


def test_command_kinematics_right_minus_left():
    hover = load_insect().hover()
    kl, kr = commanded_kinematics(hover, [0.1, 0.05, 0.02, 0.04, 0.0])
    assert np.isclose(kr.phi_amplitude - kl.phi_amplitude, 0.02)
    assert np.isclose(kr.eta_mean - kl.eta_mean, 0.04)
    assert np.isclose(kl.phi_mean, hover.phi_mean + 0.05)
    with pytest.raises(ValueError, match="not positive"):
        commanded_kinematics(hover, [-10.0, 0, 0, 0])


def test_bad_input_rejected(averager, tmp_path):
    with pytest.raises(ValueError, match="speed"):
        trim.trim_forward(averager, -1.0, 40, 5)
    # a stale trim file (base kinematics changed) is refused with the file and key
    cfg = tmp_path / "cfg"
    shutil.copytree(REPO / "config", cfg)
    text = (cfg / "bumblebee.yaml").read_text().replace("phi_amplitude_deg: 136.0", "phi_amplitude_deg: 130.0")
    (cfg / "bumblebee.yaml").write_text(text)
    with pytest.raises(ConfigError, match=r"hover_trim.yaml: base.phi_amplitude_deg: .*re-run"):
        load_insect(cfg / "bumblebee.yaml")


def test_cli_json(tmp_path):
    cfg = tmp_path / "cfg"
    shutil.copytree(REPO / "config", cfg)
    exe = [sys.executable, "-m", "flap_ros.cli.main", "trim"]
    p = subprocess.run(exe + ["--hover", "--write", "--json", "--config", str(cfg / "bumblebee.yaml")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["converged"] and set(d["residual"]) >= {"force_rel", "moment_rel"} and d["written"]
    assert load_insect(cfg / "bumblebee.yaml").hover_trim is not None
    p = subprocess.run(exe + ["--speed", "1.005", "--body-angle", "45", "--stroke-plane", "10", "--json"],
                       capture_output=True, text=True, timeout=120)
    d = json.loads(p.stdout)
    for k in ("frequency_hz", "phi_amplitude_deg", "eta_amplitude_deg", "residual", "evaluations", "wall_s"):
        assert k in d
    assert set(d["residual"]) >= {"force_rel", "moment_rel"}
    p = subprocess.run(exe + ["--speed", "nan", "--json"], capture_output=True, text=True, timeout=60)
    assert p.returncode != 0 and p.stdout == "" and "speed" in p.stderr


def test_trim_hover_write_recomputes_a_stale_trim(tmp_path):
    """A trim file made stale (here: the CDAM coefficients file changed) stops every tool with the reason,
    but not `flap-ros trim --hover --write`, which computes it anew (and the insect loads again)."""
    import shutil

    from flap_ros.cli.main import main
    from flap_ros.core.config import ConfigError
    from flap_ros.core.params import load_insect

    cfg = tmp_path / "config"
    shutil.copytree(REPO / "config", cfg)
    coeffs = cfg / "cdam_coefficients.yaml"
    coeffs.write_text(coeffs.read_text() + "# edited\n")
    with pytest.raises(ConfigError, match="re-run `flap-ros trim --hover --write`"):
        load_insect(cfg / "bumblebee.yaml")
    assert main(["trim", "--hover", "--write", "--config", str(cfg / "bumblebee.yaml"), "--samples", "64",
                 "--json"]) == 0
    assert load_insect(cfg / "bumblebee.yaml").hover_trim is not None
