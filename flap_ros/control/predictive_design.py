r"""Design of the predictive law (:mod:`flap_ros.core.predictive`): the forward model, the feedback, the bound.

``flap-ros design pd --law predictive`` runs :func:`design_predictive`:

1. the forward model: the per-stroke map of the nodes' physics identified at the controlled hover
   (:func:`flap_ros.control.sampled_loop.identified_stroke_map`, with the start gains, by default the
   shipped thesis-PD gains: the hover they hold is the one the map is taken at, and its state and
   command become the law's ``hover``);
2. the feedback ``G`` of the predicted present state: CMA-ES over every entry of the longitudinal and
   lateral blocks (:func:`flap_ros.control.sampled_loop.static_feedback_bound` with
   ``feedback="predicted"``), minimising the worst restoring time of z, roll, pitch and yaw over the six
   small kicks (x and y within 100 strokes) on that linear loop, started from the PD's own feedback;
3. the bound of the prediction's correction (:class:`flap_ros.core.predictive.PredictionBound`): the
   state scale is each state's largest deviation over the six small-kick responses of the designed
   linear loop, and the correction is used as the model gives it up to ``max_correction`` times that
   scale (by default 3: the small kicks are predicted exactly, a 10x kick's correction is capped at
   about a third of its linear size).

The result is a mapping :func:`flap_ros.core.laws.gains_from_data` accepts (``law: predictive``) with
the command, plant and date in ``provenance``.

Pure numpy (+ cma through the search); no ROS import.
"""
from __future__ import annotations

import datetime as _dt

import numpy as np

from flap_ros.core.dynamics import SL
from flap_ros.core.frames import quat_to_R

__all__ = ["DEFAULT_MAX_CORRECTION", "design_predictive", "gains_mapping", "state_scale"]

#: prediction correction used in full up to this many times the small-kick state scale
DEFAULT_MAX_CORRECTION = 3.0


def state_scale(model, G, strokes: int = 150) -> np.ndarray:
    """Largest |deviation| of each of the 12 states over the six small-kick responses of the linear loop
    with the predicted-state feedback ``G`` (nondimensional; a floor of 1e-6 of the largest)."""
    from flap_ros.control.sampled_loop import KICKS, SampledLoop

    loop = SampledLoop(model, 1, 1, feedback="predicted")
    Z = np.zeros_like(np.asarray(G, float))
    peak = np.zeros(12)
    for name in KICKS:
        X, _ = loop.simulate(G, Z, model.kick_state(name), strokes)
        peak = np.maximum(peak, np.abs(X).max(axis=0))
    return np.maximum(peak, 1e-6 * peak.max())


def gains_mapping(model, G, insect, *, scale, max_correction: float, command: str, source: str,
                  limits: dict | None = None, date: str | None = None) -> dict:
    """The gains file contents (``law: predictive``) of a forward model and a feedback."""
    if model.x_ref is None or model.u_ref is None:
        raise ValueError("the stroke map has no linearisation point (x_ref, u_ref): identify it with "
                         "identified_stroke_map")
    Phi, G0, G1 = model.sub[-1]
    x = np.asarray(model.x_ref, float)
    hover = insect.hover()
    m = insect.morphology
    fl = lambda a: [[float(v) for v in row] for row in np.asarray(a, float)]       # noqa: E731
    date = date or _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    return {
        "law": "predictive",
        "units": "thesis_nondimensional",
        "source": source,
        "provenance": {"command": command, "plant": f"identified stroke map of the nodes' physics at stroke "
                                                    f"{model.reference_stroke} of the controlled hover "
                                                    f"(finite-difference change {model.rel_change:.2g})",
                       "date": date},
        "hover": {"frequency_hz": float(hover.frequency_hz), "phi_amplitude_rad": float(hover.phi_amplitude),
                  "mean_chord_m": float(m.mean_chord_m), "reference_velocity_m_s": float(m.reference_velocity_m_s),
                  "q_WB": [float(v) for v in x[SL.q] / np.linalg.norm(x[SL.q])],
                  "v_WB_W_m_s": [float(v) for v in quat_to_R(x[SL.q]) @ x[SL.v]],
                  "w_WB_B_rad_s": [float(v) for v in x[SL.w]],
                  "command_rad": [float(v) for v in model.u_ref]},
        "model": {"kind": "identified_stroke_map", "A": fl(Phi), "B0": fl(G0), "B1": fl(G1),
                  "rate_delay_strokes": 1.0},
        "feedback": {"structure": "static", "G": fl(G)},
        "prediction": {"state_scale": [float(v) for v in scale], "max_correction": float(max_correction)},
        "limits": dict(limits or {}),
    }


def design_predictive(insect=None, start_gains=None, *, evaluations: int = 3000, restarts: int = 3, seed: int = 1,
                      objective: str = "all", max_correction: float = DEFAULT_MAX_CORRECTION,
                      command: str = "flap-ros design pd --law predictive", model=None) -> dict:
    """Design the predictive law (module docstring).

    Parameters
    ----------
    insect : InsectParams or path, optional
    start_gains : ControllerGains, optional
        The thesis-PD gains that hold the hover the model is identified at, and the feedback the search
        starts from (default: the shipped ones).
    evaluations, restarts, seed, objective
        Of :func:`flap_ros.control.sampled_loop.static_feedback_bound`.
    max_correction : float
        :class:`flap_ros.core.predictive.PredictionBound` ``max_correction``.
    model : StrokeMap, optional
        A map already identified (it must carry its linearisation point).

    Returns
    -------
    dict
        ``{"gains": mapping for the gains file, "bound": the search's report}``.
    """
    from flap_ros.control import sampled_loop as sl
    from flap_ros.core.controller import load_controller_gains
    from flap_ros.core.params import load_insect

    if insect is None or not hasattr(insect, "morphology"):
        insect = load_insect(insect)
    g = start_gains if start_gains is not None else load_controller_gains()
    if g.layout != "six_dof":
        raise ValueError(f"the start gains must be six_dof, got layout {g.layout!r}")
    if not max_correction > 0:
        raise ValueError(f"max_correction must be > 0, got {max_correction!r}")
    if model is None:
        model = sl.identified_stroke_map(insect, gains=g)
    Kp, Kd = g.matrices()
    Gp, Ga = sl.loop_gains_matrices(Kp, Kd, g.indirect_gains())
    res = sl.static_feedback_bound(model, Gp, Ga, objective=objective, feedback="predicted", seed=seed,
                                   maxfevals=evaluations, restarts=restarts)
    G = np.asarray(res["G_pos"], float) + np.asarray(res["G_att"], float)
    scale = state_scale(model, G)
    fmt = lambda v: "-" if v is None else f"{v:.1f}"          # noqa: E731
    source = (f"{command}: feedback of the present state predicted by the identified stroke map from the "
              f"stroke-old reading and the efference copy; CMA-ES (seed {seed}, {evaluations} evaluations x "
              f"{restarts} runs per block, objective {objective!r}) on the linear loop: worst restoring time "
              f"z/roll/pitch/yaw {fmt(res['worst_fast_strokes'])} strokes, x/y {fmt(res['worst_slow_strokes'])} "
              f"strokes; correction bounded at {max_correction:g} x the small-kick state scale")
    gains = gains_mapping(model, G, insect, scale=scale, max_correction=max_correction, command=command,
                          source=source)
    return {"gains": gains, "bound": res}
