"""CDAM fit (eq. 2.33-2.34) against the public CFD case, a synthetic round trip, and the CLI contract."""
from __future__ import annotations

import json
import shutil
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flap_ros.fit import cdam_fit
from flap_ros.fit.cfd_wabbit import load_case
from flap_ros.core import cdam
from flap_ros.core import frames as F

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def fit():
    from tests.conftest import CFD_CASE, require_shared

    return cdam_fit.fit_cases([require_shared(CFD_CASE)], n_elements=30)


def test_thesis_variant_targets_on_held_out_wingbeat(fit):
    test = fit["models"]["thesis"]["test"]
    assert test["wingbeat"] == 3
    for side in ("right", "left"):
        assert test["r2_normal_force"][side] >= 0.97, test["r2_normal_force"]
    assert test["mean_normal_force_rel_error"] <= 0.06
    # what the thesis form cannot do on this case (issue text: ~22 % and ~40 %): measured, not tuned
    assert test["mean_force_rel_error"] > 0.15
    assert test["mean_power_rel_error"] > 0.3


def test_extended_variant_targets_on_held_out_wingbeat(fit):
    test = fit["models"]["extended"]["test"]
    assert test["mean_force_rel_error"] <= 0.10
    assert test["mean_power_rel_error"] <= 0.15
    assert fit["models"]["extended"]["startup"]["wingbeat"] == 1


def test_fit_report_contents(fit):
    m = fit["models"]["thesis"]
    assert set(m["fit"]["term_share"]) == set(cdam.WING_TERMS)
    assert np.isclose(sum(m["fit"]["term_share"].values()), 1.0)
    assert 1 <= m["fit"]["condition_number_scaled"] < 1e3
    # physically signed coefficients: translational, drag and added-mass terms positive
    co = m["coefficients"]
    for k in ("C_T", "C_D", "A_1"):
        assert co[k] > 0


def test_least_squares_recovers_known_coefficients(fit):
    """Synthetic 'CFD' made by the model with known coefficients is fitted back exactly."""
    from tests.conftest import CFD_CASE

    case = load_case(CFD_CASE)
    geom = cdam_fit.case_geometry(case, 20)
    truth = cdam.WingCoefficients(C_T=1.3, C_R=1.7, C_D=3.1, C_rd=2.0, A_1=0.8, A_2=0.2)
    samples = []
    for side in F.SIDES:
        s = cdam_fit.wing_samples(case, side, case.wingbeat_mask(2))
        loads = cdam.wing_loads(geom, truth, *s.kin_inputs, rho=1.0)
        s.force_W = loads.F_W.copy()
        samples.append(s)
    I, info = cdam_fit.fit_normal(geom, samples)
    assert np.allclose(I, truth.normal_vector, rtol=1e-9)


def test_shipped_default_is_what_the_fit_computes(fit):
    """config/cdam_coefficients.yaml holds what our fit computes from the public case (provenance)."""
    path = REPO / "config" / "cdam_coefficients.yaml"
    for variant in cdam.VARIANTS:
        shipped = cdam.load_wing_coefficients(path, variant).as_dict()
        fresh = fit["models"][variant]["coefficients"]
        for k, v in shipped.items():
            if k != "variant":
                # the shipped file was fitted on 40 elements, this fit on 30: a discretisation difference
                # (C_m_rd, from the fourth power of the chord, moves by 0.3 %)
                assert np.isclose(v, fresh[k], rtol=5e-3, atol=1e-3), (variant, k, v, fresh[k])


def test_cli_json_contract_and_no_output_on_bad_data(tmp_path):
    from tests.conftest import CFD_CASE, require_shared

    src = require_shared(CFD_CASE)
    exe = [sys.executable, "-m", "flap_ros.cli.main"]
    out = tmp_path / "coeffs.yaml"
    p = subprocess.run(exe + ["cdam", "fit", "--cfd", str(src), "--out", str(out), "--json", "--elements", "20"],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)              # exactly one JSON object on stdout
    for variant in ("thesis", "extended"):
        m = doc["models"][variant]
        assert set(m["coefficients"]) >= set(cdam.WING_TERMS)
        for block in ("train", "test"):
            b = m[block]
            assert set(b["r2_normal_force"]) == {"right", "left"}
            for k in ("mean_force_rel_error", "mean_normal_force_rel_error", "mean_power_rel_error"):
                assert isinstance(b[k], float)
    assert out.is_file() and cdam.load_wing_coefficients(out, "extended").C_tan != 0
    # a case with a too-short wingbeat: clear error naming the file, nothing written
    bad = tmp_path / "bad"
    shutil.copytree(src, bad)
    for name in ("kinematics.t",):
        text = (bad / name).read_text().splitlines()
        (bad / name).write_text("\n".join(text[:200]) + "\n")
    out2 = tmp_path / "never.yaml"
    p = subprocess.run(exe + ["cdam", "fit", "--cfd", str(bad), "--out", str(out2), "--json"],
                       capture_output=True, text=True, cwd=REPO, timeout=300)
    assert p.returncode != 0
    assert p.stdout == ""
    assert "bad" in p.stderr and ("wingbeat" in p.stderr or "time column" in p.stderr)
    assert not out2.exists()


