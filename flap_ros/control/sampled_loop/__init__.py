r"""The closed loop as the nodes run it, linearised: per-stroke commands, delayed readings, both PD loops.

Why this exists
---------------
The thesis designs its gains for the time-continuous loop ``p(t) = -k [xi(t - T) + tau xi'(t - T)]``
(eq. 5.13, 5.27) and notes that the real controller is time-discrete (section 5.2.2, 5.3.3). The
flap_ros loop is discrete by construction (``flap_ros.core.closed_loop``): at ``n T`` the haltere
reading carries the state of ``(n - 1) T`` (one-stroke sensor delay), the controller turns it into
the command of stroke ``n``, and that command is held over ``[n T, (n + 1) T)``. The command thus
acts on average 1.5 strokes after the state it came from, not 1, and gains designed for the continuous
1-stroke delay (``flap-ros design pd --loop continuous``) restore much more slowly in this sampled
loop than they were designed for, as the recorded bags show (docs/validation.md). This module models
the sampled loop exactly (for the linearised cycle-averaged dynamics) and designs the gains for it.

Model (nondimensional: length ``c_m``, velocity ``U_ref``, time ``c_m/U_ref``; thesis eq. 5.1-5.3 /
5.17 with the cycle-averaged CDAM, wing inertia neglected, as :mod:`flap_ros.flight.linearize`)
----------------------------------------------------------------------------------------------------
State ``s = (x, y, z, theta_x, theta_y, theta_z, v_x, v_y, v_z, w_x, w_y, w_z)``
(:data:`STATES`): CoM position and velocity in the world frame W (x forward, y left, z up),
attitude deviation ``theta_B`` as a body-axis rotation vector from the trimmed hover
(``R_WB = R_WB0 exp([theta_B]x)``, B: x head, y left, z dorsal; to first order ``theta_B' = w_B``,
which is also what the haltere's per-axis integral of the rate gives) and the body rate ``w_B``::

    s' = A s + B u,     u = (dPhi, dphi_mean, dPhi_RL, deta_RL, deta_mean)  (flap_ros.core.commands)

with ``A``, ``B`` the central-difference Jacobians of the cycle-mean accelerations at the trimmed
hover (:func:`linear_hover_model`). Unlike eq. 5.23 it keeps every coupling (longitudinal and
lateral blocks, the force tilt of all three attitude angles).

Sampled loop (:class:`SampledLoop`): zero-order hold over one stroke ``T``,
``s_{n+1} = Ad s_n + Bd u_n``; the reading of stroke ``n`` is the state ``d_rate`` strokes before for
the attitude and rate channels and ``d_pos`` strokes before for the vision-like position and velocity
(integers; the sensor defaults are one stroke each); the controller is the hierarchical PD of
:mod:`flap_ros.core.controller` (eq. 5.29 + 5.32, heading frame = W to first order)::

    u_n = -(G_pos s_{n - d_pos} + G_att s_{n - d_rate})

The plant can also be identified from the nonlinear simulation itself (:func:`identified_stroke_map`,
:class:`StrokeMap`): the per-stroke map ``s_{n+1} = Ad s_n + B0 u_n + B1 u_{n-1}`` of the nodes'
integrator at the controlled hover by central differences, with the wing inertia, the forces within
the stroke and the blending of each command from the previous one over 0.1 T, which the
cycle-averaged model leaves out. It predicts the kick responses of the recorded runs stroke by stroke
(the haltere reads the state at a kick's time as the kicked one, as :class:`SampledLoop` does) closer
than the averaged model, which falls short on the lateral restoring times (docs/validation.md);
neither has the second-order couplings of the nonlinear loop (z and pitch after a lateral kick).

Closed loop on ``(s_n, s_{n-1}, ..., s_{n-d}, u_{n-1})``: its spectral radius ``rho`` (< 1 stable; the
equivalent closed-loop time constant is ``-1 / ln rho`` strokes) and the responses to the scenario
kicks (velocity kick in W, angular-velocity kick in B, applied at ``n = 0`` after a steady hover),
sampled within strokes (exact ZOH propagation) and mapped to the six DoF the bag analysis uses
(``x, y, z`` and the REP-103 roll, pitch, yaw, linearised at the hover attitude), with the restoring
times of :func:`flap_ros.bags.metrics.dof_metrics` (5 % of the peak, one-stroke moving mean).

Design (:func:`design_sampled`): the modal structure of the thesis is kept (``K_position =
W^-1 P^-1 diag(k) P``, ``K_rate = W^-1 P^-1 diag(k tau) P`` with the decoupling ``P`` of eq. 5.24 and
the effect matrix ``W`` of eq. 5.23) and so is the indirect law (eq. 5.32); the eight direct and four
indirect numbers ``(k_i, tau_i, k_x, tau_x, k_y, tau_y)`` are chosen by CMA-ES (``cma``) to minimise
the worst restoring time, over the six small kicks of the thesis (section 5.3.2), of z, roll, pitch
and yaw, plus the x and y restoring times against their own (softer) target, on this sampled loop,
optionally over a set of effect-matrix scalings (robustness to the nonlinear plant). The result is
then checked in the nonlinear simulation (``flap-ros sim``, ``bench/ros_targets.py``).

Pure numpy/scipy (and cma); no ROS import.
"""
from __future__ import annotations

from flap_ros.control.sampled_loop.plant import (
    DOFS, FAST_DOFS, FEEDBACKS, KICKS, LinearHover, SLOW_DOFS, STATES, StrokeMap, identified_stroke_map,
    linear_hover_model, zoh,
)
from flap_ros.control.sampled_loop.loop import (
    KickResponse, SampledLoop, worst_restoring_time, loop_gains_matrices, predict, restoring_times,
)
from flap_ros.control.sampled_loop.search import (
    BLOCKS, KICKED_DOF, OBJECTIVES, STRUCTURES, SampledDesign, design_sampled, evaluate_gains, modal_matrices,
    restoring_score,
)
from flap_ros.control.sampled_loop.bound import (
    BLOCK_STATES, static_feedback_bound,
)

__all__ = [
    "DOFS", "FAST_DOFS", "FEEDBACKS", "KICKS", "LinearHover", "SLOW_DOFS", "STATES", "StrokeMap",
    "identified_stroke_map", "linear_hover_model", "zoh", "KickResponse", "SampledLoop",
    "worst_restoring_time", "loop_gains_matrices", "predict", "restoring_times", "BLOCKS", "KICKED_DOF",
    "OBJECTIVES", "STRUCTURES", "SampledDesign", "design_sampled", "evaluate_gains", "modal_matrices",
    "restoring_score", "BLOCK_STATES", "static_feedback_bound",
]
