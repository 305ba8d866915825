"""Gains for the sampled loop: the thesis' modal structure with its numbers chosen by CMA-ES on the restoring
times of the six small kicks (:func:`design_sampled`), and the objective shared with the flown tuning.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import numpy as np

from flap_ros.control.sampled_loop.loop import SampledLoop, loop_gains_matrices, predict, restoring_times
from flap_ros.control.sampled_loop.plant import KICKS, LinearHover, SLOW_DOFS

# ------------------------------------------------------------------------------------------------
# design


#: the DoF each small kick perturbs directly (``objective="kicked"``)
KICKED_DOF = {"kick_vx": "x", "kick_vy": "y", "kick_vz": "z", "kick_wx": "roll", "kick_wy": "pitch", "kick_wz": "yaw"}
OBJECTIVES = ("all", "kicked")


def restoring_score(tables: Sequence[Mapping[str, Mapping[str, float | None]]], strokes: int,
                    fast_target: float = 10.0, slow_target: float = 100.0, objective: str = "all") -> float:
    """The objective of the gain searches from restoring times ``tables[i][kick][dof]`` (strokes).

    The largest ``t / fast_target`` over the kicks and the fast DoFs (z, roll, pitch, yaw; with
    ``objective="kicked"`` only the DoF a kick perturbs directly, :data:`KICKED_DOF`) and over the
    tables, plus ``0.1`` times the largest ``t / slow_target`` of x and y (a tie-breaker: the minimax
    of the fast DoFs is flat, and among its solutions the one that also returns x and y sooner is
    preferred); x and y above ``slow_target`` add ``10 + t / slow_target``. A DoF not restored
    (None) counts as restored at ``strokes + slow_target``.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    worst = slow = penalty = 0.0
    for table in tables:
        for name, r in table.items():
            for dof, t in r.items():
                t = strokes + slow_target if t is None else t
                if dof in SLOW_DOFS:
                    slow = max(slow, t / slow_target)
                    if t > slow_target:
                        penalty = max(penalty, 10.0 + t / slow_target)
                elif objective == "all" or KICKED_DOF.get(name) == dof:
                    worst = max(worst, t / fast_target)
    return worst + 0.1 * slow + penalty


