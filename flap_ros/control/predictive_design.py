r"""Design of the predictive law (:mod:`flap_ros.core.predictive`): the forward model, the feedback, the bound.

``flap-ros design pd --law predictive`` runs :func:`design_predictive`:

1. the forward model: the per-stroke map of the nodes' physics identified at the controlled hover
   (:func:`flap_ros.control.sampled_loop.identified_stroke_map`, with the start gains, by default the
   shipped thesis-PD gains: the hover they hold is the one the map is taken at, and its state and
   command become the law's ``hover``);
2. the feedback ``G`` of the predicted present state: CMA-ES over every entry of the longitudinal and
   lateral blocks (:func:`search_feedback`, the search of
   :func:`flap_ros.control.sampled_loop.static_feedback_bound` with ``feedback="predicted"``; the
   longitudinal block's commands are ``longitudinal_commands``, by default the amplitude, the mean
   positional angle and the mean feathering angle: the thesis' six-DoF law (eq. 5.29) steers x only
   through pitch with the first two, and section 5.3.2 names the direct one, the mean feathering angle of
   its longitudinal law (eq. 5.15, Cai et al. 2021), as the way to a faster x; the lateral block's are the
   amplitude and feathering differences),
   minimising the worst restoring time of z, roll, pitch and yaw over the six small kicks (x and y
   within 100 strokes) on that linear loop, started from the PD's own feedback, with the small kicks'
   commands kept within a fraction of the wing-command ranges of section 5.3.3
   (:func:`command_budget`). Without that budget the search finds 5-6.5 strokes with commands of
   130 deg (mean positional angle, limit 20 deg) that no wing can fly: flown, such gains saturate on the
   small kicks and restore slower than the PD (docs/validation.md);
3. the blend into the thesis PD far from hover (:class:`flap_ros.core.predictive.Fallback`: the start
   gains, from ``blend[0]`` to ``blend[1]`` small-kick state scales of the reading's deviation), so the
   10x kicks, which the linear design cannot hold within the wing-command limits, are flown by the PD;
4. the bound of the prediction's correction (:class:`flap_ros.core.predictive.PredictionBound`): the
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

from flap_ros.core.commands import COMMAND_NAMES
from flap_ros.core.dynamics import SL
from flap_ros.core.predictive import FORWARD_MODELS, MAX_RECURSION_RADIUS, efference_recursion_radius
from flap_ros.core.frames import quat_to_R

__all__ = ["DEFAULT_MAX_CORRECTION", "DEFAULT_COMMAND_FRACTION", "LONGITUDINAL_COMMANDS", "DEFAULT_LONGITUDINAL_COMMANDS",
           "MEAN_FEATHERING_RANGE_DEG", "feedback_blocks", "command_budget", "search_feedback",
           "design_predictive", "gains_mapping", "state_scale"]

#: prediction correction used in full up to this many times the small-kick state scale
DEFAULT_MAX_CORRECTION = 3.0
#: the small kicks may use this fraction of each wing input's range (:func:`command_budget`)
DEFAULT_COMMAND_FRACTION = 0.5
#: reading deviations (in small-kick state scales) between which the command goes over to the thesis PD
DEFAULT_BLEND = (2.0, 4.0)
#: the commands the longitudinal block (x, z, pitch) may use (:data:`flap_ros.core.commands.COMMAND_NAMES`)
LONGITUDINAL_COMMANDS = ("amplitude", "mean_positional", "mean_feathering")
#: the default: all three (module docstring, step 2)
DEFAULT_LONGITUDINAL_COMMANDS = LONGITUDINAL_COMMANDS
#: the range of the mean feathering angle the design keeps (deg; :func:`command_budget`); written into the
#: gains file's ``limits.mean_feathering_max_deg`` when the law uses that command, so the flown limit is the design's
MEAN_FEATHERING_RANGE_DEG = 20.0


def command_budget(insect, fraction: float = DEFAULT_COMMAND_FRACTION) -> np.ndarray:
    """Largest |command| (rad) per input the small kicks may ask for: ``fraction`` of the range of section
    5.3.3 (amplitude: up to 1.2 of hover, so 0.2 Phi_h; mean positional 20 deg; amplitude difference: each
    wing within 0.2 Phi_h, so 0.4 Phi_h; mean feathering difference and mean feathering: no limit in the
    thesis, 20 deg taken as the range where the linear model holds)."""
    phi = float(insect.hover().phi_amplitude)
    lim = np.array([0.2 * phi, np.radians(20.0), 0.4 * phi, np.radians(20.0), np.radians(MEAN_FEATHERING_RANGE_DEG)])
    return fraction * lim


#: the blocks of ``G`` (:func:`feedback_blocks`, in its order)
BLOCKS = ("longitudinal", "lateral")


def start_feedback(G_pd, starts: dict | None, longitudinal_commands=DEFAULT_LONGITUDINAL_COMMANDS) -> np.ndarray:
    """The ``G`` a search starts from: ``G_pd`` (the PD's loop gains) with the entries of each block named in
    ``starts`` (``{"longitudinal" | "lateral" | "all": G (5, 12)}``) taken from that ``G`` ("all": every entry)."""
    G = np.array(G_pd, float)
    starts = dict(starts or {})
    if "all" in starts:
        G = np.array(starts.pop("all"), float)
    blocks = dict(zip(BLOCKS, feedback_blocks(longitudinal_commands)))
    for name, Gs in starts.items():
        if name not in blocks:
            raise ValueError(f"start blocks are {BLOCKS + ('all',)}, got {name!r}")
        Gs = np.asarray(Gs, float)
        if Gs.shape != G.shape:
            raise ValueError(f"start feedback of block {name!r} must be {G.shape[0]}x{G.shape[1]}, got {Gs.shape}")
        rows, cols, _ = blocks[name]
        G[np.ix_(rows, cols)] = Gs[np.ix_(rows, cols)]
    return G


def feedback_blocks(longitudinal_commands=DEFAULT_LONGITUDINAL_COMMANDS) -> tuple:
    """The blocks of ``G`` the search fills: ``((rows, state columns, kicks), ...)``, longitudinal then lateral
    (:data:`flap_ros.control.sampled_loop.BLOCK_STATES`), the longitudinal rows those of ``longitudinal_commands``
    (a non-empty subset of :data:`LONGITUDINAL_COMMANDS`)."""
    from flap_ros.control.sampled_loop import BLOCK_STATES

    names = tuple(longitudinal_commands)
    if not names or len(set(names)) != len(names) or any(n not in LONGITUDINAL_COMMANDS for n in names):
        raise ValueError(f"longitudinal_commands must be distinct names among {LONGITUDINAL_COMMANDS}, got {list(names)!r}")
    rows = tuple(sorted(COMMAND_NAMES.index(n) for n in names))
    (_, cols, kicks), lateral = BLOCK_STATES
    return ((rows, cols, kicks), lateral)


def search_feedback(model, G0, budget, *, evaluations: int = 1500, restarts: int = 2, seed: int = 1,
                    objective: str = "all", strokes: int = 150,
                    max_recursion_radius: float | None = MAX_RECURSION_RADIUS,
                    longitudinal_commands=DEFAULT_LONGITUDINAL_COMMANDS, search=BLOCKS) -> dict:
    """CMA-ES over every entry of the longitudinal and lateral blocks of the predicted-state feedback ``G``
    (5 x 12), each block with its three kicks, as :func:`flap_ros.control.sampled_loop.static_feedback_bound`
    does, with the small kicks' commands kept within ``budget`` (rad per input; a peak above it adds
    ``5 (peak / budget - 1)`` per input to the objective, so the search stays inside the limits of section
    5.3.3, which the unconstrained search leaves far behind), and the efference-copy recursion's spectral radius
    (:func:`flap_ros.core.predictive.efference_recursion_radius`) at or below ``max_recursion_radius`` (a candidate
    beyond it scores ``2000 + excess``, above any other; None: unbounded). The blocks are those of
    :func:`feedback_blocks` (``longitudinal_commands``): a longitudinal command left out feeds nothing of x, z
    and pitch back (its entries there are set to 0); other entries outside the blocks keep ``G0``'s. ``search``: the
    blocks searched (of :data:`BLOCKS`); a block left out keeps ``G0``'s entries (none searched: ``G0``
    itself, reported). Returns ``{"G", "restoring_strokes",
    "worst_fast_strokes", "worst_slow_strokes", "peak_command_rad", "spectral_radius", "recursion_spectral_radius",
    "objective"}``."""
    import cma

    from flap_ros.control.sampled_loop import (FAST_DOFS, KICKS, SLOW_DOFS, SampledLoop, restoring_score,
                                               restoring_times, worst_restoring_time)

    loop = SampledLoop(model, 1, 1, feedback="predicted")
    budget = np.asarray(budget, float)
    G = np.array(G0, float)
    Z = np.zeros_like(G)

    B0, B1 = model.sub[-1][1], model.sub[-1][2]

    def score(Gt, kicks):
        if max_recursion_radius is not None:
            excess = efference_recursion_radius(Gt, B0, B1) - float(max_recursion_radius)
            if excess > 0:
                return 2000.0 + excess
        rho = loop.spectral_radius(Gt, Z)
        if not rho < 1.0:
            return 1000.0 + rho
        table, pen = {}, 0.0
        for name in kicks:
            resp = loop.response(Gt, Z, model.kick_state(name), strokes)
            table[name] = restoring_times(resp.metrics)
            pk = np.abs(resp.u).max(axis=0)
            pen += float(np.sum(np.maximum(pk / budget - 1.0, 0.0)))
        return restoring_score([table], strokes, objective=objective) + 5.0 * pen

    total = 0.0
    blocks = feedback_blocks(longitudinal_commands)
    (rows_long, cols_long, _), _ = blocks
    left_out = [COMMAND_NAMES.index(n) for n in LONGITUDINAL_COMMANDS if COMMAND_NAMES.index(n) not in rows_long]
    G[np.ix_(left_out, cols_long)] = 0.0
    search = tuple(search)
    if any(b not in BLOCKS for b in search):
        raise ValueError(f"search must be a subset of {BLOCKS}, got {list(search)!r}")
    for block, (rows, cols, names) in zip(BLOCKS, blocks):
        if block not in search:
            continue
        G_b = G[np.ix_(rows, cols)].copy()
        sc = np.maximum(np.abs(G_b).max(axis=0), 1e-12)

        def place(z, G_b=G_b, rows=rows, cols=cols, sc=sc):
            Gt = G.copy()
            Gt[np.ix_(rows, cols)] = G_b + np.asarray(z).reshape(G_b.shape) * sc
            return Gt

        f = lambda z, place=place, names=names: score(place(z), names)       # noqa: E731
        best_z, best = np.zeros(G_b.size), f(np.zeros(G_b.size))
        for r in range(int(restarts)):
            es = cma.CMAEvolutionStrategy(best_z, 0.3 * (1.0 if r == 0 else 1.5),
                                          {"seed": int(seed) + r, "maxfevals": int(evaluations), "verbose": -9})
            es.optimize(f)
            if es.result.fbest < best:
                best_z, best = np.array(es.result.xbest), float(es.result.fbest)
        G = place(best_z)
        total = max(total, best)
    table, peak = {}, np.zeros(5)
    for name in KICKS:
        resp = loop.response(G, Z, model.kick_state(name), strokes)
        table[name] = restoring_times(resp.metrics)
        peak = np.maximum(peak, np.abs(resp.u).max(axis=0))
    return {"G": G.tolist(), "restoring_strokes": table,
            "worst_fast_strokes": worst_restoring_time(table, lambda n, k: k in FAST_DOFS),
            "worst_slow_strokes": worst_restoring_time(table, lambda n, k: k in SLOW_DOFS),
            "peak_command_rad": peak.tolist(), "command_budget_rad": budget.tolist(),
            "spectral_radius": loop.spectral_radius(G, Z), "recursion_spectral_radius": efference_recursion_radius(G, B0, B1),
            "objective": float(total),
            "settings": {"evaluations": int(evaluations), "restarts": int(restarts), "seed": int(seed),
                         "objective": objective, "strokes": int(strokes),
                         "max_recursion_radius": None if max_recursion_radius is None else float(max_recursion_radius),
                         "longitudinal_commands": list(longitudinal_commands), "search": list(search)}}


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


def _plain(obj):
    """A gains dataclass as plain YAML-ready data (tuples as lists)."""
    import dataclasses
    import json

    return json.loads(json.dumps(dataclasses.asdict(obj)))


def gains_mapping(model, G, insect, *, scale, max_correction: float, command: str, source: str,
                  limits: dict | None = None, date: str | None = None, fallback_gains=None,
                  blend: tuple[float, float] = DEFAULT_BLEND, forward_model: str = "identified_stroke_map",
                  model_insect: str | None = None) -> dict:
    """The gains file contents (``law: predictive``) of a forward model and a feedback (with the thesis-PD
    ``fallback_gains`` blended in between ``blend`` small-kick state scales, when given). ``forward_model``:
    the ``model.kind`` (``physics_one_stroke``: the insect's physics predicts, the identified map is its
    linearisation; ``model_insect`` the insect file it is of, None: the shipped one)."""
    if forward_model not in FORWARD_MODELS:
        raise ValueError(f"forward_model must be one of {FORWARD_MODELS}, got {forward_model!r}")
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
        "model": {"kind": forward_model, "A": fl(Phi), "B0": fl(G0), "B1": fl(G1), "rate_delay_strokes": 1.0,
                  **({"insect": model_insect} if forward_model == "physics_one_stroke" and model_insect else {})},
        "feedback": {"structure": "static", "G": fl(G)},
        "prediction": {"state_scale": [float(v) for v in scale], "max_correction": float(max_correction)},
        **({"fallback": {"blend_from": float(blend[0]), "blend_to": float(blend[1]),
                         "thesis_pd": _plain(fallback_gains)}} if fallback_gains is not None else {}),
        "limits": dict(limits or {}),
    }


def design_predictive(insect=None, start_gains=None, *, evaluations: int = 2000, restarts: int = 2, seed: int = 1,
                      objective: str = "all", max_correction: float = DEFAULT_MAX_CORRECTION,
                      command_fraction: float = DEFAULT_COMMAND_FRACTION, blend=DEFAULT_BLEND,
                      command: str = "flap-ros design pd --law predictive", model=None,
                      forward_model: str = "identified_stroke_map", model_insect: str | None = None,
                      max_recursion_radius: float | None = MAX_RECURSION_RADIUS,
                      longitudinal_commands=DEFAULT_LONGITUDINAL_COMMANDS, starts: dict | None = None,
                      search=BLOCKS, start_note: str = "") -> dict:
    """Design the predictive law (module docstring).

    Parameters
    ----------
    insect : InsectParams or path, optional
    start_gains : ControllerGains, optional
        The thesis-PD gains that hold the hover the model is identified at, and the feedback the search
        starts from (default: the shipped ones).
    evaluations, restarts, seed, objective
        Of :func:`search_feedback`.
    max_correction : float
        :class:`flap_ros.core.predictive.PredictionBound` ``max_correction``.
    command_fraction : float
        Fraction of each wing input's range the small kicks may use (:func:`command_budget`).
    model : StrokeMap, optional
        A map already identified (it must carry its linearisation point).
    max_recursion_radius : float or None
        Of :func:`search_feedback` (the efference-copy recursion kept contractive; None: unbounded).
    forward_model, model_insect
        The file's ``model.kind`` and ``model.insect`` (:func:`gains_mapping`); the feedback is designed on the
        identified map either way (the physics model's linearisation at the hover).
    longitudinal_commands : sequence of str
        The commands the longitudinal block uses (:func:`feedback_blocks`; module docstring, step 2). With
        ``mean_feathering`` the file limits it to :data:`MEAN_FEATHERING_RANGE_DEG` (the design's range).
    starts, search
        Where the search starts (:func:`start_feedback`; default the start gains' PD) and the blocks it searches
        (:func:`search_feedback`); ``start_note`` says in the file's source where the starts came from.

    Returns
    -------
    dict
        ``{"gains": mapping for the gains file, "search": the search's report}``.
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
    if not 0 < command_fraction <= 1:
        raise ValueError(f"command_fraction must be in (0, 1], got {command_fraction!r}")
    feedback_blocks(longitudinal_commands)                  # checks the names before any work
    if model is None:
        model = sl.identified_stroke_map(insect, gains=g)
    Kp, Kd = g.matrices()
    Gp, Ga = sl.loop_gains_matrices(Kp, Kd, g.indirect_gains())
    G0 = start_feedback(Gp + Ga, starts, longitudinal_commands)
    res = search_feedback(model, G0, command_budget(insect, command_fraction), evaluations=evaluations,
                          restarts=restarts, seed=seed, objective=objective, max_recursion_radius=max_recursion_radius,
                          longitudinal_commands=longitudinal_commands, search=search)
    G = np.asarray(res["G"], float)
    scale = state_scale(model, G)
    fmt = lambda v: "-" if v is None else f"{v:.1f}"          # noqa: E731
    predictor = ("the insect's physics run one stroke ahead (its linearisation, the identified stroke map, for the "
                 "design)" if forward_model == "physics_one_stroke" else "the identified stroke map")
    if search:
        how = (f"CMA-ES (seed {seed}, {evaluations} evaluations x {restarts} runs per block, blocks searched "
               f"{', '.join(search)}{start_note}, objective {objective!r}, longitudinal commands "
               f"{', '.join(longitudinal_commands)}, small-kick commands within {command_fraction:g} of the ranges "
               f"of section 5.3.3)")
        bound = f"kept <= {max_recursion_radius:g}" if max_recursion_radius is not None else "unconstrained"
    else:                                   # the start itself (blocks put together): nothing searched or bounded
        how = f"no search: the start itself{start_note}"
        bound = "not searched"
    source = (f"{command}: feedback of the present state predicted by {predictor} from the "
              f"stroke-old reading and the efference copy; {how} on the linear loop: worst restoring time "
              f"z/roll/pitch/yaw {fmt(res['worst_fast_strokes'])} strokes, x/y {fmt(res['worst_slow_strokes'])} "
              f"strokes; correction bounded at {max_correction:g} x the small-kick state scale; the efference-copy "
              f"recursion's spectral radius {bound}: {res['recursion_spectral_radius']:.3f}")
    if blend is not None:
        source += (f"; beyond {blend[0]:g} small-kick state scales of deviation the command blends into the thesis "
                   f"PD's (the start gains), entirely at {blend[1]:g}")
    limits = {"mean_feathering_max_deg": MEAN_FEATHERING_RANGE_DEG} if "mean_feathering" in longitudinal_commands else {}
    gains = gains_mapping(model, G, insect, scale=scale, max_correction=max_correction, command=command,
                          source=source, fallback_gains=g if blend is not None else None, limits=limits,
                          blend=blend if blend is not None else DEFAULT_BLEND, forward_model=forward_model,
                          model_insect=model_insect)
    return {"gains": gains, "search": res}
