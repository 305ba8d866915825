"""Issue 16's control targets, measured from recorded bags of the full ROS pipeline, for both controller laws.

For each law (``thesis_pd``: ``config/controller_gains.yaml``; ``predictive``:
``config/controller_gains_predictive.yaml``) and each shipped perturbation scenario (``kick_v*``,
``kick_w*``, their ``_large`` versions, ``gust_1cos``, ``torque_pulse_roll``; every run starts on the
periodic hover and perturbs at stroke 20) it runs ``flap-ros sim --gains FILE`` (five node processes, a
bag), reads the bag back and reports per DoF the peak deviation and the restoring time in strokes
(:func:`flap_ros.bags.metrics.dof_metrics`: 5 % criterion of thesis section 4.5.3 on the one-stroke
moving mean, from the applied perturbation), whether the run diverged, and how many of the last 50
strokes had a command limit active. Each scenario is measured from the value before the perturbation
(``dofs``, what ``flap-ros analyze BAG`` reports) and against the unperturbed ``hover`` run of the same
law, length and seed (``dofs_vs_hover``).

Then the model-mismatch and delay cases of the predictive law (``robustness``; the six small kicks,
each against its own hover): a bumblebee with 10 % more body mass, with CDAM coefficients x0.9 and
x1.1 (the trimmed kinematics of the nominal insect kept: a copy of ``hover_trim.yaml`` that names the
scaled coefficient file, so the trim is deliberately the nominal one), each with sensor noise and bias
on (rate noise 0.2 rad/s per sample, bias 0.01 rad/s, position noise 10 um, velocity noise 1 mm/s);
and a 1.5-stroke sensor delay while the law's model assumes 1. ``--no-noise``: the mismatch cases without
noise and bias (the bias integrates into the attitude estimate, a drift that keeps small kicks' DoFs
outside their 5 % bands: restoring times then measure the drift, not the law).

Prints one JSON object: ``laws.<law>.scenarios.<scenario>.dofs.<dof>.t_restore_strokes`` (and
``dofs_vs_hover``), ``laws.<law>.worst_fast`` (z/roll/pitch/yaw over the six small kicks; None if one
is not restored), ``laws.<law>.worst_position`` (x/y), ``laws.<law>.common_band`` (the fast DoFs' restoring
times against 5 % of each DoF's largest small-kick peak, :func:`common_band`), ``laws.<law>.large`` (every DoF of the 10x
kicks, the gust and the pulse returns, none diverges or ends saturated), ``robustness.<case>`` (the
same keys), ``timeouts`` (lockstep timeouts over every run). The figures are measurements, not
assertions (no test fails on them).

Usage: ``python bench/ros_targets.py [--laws thesis_pd predictive] [--scenarios ...] [--no-robustness]
[--keep DIR] [--figure docs/laws_roll_kick_wx.png] [--predictive-gains FILE]`` (about 60 runs; 15-30 min on two cores).
"""
from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SMALL = ["kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz"]
LARGE = [s + "_large" for s in SMALL]
OTHER = ["gust_1cos", "torque_pulse_roll"]
FAST_DOFS = ("z", "roll", "pitch", "yaw")
SLOW_DOFS = ("x", "y")
NEGLIGIBLE = 1e-9
GAINS = {"thesis_pd": REPO / "config" / "controller_gains.yaml",
         "predictive": REPO / "config" / "controller_gains_predictive.yaml"}
NOISE = {"rate_noise_sigma_rad_s": [0.2, 0.2, 0.2], "rate_bias_rad_s": [0.01, -0.01, 0.01],
         "position_noise_sigma_m": [1e-5, 1e-5, 1e-5], "velocity_noise_sigma_m_s": [1e-3, 1e-3, 1e-3]}


def _table(metrics: dict) -> dict:
    dofs = {}
    for k, m in (metrics or {}).items():
        peak = m.get("peak")
        excited = peak is not None and abs(peak) > NEGLIGIBLE
        dofs[k] = {"peak": peak, "t_peak_strokes": m.get("t_peak_strokes"),
                   "t_restore_strokes": m.get("t_restore_strokes") if excited else 0.0,
                   "excited": excited, "overshoot": m.get("overshoot")}
    return dofs


