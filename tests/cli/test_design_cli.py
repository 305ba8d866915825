"""``flap-ros design siso|modal``: JSON contract, figures, error handling, light import."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
import pytest

from flap_ros.cli import main as cli
from flap_ros.control import delayed_pd as dpd

REPO = Path(__file__).resolve().parents[2]
D_LONG = (np.array([[-4.47, 2.28, -5.99], [-0.15, -9.37, -0.69], [-10.7, 3.62, -31.2]]) * 1e-4).tolist()
W_LONG = (np.array([[0.29, -0.45, 6.55], [7.71, 0.00, -1.24], [1.66, -7.36, 9.84]]) * 1e-4).tolist()
BEE_ARGS = ["--frequency", "139", "--chord", "0.0041", "--uref", "10.05"]


def _run(capsys, argv):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def _pairs_ok(poles, n=4):
    assert len(poles) == n and all(len(p) == 2 and all(isinstance(v, float) for v in p) for p in poles)


def test_siso_json_contract(capsys):
    code, out, err = _run(capsys, ["design", "siso", "--damping", "0.46", "--delay", "0.96",
                                   "--kp", "0.2964", "--lam", "1.863", "--json"])
    assert code == 0, err
    assert out.count("\n") == 1
    r = json.loads(out)
    assert set(r) == {"closed_loop", "restoring", "restoring_unconstrained", "p_only", "evaluated", "check",
                      "input", "figures"}
    assert set(r["closed_loop"]) == {"kp", "lam", "t_cl", "poles"}
    assert set(r["restoring"]) == {"kp", "lam", "t_rt", "t_cl"}
    assert set(r["restoring_unconstrained"]) == {"kp", "lam", "t_rt", "t_cl"}
    assert set(r["p_only"]) == {"kp", "t_cl"}
    assert set(r["evaluated"]) == {"t_cl", "t_rt", "poles", "stable"}
    assert set(r["check"]) == {"restoring", "restoring_unconstrained"} and r["figures"] == []
    assert r["input"] == {"damping": 0.46, "delay": 0.96, "initial": "rate", "history": "constant",
                          "evaluated_gains": {"kp": 0.2964, "lam": 1.863}}
    _pairs_ok(r["closed_loop"]["poles"])
    _pairs_ok(r["evaluated"]["poles"])
    # the numbers are the library's (stroke units)
    cl = dpd.closed_loop_optimum(0.46, 0.96)
    assert r["closed_loop"]["t_cl"] == pytest.approx(cl.t_cl, rel=1e-12)
    assert r["closed_loop"]["poles"][0][0] == pytest.approx(-1 / cl.t_cl, rel=1e-9)
    ev = dpd.evaluate(0.46, 0.96, 0.2964, 1.863)
    assert r["evaluated"]["t_rt"] == pytest.approx(ev.t_rt, rel=1e-12)
    assert r["restoring_unconstrained"]["t_rt"] <= r["restoring"]["t_rt"] < ev.t_rt * 1.2
    # the verification on the exact delay equation, as --json and the table both report it
    for key in ("restoring", "restoring_unconstrained"):
        g = r[key]
        t, x = dpd.simulate_delayed_pd(0.46, 0.96, g["kp"], g["lam"], 3 * g["t_rt"] + 5 * 0.96, step=0.96 / 400)
        assert r["check"][key] == dpd.restoring_time_from_samples(t, x[:, 0])
    code, human, err = _run(capsys, ["design", "siso", "--damping", "0.46", "--delay", "0.96",
                                     "--kp", "0.2964", "--lam", "1.863"])
    assert code == 0, err
    for key in ("restoring", "restoring_unconstrained"):
        assert f"{r['check'][key]:.4g}" in human


def test_siso_figures_and_human_output(capsys, tmp_path):
    rl, mp = tmp_path / "rl.png", tmp_path / "map.png"
    code, out, err = _run(capsys, ["design", "siso", "--damping", "0.426", "--delay", "0.756",
                                   "--plot-root-locus", str(rl), "--plot-map", str(mp)])
    assert code == 0, err
    for f in (rl, mp):
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000
    assert "closed-loop optimum" in out and "exact-DDE restoring time" in out


@pytest.mark.parametrize("argv,msg", [
    (["--damping", "0.4", "--delay", "-1"], "delay"),
    (["--damping", "0.4", "--delay", "0"], "delay"),
    (["--damping", "nan", "--delay", "1"], "finite"),
    (["--damping", "0.4", "--delay", "1", "--kp", "0.2"], "together"),
], ids=["negative-delay", "zero-delay", "nan", "kp-without-lam"])
def test_siso_bad_input(capsys, argv, msg):
    code, out, err = _run(capsys, ["design", "siso", *argv, "--json"])
    assert code == 2 and out == "" and msg in err


def test_modal_json_contract(capsys, tmp_path):
    f = tmp_path / "long.yaml"
    f.write_text("D: " + json.dumps(D_LONG) + "\nW: " + json.dumps(W_LONG) + "\n")
    code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(f), *BEE_ARGS, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert {"eigenvalues", "P", "modes", "controller"} <= set(r)
    assert len(r["modes"]) == 3
    for m in r["modes"]:
        assert set(m) == {"lambda", "k", "tau", "poles", "t_cl"}
        _pairs_ok(m["poles"])
    P, lam = np.array(r["P"]), np.array(r["eigenvalues"])
    np.testing.assert_allclose(P @ np.array(D_LONG) @ np.linalg.inv(P), np.diag(lam), atol=1e-16)
    ctl = r["controller"]
    assert np.array(ctl["K_position"]).shape == (3, 3) and np.array(ctl["K_rate"]).shape == (3, 3)
    assert ctl["state"] == ["x", "z", "chi"]


def test_modal_separate_files_and_errors(capsys, tmp_path):
    d, w = tmp_path / "d.json", tmp_path / "w.yaml"
    d.write_text(json.dumps({"D": D_LONG}))
    w.write_text("W: " + json.dumps(W_LONG) + "\n")
    code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(d), "--effect-matrix", str(w),
                                   *BEE_ARGS, "--delay-strokes", "2", "--json"])
    assert code == 0, err
    assert json.loads(out)["rate_delay_strokes"] == 2.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("D: [[-1.0e-4, 0.0, 0.0], [0.0, -2.0e-4, 0.0]]\n")
    code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(bad), *BEE_ARGS, "--json"])
    assert code == 2 and out == "" and "square" in err and str(bad) in err
    sing = tmp_path / "singular.yaml"
    sing.write_text("D: [[-1.0e-4, 0.0], [0.0, 0.0]]\n")
    code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(sing), *BEE_ARGS])
    assert code == 2 and "singular" in err
    code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(tmp_path / "missing.yaml"),
                                   *BEE_ARGS])
    assert code == 2 and "missing.yaml" in err


def test_design_cli_import_is_light():
    code = ("import sys; import flap_ros.cli.design as m; "
            "print(sorted(k for k in ('numpy', 'scipy', 'matplotlib', 'control') if k in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_entry_point_prints_exactly_one_json_object():
    exe = Path(sys.executable).with_name("flap-ros")
    if not exe.exists():
        pytest.skip("flap-ros entry point not installed in this environment")
    res = subprocess.run([str(exe), "design", "siso", "--damping", "0.75", "--delay", "2.5", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert len(res.stdout.splitlines()) == 1
    assert set(json.loads(res.stdout)) == {"closed_loop", "restoring", "restoring_unconstrained", "p_only", "check",
                                           "input", "figures"}


@pytest.mark.parametrize("argv,msg", [
    (["--rate-delay-strokes", "-1"], "--rate-delay-strokes must be >= 0"),
    (["--evaluations", "0"], "--evaluations must be >= 1"),
    (["--restarts", "0"], "--restarts must be >= 1"),
    (["--gains", "/nonexistent/gains.yaml"], "gains.yaml"),
    (["--feedback", "predicted", "--rate-delay-strokes", "2"], "--feedback predicted predicts over one stroke"),
], ids=["negative-delay", "no-evaluations", "no-restarts", "missing-gains", "predictor-needs-one-stroke"])
def test_bound_bad_input(capsys, argv, msg):
    code, out, err = _run(capsys, ["design", "bound", "--plant", "averaged", *argv, "--json"])
    assert code == 2 and out == "" and msg in err


def test_bound_json_contract(capsys):
    """A tiny search on the averaged plant: the keys, six kicks of six DoFs, and the start included."""
    code, out, err = _run(capsys, ["design", "bound", "--plant", "averaged", "--evaluations", "12",
                                   "--restarts", "1", "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert set(r) >= {"restoring_strokes", "worst_fast_strokes", "worst_slow_strokes", "worst_kicked_strokes",
                      "spectral_radius", "start_objective", "objective", "G_pos", "G_att", "settings", "plant"}
    assert len(r["restoring_strokes"]) == 6 and all(len(v) == 6 for v in r["restoring_strokes"].values())
    assert r["objective"] <= r["start_objective"] + 1e-12 and r["spectral_radius"] < 1


@pytest.mark.parametrize("argv,msg", [
    (["--rate-delay-strokes", "-1"], "--rate-delay-strokes must be >= 0"),
    (["--vision-delay-strokes", "-2"], "--position-delay-strokes must be >= 0"),
    (["--attitude-damping", "nan"], "--attitude-damping must be finite"),
    (["--axis", "roll", "--attitude-damping", "0.1"], "give it or --attitude-damping/--position-damping"),
    (["--config", "config/bumblebee.yaml"], "--config is the insect of --axis"),
    (["--axis", "pitch", "--config", "/nonexistent/insect.yaml"], "insect.yaml"),
    (["--slow-target", "0"], "--slow-target must be > 0"),
    (["--evaluations", "0"], "--evaluations must be >= 1"),
    (["--substeps", "0"], "--substeps must be >= 1"),
    (["--delay-strokes", "0.25"], "rate_delay_strokes must be >= 0 strokes and a whole multiple of 1/substeps"),
    (["--vision-delay-strokes", "0.5", "--substeps", "3"], "a whole multiple of 1/substeps = 1/3"),
    (["--delay-strokes", "inf"], "--rate-delay-strokes must be finite"),
], ids=["negative-delay", "negative-vision-delay", "nan-damping", "axis-and-damping", "config-without-axis",
                      "missing-insect", "no-slow-target",
        "no-evaluations", "no-substeps", "delay-off-the-samples", "vision-delay-off-the-samples", "infinite-delay"])
def test_cascade_bad_input(capsys, argv, msg):
    code, out, err = _run(capsys, ["design", "cascade", *argv, "--json"])
    assert code == 2 and out == "" and msg in err


def test_cascade_unknown_timing_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["design", "cascade", "--timing", "half_stroke"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_cascade_json_contract_and_human_output(capsys):
    """A tiny search: the keys, both kicks with both times, the settings echoed; the human form."""
    argv = ["design", "cascade", "--evaluations", "30", "--restarts", "1", "--seed", "2"]
    code, out, err = _run(capsys, [*argv, "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert set(r) >= {"worst_attitude_strokes", "worst_position_strokes", "restoring_strokes", "gains",
                      "spectral_radius", "objective", "start_objective", "evaluations", "settings"}
    assert set(r["restoring_strokes"]) == {"attitude_rate", "position_velocity"}
    assert all(set(v) == {"attitude", "position"} for v in r["restoring_strokes"].values())
    assert r["settings"]["timing"] == "per_stroke" and r["settings"]["seed"] == 2
    assert r["settings"]["rate_delay_strokes"] == 1 and isinstance(r["settings"]["rate_delay_strokes"], int)
    assert r["objective"] <= r["start_objective"] and r["spectral_radius"] < 1
    code, out, err = _run(capsys, [*argv, "--direct-only", "--timing", "continuous"])
    assert code == 0, err
    assert "attitude PD alone" in out and "thesis' design loop" in out and "position" not in out.split("gains")[1]


def test_cascade_axis_takes_the_insects_damping(capsys):
    """--axis roll: c_a and c_p from the linearised hover, per stroke (the diagonal of D and the y drag
    times the stroke time); --axis yaw: no position loop."""
    from flap_ros.flight.linearize import linearize
    from flap_ros.flight.cycle import CycleAverager

    L = linearize(CycleAverager.from_insect(n_samples=256))
    code, out, err = _run(capsys, ["design", "cascade", "--axis", "roll", "--evaluations", "20", "--restarts", "1",
                                   "--json"])
    assert code == 0, err
    r = json.loads(out)
    T = r["axis"]["t_stroke"]
    assert T == pytest.approx(1.0 / 139.0 / (0.0041 / 10.05), rel=1e-3)       # f, c_m, U_ref of Table 2.1
    assert r["settings"]["attitude_damping"] == pytest.approx(-L["six_dof"]["D"][1][1] * T, rel=1e-9)
    assert r["settings"]["position_damping"] == pytest.approx(-L["xy"]["day_dvy"] * T, rel=1e-9)
    assert r["settings"]["attitude_damping"] > 0 and not r["settings"]["direct_only"]
    code, out, err = _run(capsys, ["design", "cascade", "--axis", "yaw", "--evaluations", "20", "--restarts", "1"])
    assert code == 0, err
    assert "attitude PD alone with the damping of Bombus ignitus's yaw" in out


def test_old_delay_flags_are_deprecated_aliases_of_the_one_name(capsys, tmp_path):
    """--delay-strokes / --vision-delay-strokes still work, mean --rate-delay-strokes /
    --position-delay-strokes, and say so in --help."""
    f = tmp_path / "long.yaml"
    f.write_text("D: " + json.dumps(D_LONG) + "\nW: " + json.dumps(W_LONG) + "\n")
    outs = []
    for flag in ("--rate-delay-strokes", "--delay-strokes"):
        code, out, err = _run(capsys, ["design", "modal", "--damping-matrix", str(f), *BEE_ARGS, flag, "2", "--json"])
        assert code == 0, err
        outs.append(json.loads(out))
    assert outs[0] == outs[1] and outs[0]["rate_delay_strokes"] == 2.0
    for sub in ("pd", "tune", "bound", "cascade"):
        with pytest.raises(SystemExit):
            cli.main(["design", sub, "--help"])
        text = re.sub(r"-\s+", "-", " ".join(capsys.readouterr().out.split()))    # argparse wraps at hyphens
        assert "--rate-delay-strokes RATE_DELAY_STROKES, --delay-strokes RATE_DELAY_STROKES" in text, sub
        assert "--delay-strokes: deprecated alias" in text and "--vision-delay-strokes: deprecated alias" in text, sub


def test_design_pd_law_predictive_writes_a_gains_file_the_controller_takes(capsys, tmp_path):
    """`design pd --law predictive` (a tiny search: the contract, not the design) identifies the stroke map at the
    controlled hover, writes a law: predictive file with its provenance and the hover of the insect; the
    controller loads it and flies it; a bad option is refused before any work."""
    from flap_ros.core.laws import load_gains, make_controller
    from flap_ros.core.params import load_insect
    from flap_ros.core.predictive import PredictiveController

    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--command-fraction", "1.5"])
    assert code == 2 and "--command-fraction" in err
    f = tmp_path / "pred.yaml"
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--evaluations", "2", "--restarts", "1",
                                   "--out", str(f), "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert r["law"] == "predictive" and r["out"] == str(f) and len(r["search"]["peak_command_rad"]) == 5
    g = load_gains(f)
    assert "--law predictive" in g.provenance.command and "identified stroke map" in g.provenance.plant
    insect = load_insect(None)
    assert g.hover.frequency_hz == insect.hover().frequency_hz
    assert isinstance(make_controller(g, insect), PredictiveController)
    assert f.read_text().startswith("# Controller gains of the predictive law")
    # the mean feathering angle is a longitudinal command by default, limited to the range the design keeps
    assert r["search"]["settings"]["longitudinal_commands"] == ["amplitude", "mean_positional", "mean_feathering"]
    assert g.limits.mean_feathering_max_deg == 20.0 and "mean_feathering" in g.source


def test_design_pd_longitudinal_commands_choose_the_rows_the_search_fills(capsys, tmp_path):
    """`--longitudinal-commands amplitude mean_positional` is the thesis' six-DoF set: the mean feathering row of G
    stays zero and the file sets no limit on it; a repeated name is refused before any work."""
    from flap_ros.control.predictive_design import feedback_blocks

    assert feedback_blocks()[0][0] == (0, 1, 4) and feedback_blocks(("mean_positional", "amplitude"))[0][0] == (0, 1)
    assert feedback_blocks()[1] == ((2, 3), (1, 3, 5, 7, 9, 11), ("kick_vy", "kick_wx", "kick_wz"))
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--longitudinal-commands", "amplitude",
                                   "amplitude"])
    assert code == 2 and "--longitudinal-commands" in err and "distinct" in err
    f = tmp_path / "four.yaml"
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--evaluations", "2", "--restarts", "1",
                                   "--longitudinal-commands", "amplitude", "mean_positional", "--out", str(f), "--json"])
    assert code == 0, err
    data = yaml.safe_load(f.read_text())
    assert np.all(np.array(data["feedback"]["G"])[4] == 0.0) and "mean_feathering_max_deg" not in data["limits"]
    # a command left out feeds nothing of x, z and pitch back, though the start PD's feedback used it
    f = tmp_path / "no_positional.yaml"
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--evaluations", "2", "--restarts", "1",
                                   "--longitudinal-commands", "amplitude", "mean_feathering", "--out", str(f), "--json"])
    assert code == 0, err
    data = yaml.safe_load(f.read_text())
    G = np.array(data["feedback"]["G"])
    assert np.all(G[1, [0, 2, 4, 6, 8, 10]] == 0.0) and np.any(G[0, [0, 2, 4, 6, 8, 10]] != 0.0)
    assert data["limits"]["mean_feathering_max_deg"] == 20.0


def test_design_pd_forward_model_physics_names_the_model_and_its_insect(capsys, tmp_path):
    """`--forward-model physics` writes model.kind physics_one_stroke and, with --config, the insect file relative
    to the gains file; the controller it makes predicts with that insect's physics."""
    import shutil

    from flap_ros.core.laws import load_gains, make_controller
    from flap_ros.core.params import load_insect

    cfg = Path(__file__).resolve().parents[2] / "config"
    f = tmp_path / "gains" / "pred.yaml"
    f.parent.mkdir()
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--forward-model", "physics",
                                   "--config", str(cfg / "bumblebee.yaml"), "--evaluations", "2", "--restarts", "1",
                                   "--out", str(f), "--json"])
    assert code == 0, err
    model = yaml.safe_load(f.read_text())["model"]
    assert model["kind"] == "physics_one_stroke" and not Path(model["insect"]).is_absolute()
    g = load_gains(f)
    assert Path(g.model.insect) == (cfg / "bumblebee.yaml").resolve()
    ctrl = make_controller(g, load_insect(None))
    assert ctrl.internal_model is not None
    moved = tmp_path / "a" / "b" / "c" / "d" / "pred.yaml"
    moved.parent.mkdir(parents=True)
    shutil.copy(f, moved)                          # the relative insect path no longer resolves: named
    with pytest.raises(Exception, match=r"model\.insect"):
        load_gains(moved)


