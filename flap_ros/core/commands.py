r"""Wing commands per stroke: offsets to the hover kinematics, blending and limits.

The controller changes, once per stroke, a few parameters of the hover kinematics (docs/model.md "Hover kinematics
and wing commands"; thesis Fig. 5.1 and 5.5):

========  =========================  ===========================================================
index     name                        meaning (rad)
========  =========================  ===========================================================
0         ``amplitude``  (dPhi)       change of the peak-to-peak positional amplitude, both wings
1         ``mean_positional`` (dphi)  change of the mean positional angle, both wings
2         ``amplitude_rl`` (dPhi_RL)  right-minus-left amplitude difference
3         ``mean_feathering_rl``      right-minus-left difference of the mean feathering angle
4         ``mean_feathering`` (deta)  change of the mean feathering angle, both wings
========  =========================  ===========================================================

The 6-DoF controller (eq. 5.29) uses indices 0-3 (``mean_feathering`` = 0); the longitudinal one
(eq. 5.15) uses 0, 1 and 4. A command vector ``u`` has shape (5,) (:data:`N_COMMAND`).

Applied to the hover angles ``(phi_h, theta_h, eta_h)(t)`` of a wing with hover mean ``phi_m`` and
peak-to-peak amplitude ``Phi_h``, with ``sigma = +1`` for the right wing and ``-1`` for the left:

    Phi_side = Phi_h + dPhi + sigma dPhi_RL / 2
    phi(t)   = phi_m + dphi + (Phi_side / Phi_h) (phi_h(t) - phi_m)
    theta(t) = theta_h(t)
    eta(t)   = eta_h(t) + deta + sigma deta_RL / 2

so that ``Phi_R - Phi_L = dPhi_RL`` and ``eta_mean,R - eta_mean,L = deta_RL``.

Blending (section 5.2.2): stroke ``n`` starts at ``t_n = n T`` (the hover kinematics' phase 0). During
``[t_n, t_n + 0.1 T]`` the angles are ``(1 - s) f_prev + s f_new`` with ``s(x) = 6x^5 - 15x^4 + 10x^3``,
``x = (t - t_n) / (0.1 T)``; the rates and accelerations follow by the product rule, so the angles are
C^2 across stroke boundaries.

Limits (section 5.3.3): each wing's amplitude ``Phi_side`` within ``[0.1, 1.2] Phi_h``, mean positional
deviation ``|dphi| <= 20 deg``; :func:`apply_limits` clips and reports what saturated.
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "N_COMMAND", "COMMAND_NAMES", "CommandLimits", "Saturation", "apply_limits", "smoothstep",
    "blend_weights", "HoverReference", "hover_reference", "side_offsets", "commanded_angles",
    "BLEND_FRACTION", "as_command_pair",
]

N_COMMAND = 5
COMMAND_NAMES = ("amplitude", "mean_positional", "amplitude_rl", "mean_feathering_rl", "mean_feathering")
#: blending window as a fraction of the stroke period (section 5.2.2)
BLEND_FRACTION = 0.1


def smoothstep(x):
    """``s(x) = 6x^5 - 15x^4 + 10x^3`` on [0, 1], 0 below and 1 above; with ``s'`` and ``s''``.

    Returns
    -------
    s, ds_dx, d2s_dx2 : ndarray, shape of ``x``
    """
    x = np.clip(np.asarray(x, float), 0.0, 1.0)
    s = x * x * x * (x * (6.0 * x - 15.0) + 10.0)
    ds = 30.0 * x * x * (x - 1.0) ** 2
    d2s = 60.0 * x * (2.0 * x - 1.0) * (x - 1.0)
    return s, ds, d2s


def blend_weights(t, period_s: float, fraction: float = BLEND_FRACTION):
    """Blend weight of the new stroke's kinematics at time ``t`` and its time derivatives.

    Returns
    -------
    s, ds_dt, d2s_dt2 : float
        ``s`` in [0, 1]; 1/s and 1/s^2 units for the derivatives.
    """
    x = float(t) / period_s
    ph = x - math.floor(x)
    tau = fraction * period_s
    s, ds, d2s = smoothstep(ph / fraction)
    return float(s), float(ds) / tau, float(d2s) / tau ** 2


@dataclasses.dataclass(frozen=True)
class CommandLimits:
    """Limits of section 5.3.3.

    Parameters
    ----------
    amplitude_min_ratio, amplitude_max_ratio : float
        Bounds of each wing's positional amplitude relative to its hover amplitude (0.1, 1.2).
    mean_positional_max_rad : float
        Largest |change of the mean positional angle|, rad (20 deg).
    mean_feathering_max_rad : float or None
        Optional bound of |mean feathering change| (not in the thesis; None = unbounded).
    feathering_rl_max_rad : float or None
        Optional bound of |right-minus-left mean feathering difference| (not in the thesis; None =
        unbounded).
    """

    amplitude_min_ratio: float = 0.1
    amplitude_max_ratio: float = 1.2
    mean_positional_max_rad: float = math.radians(20.0)
    mean_feathering_max_rad: float | None = None
    feathering_rl_max_rad: float | None = None

    def __post_init__(self):
        if not (0.0 <= self.amplitude_min_ratio <= self.amplitude_max_ratio):
            raise ValueError("need 0 <= amplitude_min_ratio <= amplitude_max_ratio")
        if not self.mean_positional_max_rad >= 0:
            raise ValueError("mean_positional_max_rad must be >= 0")


class Saturation(NamedTuple):
    """What :func:`apply_limits` clipped (True = that limit was active)."""

    amplitude_left: bool
    amplitude_right: bool
    mean_positional: bool
    mean_feathering: bool
    feathering_rl: bool = False

    @property
    def any(self) -> bool:
        return bool(self.amplitude_left or self.amplitude_right or self.mean_positional or self.mean_feathering
                    or self.feathering_rl)


def apply_limits(u, hover_amplitude_rad: float, limits: CommandLimits = CommandLimits()):
    """Clip a command to the limits of section 5.3.3.

    Each wing's amplitude ``Phi_h + dPhi -/+ dPhi_RL/2`` is clipped to
    ``[min_ratio, max_ratio] Phi_h``; ``dPhi`` and ``dPhi_RL`` are then recomputed from the clipped
    amplitudes, so the applied command is exactly what the wings do. ``dphi`` is clipped to
    ``+-mean_positional_max_rad``.

    Parameters
    ----------
    u : array_like, shape (5,)
        Command (see module docstring), rad.
    hover_amplitude_rad : float
        Hover peak-to-peak positional amplitude ``Phi_h``, rad (the same for both wings).
    limits : CommandLimits

    Returns
    -------
    u_applied : ndarray, shape (5,)
    saturation : Saturation

    Raises
    ------
    ValueError
        On a non-finite command (it is rejected, not clipped).
    """
    u = np.array(u, dtype=float).reshape(-1)
    if u.shape != (N_COMMAND,):
        raise ValueError(f"wing command must have {N_COMMAND} components {COMMAND_NAMES}, got shape {u.shape}")
    if not np.isfinite(u).all():
        bad = [COMMAND_NAMES[i] for i in np.nonzero(~np.isfinite(u))[0]]
        raise ValueError(f"wing command has non-finite components: {', '.join(bad)}")
    Ph = float(hover_amplitude_rad)
    v = u.tolist()                      # Python floats: the same double arithmetic, without numpy's scalar calls
    lo, hi = limits.amplitude_min_ratio * Ph, limits.amplitude_max_ratio * Ph
    amp_l = Ph + v[0] - 0.5 * v[2]
    amp_r = Ph + v[0] + 0.5 * v[2]
    cl = min(max(amp_l, lo), hi)
    cr = min(max(amp_r, lo), hi)
    sat_l, sat_r = cl != amp_l, cr != amp_r
    out = u.copy()
    if sat_l or sat_r:
        out[0] = 0.5 * (cl + cr) - Ph
        out[2] = cr - cl

    def clip(i: int, bound: float | None) -> bool:
        """Clip component ``i`` to ``+-bound`` (None: unbounded); True if that changed it."""
        if bound is None:
            return False
        c = min(max(v[i], -bound), bound)
        out[i] = c
        return bool(c != v[i])

    sat_m = clip(1, limits.mean_positional_max_rad)
    sat_f = clip(4, limits.mean_feathering_max_rad)
    sat_rl = clip(3, limits.feathering_rl_max_rad)
    return out, Saturation(bool(sat_l), bool(sat_r), sat_m, sat_f, sat_rl)


class HoverReference(NamedTuple):
    """Mean and peak-to-peak positional angle of a wing's hover kinematics (rad)."""

    phi_mean: float
    phi_amplitude: float


