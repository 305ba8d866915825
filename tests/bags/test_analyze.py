"""bag_metrics and ``flap-ros analyze``/``compare`` against a synthetic flight with a known analytic response.

The bag (tests/bags/test_analyze_synthetic.py) is written by flap_ros' BagWriter: damped
oscillations, an overdamped return and a ramp that never returns, each with a stroke-periodic
ripple, after a kick announced on /flap/applied/*. References come from the closed forms on a
fine grid; the analysis reads the sampled bag without rclpy.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flap_ros.bags import metrics as bm
from flap_ros.bags import reader as br
from flap_ros.cli.main import main
from tests.bags.test_analyze_synthetic import (
    COMMAND_NAMES,
    HOVER_PITCH_RAD,
    T_S,
    deviation,
    reference,
    ripple,
    write_synthetic_flight,
)

pytest.importorskip("rclpy")   # the bags are serialized with rclpy; the analysis itself does not use it

REQUIRED_DOF_KEYS = {"peak", "t_peak", "t_restore_s", "t_restore_strokes", "overshoot"}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return write_synthetic_flight(tmp_path_factory.mktemp("flight") / "run")


@pytest.fixture(scope="module")
def analysis(flight):
    return bm.analyze_bag(flight.path)


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# ----------------------------------------------------------------------------- per DoF
@pytest.mark.parametrize("dof", ["x", "y", "z", "roll", "pitch"])
def test_restoring_metrics_match_the_closed_form(analysis, dof):
    """Peak, its time, 5 % restoring time, overshoot and time constant of the sampled, rippled,
    cycle-averaged bag agree with the analytic response (tolerances: the one-stroke mean lowers
    a sharp peak by a few %, sampling is T/20)."""
    m = analysis.report["dofs"][dof]
    ref = reference(dof, m["t_end_s"])
    assert m["cycle_averaged"] is True
    assert m["peak"] == pytest.approx(ref.peak, rel=0.04)
    assert m["t_peak"] == pytest.approx(ref.t_peak, abs=0.1 * T_S)
    assert m["restored"] is True
    assert m["t_restore_s"] == pytest.approx(ref.t_restore_s, abs=0.1 * T_S)
    assert m["t_restore_strokes"] == pytest.approx(ref.t_restore_s / T_S, abs=0.1)
    assert m["overshoot"] == pytest.approx(ref.overshoot, abs=0.005)
    assert m["time_constant_s"] == pytest.approx(ref.tau_s, rel=0.02)
    assert m["time_constant_strokes"] == pytest.approx(ref.tau_s / T_S, rel=0.02)
    assert m["t_perturbation_s"] == pytest.approx(10 * T_S, abs=1e-9)


def test_value_before_is_the_hover_value_and_units(analysis):
    dofs = analysis.report["dofs"]
    assert set(dofs) == {"x", "y", "z", "roll", "pitch", "yaw"}
    for dof, m in dofs.items():
        assert REQUIRED_DOF_KEYS <= set(m)
        assert m["unit"] == ("m" if dof in "xyz" else "rad")
    # the ripple averages out exactly over a stroke; hover pitch is -45 deg in REP-103
    assert dofs["pitch"]["value_before"] == pytest.approx(HOVER_PITCH_RAD, abs=1e-9)
    for dof in ("x", "y", "z", "roll", "yaw"):
        assert dofs[dof]["value_before"] == pytest.approx(0.0, abs=1e-9)


def test_a_deviation_that_never_returns_has_no_restoring_time(analysis):
    yaw = analysis.report["dofs"]["yaw"]
    assert yaw["restored"] is False
    assert yaw["t_restore_s"] is None and yaw["t_restore_strokes"] is None
    assert yaw["time_constant_s"] is None
    assert yaw["t_peak"] == pytest.approx(yaw["t_end_s"])


def test_raw_samples_without_ripple_match_to_sample_resolution():
    """dof_metrics on arrays (no bag, no cycle average): exact to the sampling interval."""
    n = 20
    t = np.arange(0, 60 * n + 1) * (T_S / n)
    t_p = 10 * T_S
    arrays = {"t_s": t, **{d: deviation(d, t - t_p) for d in ("x", "z", "roll")}}
    got = bm.dof_metrics(arrays, t_perturbation_s=t_p, stroke_period_s=T_S, cycle_average=False)
    assert set(got) == {"x", "z", "roll"}
    for dof, m in got.items():
        ref = reference(dof, m["t_end_s"])
        assert m["cycle_averaged"] is False
        assert m["peak"] == pytest.approx(ref.peak, rel=0.005)
        assert m["t_restore_s"] == pytest.approx(ref.t_restore_s, abs=T_S / n)
        assert m["overshoot"] == pytest.approx(ref.overshoot, abs=0.002)
        assert m["time_constant_s"] == pytest.approx(ref.tau_s, rel=0.01)


def test_rounding_noise_is_no_deviation():
    """A DoF a symmetric run leaves alone (deviation ~1e-16) is restored at once, not 'not restored'."""
    t = np.arange(0, 1201) * (T_S / 20)
    noise = 1e-16 * np.sin(np.arange(t.size) * 1.7) * np.linspace(1, 3, t.size)
    m = bm.dof_metrics({"t_s": t, "y": noise}, t_perturbation_s=10 * T_S, stroke_period_s=T_S)["y"]
    assert m["restored"] is True and m["t_restore_s"] == 0.0 and m["time_constant_s"] is None
    assert "below the resolution" in m["time_constant_method"]


def test_pure_exponential_restores_at_tau_ln20():
    """d = A e^(-t/tau) after a step: the 5 % time is tau ln 20, the fitted time constant tau."""
    tau = 3 * T_S
    t = np.linspace(0.0, 40 * T_S, 8001)
    m = bm.response_metrics(t, 0.01 * np.exp(-t / tau), 0.0, T_S, value_before=0.0, unit="m")
    assert m["peak"] == pytest.approx(0.01) and m["t_peak"] == 0.0
    assert m["t_restore_s"] == pytest.approx(tau * math.log(20), abs=1e-6 * T_S + 40 * T_S / 8000)
    assert m["t_restore_strokes"] == pytest.approx(3 * math.log(20), abs=0.01)
    assert m["overshoot"] == 0.0
    assert m["time_constant_s"] == pytest.approx(tau, rel=1e-9)


def test_cycle_average_removes_a_stroke_periodic_ripple_exactly():
    n = 24
    t = np.arange(0, 10 * n + 1) * (T_S / n)
    rip = ripple("pitch", t)
    avg = bm.cycle_average(t, rip + 0.3, T_S)
    ok = np.isfinite(avg)
    assert ok.sum() == t.size - n       # half a stroke lost at each end
    np.testing.assert_allclose(avg[ok], 0.3, atol=1e-15 + 1e-6 * np.abs(rip).max())
    # a line is its own moving mean; an exponential is scaled by sinh(a)/a, a = T / (2 tau)
    np.testing.assert_allclose(bm.cycle_average(t, 2.0 * t + 1.0, T_S)[ok], 2.0 * t[ok] + 1.0, rtol=1e-12)
    tau = 2 * T_S
    a = T_S / (2 * tau)
    got = bm.cycle_average(t, np.exp(-t / tau), T_S)[ok]
    np.testing.assert_allclose(got, np.exp(-t[ok] / tau) * math.sinh(a) / a, rtol=2e-4)


def test_dof_metrics_of_a_bag_path_equals_the_report(flight, analysis):
    got = bm.dof_metrics(flight.path)
    assert got == analysis.report["dofs"]


def test_dof_metrics_rejects_bad_input():
    with pytest.raises(ValueError, match="t_s"):
        bm.dof_metrics({"x": np.zeros(3)})
    with pytest.raises(ValueError, match="shape"):
        bm.dof_metrics({"t_s": np.arange(3.0), "x": np.zeros(4)})
    with pytest.raises(ValueError, match="increasing"):
        bm.dof_metrics({"t_s": np.array([0.0, 2.0, 1.0]), "x": np.zeros(3)})
    with pytest.raises(TypeError, match="dof_metrics takes"):
        bm.dof_metrics(42)


# ----------------------------------------------------------------------------- per stroke, diagnostics
def test_stroke_period_and_perturbation_come_from_the_bag(analysis):
    r = analysis.report
    assert r["stroke_period_s"] == pytest.approx(T_S, rel=1e-7)
    assert "/flap/wing_command" in r["stroke_period_source"]
    assert r["perturbation"]["t_s"] == pytest.approx(10 * T_S, abs=1e-9)   # the zero message at t=0 is ignored
    assert "/flap/applied/velocity_kick" in r["perturbation"]["source"]
    assert r["perturbation"]["stroke"] == pytest.approx(10.0, abs=1e-6)


def test_per_stroke_power_commands_and_saturation(flight, analysis):
    r = analysis.report
    assert r["strokes"]["count"] == flight.strokes
    assert r["strokes"]["command_names"] == list(COMMAND_NAMES)
    # aerodynamic power of both wings = left (vector.x) + right (vector.y); vector.z is the actuator's
    np.testing.assert_allclose(r["power"]["per_stroke"], flight.power_w, rtol=1e-15)
    assert r["power"]["mean_actuator_positive_w"] == pytest.approx(1.3 * flight.power_w.mean(), rel=1e-12)
    assert r["power"]["mean_left_w"] == pytest.approx(0.4 * flight.power_w.mean(), rel=1e-12)
    assert r["power"]["mean_w"] == pytest.approx(flight.power_w.mean(), rel=1e-12)
    assert r["power"]["mean_w_before_perturbation"] == pytest.approx(flight.power_w[:10].mean(), rel=1e-12)
    for k, row in enumerate(r["strokes"]["per_stroke"]):
        assert row["index"] == k
        assert row["power_w"] == pytest.approx(flight.power_w[k], rel=1e-15)
        assert [row["command_rad"][n] for n in COMMAND_NAMES] == list(flight.command_rad[k])
        assert [row["command_unlimited_rad"][n] for n in COMMAND_NAMES] == list(flight.command_unlimited_rad[k])
        assert row["saturated"] == flight.saturated.get(k, [])
        assert row["saturated_time_s"] == (pytest.approx(T_S, abs=2e-9) if k in flight.saturated else 0.0)
    assert r["saturation_fraction"] == pytest.approx(3 / 60, abs=1e-7)
    s = r["saturation"]
    assert s["saturated_strokes"] == 3 and s["longest_saturated_run_strokes"] == 3
    assert s["per_command_fraction"]["amplitude"] == pytest.approx(2 / 60, abs=1e-7)
    assert s["per_command_fraction"]["mean_positional"] == pytest.approx(1 / 60, abs=1e-7)
    assert s["per_command_fraction"]["amplitude_rl"] == 0.0


def test_timeouts_and_rejected_perturbations(flight, analysis):
    r = analysis.report
    assert [e["stroke"] for e in r["timeouts"]] == flight.timeouts_at_stroke
    assert [e["stroke"] for e in r["rejected"]] == flight.rejected_at_stroke
    assert r["timeouts"][0]["values"]["missing"] == "wing_command"
    assert r["rejected"][0]["values"]["reason"] == "non-finite value"
    # a perturbation applied later than stamped is reported, but is not a rejection
    assert [e["stroke"] for e in r["late_perturbations"]] == [40]
    assert r["divergence"] == [] and r["late_commands"] == []
    assert r["other_warnings"] == 0                # the OK run status is none of them


def _scenario_kick_stroke(name: str) -> float:
    """The stroke of the first event of a shipped scenario (read from config/scenarios, not assumed)."""
    from flap_ros.core.scenario import load_scenario

    return float(load_scenario(name).events[0].at_stroke)


def test_perturbation_time_falls_back_to_the_scenario_then_the_first_sample(tmp_path):
    f = write_synthetic_flight(tmp_path / "noapplied", strokes=30, topics=("/flap/state", "/flap/wing_command"),
                               custom_data={"flap_ros.scenario": "kick_wx"})
    with br.open_bag(f.path) as bag:
        p = bm.perturbation_time(bag)
        assert p["t_s"] == pytest.approx(_scenario_kick_stroke("kick_wx") * T_S, rel=1e-6)
        assert p["source"].startswith("scenario kick_wx")
        q = bm.perturbation_time(bag, scenario="no_such_scenario_xyz")
        assert q["source"].startswith("scenario kick_wx")       # the bag's scenario still used after the bad one
    h = write_synthetic_flight(tmp_path / "run_diag", strokes=30, topics=("/flap/state", "/flap/diagnostics"),
                               scenario_name="kick_vx")
    with br.open_bag(h.path) as bag:
        p = bm.perturbation_time(bag, stroke_period_s=T_S)
        assert p["t_s"] == pytest.approx(_scenario_kick_stroke("kick_vx") * T_S)
        assert p["source"].startswith("scenario kick_vx")
    g = write_synthetic_flight(tmp_path / "bare", strokes=30, topics=("/flap/state",),
                               custom_data={"flap_ros.stroke_period_s": repr(T_S)})
    with br.open_bag(g.path) as bag:
        p = bm.perturbation_time(bag, t_first_s=0.0)
        assert p["t_s"] == 0.0 and p["source"].startswith("first sample")
        sp = bm.stroke_period(bag)
        assert sp["period_s"] == T_S and sp["source"] == "custom_data flap_ros.stroke_period_s"


# ----------------------------------------------------------------------------- the command
def test_analyze_json_plot_csv(flight, tmp_path, capsys):
    png, csv_dir = tmp_path / "fig.png", tmp_path / "csv"
    rc, out, err = run_cli(capsys, "analyze", str(flight.path), "--json", "--plot", str(png), "--csv", str(csv_dir))
    assert rc == 0, err
    r = json.loads(out)
    for key in ("dofs", "power", "saturation_fraction", "timeouts", "rejected", "strokes"):
        assert key in r, key
    assert set(r["power"]) >= {"mean_w", "per_stroke"}
    assert "recovery" not in r                 # a whole bag
    assert r["dofs"]["yaw"]["t_restore_s"] is None
    assert r["plot"] == str(png)
    # the figure: a PNG of several panels' height
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 1000 and img.shape[1] > 1000
    # tidy CSV: one row per message (per joint for JointState), exact values
    import csv

    with open(csv_dir / "flap__state.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == flight.topics["/flap/state"]
    np.testing.assert_array_equal([float(x["x_m"]) for x in rows], flight.values["x"])
    np.testing.assert_allclose([float(x["pitch_rad"]) for x in rows], flight.values["pitch"], atol=1e-12)
    assert [int(x["stamp_ns"]) for x in rows[:3]] == [0, round(T_S / 20 * 1e9), round(2 * T_S / 20 * 1e9)]
    with open(csv_dir / "flap__wing_command.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == flight.strokes * len(COMMAND_NAMES)
    assert {x["name"] for x in rows} == set(COMMAND_NAMES)
    with open(csv_dir / "strokes.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(x["amplitude_saturated"]) for x in rows[9:14]] == [0, 1, 1, 0, 0]
    with open(csv_dir / "dofs.csv") as fh:
        assert [x["dof"] for x in csv.DictReader(fh)] == ["x", "y", "z", "roll", "pitch", "yaw"]
    assert {p.name for p in csv_dir.iterdir()} >= {"clock.csv", "flap__diagnostics.csv", "flap__wing_joints.csv",
                                                   "flap__applied__velocity_kick.csv"}


def test_analyze_human_table(flight, capsys):
    rc, out, _err = run_cli(capsys, "analyze", str(flight.path))
    assert rc == 0
    assert "restoring time: 5 % criterion" in out
    assert "not restored" in out                       # yaw
    assert "lockstep timeouts: 1" in out and "rejected perturbations: 1" in out
    assert "saturation: 5.0 % of the time (3 strokes" in out


def test_missing_topics_are_named_and_their_metrics_omitted(tmp_path, capsys):
    f = write_synthetic_flight(tmp_path / "state_only", strokes=30, topics=("/flap/state",))
    rc, out, err = run_cli(capsys, "analyze", str(f.path), "--json")
    assert rc == 0
    r = json.loads(out)
    for key in ("power", "saturation_fraction", "timeouts", "rejected", "strokes"):
        assert key not in r, key
        assert key in r["omitted"]
    assert set(r["missing_topics"]) == {"/flap/wing_command", "/flap/stroke_power", "/flap/diagnostics",
                                        "/flap/wing_joints"}
    for topic in r["missing_topics"]:
        assert topic in err
    # no stroke period anywhere: stroke-unit values are not made up
    assert r["stroke_period_s"] is None
    assert all(m["t_restore_strokes"] is None and m["cycle_averaged"] is False for m in r["dofs"].values())
    assert r["dofs"]["roll"]["t_restore_s"] is not None
    g = write_synthetic_flight(tmp_path / "no_state", strokes=15, topics=("/flap/wing_command",))
    rc, out, err = run_cli(capsys, "analyze", str(g.path), "--json")
    assert rc == 0
    r = json.loads(out)
    assert "dofs" not in r and "/flap/state" in r["omitted"]["dofs"] and "/flap/state" in err
    assert r["saturation_fraction"] == pytest.approx(3 / 15)


def test_a_topic_of_another_type_is_named_and_ignored(tmp_path, capsys):
    from geometry_msgs.msg import Vector3Stamped

    from flap_ros.ros.bag_writer import BagWriter

    with BagWriter(tmp_path / "odd", flush_interval_s=None) as bag:
        for i in range(5):
            m = Vector3Stamped()
            m.header.stamp.nanosec = i * 1000
            bag.write("/flap/state", m, log_time_ns=i * 1000)
    rc, out, err = run_cli(capsys, "analyze", str(tmp_path / "odd"), "--json")
    assert rc == 0, err
    r = json.loads(out)
    assert "dofs" not in r and r["wrong_type_topics"] == ["/flap/state"]
    assert "of another type" in r["omitted"]["dofs"]
    assert any("carries geometry_msgs/msg/Vector3Stamped, expected nav_msgs/msg/Odometry" in n for n in r["notes"])


def test_analyze_rejects_bad_arguments(flight, capsys):
    rc, _out, err = run_cli(capsys, "analyze", str(flight.path), "--stroke-period", "-1")
    assert rc == 2 and "--stroke-period" in err
    rc, _out, err = run_cli(capsys, "analyze", str(flight.path), "--restore-fraction", "1.5")
    assert rc == 2 and "--restore-fraction" in err
    rc, _out, err = run_cli(capsys, "analyze", "/nonexistent/bag")
    assert rc == 1 and "nothing readable" in err


def test_overrides_change_what_is_measured(flight, capsys):
    rc, out, _ = run_cli(capsys, "analyze", str(flight.path), "--json", "--perturbation-time", "0",
                         "--no-cycle-average", "--restore-fraction", "0.1")
    r = json.loads(out)
    assert r["perturbation"] == {"t_s": 0.0, "source": "given", "stroke": 0.0}
    assert all(m["cycle_averaged"] is False for m in r["dofs"].values())
    # measured from t = 0 on the raw samples (ripple included) against the first sample's value
    t = np.linspace(0.0, 60 * T_S, 2_000_001)
    d = deviation("roll", t - 10 * T_S) + ripple("roll", t) - ripple("roll", 0.0)
    above = np.flatnonzero(np.abs(d) > 0.1 * np.abs(d).max())
    assert r["dofs"]["roll"]["t_restore_s"] == pytest.approx(t[above[-1]], abs=T_S / 20)
    assert r["dofs"]["roll"]["peak"] == pytest.approx(d[np.argmax(np.abs(d))], rel=0.01)


# ----------------------------------------------------------------------------- compare
def test_compare_two_runs(flight, tmp_path, capsys):
    slow = write_synthetic_flight(tmp_path / "slow", time_scale=1.5)
    png = tmp_path / "cmp.png"
    rc, out, err = run_cli(capsys, "compare", str(flight.path), str(slow.path), "--json", "--plot", str(png),
                           "--labels", "fast", "slow")
    assert rc == 0, err
    c = json.loads(out)
    assert c["labels"] == ["fast", "slow"]
    for dof in ("x", "z", "roll", "pitch"):
        d = c["dofs"][dof]
        # every time constant 1.5 x: restoring time and fitted tau scale, overshoot does not
        assert d["t_restore_s"]["b"] == pytest.approx(1.5 * d["t_restore_s"]["a"], rel=0.02)
        assert d["t_restore_s"]["diff"] == pytest.approx(d["t_restore_s"]["b"] - d["t_restore_s"]["a"])
        assert d["time_constant_s"]["b"] == pytest.approx(1.5 * d["time_constant_s"]["a"], rel=0.02)
        assert d["overshoot"]["b"] == pytest.approx(d["overshoot"]["a"], abs=0.01)
    assert c["saturation_fraction"]["diff"] == pytest.approx(0.0, abs=1e-9)
    assert c["a"]["dofs"] and c["b"]["dofs"]
    import matplotlib.image as mpimg

    assert mpimg.imread(png).shape[0] > 500
    rc, out, _ = run_cli(capsys, "compare", str(flight.path), str(slow.path))
    assert rc == 0 and "t_restore_strokes" in out and "B - A" in out


def test_a_single_mcap_from_another_writer(tmp_path, capsys):
    """An MCAP written by mcap-ros2-support (zstd chunks, no QoS, no custom_data), as other recorders
    leave them: read without our writer's extras; what it cannot know (period, perturbation) is said."""
    from tests.bags.test_bag_reader import N, write_reference_bag

    path = tmp_path / "other.mcap"
    write_reference_bag(path, compression="zstd")
    rc, out, err = run_cli(capsys, "analyze", str(path), "--json")
    assert rc == 0, err
    r = json.loads(out)
    assert r["stroke_period_s"] is None and r["perturbation"]["source"].startswith("first sample")
    x, yaw, z = r["dofs"]["x"], r["dofs"]["yaw"], r["dofs"]["z"]
    # the reference bag's odometry: x = 0.01 i, yaw = 0.01 i rad, z = 0.5, stamps i ms
    assert x["peak"] == pytest.approx(0.01 * (N - 1)) and x["t_peak"] == pytest.approx((N - 1) * 1e-3)
    assert x["restored"] is False and yaw["peak"] == pytest.approx(0.01 * (N - 1))
    assert z["peak"] == 0.0 and z["restored"] is True and z["t_restore_s"] == 0.0
    assert "/flap/wing_command" in r["missing_topics"] and "recovery" not in r


