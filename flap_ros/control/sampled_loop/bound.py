"""What any static feedback of the readings can do in the sampled loop: the best restoring times over every
feedback matrix (:func:`static_feedback_bound`), with the delay compensated or not.
"""
from __future__ import annotations


import numpy as np

from flap_ros.control.sampled_loop.loop import SampledLoop, worst_restoring_time, restoring_times
from flap_ros.control.sampled_loop.plant import FAST_DOFS, KICKS, SLOW_DOFS
from flap_ros.control.sampled_loop.search import KICKED_DOF, OBJECTIVES, evaluate_gains

# ------------------------------------------------------------------------------------------------
# what any static feedback of the readings can do


#: (wing inputs, states, kicks) of the longitudinal and the lateral block of the loop
BLOCK_STATES = (((0, 1), (0, 2, 4, 6, 8, 10), ("kick_vx", "kick_vz", "kick_wy")),
                ((2, 3), (1, 3, 5, 7, 9, 11), ("kick_vy", "kick_wx", "kick_wz")))
_POSITION_STATES = (0, 1, 2, 6, 7, 8)


def static_feedback_bound(model, G_pos0, G_att0, *, objective: str = "all", rate_delay_strokes: int = 1,
                          position_delay_strokes: int = 1, strokes: int = 150, seed: int = 1,
                          maxfevals: int = 3000, sigma0: float = 0.3, restarts: int = 3,
                          feedback: str = "reading") -> dict:
    """Best restoring times found for *any* static feedback ``u_n = -(G_pos s_{n-d_pos} + G_att
    s_{n-d_rate})`` of the readings, the loop timing fixed.

    With ``feedback="stroke_mean"`` or ``"predicted"`` (:class:`SampledLoop`) the same search runs
    over the feedback of the state the model computes from the reading and the commands already sent:
    the best any feedback finds with the thesis' timing (a delay of exactly one stroke) or with the
    delay compensated, for comparison with the nodes' loop (``"reading"``, the default).

    A PD law of any structure (the thesis' modal one, full matrices, the indirect x/y loop through
    the desired attitude) is such a feedback, so is one that feeds x and v_x straight to the wings:
    this searches all of them, every entry of ``G`` that couples a block's two wing inputs to its
    six states (:data:`BLOCK_STATES`; at hover the longitudinal and lateral blocks decouple, so each
    block is searched alone with its three kicks, the other held at the start). CMA-ES (``cma``,
    seeded), ``restarts`` runs per block from the best so far (the first with ``sigma0``, then
    ``1.5 sigma0``), steps relative to the largest start entry of each column, objective
    :func:`evaluate_gains`. A search, not a proof: the result is an upper bound on the best restoring
    time this timing allows, and evidence about where it lies.

    Returns ``{"restoring_strokes", "worst_fast_strokes", "worst_slow_strokes",
    "worst_kicked_strokes", "spectral_radius", "start_objective", "objective", "G_pos", "G_att",
    "settings"}`` (restoring times on the 5 % band; G as nested lists).
    """
    import cma

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if int(restarts) != restarts or restarts < 1:
        raise ValueError(f"restarts must be an integer >= 1, got {restarts!r}")
    loop = SampledLoop(model, rate_delay_strokes, position_delay_strokes, substeps=5, feedback=feedback)
    Gp, Ga = np.array(G_pos0, float), np.array(G_att0, float)
    if Gp.shape != (5, 12) or Ga.shape != (5, 12):
        raise ValueError(f"G_pos0 and G_att0 must be 5 x 12, got {Gp.shape} and {Ga.shape}")
    G = Gp + Ga
    start_all = evaluate_gains([loop], Gp, Ga, {n: model.kick_state(n) for n in KICKS}, strokes, objective=objective)[0]
    total = 0.0
    for rows, cols, names in BLOCK_STATES:
        kicks = {n: model.kick_state(n) for n in names}
        G0 = G[np.ix_(rows, cols)].copy()
        scale = np.maximum(np.abs(G0).max(axis=0), 1e-12)

        def place(z, G0=G0, rows=rows, cols=cols, scale=scale):
            Gb = G0 + np.asarray(z).reshape(G0.shape) * scale
            P, A = Gp.copy(), Ga.copy()
            for j, c in enumerate(cols):
                (P if c in _POSITION_STATES else A)[list(rows), c] = Gb[:, j]
                (A if c in _POSITION_STATES else P)[list(rows), c] = 0.0
            return P, A

        def f(z, place=place, kicks=kicks):
            return evaluate_gains([loop], *place(z), kicks, strokes, objective=objective)[0]

        best_z, best = np.zeros(G0.size), f(np.zeros(G0.size))
        for r in range(int(restarts)):
            es = cma.CMAEvolutionStrategy(best_z, sigma0 * (1.0 if r == 0 else 1.5),
                                          {"seed": int(seed) + r, "maxfevals": int(maxfevals), "verbose": -9})
            es.optimize(f)
            if es.result.fbest < best:
                best_z, best = np.array(es.result.xbest), float(es.result.fbest)
        Gp, Ga = place(best_z)
        G = Gp + Ga
        total = max(total, best)
    report = SampledLoop(model, rate_delay_strokes, position_delay_strokes, feedback=feedback)   # 10 samples/stroke
    table = {n: restoring_times(report.response(Gp, Ga, model.kick_state(n), strokes).metrics) for n in KICKS}

    return {"restoring_strokes": table,
            "worst_fast_strokes": worst_restoring_time(table, lambda n, k: k in FAST_DOFS),
            "worst_slow_strokes": worst_restoring_time(table, lambda n, k: k in SLOW_DOFS),
            "worst_kicked_strokes": worst_restoring_time(table, lambda n, k: k in FAST_DOFS and KICKED_DOF[n] == k),
            "spectral_radius": loop.spectral_radius(Gp, Ga), "start_objective": float(start_all),
            "objective": float(total), "G_pos": Gp.tolist(), "G_att": Ga.tolist(),
            "settings": {"objective": objective, "feedback": feedback, "rate_delay_strokes": int(rate_delay_strokes),
                         "position_delay_strokes": int(position_delay_strokes), "strokes": int(strokes),
                         "seed": int(seed), "maxfevals": int(maxfevals), "sigma0": float(sigma0),
                         "restarts": int(restarts)}}