def hover_reference(kinematics, period_s: float, n_samples: int = 4096) -> HoverReference:
    """Mean and peak-to-peak of the hover positional angle.

    Uses the exact ``phi_mean``/``phi_amplitude`` attributes of a
    :class:`flap_ros.core.kinematics.HoverKinematics`; otherwise samples one period uniformly.
    """
    if hasattr(kinematics, "phi_mean") and hasattr(kinematics, "phi_amplitude"):
        return HoverReference(float(kinematics.phi_mean), float(kinematics.phi_amplitude))
    t = np.arange(n_samples) * (period_s / n_samples)
    phi = np.asarray(kinematics.evaluate(t)[0])[0]
    amp = float(phi.max() - phi.min())
    if not amp > 1e-12:
        amp = 0.0          # constant positional angle: amplitude commands have no effect
    return HoverReference(float(phi.mean()), amp)


def side_offsets(u, side_sigma: float, hover: HoverReference):
    """Scale and offsets of one wing for command ``u`` (see module docstring).

    Returns
    -------
    scale, phi_offset, eta_offset : float
        ``phi = phi_m + phi_offset + scale (phi_h - phi_m)``, ``eta = eta_h + eta_offset``.
    """
    u = np.asarray(u, float)
    if hover.phi_amplitude > 0:
        scale = (hover.phi_amplitude + u[0] + 0.5 * side_sigma * u[2]) / hover.phi_amplitude
    else:
        scale = 1.0        # constant positional angle: no amplitude to scale
    return scale, float(u[1]), float(u[4] + 0.5 * side_sigma * u[3])


