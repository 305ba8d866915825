r"""The whole controller-design pipeline: trim -> linearize -> modal design -> gains file.

``flap-ros design pd`` runs it: the hover system identification (section 5.2.3,
:mod:`flap_ros.flight.trim`), the linearization of the cycle-averaged CDAM at that hover
(eq. 5.21-5.23, :mod:`flap_ros.flight.linearize`), the modal delayed-PD design of the direct loop on
z, roll, pitch, yaw (eq. 5.24-5.29) and of the indirect x/y loop (eq. 5.30-5.32,
:mod:`flap_ros.control.modal_design`), and writes the gains the controller node loads
(``config/controller_gains.yaml``, schema of :mod:`flap_ros.core.controller`) with their provenance.

Latencies: the direct loop is designed for the sensor delay (one stroke by default, eq. 5.27). The
indirect loop sees the position through the vision-like channel (delay ``position_delay_strokes``,
default one stroke) and acts through an attitude that takes about two strokes to follow (eq. 5.30-5.31),
so it is designed for ``2 + position_delay_strokes`` strokes.

Criterion: each mode's gains minimise its restoring time on the three-equal-real-parts family
(section 4.5.3, ``criterion="restoring"``, default) or its closed-loop time constant (section 4.3, as
chapter 5 does, ``"closed_loop"``). The restoring times both reach on the linearized hover, and the
thesis' own figures, are in docs/validation.md with the commands that measure them.
"""
from __future__ import annotations

import datetime as _dt
import math

import numpy as np

from flap_ros.flight import linearize as lin
from flap_ros.control import modal_design as md
from flap_ros.flight import trim as trim_mod
from flap_ros.flight.cycle import CycleAverager


#: default bound of the indirect loop's desired pitch and roll change (deg), written to the gains file
DESIRED_ATTITUDE_MAX_DEG = 15.0


def format_strokes(v) -> str:
    """A restoring time in strokes for reports (None: not restored)."""
    return "not restored" if v is None else f"{v:.1f} strokes"


def indirect_tuple(gains: dict) -> tuple[float, float, float, float]:
    """``(k_x, tau_x, k_y, tau_y)`` of a gains document (our axes)."""
    i = gains["indirect"]
    return i["x"]["k"], i["x"]["tau"], i["y"]["k"], i["y"]["tau"]