def test_analyze_against_a_baseline_bag(flight, tmp_path, capsys):
    """A flight measured against a slower copy of itself: the metrics are of the difference of the two
    closed forms (ripple and hover values cancel); a missing baseline is refused with its name."""
    slow = write_synthetic_flight(tmp_path / "slow", time_scale=2.0)
    rc, out, err = run_cli(capsys, "analyze", str(flight.path), "--baseline", str(slow.path), "--json")
    assert rc == 0, err
    r = json.loads(out)
    assert r["baseline"]["bag"] == str(slow.path)
    t = np.arange(0, 0.3, 1e-5)
    d = deviation("x", t) - deviation("x", t, time_scale=2.0)
    i = int(np.argmax(np.abs(d)))
    assert r["dofs"]["x"]["peak"] == pytest.approx(d[i], rel=0.03)
    assert r["dofs"]["pitch"]["value_before"] == pytest.approx(0.0, abs=1e-9)    # hover pitch cancels
    # the figure's curves are what the table measures: the deviation from the baseline, not the raw pose
    from flap_ros.bags.metrics import analyze_bag, cycle_average

    a = analyze_bag(flight.path, baseline=slow.path)
    s = a.series
    assert s["baseline"] == str(slow.path)
    after = s["t_s"] >= a.report["perturbation"]["t_s"]
    for dof in ("x", "pitch"):
        drawn = cycle_average(s["t_s"], s["values"][dof], T_S) - a.report["dofs"][dof]["value_before"]
        assert np.nanmax(np.abs(drawn[after])) == pytest.approx(abs(a.report["dofs"][dof]["peak"]), rel=1e-9)
    assert np.max(np.abs(s["values"]["pitch"])) < 0.1          # not the -45 deg hover pitch
    rc, out, err = run_cli(capsys, "analyze", str(flight.path), "--baseline", str(tmp_path / "nope"))
    assert rc != 0 and "--baseline" in err and "nope" in err
    rc, out, err = run_cli(capsys, "analyze", str(flight.path), "--baseline", str(flight.path))
    assert rc == 0 and "deviations from the baseline flight" in out


