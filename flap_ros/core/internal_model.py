r"""The insect's own physics as an internal model: one stroke ahead from a reading and the commands sent.

What it is for. The predictive law (:mod:`flap_ros.core.predictive`) predicts the present state from a
stroke-old reading and the commands it has sent since (its efference copy). With ``model.kind:
identified_stroke_map`` the prediction is the linear per-stroke map identified at hover; with
``model.kind: physics_one_stroke`` it is this module: the nonlinear wing-body dynamics and CDAM of the
insect the gains were designed on, integrated over the stroke between the reading and now. It predicts
what no linear map has: the second-order couplings of the hover (z and pitch after a lateral kick,
zero at hover by symmetry), the aerodynamics' nonlinearity in the commands, the attitude kinematics
beyond small angles.

Model. The reading of stroke ``n`` carries the body state at the boundary ``t_{n-1} = (n-1) T``:
position ``p_W``, attitude ``q_WB``, CoM velocity ``v_W`` (world frame) and body rate ``w_B``. The wing
angles and rates there are not read; the model takes them from the commanded kinematics at phase 0
with the command held during stroke ``n-2`` (the physics blends each command in from the one before
over the first 0.1 T, so at the boundary the wings are on ``u_{n-2}``'s kinematics; exact for
prescribed hinges; passive hinge angles are taken at rest, an approximation). Then the same compiled
RK4 integrator as the physics node (:class:`flap_ros.core.dynamics_fast.FastDynamics`, the insect's
``steps_per_stroke``) over one stroke from phase 0 (the kinematics are stroke-periodic), with the
command ``u_{n-1}`` blended in from ``u_{n-2}``::

    x_hat(t_n) = Phi(x(t_{n-1}); u_{n-2} -> u_{n-1})

No wind and no external wrench (the model does not know the perturbations: those are what the
feedback corrects). With the insect's own parameters and a noise-free reading the prediction is the
physics' next boundary state to the integrator's rounding (tests/core/test_internal_model.py); with
another mass or CDAM (model mismatch) it is the nominal insect's.

Cost: one stroke of the compiled core per prediction (the controller's update).

Pure numpy (+ the numba integrator); no ROS import.
"""
from __future__ import annotations

import numpy as np

from flap_ros.core import frames as F
from flap_ros.core.commands import N_COMMAND
from flap_ros.core.dynamics import SL, initial_state
from flap_ros.core.integrator import IntegrationError

__all__ = ["OneStrokeModel"]


class OneStrokeModel:
    """Phi of the module docstring for one insect.

    Parameters
    ----------
    insect : InsectParams
        The insect the model is of (the gains' design insect, not necessarily the one flown).
    """

    def __init__(self, insect):
        from flap_ros.core.dynamics_fast import FastDynamics
        from flap_ros.core.insect_model import params_from_insect

        self.insect = insect
        self.params = params_from_insect(insect).replace(wind=None, external_wrench_B=None)
        self.fd = FastDynamics(self.params)
        self.steps_per_stroke = int(self.params.steps_per_stroke)
        self.period_s = float(self.params.period_s)

    def state(self, p_W_m, q_WB, v_W_m_s, w_B_rad_s, u_before) -> np.ndarray:
        """The full state (25,) at a stroke boundary: the body state read, the wings on ``u_before``'s kinematics."""
        q = np.asarray(q_WB, float)
        q = q / np.linalg.norm(q)
        v_B = F.quat_to_R(q).T @ np.asarray(v_W_m_s, float)
        u = np.asarray(u_before, float)
        return initial_state(self.params, u=np.concatenate([u, u]), p_WB_W=np.asarray(p_W_m, float), q_WB=q,
                             v_B=v_B, w_WB_B=np.asarray(w_B_rad_s, float))

    def predict(self, p_W_m, q_WB, v_W_m_s, w_B_rad_s, u_before, u_stroke):
        """The body state one stroke later: ``(p_W_m, q_WB, v_W_m_s, w_B_rad_s)``, or None when the integration
        leaves the integrator's bounds (a state far beyond hover; the caller falls back)."""
        u0 = np.asarray(u_before, float).reshape(N_COMMAND)
        u1 = np.asarray(u_stroke, float).reshape(N_COMMAND)
        x = self.state(p_W_m, q_WB, v_W_m_s, w_B_rad_s, u0)
        try:
            xe = self.fd.integrate(x, 0.0, self.steps_per_stroke, [u1, u1], u_before=u0, diagnostics=False).x[-1]
        except IntegrationError:
            return None
        if not np.all(np.isfinite(xe)):
            return None
        q = xe[SL.q] / np.linalg.norm(xe[SL.q])
        return xe[SL.p].copy(), q, F.quat_to_R(q) @ xe[SL.v], xe[SL.w].copy()

    def warm_up(self) -> None:
        """Compile or load the kernels (two steps, result unused)."""
        u = np.zeros(N_COMMAND)
        x = self.state(np.zeros(3), (1.0, 0.0, 0.0, 0.0), np.zeros(3), np.zeros(3), u)
        self.fd.integrate(x, 0.0, 2, [u, u], diagnostics=False)

    def __deepcopy__(self, memo):
        return self           # stateless between predictions: a copied loop (a batch's fork) shares it

    def __repr__(self) -> str:
        return f"OneStrokeModel(steps_per_stroke={self.steps_per_stroke}, period_s={self.period_s:.6g})"