def _apply(u, sigma, hover, q, qd, qdd):
    a, dphi, deta = side_offsets(u, sigma, hover)
    q = np.array(q, float)
    qd = np.array(qd, float)
    qdd = np.array(qdd, float)
    q[0] = hover.phi_mean + dphi + a * (q[0] - hover.phi_mean)
    qd[0] *= a
    qdd[0] *= a
    q[2] += deta
    return q, qd, qdd


def as_command_pair(u):
    """``(u_prev, u_new)`` from a command of shape (5,) (no blending) or (10,) ``[u_prev, u_new]``."""
    if u is None:
        z = np.zeros(N_COMMAND)
        return z, z
    u = np.asarray(u, float).reshape(-1)
    if u.shape == (N_COMMAND,):
        return u, u
    if u.shape == (2 * N_COMMAND,):
        return u[:N_COMMAND], u[N_COMMAND:]
    raise ValueError(f"command must have shape ({N_COMMAND},) or ({2 * N_COMMAND},) = [u_prev, u_new], got {u.shape}")


def commanded_angles(hover_q, hover_qd, hover_qdd, u, side_sigma: float, hover: HoverReference,
                     t: float, period_s: float):
    """Angles, rates, accelerations of one wing under a (possibly blending) command.

    Parameters
    ----------
    hover_q, hover_qd, hover_qdd : array_like, shape (3,)
        Hover ``(phi, theta, eta)`` at ``t`` and their derivatives (rad, rad/s, rad/s^2).
    u : array_like, shape (5,) or (10,)
        Command, or ``[u_prev, u_new]`` blended over the first 0.1 T of each stroke.
    side_sigma : float
        +1 right wing, -1 left wing.
    hover : HoverReference
    t : float
        Time, s (stroke n starts at n T).
    period_s : float

    Returns
    -------
    q, qd, qdd : ndarray, shape (3,)
    """
    u_prev, u_new = as_command_pair(u)
    q1, qd1, qdd1 = _apply(u_new, side_sigma, hover, hover_q, hover_qd, hover_qdd)
    if np.array_equal(u_prev, u_new):
        return q1, qd1, qdd1
    s, ds, d2s = blend_weights(t, period_s)
    if s >= 1.0:
        return q1, qd1, qdd1
    q0, qd0, qdd0 = _apply(u_prev, side_sigma, hover, hover_q, hover_qd, hover_qdd)
    dq = q1 - q0
    q = (1 - s) * q0 + s * q1
    qd = (1 - s) * qd0 + s * qd1 + ds * dq
    qdd = (1 - s) * qdd0 + s * qdd1 + 2 * ds * (qd1 - qd0) + d2s * dq
    return q, qd, qdd