def measure(scenario: str, work: Path, gains: Path, tag: str, baseline: Path | None = None,
            strokes: int | None = None, insect: Path | None = None) -> dict:
    import numpy as np

    from flap_ros.bags import metrics as bm
    from flap_ros.bags import reader as br
    from flap_ros.ros.sim import run_simulation

    bag = work / f"{tag}-{Path(scenario).stem}"
    res = run_simulation(scenario, bag=bag, strokes=strokes, gains_file=gains, insect=insect)
    rep = res.report
    dofs = _table(rep.get("dofs"))
    vs_hover = None
    if baseline is not None and rep.get("exit") != 3:
        try:
            vs_hover = _table(bm.dof_metrics(res.bag, baseline=baseline))
        except Exception as exc:  # noqa: BLE001 - a measurement, reported
            vs_hover = {"error": f"{type(exc).__name__}: {exc}"}
    sat_end = None
    with br.open_bag(res.bag) as b:
        if "/flap/wing_command" in b.topics:
            js = br.joint_state(b, "/flap/wing_command")
            flags = np.nan_to_num(np.asarray(js.effort, float)) > 0.5
            sat_end = int(flags[-50:].any(axis=1).sum())
    return {"dofs": dofs, "dofs_vs_hover": vs_hover, "diverged": rep.get("exit") == 3, "reason": rep.get("reason"),
            "exit": rep.get("exit"), "strokes_done": rep.get("strokes_done"), "timeouts": rep.get("timeouts"),
            "saturated_strokes_of_last_50": sat_end, "real_time_factor": rep.get("real_time_factor"), "bag": str(bag)}


def _worst(results: dict, dofs, key: str = "dofs"):
    vals = []
    for s in SMALL:
        r = results.get(s)
        if r is None:
            continue
        if r["diverged"] or not isinstance(r.get(key), dict) or "error" in r[key]:
            return None
        vals += [r[key].get(k, {}).get("t_restore_strokes") for k in dofs]
    return None if not vals or any(v is None for v in vals) else float(max(vals))


def common_band(results: dict) -> dict:
    """Restoring time of every fast DoF after each small kick against one band per DoF: 5 % of that DoF's
    largest peak over the six small kicks (not of its own peak in the run, as ``dofs`` is), from the bags;
    a response that never leaves that band counts 0. ``{scenario: {dof: t}}`` and ``worst``: the largest
    (None if one does not return or a run diverged)."""
    from flap_ros.bags import metrics as bm

    runs = {s: results[s] for s in SMALL if s in results}
    if not runs or any(r["diverged"] for r in runs.values()):
        return {"scenarios": None, "worst": None}
    out = {s: {} for s in runs}
    for dof in FAST_DOFS:
        ref = max(abs(r["dofs"].get(dof, {}).get("peak") or 0.0) for r in runs.values())
        for s, r in runs.items():
            m = r["dofs"].get(dof)
            if not m or not m["excited"]:
                continue
            frac = 0.05 * ref / abs(m["peak"])
            out[s][dof] = 0.0 if frac >= 1.0 else bm.dof_metrics(r["bag"], restore_fraction=frac)[dof]["t_restore_strokes"]
    vals = [t for d in out.values() for t in d.values()]
    return {"scenarios": out, "worst": None if any(t is None for t in vals) else float(max(vals, default=0.0))}


def _large(results: dict, key: str = "dofs") -> dict:
    out = {}
    for s in LARGE + OTHER:
        r = results.get(s)
        if r is None:
            continue
        fails = [f"{k}: does not return" for k, m in (r.get(key) or {}).items()
                 if isinstance(m, dict) and m.get("t_restore_strokes") is None]
        if r["diverged"]:
            fails.insert(0, f"diverged: {r['reason']}")
        if r["saturated_strokes_of_last_50"]:
            fails.append(f"saturated in {r['saturated_strokes_of_last_50']} of the last 50 strokes")
        out[s] = {"met": not fails, "misses": fails}
    return out


