"""Elastic wing hinges (thesis chapter 3): the hinge-study point function, its sweep and CLI, and the
three-spring hinge's rigid-vs-elastic power comparison. Few, short points (2 shared cores)."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from flap_ros.studies import hinge_study as hs
from flap_ros.studies import sweep
from flap_ros.core.config import ConfigError
from flap_ros.core.hinges import K0_N_M
from flap_ros.core.params import load_insect

FAST = dict(max_strokes=24, fft_strokes=8, n_elements=12)


def _independent_elevation_inertia_and_phi_rate():
    """I about the elevation axis at eta = 90 deg (wing z through the hinge) from Table 2.1's central
    inertia by the parallel-axis theorem, and the cycle mean of phi'^2 of the trimmed hover kinematics."""
    ins = load_insect()
    m = ins.morphology
    c = m.wing_cg_W
    I_H = m.wing_inertia_tensor_W + m.wing_mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    hk = ins.hover()
    t = np.arange(2000) / 2000 / hk.frequency_hz
    phid = np.asarray(hk.evaluate(t)[1])[0]
    return I_H, float(np.mean(phid ** 2)), hk.frequency_hz


def test_vacuum_deviation_frequency_is_the_natural_frequency():
    """Fig. 3.5a in vacuum: the deviation's dominant frequency is (1/2 pi) sqrt(k_theta / I) within the
    FFT resolution where the stroke's centrifugal stiffness (I_xx - I_yy) <phi'^2> is negligible, and the
    stiffened relation where it is not (there the plain formula is off by several bins)."""
    I_H, phid2, f = _independent_elevation_inertia_and_phi_rate()
    I = I_H[2, 2]
    k_c = (I_H[0, 0] - I_H[1, 1]) * phid2
    assert 15 * K0_N_M < k_c < 20 * K0_N_M                          # ~18 k0 for our hover
    # stiff: k_c / k < 1 %, the plain formula holds within one bin
    single = dict(damping_eta=0.0, eta_rest_deg=90.0)                # the single-spring model of section 3.3
    r = hs.hinge_point(2000.0, 100.0, "vacuum", max_strokes=24, fft_strokes=16, steps_per_stroke=200, **single)
    df = r["fft_resolution_hz"]
    assert math.isclose(df, f / 16, rel_tol=1e-9)
    f_plain = math.sqrt(2000 * K0_N_M / I) / (2 * math.pi)
    assert math.isclose(r["f_theta_natural_hz"], f_plain, rel_tol=1e-9)
    assert abs(r["f_theta_dominant_hz"] - f_plain) <= df, (r["f_theta_dominant_hz"], f_plain, df)
    assert not r["periodic"]                                        # undamped: the free oscillation persists
    # soft: the stroke's centrifugal stiffness moves the frequency by ~16 %
    r = hs.hinge_point(50.0, 100.0, "vacuum", max_strokes=24, fft_strokes=16, **single)
    f_plain = math.sqrt(50 * K0_N_M / I) / (2 * math.pi)
    f_stiff = math.sqrt((50 * K0_N_M + k_c) / I) / (2 * math.pi)
    assert math.isclose(r["f_theta_natural_stiffened_hz"], f_stiff, rel_tol=1e-3)
    assert abs(r["f_theta_dominant_hz"] - f_stiff) <= df
    assert abs(r["f_theta_dominant_hz"] - f_plain) > 2 * df
    assert r["vertical_force_N"] == 0.0 and r["mean_aero_power_W"] == 0.0


def test_air_reaches_a_periodic_state_with_harmonic_spectrum():
    r = hs.hinge_point(190.0, 1.0, "air", **FAST)
    assert r["periodic"] and r["strokes_to_periodic"] <= FAST["max_strokes"] - FAST["fft_strokes"]
    assert r["stroke_change_deg"] < r["tol_deg"]
    assert r["strokes_run"] == r["strokes_to_periodic"] + FAST["fft_strokes"]
    # a periodic motion has only harmonics of the flapping frequency
    for key in ("f_theta_dominant_hz", "f_eta_dominant_hz"):
        n = r[key] / r["f_flap_hz"]
        assert n >= 1 and abs(n - round(n)) < 1e-9, (key, n)
    spec = np.array(r["theta_spectrum_deg"])
    assert spec.size == 10 * FAST["fft_strokes"] + 1
    harmonic = spec[::FAST["fft_strokes"]]
    assert spec.sum() - harmonic.sum() < 1e-3 * harmonic.sum()
    # power bookkeeping: the passive springs only return what they store, the springs' timing decides
    # how much positive power they shave; the eq. 3.1 stroke spring in parallel saves more
    assert r["power_W"] > 0 and r["power_rigid_W"] > 0
    assert r["power_saving"] == pytest.approx(1 - r["power_W"] / r["power_rigid_W"])
    assert r["power_saving_stroke_spring"] > r["power_saving"]
    assert r["power_efficiency_N_per_W"] == pytest.approx(r["vertical_force_N"] / r["power_W"])
    assert 0 < r["elevation_amplitude_deg"] < 30 and 0 < r["feathering_amplitude_deg"] < 360


