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
bit-identical to the ROS runs) flies each kick scenario and the unperturbed hover with the same
gains, and :func:`flap_ros.bags.metrics.dof_metrics` gives the restoring time of the
difference (5 % band, one-stroke moving mean). A run that diverges scores 1000.

The tuning runs kick after ``hover_strokes`` (default 60) strokes of hover (the shipped scenarios kick
at stroke 20 of a run started on the periodic hover); against the hover run of the same gains the
restoring times agree with the shipped scenarios' within 0.2 stroke
(tests/control/test_flown_tuning.py).
The result is then flown through the five node processes (``bench/ros_targets.py``).

Pure numpy (and cma); no ROS import.
"""
from __future__ import annotations

import copy
import dataclasses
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


def flown_restoring(gains: Mapping, kicks: Sequence[str] = SMALL_KICKS, *, hover_strokes: int | None = 60,
                    after_strokes: int | None = 150, insect=None, executor=None,
                    sensor: Mapping | None = None, workers: int | None = 1) -> dict | None:
    """Restoring times (strokes) of the flown loop with ``gains`` (a gains mapping):
    ``{kick: {dof: t}}`` (0 for a DoF the kick does not move, None if not restored in the run), each
    kick scenario against the unperturbed hover of the same gains and length; None if any run
    diverges. ``hover_strokes=None`` flies the scenarios as shipped. The runs are one batch
    (:func:`flap_ros.core.batch.run_batch`): ``executor`` (a ``concurrent.futures`` executor) or
    ``workers`` processes fly them in parallel (default: one after the other, in this process).
    ``sensor``: :class:`~flap_ros.core.sensor.SensorConfig` fields replaced in every run, the hover's
    too (e.g. ``{"rate_delay_strokes": 0.5, "position_delay_strokes": 0.5}``; None: the scenarios')."""
    return flown_restoring_many([gains], kicks, hover_strokes=hover_strokes, after_strokes=after_strokes,
                                insect=insect, executor=executor, sensor=sensor, workers=workers)[0]


def flown_restoring_many(gains_list: Sequence[Mapping], kicks: Sequence[str] = SMALL_KICKS, *,
                         hover_strokes: int | None = 60, after_strokes: int | None = 150, insect=None,
                         executor=None, sensor: Mapping | None = None, workers: int | None = 1) -> list:
    """:func:`flown_restoring` of every gains mapping of ``gains_list``, all runs flown as one batch."""
    from flap_ros.bags.metrics import dof_metrics
    from flap_ros.core.batch import BatchMember, BatchTree, run_batch
    from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES
    from flap_ros.core.scenario import load_scenario

    scen = {name: _shifted(name, hover_strokes, after_strokes, sensor) for name in kicks}
    n = max(s.strokes for s in scen.values())
    hover = _with_sensor(load_scenario("hover"), sensor)
    members = []
    for gains in gains_list:
        trunk = BatchMember(hover, strokes=n, gains=dict(gains), insect=insect)
        if hover_strokes is not None:
            # the kick runs are the hover run until their kick reaches the physics: flown once
            # (flap_ros.core.batch.BatchTree; each branch is still exactly its own run_closed_loop)
            fork = max(0, int(hover_strokes) - DEFAULT_LOOKAHEAD_STROKES - 1)
            members.append(BatchTree(trunk, tuple((s, None) for s in scen.values()), fork))
        else:
            members.append(trunk)
            members += [BatchMember(s, gains=dict(gains), insect=insect) for s in scen.values()]
    flat = []
    for r in run_batch(members, workers=workers, executor=executor):
        flat.extend(r if isinstance(r, list) else [r])
    runs = [_pose(r) for r in flat]
    per = 1 + len(scen)
    tables = []
    for i in range(len(gains_list)):
        (base, T, div_b), flights = runs[i * per], runs[i * per + 1:(i + 1) * per]
        if div_b or any(f[2] for f in flights):
            tables.append(None)
            continue
        out = {}
        for name, (pose, _, _) in zip(scen, flights):
            t_kick = scen[name].events[0].at_stroke * T
            met = dof_metrics(pose, t_perturbation_s=t_kick, stroke_period_s=T, baseline=base)
            out[name] = {k: q["t_restore_strokes"] for k, q in met.items()}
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
               hover_strokes: int | None = 60, after_strokes: int | None = 150, popsize: int | None = None,
               insect=None, sensor: Mapping | None = None, progress=None) -> FlownTuning:
    """CMA-ES over the modal and indirect gains on the flown loop (module docstring).

    ``start``: a six-DoF gains mapping in the modal structure of ``(W, P)``; ``evaluations``: the
    CMA-ES budget (one evaluation flies every kick and the hover); ``workers``: processes flying
    them in parallel; ``popsize``: CMA-ES population (default cma's, 11 for twelve numbers);
    ``insect``: the insect YAML path the runs load (None: the shipped one; an ``InsectParams`` only
    with ``workers=1``, since it does not cross process boundaries); ``sensor``: sensor fields replaced
    in every run (:func:`flown_restoring`), e.g. other haltere and vision delays, whose
    ``rate_delay_strokes`` the result's ``direct.rate_delay_strokes`` then records (the delay the gains are
    designed for); ``progress(done, budget, best)``, if given, is called after each CMA-ES generation with the
    evaluations so far and the best score. Seeded: the same arguments give the same gains. The best of the search and the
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
                                          insect=insect, sensor=sensor, workers=int(workers))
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
                "sensor": None if not sensor else dict(sensor)}
    if sensor and sensor.get("rate_delay_strokes") is not None:
        gains["direct"]["rate_delay_strokes"] = float(sensor["rate_delay_strokes"])
    return FlownTuning(gains=gains, k=k, tau=tau, indirect=tuple(ind),
                       restoring=table, start_restoring=start_table, objective=float(best),
                       start_objective=float(start_score), evaluations=n_eval, settings=settings)
