"""The sampled closed loop of the nodes, linearised: the hierarchical PD as matrices, delayed readings, one
held command per stroke (:class:`SampledLoop`), its kick responses and restoring times.
"""
from __future__ import annotations

import math
from typing import Mapping, NamedTuple

import numpy as np

from flap_ros.control.sampled_loop.plant import FAST_DOFS, FEEDBACKS, KICKS, LinearHover, SLOW_DOFS, StrokeMap, zoh

# ------------------------------------------------------------------------------------------------
# controller as matrices


def loop_gains_matrices(K_position, K_rate, indirect=(0.0, 0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """``(G_pos, G_att)`` (5 x 12) with ``u = -(G_pos s_pos + G_att s_att)`` for the six-DoF law of
    :class:`flap_ros.core.controller.HierarchicalPD` linearised at hover (heading frame = W).

    ``K_position``, ``K_rate``: (4, 4) on ``e = (z, theta_x - roll_des, theta_y + chi_des, theta_z)``
    and ``(z', w_x, w_y, w_z)``; ``indirect = (k_x, tau_x, k_y, tau_y)`` in our axes
    (``chi_des = -k_x (x + tau_x x')``, ``roll_des = -k_y (y + tau_y y')``). Position-channel terms
    (x, y, z and their rates) go into ``G_pos``, attitude and body-rate terms into ``G_att``.
    """
    Kp, Kd = np.asarray(K_position, float), np.asarray(K_rate, float)
    kx, tx, ky, ty = (float(v) for v in indirect)
    Ep = np.zeros((4, 12))   # position-channel part of e
    Ea = np.zeros((4, 12))   # attitude part of e
    Ep[0, 2] = 1.0
    Ea[1, 3] = 1.0
    Ep[1, 1], Ep[1, 7] = ky, ky * ty                   # - roll_des = k_y (y + tau_y v_y)
    Ea[2, 4] = 1.0
    Ep[2, 0], Ep[2, 6] = -kx, -kx * tx                 # + chi_des = -k_x (x + tau_x v_x)
    Ea[3, 5] = 1.0
    Qp = np.zeros((4, 12))
    Qa = np.zeros((4, 12))
    Qp[0, 8] = 1.0
    Qa[1, 9] = Qa[2, 10] = Qa[3, 11] = 1.0
    G_pos = np.zeros((5, 12))
    G_att = np.zeros((5, 12))
    G_pos[:4] = Kp @ Ep + Kd @ Qp
    G_att[:4] = Kp @ Ea + Kd @ Qa
    return G_pos, G_att


# ------------------------------------------------------------------------------------------------
# sampled loop


class KickResponse(NamedTuple):
    """Response of the sampled loop to one kick.

    t_strokes : (M,) time after the kick in strokes (samples within strokes).
    dofs : dict DoF -> (M,) deviation (x, y, z in c_m; roll, pitch, yaw in rad).
    u : (N, 5) commands per stroke (rad).
    metrics : dict DoF -> restoring metrics of :func:`flap_ros.bags.metrics.dof_metrics`.
    """

    t_strokes: np.ndarray
    dofs: Mapping[str, np.ndarray]
    u: np.ndarray
    metrics: Mapping[str, dict]


class SampledLoop:
    """The linear sampled-data closed loop (module docstring).

    Parameters
    ----------
    model : LinearHover or StrokeMap
        The continuous linear model (discretised here with a zero-order hold; the command of a stroke
        acts from its start) or a per-stroke map identified from the nonlinear simulation
        (:func:`identified_stroke_map`: its command blends in from the previous one, so it has an
        input matrix for the previous command too).
    rate_delay_strokes, position_delay_strokes : int
        Sensor delays (whole strokes, >= 0).
    effect_scale : float
        Factor on the input matrices (robustness studies).
    substeps : int
        Samples per stroke of the responses (a StrokeMap fixes its own).
    feedback : {'reading', 'stroke_mean', 'predicted'}
        What the gains act on (:data:`FEEDBACKS`). ``'reading'`` (default) is the nodes' loop: the
        reading itself, ``u_n = -(G_pos s_{n-d_pos} + G_att s_{n-d_rate})``. The other two need both
        delays to be one stroke and act on ``G = G_pos + G_att`` times a state the model's own
        per-stroke map computes from the reading ``s_{n-1}`` and the two commands already sent,
        ``u_{n-1}`` and ``u_{n-2}`` (an efference copy; exact for this linear model):
        ``'stroke_mean'``, the mean state over the stroke before (trapezoid over the samples), which
        is the thesis' timing: eq. 5.27 ``p(t) = -k [xi(t - T) + tau xi'(t - T)]`` averaged over
        stroke ``n`` is the law acting on the mean of stroke ``n - 1``, a delay of exactly ``T``
        where the nodes' sampled reading is on average 1.5 ``T`` old; ``'predicted'``, the state
        ``s_n`` now (the delay compensated, as a Smith predictor does).
    """

    def __init__(self, model, rate_delay_strokes: int = 1, position_delay_strokes: int = 1,
                 effect_scale: float = 1.0, substeps: int = 10, feedback: str = "reading"):
        for name, d in (("rate_delay_strokes", rate_delay_strokes), ("position_delay_strokes", position_delay_strokes)):
            if int(d) != d or d < 0:
                raise ValueError(f"{name} must be a whole number of strokes >= 0 for the sampled model, got {d!r}")
        if not (int(substeps) == substeps and substeps >= 1):
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
        if feedback != "reading" and not (rate_delay_strokes == 1 and position_delay_strokes == 1):
            raise ValueError(f"feedback {feedback!r} predicts over one stroke: it needs rate_delay_strokes = "
                             f"position_delay_strokes = 1, got {rate_delay_strokes!r} and {position_delay_strokes!r}")
        self.model = model
        self.feedback = feedback
        self.d_rate, self.d_pos = int(rate_delay_strokes), int(position_delay_strokes)
        e = float(effect_scale)
        if isinstance(model, StrokeMap):
            self.substeps = len(model.sub) - 1
            self._sub = [(P, e * G0, e * G1) for P, G0, G1 in model.sub]
        else:
            self.substeps = int(substeps)
            z = np.zeros_like(model.B)
            self._sub = [zoh(model.A, model.B * e, model.t_stroke * j / self.substeps) + (z,)
                         for j in range(self.substeps + 1)]
        self.Ad, self.Bd, self.Bd_prev = self._sub[-1]
        self.J_euler = model.euler_jacobian()
        # the state fed back: s_hat = Phi_f s_{n-1} + Gam_f u_{n-1} + Gam1_f u_{n-2} (not for 'reading')
        if feedback == "predicted":
            self._forward = self._sub[-1]
        elif feedback == "stroke_mean":
            m = len(self._sub) - 1
            w = np.full(m + 1, 1.0 / m)
            w[0] = w[-1] = 0.5 / m
            self._forward = tuple(sum(wj * sub[i] for wj, sub in zip(w, self._sub)) for i in range(3))
        else:
            self._forward = None

    def closed_loop_matrix(self, G_pos, G_att) -> np.ndarray:
        """One-stroke transition of ``(s_n, s_{n-1}, ..., s_{n-d}, u_{n-1})``, ``d = max(delays)``,
        with ``u_{n-2}`` appended for the ``feedback`` modes that use it."""
        d = max(self.d_rate, self.d_pos)
        n = self.Ad.shape[0]
        m = self.Bd.shape[1]
        N = n * (d + 1)
        extra = 0 if self._forward is None else m
        M = np.zeros((N + m + extra, N + m + extra))
        K = np.zeros((m, N + m + extra))           # u_n = K z
        if self._forward is None:
            K[:, self.d_pos * n:(self.d_pos + 1) * n] -= G_pos
            K[:, self.d_rate * n:(self.d_rate + 1) * n] -= G_att
        else:
            G = np.asarray(G_pos) + np.asarray(G_att)
            Phi, Gam, Gam1 = self._forward
            K[:, n:2 * n] = -G @ Phi
            K[:, N:N + m] = -G @ Gam
            K[:, N + m:] = -G @ Gam1
            M[N + m:, N:N + m] = np.eye(m)         # u_{n-1} becomes u_{n-2}
        M[:n] = self.Bd @ K
        M[:n, :n] += self.Ad
        M[:n, N:N + m] += self.Bd_prev
        for k in range(d):
            M[(k + 1) * n:(k + 2) * n, k * n:(k + 1) * n] = np.eye(n)
        M[N:N + m] = K
        return M

    def spectral_radius(self, G_pos, G_att) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop_matrix(G_pos, G_att)))))

    def simulate(self, G_pos, G_att, s0, strokes: int) -> tuple[np.ndarray, np.ndarray]:
        """States at the samples ``(strokes * substeps + 1, 12)`` and commands ``(strokes, 5)`` after
        ``s(0) = s0`` with a steady (zero) history before ``t = 0``."""
        d = max(self.d_rate, self.d_pos)
        hist = [np.zeros(12) for _ in range(d)]   # s_{-1}, s_{-2}, ...
        s = np.asarray(s0, float).copy()
        states = [s]
        us = []
        u_prev = np.zeros(self.Bd.shape[1])
        u_prev2 = np.zeros_like(u_prev)
        G = None if self._forward is None else np.asarray(G_pos) + np.asarray(G_att)
        for _ in range(int(strokes)):
            past = [s] + hist
            if G is None:
                u = -(G_pos @ past[self.d_pos] + G_att @ past[self.d_rate])
            else:
                Phi, Gam, Gam1 = self._forward
                u = -G @ (Phi @ past[1] + Gam @ u_prev + Gam1 @ u_prev2)
            us.append(u)
            hist = past[:d]
            s = self.Ad @ s + self.Bd @ u + self.Bd_prev @ u_prev
            u_prev2, u_prev = u_prev, u
            states.append(s)
        S = np.array(states)
        U = np.array(us).reshape(-1, self.Bd.shape[1])
        U_prev = np.vstack([np.zeros((1, U.shape[1])), U[:-1]])
        # within strokes: s(nT + jT/m) = Phi_j s_n + Gam_j u_n + Gam'_j u_{n-1}
        m = self.substeps
        out = np.zeros((int(strokes) * m + 1, 12))
        for j in range(m):
            Phi, Gam, Gam1 = self._sub[j]
            out[j:-1:m] = S[:-1] @ Phi.T + U @ Gam.T + U_prev @ Gam1.T
        out[-1] = S[-1]
        return out, U

    def response(self, G_pos, G_att, s0, strokes: int = 150, pre_strokes: int = 2,
                 restore_fraction: float | None = None) -> KickResponse:
        """Kick response as the bag analysis would measure it (module docstring); ``restore_fraction``
        replaces the 5 % band of the restoring times (a design margin)."""
        from flap_ros.bags.metrics import RESTORING_FRACTION, dof_metrics

        X, U = self.simulate(G_pos, G_att, s0, strokes)
        m = self.substeps
        t = np.arange(X.shape[0]) / m
        att = X[:, 3:6] @ self.J_euler.T
        dofs = {"x": X[:, 0], "y": X[:, 1], "z": X[:, 2], "roll": att[:, 0], "pitch": att[:, 1], "yaw": att[:, 2]}
        pre = pre_strokes * m
        t_all = np.concatenate([np.arange(-pre, 0) / m, t])
        arrays = {"t_s": t_all}
        for k, v in dofs.items():
            arrays[k] = np.concatenate([np.zeros(pre), v])
        scale = float(np.max(np.abs(X))) or 1.0
        # the metrics treat peaks below 1e-9 as "not deviated": scale so resolution is relative
        arrays = {k: (v if k == "t_s" else v * (1.0 / scale)) for k, v in arrays.items()}
        met = dof_metrics(arrays, t_perturbation_s=0.0, stroke_period_s=1.0,
                          restore_fraction=RESTORING_FRACTION if restore_fraction is None else float(restore_fraction))
        return KickResponse(t, dofs, U, met)