def design_pd(averager: CycleAverager, rate_delay_strokes: float = 1.0, position_delay_strokes: float = 1.0,
              attitude_latency_strokes: float = 2.0, criterion: str = "restoring",
              desired_attitude_max_deg: float | None = DESIRED_ATTITUDE_MAX_DEG,
              sampled_report: bool = True) -> dict:
    """Run the pipeline; returns ``{"gains": <controller_gains.yaml document>, "report": {...}}``.

    ``desired_attitude_max_deg`` bounds the indirect loop's desired pitch and roll change (not in the
    thesis; ``None``: unbounded). The linear design does not see it (small perturbations never reach
    it); in the nonlinear loop, a large velocity kick otherwise asks for a desired attitude of tens of
    degrees and the insect tumbles (which 10x kicks recover with and without the bound:
    docs/validation.md).

    The report's ``sampled_loop`` block (``sampled_report``, whole-stroke delays) predicts the gains
    in the loop as the nodes run it (per-stroke command held over the stroke, readings one sensor
    delay old; :mod:`flap_ros.control.sampled_loop`): spectral radius and restoring times of the
    six small kicks.
    """
    ins = averager.insect
    if ins.hover_trim is None:
        raise ValueError("the insect has no hover trim: run `flap-ros trim --hover --write` first")
    fresh = trim_mod.trim_hover(averager, ins.hover(trimmed=False))
    if not fresh.converged:
        raise ValueError(f"hover trim did not converge: {fresh.residual}")
    shipped = ins.hover_trim.offsets
    drift = max(abs(math.degrees(a) - b) for a, b in zip(
        fresh.offsets_rad, (shipped.amplitude_deg, shipped.mean_positional_deg, shipped.mean_feathering_deg)))
    if drift > 1e-3:
        raise ValueError(f"the shipped hover trim differs from a fresh one by {drift:.3g} deg: "
                         "run `flap-ros trim --hover --write` first")
    L = lin.linearize(averager)
    if not L["step_study"]["converged"]:
        raise ValueError("the linearization's step-size study did not converge")
    m = ins.morphology
    hover = ins.hover()
    xy = L["xy"]
    indirect_latency = attitude_latency_strokes + position_delay_strokes
    design = md.modal_design(L["six_dof"]["D"], L["six_dof"]["W"], frequency_hz=hover.frequency_hz,
                             chord_m=m.mean_chord_m, u_ref_m_s=m.reference_velocity_m_s,
                             rate_delay_strokes=rate_delay_strokes,
                             indirect={"x": (xy["dax_dvx"], xy["dax_dpitch"]), "y": (xy["day_dvy"], xy["day_droll"])},
                             indirect_latency_strokes=indirect_latency, criterion=criterion)
    unstable = [i for i, mo in enumerate(design.modes) if np.any(np.real(mo.poles) >= 0)]
    unstable += [a for a, d in design.indirect.items() if np.any(np.real(d.poles) >= 0)]
    if unstable:
        raise ValueError(f"the designed loops are not stable: {unstable}")
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    source = (f"flap-ros design pd ({stamp}): hover trim residual |F|/W {fresh.residual['force_rel']:.1e}, "
              f"|M|/(W R) {fresh.residual['moment_rel']:.1e}; six-DoF linearization of the cycle-averaged "
              f"CDAM ({ins.cdam.variant}) at the trimmed hover, {averager.n_samples} samples/wingbeat, step "
              f"study converged; modal design by the {criterion} criterion, direct delay "
              f"{rate_delay_strokes:g} stroke(s), indirect latency {indirect_latency:g} strokes")
    gains = {
        "layout": "six_dof",
        "state_convention": "body_flu",
        "units": "thesis_nondimensional",
        "source": source,
        "direct": {"K_position": design.K_position.tolist(), "K_rate": design.K_rate.tolist(),
                   "rate_delay_strokes": float(rate_delay_strokes)},
        "indirect": {"x": {"k": design.indirect["x"].k, "tau": design.indirect["x"].tau},
                     "y": {"k": design.indirect["y"].k, "tau": design.indirect["y"].tau},
                     "latency_strokes": float(indirect_latency)},
    }
    if desired_attitude_max_deg is not None:
        if not (math.isfinite(desired_attitude_max_deg) and 0 < desired_attitude_max_deg <= 90):
            raise ValueError(f"desired_attitude_max_deg must be in (0, 90], got {desired_attitude_max_deg!r}")
        gains["limits"] = {"desired_attitude_max_deg": float(desired_attitude_max_deg)}
    T = design.t_stroke
    report = {
        "t_stroke": T,
        "eigenvalues": design.eigenvalues.tolist(),
        "modes": [dict(mo.to_dict(), t_cl_strokes=mo.t_cl / T) for mo in design.modes],
        "indirect": {a: dict(d.to_dict(), t_cl_strokes=d.t_cl / T) for a, d in design.indirect.items()},
        "D": L["six_dof"]["D"], "W": L["six_dof"]["W"], "xy": xy,
        "hover_trim": fresh.as_dict(),
    }
    if sampled_report and float(rate_delay_strokes).is_integer() and float(position_delay_strokes).is_integer():
        from flap_ros.control import sampled_loop as sl
        model = sl.linear_hover_model(averager)
        report["sampled_loop"] = sl.predict(model, design.K_position, design.K_rate, indirect_tuple(gains),
                                            rate_delay_strokes=int(rate_delay_strokes),
                                            position_delay_strokes=int(position_delay_strokes))
    return {"gains": gains, "report": report}


PLANTS = ("identified", "averaged", "both")


def sampled_plant(averager: CycleAverager, plant: str, start_gains: dict):
    """The linear plant of the sampled-loop design: ``averaged`` (default): the cycle-averaged
    model, zero-order hold (:func:`~flap_ros.control.sampled_loop.linear_hover_model`);
    ``identified``: the per-stroke map of the nodes' own physics at the hover controlled by
    ``start_gains`` (:func:`flap_ros.control.sampled_loop.identified_stroke_map`).
    ``both``: the identified one, and the gains must also do on the averaged one (robust design).
    Returns ``(model, also_models)``.

    The identified one also has the wing inertia, the forces within the stroke and the command
    blending, and predicts the kick responses of the nonlinear loop closer than the averaged one
    (tests/control/test_sampled_loop.py checks both against the flown loop; docs/validation.md has the
    figures). Neither has the second-order couplings of the nonlinear loop (z and pitch after a
    lateral kick). The shipped gains use ``identified`` (docs/validation.md)."""
    from flap_ros.control import sampled_loop as sl
    from flap_ros.core.controller import gains_from_mapping

    if plant == "averaged":
        return sl.linear_hover_model(averager), ()
    if plant in ("identified", "both"):
        g = gains_from_mapping(start_gains, source="start gains")
        ident = sl.identified_stroke_map(averager.insect, gains=g)
        return ident, ((sl.linear_hover_model(averager),) if plant == "both" else ())
    raise ValueError(f"plant must be one of {PLANTS}, got {plant!r}")


