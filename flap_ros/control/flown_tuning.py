r"""Controller gains tuned on the nodes' nonlinear loop itself (``flap-ros design tune``).

Why this exists
---------------
:mod:`flap_ros.control.sampled_loop` designs the gains on a linear plant of the loop the nodes run.
The identified plant predicts the restoring time of the DoF each small kick hits closely, but no
linear plant has the second-order couplings of the nonlinear loop (z and pitch after a lateral kick;
zero at hover by symmetry). Those set the worst flown restoring times of the linear designs, well above
those of the kicked DoF (docs/validation.md). This module keeps the thesis' structure and searches its
twelve numbers on the flown loop instead.

What it searches
----------------
The modal structure of eq. 5.29, ``K_position = W^-1 P^-1 diag(k) P`` and ``K_rate = W^-1 P^-1
diag(k tau) P`` (``P`` diagonalises ``D`` of eq. 5.23; ``W`` the effect matrix), and the indirect
law of eq. 5.32 (``k_x, tau_x, k_y, tau_y``; their signs kept): CMA-ES (``cma``, seeded) over
``log k_i, log tau_i, log |k_x|, log tau_x, log |k_y|, log tau_y``, started from a gains file in
that structure (:func:`modal_parameters` checks it).

What it minimises
-----------------
The objective of :func:`flap_ros.control.sampled_loop.evaluate_gains` (:func:`~flap_ros.control.
sampled_loop.restoring_score`: the worst restoring time of z, roll, pitch and yaw over the small
kicks against 10 strokes, x and y against 100), with the restoring times measured where the bags
measure them: :func:`flap_ros.core.closed_loop.run_closed_loop` (the nodes' cores in one process,
bit-identical to the ROS runs from the same start) flies each kick scenario with the gains, the
unperturbed hover of the same gains is the baseline (flown, or its first stroke repeated: below), and
:func:`flap_ros.bags.metrics.dof_metrics` gives the restoring time of the difference (5 % band,
one-stroke moving mean). A run that diverges scores 1000.

The shipped scenarios kick at stroke 20 of a run started on the periodic hover and are measured against
the hover run flown. The tuning flies less for the same restoring times (within 0.2 stroke,
tests/control/test_flown_tuning.py). On a loop that is periodic from its start (:func:`periodic_loop`: the
thesis PD, readings delayed by whole strokes, no noise; the shipped loop) the unperturbed hover is its first
stroke repeated, so the baseline is that stroke of the kick runs themselves (:func:`orbit_baseline`) and
the kicks come after ``hover_strokes`` = 2 strokes (kicks at strokes 2 to 20 agree with the shipped ones within
0.05 stroke; one at stroke 1 put roll's restoring time after ``kick_wx`` 0.25 stroke off, so not earlier than
2: docs/speed.md). On any other loop the start is
not on the loop's orbit: the kicks come after 60 strokes, against the hover run of the same gains and
length (the kick runs share its first strokes, :class:`flap_ros.core.batch.BatchTree`). Every run starts
on its periodic hover solved by the linearised method (:func:`flap_ros.core.periodic_hover.periodic_hover`,
a few strokes per candidate instead of 54; the start agrees with the nodes' to 1e-13, not bit for bit). A kick run
measured against the orbit stops once it has settled (:class:`flap_ros.core.settle.OrbitSettled`: every DoF within
1 % of its peak and not growing over 20 strokes), which gives the full run's restoring times with about half its
strokes (tests/core/test_settle.py); ``settle=False`` (``design tune --full-runs``) flies every run in full.
A kick run on the orbit that shares nothing with the others (the kicks at stroke 2: the tuning's protocol) is
measured where it is flown (the batch member's ``reduce``, :func:`orbit_restoring`: against its own first stroke,
which every kick run of one gains shares), so a worker sends back restoring times, not trajectories.
The result is then flown through the five node processes (``bench/ros_targets.py``).

Pure numpy (and cma); no ROS import.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import math
import os
from typing import Mapping, Sequence

import numpy as np

__all__ = ["SMALL_KICKS", "modal_parameters", "modal_gains", "flown_restoring", "tune_flown", "FlownTuning"]

#: the six small kicks of thesis section 5.3.2 (the shipped scenarios of issue 5)
SMALL_KICKS = ("kick_vx", "kick_vy", "kick_vz", "kick_wx", "kick_wy", "kick_wz")


def modal_parameters(K_position, K_rate, W, P, rel_tol: float = 2e-3) -> tuple[np.ndarray, np.ndarray]:
    """``(k, tau)`` of gains in the modal structure of eq. 5.29 (``P W K P^-1`` diagonal).

    Raises
    ------
    ValueError
        If ``P W K_position P^-1`` or ``P W K_rate P^-1`` is not diagonal within ``rel_tol`` of its
        largest diagonal entry, or a ``k_i`` or ``tau_i`` is not positive.
    """
    W, P = np.asarray(W, float), np.asarray(P, float)
    Pi = np.linalg.inv(P)
    diags = []
    for name, K in (("K_position", K_position), ("K_rate", K_rate)):
        M = P @ W @ np.asarray(K, float) @ Pi
        d = np.diag(M)
        off = np.abs(M - np.diag(d)).max()
        if not off <= rel_tol * np.abs(d).max():
            raise ValueError(f"start gains are not in the modal structure of eq. 5.29: P W {name} P^-1 has "
                             f"off-diagonal entries up to {off:.3g} against a diagonal of {np.abs(d).max():.3g} "
                             f"(design them with `flap-ros design pd`, not --structure block)")
        diags.append(d)
    k, kt = diags
    if np.any(k <= 0) or np.any(kt <= 0):
        raise ValueError(f"start gains need positive modal k and k tau, got k = {k}, k tau = {kt}")
    return k, kt / k


def modal_gains(start: Mapping, W, P, k, tau, indirect) -> dict:
    """A copy of the gains mapping ``start`` with ``K_position``, ``K_rate`` of eq. 5.29 from
    ``(k, tau)`` and the indirect gains ``indirect = (k_x, tau_x, k_y, tau_y)`` (eq. 5.32)."""
    from flap_ros.control.sampled_loop import modal_matrices

    Kp, Kd = modal_matrices(W, P, np.asarray(k, float), np.asarray(tau, float))
    g = copy.deepcopy(dict(start))
    g["direct"] = dict(g["direct"], K_position=Kp.tolist(), K_rate=Kd.tolist())
    kx, tx, ky, ty = (float(v) for v in indirect)
    g["indirect"] = dict(g["indirect"], x={"k": kx, "tau": tx}, y={"k": ky, "tau": ty})
    return g


def _with_sensor(sc, sensor: Mapping | None):
    """``sc`` with the :class:`~flap_ros.core.sensor.SensorConfig` fields of ``sensor`` replaced (strict:
    an unknown field or a bad value is an error, as in a scenario's ``sensor:`` mapping). A delay
    given in strokes replaces the scenario's in seconds, and the other way round."""
    if not sensor:
        return sc
    from flap_ros.core import durations
    from flap_ros.core.config import from_mapping
    from flap_ros.core.sensor import SensorConfig

    merged = durations.override(dataclasses.asdict(sc.sensor), sensor)
    return dataclasses.replace(sc, sensor=from_mapping(SensorConfig, merged, source="sensor overrides",
                                                       prefix="sensor"))


def _shifted(name: str, hover_strokes: int | None, after_strokes: int | None, sensor: Mapping | None = None):
    """The scenario ``name`` with its perturbation after ``hover_strokes`` of hover and the run
    ``after_strokes`` longer than that (None: as shipped), its sensor fields ``sensor`` replaced."""
    from flap_ros.core.scenario import load_scenario

    sc = _with_sensor(load_scenario(name), sensor)
    if hover_strokes is None:
        return sc
    (ev,) = sc.events
    if ev.at_stroke is None:
        raise ValueError(f"scenario {name!r}: the tuning shifts kicks given in strokes (at_stroke), not at_s")
    ev = dataclasses.replace(ev, at_stroke=float(hover_strokes))
    n = int(hover_strokes) + int(after_strokes if after_strokes is not None else sc.strokes - sc.events[0].at_stroke)
    return dataclasses.replace(sc, events=(ev,), strokes=n)


def _pose(r):
    """``(PoseSeries, period_s, diverged)`` of one run."""
    from flap_ros.bags.metrics import pose_arrays
    from flap_ros.core.dynamics import SL

    # the conversion the bags' state gets (a kick's pre/post pair is 1 ns apart there too)
    return pose_arrays(r.t_ns / 1e9, r.x[:, SL.p], r.x[:, SL.q]), r.period_s, r.divergence is not None


#: strokes of hover before the kick on a loop that is periodic from its start (:func:`periodic_loop`)
PERIODIC_HOVER_STROKES = 2
#: strokes of hover before the kick otherwise (the start-up of a start off the loop's orbit decays first)
HOVER_STROKES = 60
#: the baselines a kick's restoring times can be measured against (:func:`flown_restoring`)
BASELINES = ("auto", "orbit", "flown")


def periodic_loop(hover, gains, period_s: float) -> bool:
    """Whether the unperturbed loop of ``hover`` (a Scenario) with ``gains`` (a gains object) repeats its first
    stroke: it starts on the periodic hover (:mod:`flap_ros.core.periodic_hover`) and every state of the loop is
    then on that orbit too. That holds when the orbit's model is the loop's: the thesis PD (a static law; the
    predictive law carries an estimator), readings delayed by whole strokes (the orbit's reading of stroke ``n`` is
    the state of a stroke boundary, and before the start the sensor holds the first sample, the orbit's boundary
    state), no noise or bias, and the ``increment`` attitude estimate (the trapezoidal ones drift at the hover).
    Such a hover differs from its first stroke repeated only by the nanosecond rounding of the stamps (the delayed
    readings land up to a nanosecond off the samples; tests/control/test_flown_tuning.py measures it)."""
    from flap_ros.core.controller import ControllerGains
    from flap_ros.core.periodic_hover import resolve_start

    if not isinstance(gains, ControllerGains) or resolve_start(hover) != "periodic":
        return False
    s, T = hover.sensor, float(period_s)
    whole = all(abs(d / T - round(d / T)) <= 1e-9 for d in (s.rate_delay(T), s.position_delay(T)))
    quiet = not any(np.any(np.asarray(v, float) != 0) for v in (
        s.rate_noise_sigma_rad_s, s.rate_bias_rad_s, s.rate_bias_walk_rad_s_per_sqrt_s, s.position_noise_sigma_m,
        s.velocity_noise_sigma_m_s))
    return whole and quiet and s.attitude_integration == "increment"


def orbit_baseline(run, strokes: int, step_s: float, steps_per_stroke: int):
    """The unperturbed hover of a run that starts on a periodic loop (:func:`periodic_loop`), from the run's own
    first stroke (which precedes its perturbation): that stroke's samples repeated for ``strokes`` strokes, as a
    :class:`~flap_ros.bags.metrics.PoseSeries` stamped as the hover run's samples are (the physics' step times
    ``n T + i h``, ``h = step_s``, rounded to the nanosecond; each stroke's last sample on its boundary stamp)."""
    from flap_ros.bags.metrics import pose_arrays
    from flap_ros.core.dynamics import SL
    from flap_ros.core.lockstep import s_to_ns, stroke_stamp_ns, stroke_start_s

    T = run.period_s
    m = int(np.searchsorted(run.t_ns, stroke_stamp_ns(1, T), side="right"))   # stroke 0, both boundaries
    if m < 2 or int(run.t_ns[m - 1]) != stroke_stamp_ns(1, T):
        raise ValueError("orbit_baseline: the run has no complete first stroke")
    every = int(steps_per_stroke) // (m - 1)
    idx = np.arange(every, int(steps_per_stroke), every)              # the samples before each stroke's end
    h = float(step_s)
    t_ns = [0]
    for n in range(int(strokes)):
        t_n = stroke_start_s(n, T) if n else 0.0
        t_ns += [s_to_ns(t_n + i * h) for i in idx.tolist()] + [stroke_stamp_ns(n + 1, T)]
    x = np.concatenate([run.x[:1], np.tile(run.x[1:m], (int(strokes), 1))])
    return pose_arrays(np.array(t_ns, dtype=np.int64) / 1e9, x[:, SL.p], x[:, SL.q])


def orbit_restoring(run, *, at_stroke: float, strokes: int, step_s: float, steps_per_stroke: int) -> dict | None:
    """The restoring times (strokes, per DoF) of a kick ``run`` on a periodic loop, against its own first stroke
    (:func:`orbit_baseline`; every kick run of one gains starts on the same orbit with the same first stroke), the
    kick at ``at_stroke``; None when the run diverged. A batch member's ``reduce`` (flown and measured in the
    worker)."""
    from flap_ros.bags.metrics import dof_metrics

    if run.divergence is not None:
        return None
    pose, T, _ = _pose(run)
    # the orbit as far as the run went (a settled run stops early): the metrics read the baseline at the run's
    # stamps only, and its angles are made continuous from its start on, so a longer one changes nothing
    flown = min(int(strokes), run.commands.shape[0])
    met = dof_metrics(pose, t_perturbation_s=at_stroke * T, stroke_period_s=T,
                      baseline=orbit_baseline(run, flown, step_s, steps_per_stroke))
    return {q: v["t_restore_strokes"] for q, v in met.items()}


def _steps(insect) -> tuple[float, int]:
    """``(step_s, steps_per_stroke)`` of the insect's dynamics (None: the shipped one; a path; an InsectParams)."""
    from flap_ros.core.batch import _insect
    from flap_ros.core.insect_model import params_from_insect

    p = params_from_insect(_insect(insect))
    return p.step_s, p.steps_per_stroke


def _protocol(gains_list, hover_strokes, insect, sensor, baseline):
    """``(hover scenario, hover_strokes, orbit baseline per gains)`` of :func:`flown_restoring_many`'s arguments."""
    from flap_ros.core.batch import _insect
    from flap_ros.core.laws import gains_from_data
    from flap_ros.core.scenario import load_scenario

    if baseline not in BASELINES:
        raise ValueError(f"baseline must be one of {BASELINES}, got {baseline!r}")
    hover = _with_sensor(load_scenario("hover"), sensor)
    T = _insect(insect).period_s
    periodic = [periodic_loop(hover, gains_from_data(dict(g), source="tuning gains"), T) for g in gains_list]
    if baseline == "orbit" and not all(periodic):
        raise ValueError("baseline 'orbit' needs a loop that is periodic from its start (flown_tuning.periodic_loop:"
                         " the thesis PD, readings delayed by whole strokes, no noise, the increment estimate)")
    if hover_strokes == "auto":
        hover_strokes = PERIODIC_HOVER_STROKES if baseline != "flown" and all(periodic) else HOVER_STROKES
    orbit = [baseline == "orbit" or (baseline == "auto" and p and hover_strokes is not None) for p in periodic]
    if any(orbit) and hover_strokes is not None and int(hover_strokes) < 1:
        raise ValueError("the orbit baseline is the runs' first stroke: the kicks need hover_strokes >= 1")
    return hover, hover_strokes, orbit


def flown_restoring(gains: Mapping, kicks: Sequence[str] = SMALL_KICKS, *, hover_strokes: int | None | str = "auto",
                    after_strokes: int | None = 150, insect=None, executor=None,
                    sensor: Mapping | None = None, workers: int | None = 1, baseline: str = "auto",
                    periodic_solver: str = "linearised", settle: bool = False) -> dict | None:
    """Restoring times (strokes) of the flown loop with ``gains`` (a gains mapping):
    ``{kick: {dof: t}}`` (0 for a DoF the kick does not move, None if not restored in the run), each
    kick scenario against the unperturbed hover of the same gains and length; None if any run
    diverges. ``hover_strokes``: strokes of hover before each kick; ``'auto'``: :data:`PERIODIC_HOVER_STROKES`
    on a loop that is periodic from its start (:func:`periodic_loop`), :data:`HOVER_STROKES` otherwise;
    None flies the scenarios as shipped. ``baseline``: the unperturbed hover the kicks are measured against,
    ``'flown'`` (the hover run flown), ``'orbit'`` (the kick runs' own first stroke repeated,
    :func:`orbit_baseline`; only on a periodic loop, and it needs ``hover_strokes >= 1``) or ``'auto'`` (the orbit
    on a periodic loop). The runs are one batch
    (:func:`flap_ros.core.batch.run_batch`): ``executor`` (a ``concurrent.futures`` executor) or
    ``workers`` processes fly them in parallel (default: one after the other, in this process).
    ``sensor``: :class:`~flap_ros.core.sensor.SensorConfig` fields replaced in every run, the hover's
    too (e.g. ``{"rate_delay_strokes": 0.5, "position_delay_strokes": 0.5}``; None: the scenarios').
    ``periodic_solver``: how the runs' periodic start is solved (:func:`flap_ros.core.periodic_hover.periodic_hover`:
    ``'linearised'``, a few strokes per gains; ``'chord'``, the nodes' and ``run_closed_loop``'s default, 54
    strokes; the two starts agree to the solve's tolerance, 1e-13, not bit for bit). ``settle``: stop each kick run
    that is flown on its own against the orbit (a periodic loop, kicked after ``hover_strokes`` >= 1 strokes with
    no hover prefix shared: the tuning's protocol) once it has settled (:class:`flap_ros.core.settle.OrbitSettled`;
    the restoring times are those of the full runs, tests/core/test_settle.py); every other run is flown in
    full."""
    return flown_restoring_many([gains], kicks, hover_strokes=hover_strokes, after_strokes=after_strokes,
                                insect=insect, executor=executor, sensor=sensor, workers=workers,
                                baseline=baseline, periodic_solver=periodic_solver, settle=settle)[0]


def flown_restoring_many(gains_list: Sequence[Mapping], kicks: Sequence[str] = SMALL_KICKS, *,
                         hover_strokes: int | None | str = "auto", after_strokes: int | None = 150, insect=None,
                         executor=None, sensor: Mapping | None = None, workers: int | None = 1,
                         baseline: str = "auto", periodic_solver: str = "linearised", settle: bool = False) -> list:
    """:func:`flown_restoring` of every gains mapping of ``gains_list``, all runs flown as one batch."""
    from flap_ros.bags.metrics import DOF_RESOLUTION, DOFS, dof_metrics
    from flap_ros.core.batch import BatchMember, BatchTree, run_batch
    from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES
    from flap_ros.core.settle import OrbitSettled

    hover, hover_strokes, orbit = _protocol(gains_list, hover_strokes, insect, sensor, baseline)
    scen = {name: _shifted(name, hover_strokes, after_strokes, sensor) for name in kicks}
    n = max(s.strokes for s in scen.values())
    rule = None
    if settle and hover_strokes is not None and int(hover_strokes) >= 1:
        rule = OrbitSettled(int(hover_strokes), n, tuple(DOF_RESOLUTION[d] for d in DOFS))
    opts = {"periodic_solver": periodic_solver}
    steps = None                    # (step_s, steps_per_stroke) of the insect, for the orbit baselines
    members, spans = [], []         # spans: per gains, (its members, flown hover or not, measured where flown)
    for gains, use_orbit in zip(gains_list, orbit):
        trunk = BatchMember(hover, strokes=n, gains=dict(gains), insect=insect, options=opts)
        i0 = len(members)
        if hover_strokes is not None:
            # the kick runs are the hover run until their kick reaches the physics: flown once
            # (flap_ros.core.batch.BatchTree; each branch is still exactly its own run_closed_loop)
            fork = max(0, int(hover_strokes) - DEFAULT_LOOKAHEAD_STROKES - 1)
            if use_orbit and fork == 0:     # nothing shared: each kick run on its own (balanced over the workers)
                kick_opts = dict(opts, settle=rule) if rule is not None else opts
                if steps is None:
                    steps = _steps(insect)
                # each run measured against its own first stroke (the orbit) where it is flown
                members += [BatchMember(s, gains=dict(gains), insect=insect, options=kick_opts,
                                        reduce=functools.partial(orbit_restoring, at_stroke=s.events[0].at_stroke,
                                                                 strokes=n, step_s=steps[0], steps_per_stroke=steps[1]))
                            for s in scen.values()]
            elif use_orbit:                 # the trunk only up to the fork (its result is not used)
                members.append(BatchTree(dataclasses.replace(trunk, strokes=fork),
                                         tuple((s, None) for s in scen.values()), fork))
            else:
                members.append(BatchTree(trunk, tuple((s, None) for s in scen.values()), fork))
        else:
            if not use_orbit:
                members.append(trunk)
            members += [BatchMember(s, gains=dict(gains), insect=insect, options=opts) for s in scen.values()]
        spans.append((slice(i0, len(members)), not use_orbit,
                      all(isinstance(m, BatchMember) and m.reduce is not None for m in members[i0:])))
    chunk = None
    if all(orbit) and all(isinstance(m, BatchMember) for m in members) and workers and int(workers) > 1:
        if rule is not None:
            # runs that stop when settled differ in length: a task per candidate (its periodic hover solved
            # once) handed to whichever worker is free, the last `workers` candidates a task per run, so that the
            # workers finish a generation together (those candidates' hovers are solved by each worker that flies
            # one of their runs)
            tail = min(len(gains_list), int(workers))
            chunk = [len(scen)] * (len(gains_list) - tail) + [1] * (len(scen) * tail)
        else:
            # kick runs of one length: one contiguous part per worker balances them (a candidate's periodic
            # hover is solved once per worker that flies one of its runs)
            chunk = math.ceil(len(members) / int(workers))
    results = run_batch(members, workers=workers, executor=executor, chunk_size=chunk)
    tables = []
    for sl, flown, reduced in spans:
        flat = []
        for r in results[sl]:
            flat.extend(r if isinstance(r, list) else [r])
        if not flown and len(flat) > len(scen):
            flat = flat[1:]                 # the trunk of the fork
        if reduced:                         # measured where flown (orbit_restoring: None for a diverged run)
            tables.append(None if any(f is None for f in flat) else dict(zip(scen, flat)))
            continue
        base_run, flights = (flat[0], flat[1:]) if flown else (None, flat)
        if (base_run is not None and base_run.divergence is not None) or any(f.divergence is not None for f in flights):
            tables.append(None)
            continue
        if base_run is not None:
            base = _pose(base_run)[0]
        else:
            if steps is None:
                steps = _steps(insect)
            base = orbit_baseline(flights[0], n, *steps)
        out = {}
        for name, f in zip(scen, flights):
            pose, T, _ = _pose(f)
            t_kick = scen[name].events[0].at_stroke * T
            met = dof_metrics(pose, t_perturbation_s=t_kick, stroke_period_s=T, baseline=base)
            out[name] = {q: v["t_restore_strokes"] for q, v in met.items()}
        tables.append(out)
    return tables


@dataclasses.dataclass(frozen=True)
class FlownTuning:
    """Result of :func:`tune_flown`.

    gains : dict
        The tuned gains mapping (the start's with new ``direct`` and ``indirect``; ``source`` not set).
    k, tau : (4,) modal gains; indirect : (k_x, tau_x, k_y, tau_y)
    restoring, start_restoring : dict
        :func:`flown_restoring` of the result and of the start.
    objective, start_objective : float; evaluations : int; settings : dict
    """

    gains: dict
    k: np.ndarray
    tau: np.ndarray
    indirect: tuple
    restoring: dict
    start_restoring: dict
    objective: float
    start_objective: float
    evaluations: int
    settings: dict


def tune_flown(start: Mapping, W, P, *, objective: str = "all", evaluations: int = 400, seed: int = 1,
               sigma0: float = 0.15, workers: int = 1, kicks: Sequence[str] = SMALL_KICKS,
               hover_strokes: int | None | str = "auto", after_strokes: int | None = 150, popsize: int | None = None,
               insect=None, sensor: Mapping | None = None, progress=None, baseline: str = "auto",
               settle: bool = True) -> FlownTuning:
    """CMA-ES over the modal and indirect gains on the flown loop (module docstring).

    ``start``: a six-DoF gains mapping in the modal structure of ``(W, P)``; ``hover_strokes``, ``after_strokes``,
    ``baseline``: the protocol of :func:`flown_restoring`; ``evaluations``: the
    CMA-ES budget (one evaluation flies every kick and the hover); ``workers``: processes flying
    them in parallel; ``popsize``: CMA-ES population (default cma's, 11 for twelve numbers);
    ``insect``: the insect YAML path the runs load (None: the shipped one; an ``InsectParams`` only
    with ``workers=1``, since it does not cross process boundaries); ``sensor``: sensor fields replaced
    in every run (:func:`flown_restoring`), e.g. other haltere and vision delays, whose
    ``rate_delay_strokes`` the result's ``direct.rate_delay_strokes`` then records (the delay the gains are
    designed for); ``progress(done, budget, best)``, if given, is called after each CMA-ES generation with the
    evaluations so far and the best score. ``settle``: each kick run measured against the orbit stops once it has
    settled (:func:`flown_restoring`; the same restoring times, about half the strokes); False flies every run in
    full. Seeded: the same arguments give the same gains. The best of the search and the
    start is returned; the start is flown and returned as given (its round trip through ``(k, tau)``
    is exact only to rounding, which would move its flown restoring times in the last digits).
    """
    import cma

    from flap_ros.control.sampled_loop import OBJECTIVES, restoring_score

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    for name, v in (("evaluations", evaluations), ("workers", workers)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if workers > 1 and insect is not None and not isinstance(insect, (str, os.PathLike)):
        raise ValueError("with workers > 1 give the insect as a YAML path (the worker processes load it)")
    if start.get("layout") != "six_dof":
        raise ValueError(f"the tuning needs six_dof gains, got layout {start.get('layout')!r}")
    unknown = [k for k in kicks if k not in SMALL_KICKS]
    if unknown or not kicks:
        raise ValueError(f"kicks must be some of {SMALL_KICKS}, got {list(kicks)!r}")
    W, P = np.asarray(W, float), np.asarray(P, float)
    k0, tau0 = modal_parameters(start["direct"]["K_position"], start["direct"]["K_rate"], W, P)
    ind0 = (float(start["indirect"]["x"]["k"]), float(start["indirect"]["x"]["tau"]),
            float(start["indirect"]["y"]["k"]), float(start["indirect"]["y"]["tau"]))
    if ind0[0] == 0 or ind0[2] == 0 or ind0[1] <= 0 or ind0[3] <= 0:
        raise ValueError(f"start indirect gains need k_x, k_y != 0 and tau_x, tau_y > 0, got {ind0}")
    sx, sy = math.copysign(1.0, ind0[0]), math.copysign(1.0, ind0[2])
    horizon = int(after_strokes) if after_strokes is not None else 150
    _, hover_strokes, _ = _protocol([start], hover_strokes, insect, sensor, baseline)      # 'auto' resolved

    def unpack(z):
        ind = (sx * math.exp(z[8]), math.exp(z[9]), sy * math.exp(z[10]), math.exp(z[11]))
        return np.exp(z[0:4]), np.exp(z[4:8]), ind

    cache: dict = {}

    def key_of(z):
        return tuple(np.round(np.asarray(z, float), 15))

    def evaluate(zs, gains_given=None):
        """Scores of the points ``zs`` (cached); the new ones flown as one batch over the workers."""
        new = []
        for z in zs:
            k = key_of(z)
            if k not in cache and k not in [key_of(x) for x in new]:
                new.append(z)
        if new:
            gl = [gains_given if gains_given is not None else modal_gains(start, W, P, *unpack(z)) for z in new]
            tables = flown_restoring_many(gl, kicks, hover_strokes=hover_strokes, after_strokes=after_strokes,
                                          insect=insect, sensor=sensor, workers=int(workers), baseline=baseline,
                                          settle=settle)
            for z, table in zip(new, tables):
                score = 1000.0 if table is None else restoring_score([table], horizon, objective=objective)
                cache[key_of(z)] = (score, table)
        return [cache[key_of(z)] for z in zs]

    z0 = np.concatenate([np.log(k0), np.log(tau0),
                         [math.log(abs(ind0[0])), math.log(ind0[1]), math.log(abs(ind0[2])), math.log(ind0[3])]])
    (start_score, start_table), = evaluate([z0], start)          # the start as given, not modal_gains of z0
    opts = {"seed": int(seed), "maxfevals": int(evaluations), "verbose": -9}
    if popsize is not None:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(z0, float(sigma0), opts)
    best_z, best = z0, start_score
    while not es.stop():
        X = es.ask()
        F = [sc for sc, _ in evaluate(X)]                       # a generation: one batch
        es.tell(X, F)
        i = int(np.argmin(F))
        if F[i] < best:
            best_z, best = np.array(X[i]), float(F[i])
        if progress is not None:
            progress(int(es.result.evaluations), int(evaluations), best)
    n_eval = int(es.result.evaluations)
    table = evaluate([best_z])[0][1]
    if best_z is z0:                                         # the start won: it, as given
        k, tau, ind, gains = k0, tau0, ind0, copy.deepcopy(dict(start))
    else:
        k, tau, ind = unpack(best_z)
        gains = modal_gains(start, W, P, k, tau, ind)
    settings = {"objective": objective, "evaluations": int(evaluations), "seed": int(seed), "sigma0": float(sigma0),
                "popsize": None if popsize is None else int(popsize), "kicks": list(kicks),
                "hover_strokes": None if hover_strokes is None else int(hover_strokes),
                "after_strokes": None if after_strokes is None else int(after_strokes),
                "sensor": None if not sensor else dict(sensor), "baseline": baseline, "settle": bool(settle)}
    if sensor and sensor.get("rate_delay_strokes") is not None:
        gains["direct"]["rate_delay_strokes"] = float(sensor["rate_delay_strokes"])
    return FlownTuning(gains=gains, k=k, tau=tau, indirect=tuple(ind),
                       restoring=table, start_restoring=start_table, objective=float(best),
                       start_objective=float(start_score), evaluations=n_eval, settings=settings)