def fly_law(gains: Path, scenarios: list, work: Path, tag: str, insect: Path | None = None,
            scenario_files: dict | None = None) -> dict:
    from flap_ros.core.scenario import load_scenario

    files = scenario_files or {}
    longest = max(load_scenario(files.get(s, s)).strokes for s in scenarios)
    hover = measure(files.get("hover", "hover"), work, gains, tag, strokes=longest, insect=insect)
    base = Path(hover["bag"]) if not hover["diverged"] else None
    res = {s: measure(files.get(s, s), work, gains, tag, base, insect=insect) for s in scenarios}
    return {"gains": str(gains), "insect": None if insect is None else str(insect), "hover": hover, "scenarios": res,
            "worst_fast": _worst(res, FAST_DOFS), "worst_position": _worst(res, SLOW_DOFS),
            "worst_fast_vs_hover": _worst(res, FAST_DOFS, "dofs_vs_hover"),
            "worst_position_vs_hover": _worst(res, SLOW_DOFS, "dofs_vs_hover"),
            "common_band": common_band(res), "large": _large(res), "timeouts": sum(int(r.get("timeouts") or 0) for r in [hover, *res.values()])}


def _variant_insect(work: Path, name: str, mass_factor: float = 1.0, cdam_factor: float = 1.0) -> Path:
    """A copy of the shipped bumblebee with another body mass or scaled CDAM force coefficients, the nominal
    hover trim kept (module docstring); paths absolute."""
    import yaml

    from flap_ros.core.params import file_sha256

    cfg = REPO / "config"
    ins = yaml.safe_load((cfg / "bumblebee.yaml").read_text())
    ins["morphology"]["body_mass_kg"] = float(ins["morphology"]["body_mass_kg"]) * mass_factor
    cdam_file = cfg / ins["cdam"]["coefficients_file"]
    trim_file = cfg / ins["hover_trim_file"]
    if cdam_factor != 1.0:
        c = yaml.safe_load(cdam_file.read_text())
        for model in c["models"].values():
            for k in ("C_T", "C_R", "C_D", "C_rd"):
                model["coefficients"][k] = float(model["coefficients"][k]) * cdam_factor
        c["provenance"]["written_by"] = f"bench/ros_targets.py: the shipped coefficients x {cdam_factor:g} (model mismatch)"
        cdam_file = work / f"cdam_{name}.yaml"
        cdam_file.write_text(yaml.safe_dump(c, sort_keys=False))
        t = yaml.safe_load(trim_file.read_text())
        t["base"]["cdam_coefficients_sha256"] = file_sha256(cdam_file)
        t["provenance"]["written_by"] = ("bench/ros_targets.py: the NOMINAL insect's hover trim, kept on purpose for "
                                         "the scaled CDAM (model mismatch)")
        trim_file = work / f"hover_trim_{name}.yaml"
        trim_file.write_text(yaml.safe_dump(t, sort_keys=False))
    ins["cdam"]["coefficients_file"] = str(cdam_file)
    ins["hover_trim_file"] = str(trim_file)
    pl = ins.get("planform", {})
    if isinstance(pl, dict) and pl.get("path"):
        pl["path"] = str(cfg / pl["path"])
    out = work / f"insect_{name}.yaml"
    out.write_text(yaml.safe_dump(ins, sort_keys=False))
    return out


def _variant_scenarios(work: Path, name: str, names: list, sensor: dict) -> dict:
    import yaml

    from flap_ros.core.scenario import load_scenario

    out = {}
    for s in ["hover"] + names:
        d = yaml.safe_load(Path(load_scenario(s).file).read_text())
        d["sensor"] = dict(d.get("sensor") or {}, **sensor)
        f = work / f"{name}-{s}.yaml"
        f.write_text(yaml.safe_dump(d, sort_keys=False))
        out[s] = str(f)
    return out