def restoring_times(metrics: Mapping[str, dict], rel_resolution: float = 1e-6) -> dict:
    """``{dof: t_restore_strokes}`` (0 for a DoF the kick does not excite, None if not restored)."""
    peaks = {k: abs(m.get("peak") or 0.0) for k, m in metrics.items()}
    big = max(peaks.values()) if peaks else 0.0
    out = {}
    for k, m in metrics.items():
        out[k] = 0.0 if peaks[k] <= rel_resolution * big else m.get("t_restore_strokes")
    return out


def worst_restoring_time(table: Mapping[str, Mapping[str, float | None]], pick) -> float | None:
    """Largest restoring time of ``table[kick][dof]`` over the pairs ``pick(kick, dof)`` selects
    (None if any of them is not restored)."""
    vals = [t for kick, r in table.items() for dof, t in r.items() if pick(kick, dof)]
    return None if any(v is None for v in vals) else float(max(vals))


def predict(model: LinearHover, K_position, K_rate, indirect, rate_delay_strokes: int = 1,
            position_delay_strokes: int = 1, strokes: int = 150) -> dict:
    """JSON-ready prediction of gains in the sampled loop: spectral radius, per-kick restoring times
    (strokes; 0 = DoF not excited, None = not restored within ``strokes``) and the worst ones of the
    fast (z, roll, pitch, yaw) and slow (x, y) DoFs (None if any is not restored)."""
    loop = SampledLoop(model, rate_delay_strokes, position_delay_strokes)
    Gp, Ga = loop_gains_matrices(K_position, K_rate, indirect)
    rho = loop.spectral_radius(Gp, Ga)
    table = {name: restoring_times(loop.response(Gp, Ga, model.kick_state(name), strokes).metrics)
             for name in KICKS}
    return {"rate_delay_strokes": int(rate_delay_strokes), "position_delay_strokes": int(position_delay_strokes),
            "spectral_radius": rho, "time_constant_strokes": (-1.0 / math.log(rho) if 0 < rho < 1 else None),
            "strokes": int(strokes), "restoring_strokes": table,
            "worst_fast_strokes": worst_restoring_time(table, lambda n, k: k in FAST_DOFS),
            "worst_slow_strokes": worst_restoring_time(table, lambda n, k: k in SLOW_DOFS)}
