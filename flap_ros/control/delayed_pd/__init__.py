"""Delayed PD control of one rotational degree of freedom (thesis chapter 4).

Everything here is nondimensional as in section 4.2: time in stroke periods ``T``, so a pole ``s+``
is in units of ``1/T``, ``c+ = c T / I``, ``dt+ = dt / T``, ``kp+ = beta kp T^2 / I`` and
``lam+ = kd / (T kp)``. The closed loop is eq. 4.4,

    xi''(t) = -c+ xi'(t) + tau+ - kp+ [xi(t - dt+) + lam+ xi'(t - dt+)],

with transfer function 4.6 and characteristic equation 4.7. The delay is replaced by the second-order
Pade approximation of eq. 4.8,

    exp(-dt s) ~ n(s) / m(s),  n = 1 - dt s/2 + (dt s)^2/12,  m = 1 + dt s/2 + (dt s)^2/12,

built here as explicit polynomials (:func:`pade2`; it is the same rational function as
``control.pade(dt, 2)``, which normalises it to a monic numerator and denominator, and a test checks
that). Multiplying eq. 4.7 by ``(s^2 + c s) m(s)`` gives the quartic of :func:`characteristic_polynomial`

    Q(s) = (s^2 + c s) m(s) + kp (1 + lam s) n(s).

Contents
--------
- poles, root locus over ``kp+`` (:mod:`.poles`; data, :func:`flap_ros.control.plots.plot_root_locus` draws it),
- the closed-loop-time-constant optimum of section 4.3 (:mod:`.optima`), found two independent ways: a direct minimax
  of the dominant real part (:func:`closed_loop_optimum` ``method="numeric"``) and the triple-pole
  conditions of eq. 4.9-4.10 (``method="triple_pole"``),
- the restoring time of section 4.5.3 from the Pade rational response by partial fractions (eq.
  4.11-4.15, repeated poles handled; :mod:`.response`) and, independently, from the exact
  delay-differential equation integrated by the method of steps (:func:`simulate_delayed_pd`, :mod:`.dde`),
- the restoring-time optima with the three-equal-real-parts constraint of section 4.5.3 and without
  it, the P-only optimum (eq. 4.25-4.26), the ``(t_CL, t_RT)`` map of Fig. 4.6c-d,
- the coupled pitch/forward model of the hawkmoth with separate angle and rate delays (eq. 4.20-4.24;
  :mod:`.hawkmoth`).

The Table 4.1 inputs of other species are :mod:`flap_ros.control.species`. This package re-exports the
public names of its modules, so ``from flap_ros.control import delayed_pd as dpd; dpd.poles(...)`` works.

Initial condition of section 4.4 (read this)
--------------------------------------------
The text of section 4.4 states ``xi(0) = 1, xi'(0) = 0``, but the equation it then writes, 4.11, has
numerator ``1 + s~/2 + s~^2/12`` = the Pade denominator, i.e. ``Xi(s) = G(s)`` (up to the factor
``dt^2`` of the ``s~`` scaling): that is the response to ``xi(0) = 0, xi'(0) = 1``, a unit rate kick
as produced by a short torque pulse. The slip comes from eq. 4.5, whose OCR/print swaps the roles of
``xi(0)`` and ``xi'(0)``; the Laplace transform of eq. 4.4 gives
``Xi (s^2 + c s + kp(1 + lam s) e^{-dt s}) = (s + c + kp lam e^{-dt s}) xi(0) + xi'(0) + T(s)``.
Stage (i) of section 4.4 (attitude grows from an initial *velocity* deviation) and Fig. 4.5 ("initial
velocity = 1") agree with the rate kick. The default here is therefore ``initial="rate"``
(``xi(0)=0, xi'(0)=1``), the case the chapter's equations compute; ``initial="angle"`` gives
``xi(0)=1, xi'(0)=0``.

History before ``t = 0``: ``history="constant"`` (default) holds ``xi(t) = xi(0)``, ``xi'(t) = 0`` for
``t < 0``; ``history="inactive"`` makes the controller output zero for ``t < dt+`` (the convention
behind eq. 4.5). For the rate kick both coincide. Both the Pade response and the method-of-steps
integration implement both conventions, so they are compared like with like.

Pure numerics (numpy, scipy); no ROS import.
"""
from __future__ import annotations

from flap_ros.bags.signals import RESTORING_FRACTION, restoring_time_from_samples
from flap_ros.control.delayed_pd.checks import History, InitialCondition, finite, nonnegative_delay, positive_delay
from flap_ros.control.delayed_pd.dde import integrate_linear_dde, simulate_delayed_pd
from flap_ros.control.delayed_pd.hawkmoth import HawkmothModel
from flap_ros.control.delayed_pd.optima import (
    ClosedLoopOptimum, Evaluation, PerformanceMap, POnlyOptimum, RestoringOptimum, closed_loop_optimum, evaluate,
    p_only_optimum, performance_map, restoring_optimum_constrained, restoring_optimum_unconstrained,
    three_pole_family,
)
from flap_ros.control.delayed_pd.poles import (
    RootLocus, characteristic_polynomial, closed_loop_time, pade2, pole_pairs, poles, root_locus,
    spectral_abscissa, tilde_coefficients,
)
from flap_ros.control.delayed_pd.response import PoleResidueResponse, RestoringTime, pade_response, restoring_time

__all__ = [
    "RESTORING_FRACTION", "History", "InitialCondition", "finite", "nonnegative_delay", "positive_delay",
    "pade2", "characteristic_polynomial", "tilde_coefficients", "poles", "pole_pairs", "spectral_abscissa",
    "closed_loop_time", "RootLocus", "root_locus", "ClosedLoopOptimum", "closed_loop_optimum",
    "PoleResidueResponse", "pade_response", "RestoringTime", "restoring_time", "restoring_time_from_samples",
    "integrate_linear_dde", "simulate_delayed_pd", "Evaluation", "evaluate", "RestoringOptimum",
    "three_pole_family", "restoring_optimum_constrained", "restoring_optimum_unconstrained", "POnlyOptimum",
    "p_only_optimum", "PerformanceMap", "performance_map", "HawkmothModel",
]