def test_cases_at_two_flight_velocities_get_a_kriging_model(tmp_path):
    """Plumbing of the velocity database: two velocity groups -> one set each + a Kriging model that
    reproduces them at the training velocities (a copy of the case with its mean flow changed)."""
    from tests.conftest import CFD_CASE, require_shared

    from flap_ros.fit.kriging import KrigingModel

    src = require_shared(CFD_CASE)
    other = tmp_path / "slower"
    shutil.copytree(src, other)
    rows = [line.split() for line in (other / "meanflow.t").read_text().splitlines() if line.strip()]
    (other / "meanflow.t").write_text("\n".join(f"{r[0]} {float(r[1]) * 0.8:.8e} {r[2]} {r[3]}" for r in rows) + "\n")
    res = cdam_fit.fit_cases([src, other], n_elements=12)
    assert len(res["groups"]) == 2
    km = KrigingModel.from_dict(res["kriging"]["model"])
    for g in res["groups"]:
        y, _ = km.predict(np.array([g["flight_velocity_B_hat"]]))
        expect = [g["models"]["thesis"]["coefficients"][k] for k in cdam.WING_TERMS]
        assert np.allclose(np.ravel(y), expect, rtol=1e-6, atol=1e-9)
    # the same case twice is one velocity group, fitted jointly
    res2 = cdam_fit.fit_cases([src, src], n_elements=12)
    assert len(res2["groups"]) == 1 and len(res2["groups"][0]["cases"]) == 2


def test_the_default_cfd_case_is_documented_and_missing_is_a_clear_error(tmp_path):
    """Without --cfd the fit reads $FLAP_ROS_CFD_CASE (here the public case, as --cfd would) and says where the
    public case comes from when there is none."""
    from tests.conftest import CFD_CASE, require_shared

    exe = [sys.executable, "-m", "flap_ros.cli.main", "cdam", "fit", "--elements", "12", "--json"]
    env = {k: v for k, v in os.environ.items() if k != "FLAP_ROS_CFD_CASE"}
    p = subprocess.run(exe, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert p.returncode == 2 and p.stdout == ""
    assert "no CFD case at ../shared/data/cfd_bumblebee_forward_wabbit" in p.stderr and "QSM-insects" in p.stderr
    src = require_shared(CFD_CASE)
    by_env = subprocess.run(exe, capture_output=True, text=True, cwd=tmp_path, timeout=300,
                            env=dict(env, FLAP_ROS_CFD_CASE=str(src)))
    given = subprocess.run(exe + ["--cfd", str(src)], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert by_env.returncode == 0 and given.returncode == 0, by_env.stderr + given.stderr
    assert json.loads(by_env.stdout)["models"] == json.loads(given.stdout)["models"]


def test_feathering_moment_against_the_cfd_pivot_moments(fit):
    """Issue 20: the moment about the feathering axis against moments_{left,right}wing.t on the held-out
    wingbeat. The thesis variant puts the force on the axis (no moment: r2 about 0); the extended one,
    with its centre of pressure, rotational damping and added-inertia moments, reaches r2 >= 0.8."""
    for side in ("right", "left"):
        th = fit["models"]["thesis"]["test"]
        assert abs(th["r2_feathering_moment"][side]) < 0.01
        assert th["feathering_moment"][side]["peak_abs_model"] == 0
        ex = fit["models"]["extended"]["test"]
        assert ex["r2_feathering_moment"][side] >= 0.8, ex["r2_feathering_moment"]
        fm = ex["feathering_moment"][side]
        assert abs(fm["peak_abs_model"] / fm["peak_abs_cfd"] - 1) < 0.2
    co = fit["models"]["extended"]["coefficients"]
    assert co["C_m_rd"] > 0 and co["C_m_am"] > 0          # dissipative, and a positive added inertia


def test_extended_moment_fit_recovers_known_coefficients(fit):
    """Synthetic round trip: moments made by the model itself give back its moment coefficients."""
    from tests.conftest import CFD_CASE

    case = load_case(CFD_CASE)
    geom = cdam_fit.case_geometry(case, 20)
    truth = cdam.WingCoefficients(C_T=1.3, C_R=1.7, C_D=3.1, C_rd=2.0, A_1=0.8, A_2=0.2, variant="extended",
                                  cp_d0=0.4, cp_d1=0.1, C_tan=0.2, C_tan_rot=0.05, C_m_rd=2.2, C_m_am=0.7)
    samples = []
    for side in F.SIDES:
        s = cdam_fit.wing_samples(case, side, case.wingbeat_mask(2))
        loads = cdam.wing_loads(geom, truth, *s.kin_inputs, rho=1.0)
        s.force_W, s.moment_W = loads.F_W.copy(), loads.M_hinge_W.copy()
        samples.append(s)
    ext = cdam_fit.fit_extended(geom, samples, truth.normal_vector)
    for k, v in ext.items():
        assert np.isclose(v, getattr(truth, k), rtol=1e-8), (k, v)