def test_design_pd_start_feedback_puts_blocks_together_and_search_none_keeps_them(capsys, tmp_path):
    """`--start-feedback BLOCK=FILE` takes that block's entries of G from a predictive file; `--search-blocks none`
    writes the start itself (two designs' blocks put together), a searched block starts from its start; bad
    values are refused before any work."""
    from flap_ros.control.predictive_design import feedback_blocks

    cfg = Path(__file__).resolve().parents[2] / "config"
    lin, con = cfg / "controller_gains_predictive_linear.yaml", cfg / "controller_gains_predictive_contractive.yaml"
    for bad in (["--start-feedback", "middle=" + str(lin)], ["--start-feedback", str(lin)],
                ["--search-blocks", "none", "lateral"]):
        code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", *bad])
        assert code == 2 and ("--start-feedback" in err or "--search-blocks" in err), (bad, err)
    code, out, err = _run(capsys, ["design", "pd", "--start-feedback", "all=" + str(lin)])
    assert code == 2 and "options of --law predictive" in err
    f = tmp_path / "spliced.yaml"
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--evaluations", "2", "--restarts", "1",
                                   "--start-feedback", f"longitudinal={lin}", "--start-feedback", f"lateral={con}",
                                   "--search-blocks", "none", "--out", str(f), "--json"])
    assert code == 0, err
    G = np.array(yaml.safe_load(f.read_text())["feedback"]["G"])
    G_lin = np.array(yaml.safe_load(lin.read_text())["feedback"]["G"])
    G_con = np.array(yaml.safe_load(con.read_text())["feedback"]["G"])
    (rl, cl, _), (ra, ca, _) = feedback_blocks()
    assert np.array_equal(G[np.ix_(rl, cl)], G_lin[np.ix_(rl, cl)]) and np.array_equal(G[np.ix_(ra, ca)], G_con[np.ix_(ra, ca)])
    src = yaml.safe_load(f.read_text())["source"]
    assert "no search: the start itself, started with the longitudinal from" in src and "not searched" in src
    f2 = tmp_path / "lat.yaml"
    code, out, err = _run(capsys, ["design", "pd", "--law", "predictive", "--evaluations", "3", "--restarts", "1",
                                   "--start-feedback", f"all={f}", "--search-blocks", "lateral", "--out", str(f2), "--json"])
    assert code == 0, err
    G2 = np.array(yaml.safe_load(f2.read_text())["feedback"]["G"])
    assert np.array_equal(G2[np.ix_(rl, cl)], G[np.ix_(rl, cl)])          # the block not searched: kept