def test_bad_and_diverging_points_fail_with_reasons_and_the_sweep_goes_on(tmp_path):
    for bad, msg in ((dict(k_theta_k0=0.0), "k_theta must be > 0"), (dict(k_theta_k0=100.0, k_eta_k0=-1.0),
                                                                      "k_eta must be > 0"),
                     (dict(k_theta_k0=float("nan")), "finite"), (dict(k_theta_k0=100.0, medium="water"), "medium")):
        with pytest.raises(hs.HingeStudyError, match=msg):
            hs.hinge_point(**bad)
    pts = hs.study_points([-5.0, 190.0, 1e7], [1.0], ["air"], **FAST)
    res = sweep.run_sweep(hs.POINT_FUNCTION, pts, tmp_path, workers=1, progress=False)
    assert res.failed == 2 and res.ran == 3
    neg, ok, stiff = res.rows
    assert neg["status"] == "failed" and "k_theta must be > 0" in neg["reason"]
    assert stiff["status"] == "failed" and "diverged" in stiff["reason"] and "stroke 1" in stiff["reason"]
    assert ok["status"] == "ok" and ok["results"]["periodic"]
    with (tmp_path / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert [t["status"] for t in table] == ["failed", "ok", "failed"]


def test_two_point_sweep_with_two_workers_matches_direct_calls(tmp_path):
    pts = hs.study_points([90.0, 400.0], [1.0], ["air"], **FAST)
    res = sweep.run_sweep(hs.POINT_FUNCTION, pts, tmp_path, workers=2, progress=False)
    assert res.workers == 2 and res.failed == 0 and res.ran == 2
    for row, p in zip(res.rows, pts):
        direct = hs.hinge_point(**p)
        assert row["results"] == json.loads(json.dumps(direct))      # bit-identical, JSON-safe
    again = sweep.run_sweep(hs.POINT_FUNCTION, pts, tmp_path, workers=2, progress=False)
    assert again.reused == 2 and again.ran == 0


def test_cli_json_contract(tmp_path, capsys):
    from flap_ros.cli.main import main

    png = tmp_path / "hinge.png"
    code = main(["sweep", "hinge", "--k-theta=-1,190,400", "--medium", "air", "--max-strokes", "24",
                 "--fft-strokes", "8", "--n-elements", "12", "--json", "--out", str(tmp_path / "out"),
                 "--plot", str(png), "--workers", "1", "--wing", "config"])
    out = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out)                                            # exactly one JSON object
    s = doc["summary"]
    assert (s["points"], s["failed"], s["ran"], s["backend"]) == (3, 1, 3, "local")
    assert set(s["files"]) == {"csv", "json", "journal"}
    rows = doc["rows"]
    assert [r["point"]["k_theta_k0"] for r in rows] == [-1.0, 190.0, 400.0]
    assert rows[0]["status"] == "failed" and "must be > 0" in rows[0]["reason"]
    for r in rows[1:]:
        v = r["results"]
        for key in ("elevation_amplitude_deg", "feathering_amplitude_deg", "vertical_force_N", "power_W",
                    "power_efficiency_N_per_W", "power_saving", "f_theta_dominant_hz", "f_eta_dominant_hz",
                    "f_theta_natural_hz", "fft_resolution_hz", "stroke_change_deg"):
            assert isinstance(v[key], float) and math.isfinite(v[key]), key
        assert isinstance(v["periodic"], bool) and isinstance(v["theta_spectrum_deg"], list)
        # the default hinge is the thesis' whole feathering model, eq. 3.2 (spring, damper, rest angle)
        d = hs.feathering_defaults()
        assert r["point"]["medium"] == "air" and r["point"]["k_eta_k0"] == pytest.approx(5.27e-6 / K0_N_M)
        assert (r["point"]["damping_eta"], r["point"]["eta_rest_deg"]) == (8.51e-10, d["eta_rest_deg"])
        assert "wing" not in r["point"] and r["point"]["wing_mass"] == "planform"
    assert doc["plot"] == str(png) and png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # an invalid range is refused before anything runs
    assert main(["sweep", "hinge", "--k-theta", "1:2", "--json"]) == 2
    err = capsys.readouterr()
    assert err.out == "" and "--k-theta" in err.err and "START:STOP:N" in err.err
    # a missing wing file is refused before anything runs, naming the file and the way out
    assert main(["sweep", "hinge", "--k-theta", "190", "--wing", str(tmp_path / "absent.ini"), "--json"]) == 2
    err = capsys.readouterr()
    assert err.out == "" and "absent.ini" in err.err and "--wing config" in err.err
    assert main(["sweep", "hinge", "--k-theta", "190", "--wing", "config", "--leading-edge-mass-bias", "1.5"]) == 2
    assert "leading_edge_mass_bias" in capsys.readouterr().err