def robustness(work: Path, kicks: list, noise: bool = True) -> dict:
    gains = GAINS["predictive"]
    tag = "_noise" if noise else ""
    cases = {f"body_mass_x1.1{tag}": dict(mass_factor=1.1), f"cdam_x0.9{tag}": dict(cdam_factor=0.9),
             f"cdam_x1.1{tag}": dict(cdam_factor=1.1)}
    out = {}
    for name, kw in cases.items():
        ins = _variant_insect(work, name, **kw)
        files = _variant_scenarios(work, name, kicks, NOISE if noise else {})
        out[name] = fly_law(gains, kicks, work, name, insect=ins, scenario_files=files)
    if noise:
        files = _variant_scenarios(work, "delay_1.5", kicks, {"rate_delay_strokes": 1.5, "position_delay_strokes": 1.5})
        out["sensor_delay_1.5"] = fly_law(gains, kicks, work, "delay_1.5", scenario_files=files)
    return out


def roll_figure(laws: dict, out: Path) -> None:
    """Roll after ``kick_wx`` for each law (one-stroke moving mean of the deviation from the value before the
    kick, from the bags), the 5 % band of each peak and the restoring times marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from flap_ros.bags import reader as br
    from flap_ros.bags.metrics import cycle_average, pose_series

    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    T = 1.0 / 139.0
    for (law, r), color in zip(laws.items(), ("tab:blue", "tab:red")):
        run = r["scenarios"].get("kick_wx")
        if run is None:
            continue
        with br.open_bag(run["bag"]) as b:
            pose = pose_series(br.odometry(b, "/flap/state"))
        t = pose.t_s
        roll = np.degrees(cycle_average(t, pose.values["roll"], T))
        n = t / T - 20.0
        d = roll - roll[np.searchsorted(n, -0.5)]
        peak = float(np.max(np.abs(d[n > 0])))
        tr = run["dofs"]["roll"]["t_restore_strokes"]
        ax.plot(n, d, color=color, label=f"{law}: restored in {tr:.1f} strokes" if tr is not None else law)
        ax.axhspan(-0.05 * peak, 0.05 * peak, color=color, alpha=0.12)
        if tr is not None:
            ax.axvline(tr, color=color, ls=":")
    ax.set_xlim(-2, 60)
    ax.set_xlabel("strokes after the 5 rad/s roll kick (kick_wx)")
    ax.set_ylabel("roll deviation (deg, stroke mean)")
    ax.set_title("roll after kick_wx, recorded bags; shaded: 5 % of each peak")
    ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laws", nargs="*", default=list(GAINS), choices=list(GAINS))
    ap.add_argument("--scenarios", nargs="*", default=SMALL + LARGE + OTHER)
    ap.add_argument("--no-robustness", action="store_true", help="skip the model-mismatch and delay cases")
    ap.add_argument("--no-noise", action="store_true",
                    help="the model-mismatch cases without sensor noise and bias (and no delay case)")
    ap.add_argument("--robustness-kicks", nargs="*", default=None,
                    help="small kicks of the model-mismatch and delay cases (default: the six)")
    ap.add_argument("--keep", default=None, help="keep the bags in this directory")
    ap.add_argument("--figure", default=None, help="also draw roll after kick_wx for the laws flown (PNG)")
    ap.add_argument("--predictive-gains", default=None,
                    help="the predictive law's gains file (default config/controller_gains_predictive.yaml)")
    args = ap.parse_args(argv)
    if args.predictive_gains:
        GAINS["predictive"] = Path(args.predictive_gains).resolve()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="flap_ros_targets_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        laws = {law: fly_law(GAINS[law], [s for s in args.scenarios if s != "hover"], work, law) for law in args.laws}
        if args.figure:
            roll_figure(laws, Path(args.figure))
        rob = None if args.no_robustness else robustness(work, args.robustness_kicks or SMALL,
                                                          noise=not args.no_noise)
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    timeouts = sum(v["timeouts"] for v in laws.values())  # noqa: E501 + sum(v["timeouts"] for v in (rob or {}).values())
    sys.stdout.write(json.dumps({"laws": laws, "robustness": rob, "timeouts": timeouts}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