def evaluate_gains(loops: Sequence[SampledLoop], G_pos, G_att, kicks: Mapping[str, np.ndarray], strokes: int,
                   fast_target: float = 10.0, slow_target: float = 100.0, objective: str = "all",
                   restore_fraction: float | None = None) -> tuple[float, dict]:
    """Objective of :func:`design_sampled` and the restoring times on the first loop.

    :func:`restoring_score` of the kick responses on every loop; an unstable loop scores
    ``1000 + rho``, worse than any stable one.
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    tables = []
    for loop in loops:
        rho = loop.spectral_radius(G_pos, G_att)
        if not rho < 1.0:
            return 1000.0 + rho, (tables[0] if tables else {})
        tables.append({name: restoring_times(loop.response(G_pos, G_att, s0, strokes,
                                                           restore_fraction=restore_fraction).metrics)
                       for name, s0 in kicks.items()})
    return restoring_score(tables, strokes, fast_target, slow_target, objective), tables[0]


@dataclasses.dataclass(frozen=True)
class SampledDesign:
    """Result of :func:`design_sampled`.

    k, tau : (4,) modal gains (1/time^2, time), None for ``structure="block"``; indirect :
    (k_x, tau_x, k_y, tau_y) in our axes;
    K_position, K_rate : (4, 4) of eq. 5.29; prediction : :func:`predict` on the nominal loop;
    objective, start_objective : of :func:`evaluate_gains`; evaluations; settings.
    """

    k: np.ndarray | None
    tau: np.ndarray | None
    indirect: tuple
    K_position: np.ndarray
    K_rate: np.ndarray
    prediction: dict
    objective: float
    start_objective: float
    evaluations: int
    settings: dict


def modal_matrices(W, P, k, tau) -> tuple[np.ndarray, np.ndarray]:
    """``K_position = W^-1 P^-1 diag(k) P``, ``K_rate = W^-1 P^-1 diag(k tau) P`` (eq. 5.29)."""
    WiPi = np.linalg.solve(np.asarray(W, float), np.linalg.inv(np.asarray(P, float)))
    return WiPi @ np.diag(k) @ P, WiPi @ np.diag(np.asarray(k) * np.asarray(tau)) @ P


#: gain structures of :func:`design_sampled`
STRUCTURES = ("modal", "block")
#: (wing inputs, error channels) of the longitudinal and the lateral block of eq. 5.29's matrices:
#: (dPhi, dphi_mean) x (z, pitch) and (dPhi_RL, deta_RL) x (roll, yaw)
BLOCKS = (((0, 1), (0, 2)), ((2, 3), (1, 3)))


def design_sampled(model: LinearHover, W, P, *, k0, tau0, indirect0, rate_delay_strokes: int = 1,
                   position_delay_strokes: int = 1, objective: str = "all",
                   effect_scales: Sequence[float] = (1.0,), strokes: int = 150, seed: int = 1,
                   maxfevals: int = 3000, sigma0: float = 0.3, also_models: Sequence = (),
                   structure: str = "modal", restore_fraction: float | None = None) -> SampledDesign:
    """Gains of the direct loop and the indirect loop for the sampled loop (module docstring).

    CMA-ES (``cma``, seeded: the same arguments give the same gains), started from ``(k0, tau0,
    indirect0)`` (e.g. the continuous-time design), minimising :func:`evaluate_gains` over the six
    small kicks of :data:`KICKS` on the loops with the given scalings of the effect matrix, of
    ``model`` and of every model in ``also_models`` (the worst over all: gains robust to the
    difference between, e.g., the identified and the cycle-averaged plant). The prediction reported
    is on ``model`` (with the 5 % band).

    ``structure``: ``"modal"`` searches ``log k_i, log tau_i`` (the four modes of eq. 5.28, the
    thesis' structure ``K = W^-1 P^-1 diag(.) P``); ``"block"`` searches every entry of the
    longitudinal and lateral 2 x 2 blocks of ``K_position`` and ``K_rate`` (:data:`BLOCKS`; still the
    PD law of eq. 5.29, no longer diagonal in the modes; steps relative to the largest start entry of
    each column). Both search ``log |k_x|, log tau_x, log |k_y|, log tau_y`` (eq. 5.32, the signs of
    ``indirect0`` kept). ``restore_fraction`` (default 5 %) is the band of the restoring times the
    search minimises: a tighter one is a design margin, since the minimax puts slow tails right on
    the band, where a small model error moves the restoring time a lot.
    """
    import cma

    W, P = np.asarray(W, float), np.asarray(P, float)
    k0, tau0 = np.asarray(k0, float), np.asarray(tau0, float)
    ind0 = np.asarray(indirect0, float)
    if np.any(k0 <= 0) or np.any(tau0 <= 0) or ind0[1] <= 0 or ind0[3] <= 0 or ind0[0] == 0 or ind0[2] == 0:
        raise ValueError("starting gains must have k_i > 0, tau_i > 0, k_x, k_y != 0 and tau_x, tau_y > 0")
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if structure not in STRUCTURES:
        raise ValueError(f"structure must be one of {STRUCTURES}, got {structure!r}")
    if restore_fraction is not None and not 0.0 < float(restore_fraction) < 1.0:
        raise ValueError(f"restore_fraction must be in (0, 1), got {restore_fraction!r}")
    sx, sy = math.copysign(1.0, ind0[0]), math.copysign(1.0, ind0[2])
    loops = [SampledLoop(mod, rate_delay_strokes, position_delay_strokes, effect_scale=e, substeps=5)
             for mod in [model, *also_models] for e in effect_scales]
    kicks = {name: model.kick_state(name) for name in KICKS}
    Kp0, Kd0 = modal_matrices(W, P, k0, tau0)
    cells = [(r, c) for rows, cols in BLOCKS for r in rows for c in cols]
    scale_p = {(r, c): np.abs(Kp0[list(rows), c]).max() for rows, cols in BLOCKS for r in rows for c in cols}
    scale_d = {(r, c): np.abs(Kd0[list(rows), c]).max() for rows, cols in BLOCKS for r in rows for c in cols}
    n_dir = 8 if structure == "modal" else 2 * len(cells)

    def unpack(z):
        ind = (sx * math.exp(z[n_dir]), math.exp(z[n_dir + 1]), sy * math.exp(z[n_dir + 2]), math.exp(z[n_dir + 3]))
        if structure == "modal":
            k, tau = np.exp(z[0:4]), np.exp(z[4:8])
            return (k, tau) + modal_matrices(W, P, k, tau) + (ind,)
        Kp, Kd = np.zeros_like(Kp0), np.zeros_like(Kd0)
        for i, rc in enumerate(cells):
            Kp[rc] = Kp0[rc] + z[i] * scale_p[rc]
            Kd[rc] = Kd0[rc] + z[len(cells) + i] * scale_d[rc]
        return None, None, Kp, Kd, ind

    def f(z):
        Gp, Ga = loop_gains_matrices(*unpack(z)[2:])
        return evaluate_gains(loops, Gp, Ga, kicks, strokes, objective=objective, restore_fraction=restore_fraction)[0]

    z_ind = [math.log(abs(ind0[0])), math.log(ind0[1]), math.log(abs(ind0[2])), math.log(ind0[3])]
    z0 = np.concatenate([np.log(k0), np.log(tau0), z_ind] if structure == "modal" else [np.zeros(n_dir), z_ind])
    start = f(z0)
    es = cma.CMAEvolutionStrategy(z0, sigma0, {"seed": int(seed), "maxfevals": int(maxfevals), "verbose": -9})
    es.optimize(f)
    z, best = (es.result.xbest, float(es.result.fbest)) if es.result.fbest < start else (z0, start)
    k, tau, Kp, Kd, ind = unpack(z)
    pred = predict(model, Kp, Kd, ind, rate_delay_strokes, position_delay_strokes, strokes)
    settings = {"rate_delay_strokes": int(rate_delay_strokes), "position_delay_strokes": int(position_delay_strokes),
                "objective": objective, "effect_scales": [float(e) for e in effect_scales], "strokes": int(strokes),
                "seed": int(seed), "maxfevals": int(maxfevals), "sigma0": float(sigma0), "structure": structure,
                "restore_fraction": None if restore_fraction is None else float(restore_fraction)}
    return SampledDesign(k=k, tau=tau, indirect=tuple(float(v) for v in ind), K_position=Kp, K_rate=Kd,
                         prediction=pred, objective=best, start_objective=float(start),
                         evaluations=int(es.result.evaluations), settings=settings)
