r"""The predictive law's feedback tuned on the nodes' nonlinear loop (``flap-ros design tune --law predictive``).

Why this exists
---------------
:mod:`flap_ros.control.predictive_design` designs the predicted-state feedback ``G`` on the identified
linear stroke map. The loop the nodes fly has what no linear map has: second-order couplings (z and
pitch after a lateral kick, zero at hover by symmetry), the wing-command limits, the blend into the
thesis PD. Those set the worst flown restoring times (docs/validation.md). This module keeps the
designed ``G`` and searches a few numbers of it on the flown loop, as
:mod:`flap_ros.control.flown_tuning` does for the thesis PD.

What it searches
----------------
One scale factor per command row of a block and per DoF the block feeds back (the position/attitude
entry and its velocity/rate entry scaled together, so each DoF's proportional-to-derivative ratio
stays the design's): the longitudinal rows (amplitude, mean positional angle, mean feathering angle) on
x, z, pitch, and the lateral rows (amplitude difference, feathering difference) on y, roll, yaw
(:data:`GROUPS`); of those, the groups the start ``G`` feeds back at all (:func:`active_groups`: twelve
for a design without the mean feathering angle, fifteen with it), searched as their logarithms by
seeded CMA-ES (``cma``) from 0 (the start ``G``).
The forward model, the prediction bound and the blend into the PD are kept as they are.

What it minimises
-----------------
:func:`flap_ros.control.sampled_loop.restoring_score` (worst z/roll/pitch/yaw restoring time over the
small kicks against 10 strokes, x/y against ``position_target``, 100 by default: the tie-break divisor, the
penalty threshold and the count of an unrestored DoF) of the restoring times flown in one process
(:func:`flap_ros.control.flown_tuning.flown_restoring_many`: :func:`flap_ros.core.closed_loop.
run_closed_loop`, bit-identical to the ROS runs, each kick against the hover of the same gains). A
run that diverges scores 1000.

The contraction constraint
--------------------------
The scaled ``G`` also changes the law's recursion on its own past commands with the reading frozen,
``du_n = -G (A s + B0 du_{n-1} + B1 du_{n-2})`` (:mod:`flap_ros.core.predictive`, "Efference-copy
recursion"). Unconstrained, the search can make that recursion expanding (the loop then stable only
through the plant's response: a reading that stopped changing would not settle the commands). The
search keeps its spectral radius (:func:`flap_ros.core.predictive.efference_recursion_radius`) at or
below ``max_recursion_radius`` (default :data:`MAX_RECURSION_RADIUS`, 0.95: a margin below 1 for
the model's own identification error): a candidate above it is not flown and scores
``INFEASIBLE + (rho - max_recursion_radius)``, worse than any flown candidate (a diverging one included)
and growing with the excess, so CMA-ES is pushed back into the feasible set (a death penalty with a
slope; the radius costs a 10 x 10 eigenvalue problem, no flight). The start is always flown (its table
is reported); it is returned only when it is feasible or nothing better was found. ``None``: unconstrained
(the search as it was first written). The result's radius and the start's are reported
(``recursion_spectral_radius``) and written into the gains file's ``source``.

Pure numpy (and cma); no ROS import.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from typing import Mapping, Sequence

import numpy as np

__all__ = ["GROUPS", "active_groups", "DOF_STATES", "MAX_RECURSION_RADIUS", "INFEASIBLE", "recursion_radius", "scaled_gains", "tune_predictive_flown", "PredictiveTuning"]

#: the two deviation states (position or attitude, velocity or rate) of each DoF, indices of
#: :data:`flap_ros.control.sampled_loop.STATES`
DOF_STATES = {"x": (0, 6), "y": (1, 7), "z": (2, 8), "roll": (3, 9), "pitch": (4, 10), "yaw": (5, 11)}

#: the groups of ``G`` a factor may scale: (command row, DoF); rows 0, 1, 4 amplitude, mean positional and mean
#: feathering angle on the longitudinal DoFs, rows 2, 3 amplitude difference and feathering difference on the
#: lateral ones
GROUPS = tuple((row, dof) for rows, dofs in (((0, 1, 4), ("x", "z", "pitch")), ((2, 3), ("y", "roll", "yaw")))
               for row in rows for dof in dofs)


from flap_ros.core.predictive import MAX_RECURSION_RADIUS  # noqa: E402  (the default bound, module docstring)

#: score of a candidate beyond the bound (plus its excess): above any flown score (a divergence scores 1000)
INFEASIBLE = 2000.0


def recursion_radius(gains: Mapping) -> float:
    """Spectral radius of the efference-copy recursion of a predictive gains mapping (module docstring)."""
    from flap_ros.core.predictive import efference_recursion_radius

    return efference_recursion_radius(gains["feedback"]["G"], gains["model"]["B0"], gains["model"]["B1"])


def active_groups(start: Mapping) -> tuple:
    """The groups of :data:`GROUPS` (in that order) whose entries of the predictive gains mapping ``start``'s ``G``
    are not all zero: the ones a factor changes."""
    if start.get("law") != "predictive":
        raise ValueError(f"the tuning needs predictive gains (law: predictive), got law {start.get('law')!r}")
    G = np.array(start["feedback"]["G"], float)
    return tuple((row, dof) for row, dof in GROUPS if np.any(G[row, list(DOF_STATES[dof])] != 0.0))


def scaled_gains(start: Mapping, log_scale) -> dict:
    """A copy of the predictive gains mapping ``start`` with each of its active groups of ``G``
    (:func:`active_groups`) multiplied by ``exp(log_scale[i])``; everything else unchanged.

    Raises
    ------
    ValueError
        ``start`` is not a predictive gains mapping, or ``log_scale`` is not one finite number per active group.
    """
    groups = active_groups(start)
    z = np.asarray(log_scale, float).reshape(-1)
    if z.shape != (len(groups),) or not np.all(np.isfinite(z)):
        raise ValueError(f"log_scale must be {len(groups)} finite numbers (one per active group of G), got {log_scale!r}")
    G = np.array(start["feedback"]["G"], float)
    for (row, dof), s in zip(groups, z):
        G[row, list(DOF_STATES[dof])] *= math.exp(float(s))
    g = copy.deepcopy(dict(start))
    g["feedback"] = dict(g["feedback"], G=G.tolist())
    return g


@dataclasses.dataclass(frozen=True)
class PredictiveTuning:
    """Result of :func:`tune_predictive_flown`.

    gains : dict -- the tuned gains mapping (``source`` and ``provenance`` those of the start).
    log_scale : the factors' logarithms, in the order of :func:`active_groups` of the start.
    restoring, start_restoring : dict -- flown restoring times of the result and of the start.
    objective, start_objective : float; evaluations : int; settings : dict
    recursion_radius, start_recursion_radius : float -- the efference-copy recursion's spectral radius
    (module docstring) of the result and of the start.
    """

    gains: dict
    log_scale: np.ndarray
    restoring: dict
    start_restoring: dict
    objective: float
    start_objective: float
    evaluations: int
    settings: dict
    recursion_radius: float = math.nan
    start_recursion_radius: float = math.nan


def tune_predictive_flown(start: Mapping, *, objective: str = "all", evaluations: int = 200, seed: int = 1,
                          sigma0: float = 0.3, workers: int = 1, kicks: Sequence[str] | None = None,
                          hover_strokes: int | None = 60, after_strokes: int | None = 150,
                          popsize: int | None = None, insect=None,
                          dofs: Sequence[str] | None = None,
                          max_recursion_radius: float | None = MAX_RECURSION_RADIUS,
                          position_target: float = 100.0, progress=None) -> PredictiveTuning:
    """CMA-ES over the active group factors of ``G`` (:func:`active_groups`) on the flown loop (module docstring).

    ``start``: a predictive gains mapping; the other arguments as
    :func:`flap_ros.control.flown_tuning.tune_flown` (``kicks`` default the six small kicks). Seeded: the
    same arguments give the same gains. The best of the search and the start is returned (the start as
    given when it wins). ``dofs``: search only the factors of these DoFs (e.g. ``("x", "z", "pitch")``, the
    longitudinal block), the others kept at 1 (default: all of them). ``max_recursion_radius``: the bound of
    the efference-copy recursion's spectral radius (module docstring; None: unconstrained). ``position_target``:
    the x/y restoring time (strokes) above which the objective adds its penalty
    (:func:`flap_ros.control.sampled_loop.restoring_score` ``slow_target``). ``progress``:
    called as ``progress(done, total, best)`` after each CMA-ES generation.
    """
    import cma

    from flap_ros.control.flown_tuning import SMALL_KICKS, flown_restoring_many
    from flap_ros.control.sampled_loop import OBJECTIVES, restoring_score

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    for name, v in (("evaluations", evaluations), ("workers", workers)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    kicks = tuple(SMALL_KICKS if kicks is None else kicks)
    unknown = [k for k in kicks if k not in SMALL_KICKS]
    if unknown or not kicks:
        raise ValueError(f"kicks must be some of {SMALL_KICKS}, got {list(kicks)!r}")
    dofs = tuple(DOF_STATES if dofs is None else dofs)
    if not dofs or any(d not in DOF_STATES for d in dofs) or len(set(dofs)) != len(dofs):
        raise ValueError(f"dofs must be distinct names among {tuple(DOF_STATES)}, got {list(dofs)!r}")
    if not (math.isfinite(position_target) and position_target > 0):
        raise ValueError(f"position_target must be a positive finite number of strokes, got {position_target!r}")
    if max_recursion_radius is not None and not (math.isfinite(max_recursion_radius) and max_recursion_radius > 0):
        raise ValueError(f"max_recursion_radius must be a positive finite number or None, got {max_recursion_radius!r}")
    groups = active_groups(start)                            # (checks the start)
    free = [i for i, (_, dof) in enumerate(groups) if dof in dofs]
    z0 = np.zeros(len(groups))

    def full(y):
        z = np.zeros(len(groups))
        z[free] = y
        return z
    horizon = int(after_strokes) if after_strokes is not None else 150
    cache: dict = {}

    def key_of(z):
        return tuple(np.round(np.asarray(z, float), 15))

    def excess(z):
        if max_recursion_radius is None:
            return 0.0
        return max(0.0, recursion_radius(scaled_gains(start, z)) - float(max_recursion_radius))

    def evaluate(zs, fly_anyway=False):
        new = []
        for z in zs:
            if key_of(z) in cache or key_of(z) in [key_of(x) for x in new]:
                continue
            e = excess(z)
            if e > 0 and not fly_anyway:
                cache[key_of(z)] = (INFEASIBLE + e, None)          # not flown (module docstring)
            else:
                new.append(z)
        if new:
            gl = [copy.deepcopy(dict(start)) if not np.any(z) else scaled_gains(start, z) for z in new]
            tables = flown_restoring_many(gl, kicks, hover_strokes=hover_strokes, after_strokes=after_strokes,
                                          insect=insect, workers=int(workers))
            for z, table in zip(new, tables):
                e = excess(z)
                cache[key_of(z)] = (INFEASIBLE + e if e > 0 else
                                    1000.0 if table is None else restoring_score([table], horizon, objective=objective,
                                                                                 slow_target=float(position_target)),
                                    table)
        return [cache[key_of(z)] for z in zs]

    (start_score, start_table), = evaluate([z0], fly_anyway=True)
    opts = {"seed": int(seed), "maxfevals": int(evaluations), "verbose": -9}
    if popsize is not None:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(np.zeros(len(free)), float(sigma0), opts)
    best_z, best = z0, start_score
    while not es.stop():
        X = es.ask()
        F = [sc for sc, _ in evaluate([full(y) for y in X])]
        es.tell(X, F)
        i = int(np.argmin(F))
        if F[i] < best:
            best_z, best = full(X[i]), float(F[i])
        if progress is not None:
            progress(int(es.countevals), int(evaluations), float(best))
    table = evaluate([best_z], fly_anyway=True)[0][1]
    gains = copy.deepcopy(dict(start)) if best_z is z0 else scaled_gains(start, best_z)
    settings = {"objective": objective, "evaluations": int(evaluations), "seed": int(seed), "sigma0": float(sigma0),
                "popsize": None if popsize is None else int(popsize), "kicks": list(kicks), "dofs": list(dofs),
                "max_recursion_radius": None if max_recursion_radius is None else float(max_recursion_radius),
                "position_target": float(position_target),
                "hover_strokes": None if hover_strokes is None else int(hover_strokes),
                "after_strokes": None if after_strokes is None else int(after_strokes)}
    return PredictiveTuning(gains=gains, log_scale=np.asarray(best_z, float), restoring=table,
                            start_restoring=start_table, objective=float(best), start_objective=float(start_score),
                            evaluations=int(es.result.evaluations), settings=settings,
                            recursion_radius=recursion_radius(gains), start_recursion_radius=recursion_radius(start))