def test_ttswhm_config_mapping_and_power_saving(tmp_path):
    cfg = hs.load_ttswhm()
    tv = cfg.thesis_values
    assert (tv.K_phi_N_m_per_rad, tv.k_eta_N_m_per_rad, tv.k_theta_N_m_per_rad) == (3.28e-5, 5.27e-6, 1.16e-4)
    # thesis -> ours: positional angle reversed, feathering from the perpendicular position
    assert math.isclose(math.degrees(cfg.phi_0_rad), -16.8)
    assert math.isclose(math.degrees(cfg.eta_0_rad), 88.3)
    h = cfg.hinges()
    assert h.phi.mode == "driven_spring" and h.phi.drive == 1.89e-5
    assert h.theta.mode == "minimal_elevation" and h.theta.damping_inside == -0.63e-8
    assert h.eta.mode == "spring" and h.eta.damping == 8.51e-10
    bad = tmp_path / "t.yaml"
    bad.write_text(hs.default_ttswhm_path().read_text().replace("K_phi_N_m_per_rad:", "K_phy_N_m_per_rad:"))
    with pytest.raises(ConfigError, match="thesis_values.K_phy_N_m_per_rad"):
        hs.load_ttswhm(bad)
    r = hs.ttswhm_power_comparison(n_elements=12, strokes=2)
    assert 0.05 < r["power_saving"] < 0.35, r
    assert r["power_elastic_W"] < r["power_rigid_W"]
    assert r["saving_stroke_only"] > r["power_saving"] > 0           # the damper of eq. 3.2 costs power
    assert r["saving_elevation_only"] == 0.0                          # our hover has no elevation
    # mean actuator power = mean aerodynamic power + what the damper dissipates (inertial and elastic
    # powers average out over a stroke)
    assert r["mean_actuator_power_W"] > r["mean_aero_power_W"] > 0


def test_hinge_sweep_on_a_dask_cluster_on_loopback(tmp_path, capsys):
    """``flap-ros sweep hinge --scheduler``: the same points on a dask.distributed LocalCluster (127.0.0.1)
    give the same results as the local run."""
    distributed = pytest.importorskip("distributed")
    from flap_ros.cli.main import main

    argv = ["sweep", "hinge", "--k-theta=-1,400", "--medium", "air", "--max-strokes", "24", "--fft-strokes", "8",
            "--n-elements", "12", "--json", "--wing", "config"]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert main(argv + ["--scheduler", cluster.scheduler_address]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["summary"]["backend"] == "dask" and doc["summary"]["failed"] == 1
    direct = hs.hinge_point(**doc["rows"][1]["point"])
    assert doc["rows"][1]["results"] == json.loads(json.dumps(direct))


def test_passive_wing_supports_the_weight_on_the_cfd_wing_and_why():
    """Issue 20 / section 3.3 at 190 k0 on the public CFD case's digitized wing with eq. 3.2's feathering
    hinge: the passive feathering stays in the bumblebee's range and the wings carry the weight when the
    wing's inertia comes from its planform (centre of mass behind the feathering axis); with Table 2.1's
    centre of mass (0.9 mm AHEAD of the axis) the same wing rotates late and carries a fraction of it."""
    from tests.conftest import require_shared
    from flap_ros.cli.sweep import DEFAULT_LEADING_EDGE_MASS_BIAS, DEFAULT_WING
    from pathlib import Path

    wing = str(require_shared(Path(__file__).resolve().parents[2] / DEFAULT_WING))
    kw = dict(max_strokes=40, fft_strokes=8, wing=wing)
    ins = hs._insect(None, wing, "planform", DEFAULT_LEADING_EDGE_MASS_BIAS)
    assert ins.morphology.wing_cg_W_m[0] < 0                         # behind the feathering axis
    r = hs.hinge_point(190.0, medium="air", leading_edge_mass_bias=DEFAULT_LEADING_EDGE_MASS_BIAS, **kw)
    assert r["periodic"]
    assert 90 <= r["feathering_amplitude_deg"] <= 140, r["feathering_amplitude_deg"]
    assert r["vertical_force_per_weight"] >= 0.9, r["vertical_force_per_weight"]
    table = hs.hinge_point(190.0, medium="air", wing_mass="table", **kw)
    assert table["vertical_force_per_weight"] < 0.5 * r["vertical_force_per_weight"]