def modal_structure(report: dict) -> tuple[np.ndarray, np.ndarray]:
    """``(W, P)`` of a :func:`design_pd` report: the effect matrix of eq. 5.23 and the ``P`` that
    diagonalises its ``D`` (eq. 5.24), the structure ``K = W^-1 P^-1 diag(.) P`` of eq. 5.29."""
    D, W = np.asarray(report["D"], float), np.asarray(report["W"], float)
    _, P = md.diagonalise(D)
    return W, P


def design_pd_sampled(averager: CycleAverager, rate_delay_strokes: int = 1, position_delay_strokes: int = 1,
                      objective: str = "all", evaluations: int = 3000, seed: int = 1,
                      desired_attitude_max_deg: float | None = DESIRED_ATTITUDE_MAX_DEG,
                      plant: str = "averaged", structure: str = "modal",
                      design_band: float | None = None) -> dict:
    """The pipeline of :func:`design_pd`, then the gains re-designed for the sampled loop.

    The continuous-time design (sensor delay ``rate_delay_strokes``) is the starting point; its modal
    structure (``P``, ``W``) is kept and the four modal ``(k, tau)`` pairs and the indirect gains are
    chosen by :func:`flap_ros.control.sampled_loop.design_sampled` (CMA-ES, seeded) for the loop as
    the nodes run it, on the linear plant :func:`sampled_plant` (``structure``, ``design_band``: the
    gain structure and the restoring band of the search, as ``structure`` and ``restore_fraction`` of
    :func:`~flap_ros.control.sampled_loop.design_sampled`). Returns ``{"gains", "report"}`` like
    :func:`design_pd`, the report with ``continuous`` (the starting design's sampled-loop prediction)
    and ``sampled`` (the result's).
    """
    from flap_ros.control import sampled_loop as sl

    base = design_pd(averager, rate_delay_strokes=float(rate_delay_strokes) or 1.0,
                     position_delay_strokes=float(position_delay_strokes),
                     desired_attitude_max_deg=desired_attitude_max_deg, sampled_report=False)
    rep, g = base["report"], base["gains"]
    W, P = modal_structure(rep)
    ind0 = indirect_tuple(g)
    model, also = sampled_plant(averager, plant, g)
    res = sl.design_sampled(model, W, P, k0=[m["k"] for m in rep["modes"]], tau0=[m["tau"] for m in rep["modes"]],
                            indirect0=ind0, rate_delay_strokes=rate_delay_strokes,
                            position_delay_strokes=position_delay_strokes, objective=objective,
                            seed=seed, maxfevals=evaluations, also_models=also, structure=structure,
                            restore_fraction=design_band)
    start = sl.predict(model, np.asarray(g["direct"]["K_position"]), np.asarray(g["direct"]["K_rate"]), ind0,
                       rate_delay_strokes, position_delay_strokes)
    kx, tx, ky, ty = res.indirect
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    pr = res.prediction
    gains = dict(g)
    gains["source"] = (
        f"flap-ros design pd --loop sampled ({stamp}): started from the continuous-time design "
        f"[{g['source'].split(': ', 1)[1]}]; "
        + ("modal (k, tau) in its modal structure (P, W)" if structure == "modal" else
           "every entry of the longitudinal and lateral blocks of K_position and K_rate")
        + f" and the indirect gains re-designed for the sampled loop "
        f"(per-stroke command, readings {rate_delay_strokes}/{position_delay_strokes} stroke(s) old; plant "
        f"'{plant}') by CMA-ES "
        f"(seed {seed}, {res.evaluations} evaluations, objective '{objective}'"
        + ("" if design_band is None else f", design band {100 * float(design_band):g} %")
        + "); predicted worst restoring time "
        f"z/roll/pitch/yaw {format_strokes(pr['worst_fast_strokes'])}, x/y {format_strokes(pr['worst_slow_strokes'])}")
    gains["direct"] = {"K_position": res.K_position.tolist(), "K_rate": res.K_rate.tolist(),
                       "rate_delay_strokes": float(rate_delay_strokes)}
    gains["indirect"] = {"x": {"k": kx, "tau": tx}, "y": {"k": ky, "tau": ty},
                         "latency_strokes": g["indirect"]["latency_strokes"]}
    report = dict(rep)
    report["continuous"] = start
    report["sampled"] = dict(pr, k=None if res.k is None else res.k.tolist(),
                             tau=None if res.tau is None else res.tau.tolist(), indirect=list(res.indirect),
                             objective=res.objective, start_objective=res.start_objective,
                             evaluations=res.evaluations, settings=dict(res.settings, plant=plant))
    return {"gains": gains, "report": report}