def test_design_schedule_writes_a_scheduled_file_from_a_near_and_a_far_one(capsys, tmp_path):
    """`design schedule`: the near file's G near hover, the far file's away from it and its PD blend (in its own
    scales); the controller takes the file; files of another model, or without the far PD, are refused."""
    import copy

    from flap_ros.core.laws import load_gains, make_controller
    from flap_ros.core.params import load_insect

    cfg = Path(__file__).resolve().parents[2] / "config"
    near, far = cfg / "controller_gains_predictive_near.yaml", cfg / "controller_gains_predictive_contractive.yaml"
    f = tmp_path / "sched.yaml"
    code, out, err = _run(capsys, ["design", "schedule", "--near", str(near), "--far", str(far), "--from", "1",
                                   "--to", "1.5", "--out", str(f), "--json"])
    assert code == 0, err
    g = load_gains(f)
    d_far, d_near = yaml.safe_load(far.read_text()), yaml.safe_load(near.read_text())
    assert g.feedback.structure == "scheduled" and g.feedback.far.blend_to == 1.5
    assert np.array_equal(np.array(g.feedback.G), np.array(d_near["feedback"]["G"]))
    assert np.array_equal(np.array(g.feedback.far.G), np.array(d_far["feedback"]["G"]))
    assert list(g.fallback.state_scale) == d_far["prediction"]["state_scale"]
    assert list(g.prediction.state_scale) == d_near["prediction"]["state_scale"]
    assert "design schedule" in g.provenance.command and make_controller(g, load_insect(None)) is not None
    shipped = yaml.safe_load((cfg / "controller_gains_predictive.yaml").read_text())   # the shipped file is this
    mine = yaml.safe_load(f.read_text())
    for key in ("hover", "model", "feedback", "prediction", "fallback", "limits"):
        assert mine[key] == shipped[key], key
    r = json.loads(out)
    assert r["recursion_spectral_radius"] > 1.0 > r["far_recursion_spectral_radius"]
    code, out, err = _run(capsys, ["design", "schedule", "--near", str(cfg / "controller_gains_predictive_linear.yaml"),
                                   "--far", str(far), "--out", str(tmp_path / "x.yaml")])
    assert code == 2 and ("must share the forward model" in err or "same hover" in err)   # another model
    d = copy.deepcopy(d_far)
    d.pop("fallback")
    nofb = tmp_path / "nofb.yaml"
    nofb.write_text(yaml.safe_dump(d))
    code, out, err = _run(capsys, ["design", "schedule", "--near", str(near), "--far", str(nofb), "--out",
                                   str(tmp_path / "y.yaml")])
    assert code == 2 and "no fallback" in err
    code, out, err = _run(capsys, ["design", "schedule", "--near", str(f), "--far", str(far), "--out",
                                   str(tmp_path / "w.yaml")])
    assert code == 2 and "already 'scheduled'" in err
    code, out, err = _run(capsys, ["design", "schedule", "--near", str(far), "--far", str(far), "--from", "2",
                                   "--to", "1", "--out", str(tmp_path / "z.yaml")])
    assert code == 2 and "--from" in err