def test_plot_without_a_file_name_writes_beside_the_bag_and_goes_with_csv(flight, tmp_path, capsys):
    """`analyze BAG --plot --csv DIR` (it failed: --plot took --csv as its file) writes BAG.png; compare's
    --plot without a name writes A_vs_B.png; --help says 5 %, not 5 %%."""
    import shutil

    bag = tmp_path / "run"
    shutil.copytree(flight.path, bag)
    rc, out, err = run_cli(capsys, "analyze", str(bag), "--plot", "--csv", str(tmp_path / "csv"), "--json")
    assert rc == 0, err
    r = json.loads(out)
    assert r["plot"] == str(tmp_path / "run.png") and (tmp_path / "run.png").stat().st_size > 10_000
    assert (tmp_path / "csv" / "flap__state.csv").is_file()
    rc, out, err = run_cli(capsys, "compare", str(bag), str(bag), "--plot", "--json")
    assert rc == 0, err
    assert json.loads(out)["plot"] == str(tmp_path / "run_vs_run.png") and (tmp_path / "run_vs_run.png").is_file()
    with pytest.raises(SystemExit):
        run_cli(capsys, "analyze", "--help")
    text = capsys.readouterr().out
    assert "5 % criterion" in " ".join(text.split()) and "%%" not in text
