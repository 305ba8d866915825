r"""Trim: forward-flight trim by CMA-ES (thesis section 2.5.2, eq. 2.36) and the hover system
identification of section 5.2.3.

Both balance the cycle-averaged aerodynamics (:mod:`flap_ros.flight.cycle`) against the weight W:
horizontal force zero, vertical force W, pitching moment about the centre of mass zero, with the
body attitude and the stroke plane held fixed. The residual is expressed as

    force_rel  = |(F_x, F_z - W)| / W,     moment_rel = |M_y| / (W R)

and the cost of eq. 2.36 is used in that normalised form,
``c = (F_x/W)^2 + (F_z/W - 1)^2 + (M_y/(W R))^2`` (eq. 2.36 adds a force and a moment squared; the
normalisation makes the two commensurable and does not move the minimum, c = 0).

Forward flight (section 2.5.2): variables frequency f, the thesis' minimal positional angle and
maximal feathering angle, the other extremes held at their hover values; equivalently f, flapping
amplitude Phi and feathering amplitude Delta_eta, with the thesis' bounds [120, 175] Hz,
[90, 140] deg, [100, 140] deg, its initial point (136 Hz, 137 deg, 125 deg) and population 50.
Seeded, hence reproducible.

Which extremes are those in our convention? Comparing the signs of our effect matrix with the
thesis' eq. 5.7 (:mod:`flap_ros.flight.linearize`) says the thesis' positional angle runs
opposite to ours (its phi_min is our most forward angle, phi_max here: we vary it and hold the rear
reversal) and its feathering angle in the same sense as ours (its eta_max is our upstroke pitch).
Varying the upstroke pitch (``vary_feathering='upstroke'``) cannot tilt the mean force forward with
our symmetric hover feathering (downstroke and upstroke angle of attack both 40 deg: the bounds
then only allow an upstroke angle of attack <= 40 deg), and it fails to trim 10 of the 11 cases of
Table 2.6. The default ``'downstroke'`` varies our downstroke pitch (eta_min here) and holds the
upstroke: a larger feathering amplitude then lowers the downstroke angle of attack and tilts the
force forward, as forward flight needs.

Hover (section 5.2.3): small offsets (dPhi, dphi_mean, deta_mean) to the parametric hover kinematics,
found with the same CMA-ES (as the thesis) and polished by a Gauss-Newton least-squares step
(scipy.optimize.least_squares) so that the residual meets the targets.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from flap_ros.flight.cycle import CycleAverager, commanded_kinematics
from flap_ros.core import frames as F
from flap_ros.core.kinematics import HoverKinematics

DEG = math.pi / 180.0

#: section 2.5.2: bounds of (f [Hz], flapping amplitude [deg], feathering amplitude [deg]) and start
FORWARD_BOUNDS_LOW = (120.0, 90.0, 100.0)
FORWARD_BOUNDS_HIGH = (175.0, 140.0, 140.0)
FORWARD_START = (136.0, 137.0, 125.0)

#: targets for a trim to count as converged
FORCE_REL_TOL = 5e-3
MOMENT_REL_TOL = 1e-3


def residual_vector(averager: CycleAverager, kin_left, kin_right, body_pitch_rad: float, stroke_plane_rad: float,
                    v_W=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(F_x/W, F_z/W - 1, M_y/(W R)) of the cycle means (world-frame force, body-frame pitching moment)."""
    R_WB = F.R_WB_pitch(body_pitch_rad)
    R_BS = F.R_BS(body_pitch_rad, stroke_plane_rad)
    loads = averager.loads(kin_left, kin_right, R_WB, R_BS, v_W=v_W)
    W = averager.weight_N
    R = averager.insect.morphology.wing_length_m
    return np.array([loads.F_W[0] / W, loads.F_W[2] / W - 1.0, loads.M_B[1] / (W * R)])


def residual_summary(r: np.ndarray) -> dict:
    return {"force_rel": float(math.hypot(r[0], r[1])), "moment_rel": float(abs(r[2])),
            "force_x_rel": float(r[0]), "force_z_rel": float(r[1]), "moment_y_rel": float(r[2])}


def _cma(fun, x0, sigma0, lower, upper, seed: int, popsize: int | None, maxfevals: int, tolfun: float):
    import cma

    opts = {"bounds": [list(lower), list(upper)], "seed": int(seed), "verbose": -9, "maxfevals": int(maxfevals),
            "tolfun": tolfun, "tolx": 1e-12}
    if popsize:
        opts["popsize"] = int(popsize)
    es = cma.CMAEvolutionStrategy(list(x0), sigma0, opts)
    es.optimize(fun)
    return np.asarray(es.result.xbest, float), float(es.result.fbest), int(es.result.evaluations)


@dataclass(frozen=True)
class HoverTrim:
    """Result of the hover system identification (offsets in rad, kinematics trimmed)."""

    offsets_rad: tuple          # (dPhi, dphi_mean, deta_mean)
    kinematics: HoverKinematics
    residual: dict
    evaluations: int
    wall_s: float
    converged: bool

    def as_dict(self) -> dict:
        k = self.kinematics
        return {
            "offsets": {"amplitude_deg": math.degrees(self.offsets_rad[0]),
                        "mean_positional_deg": math.degrees(self.offsets_rad[1]),
                        "mean_feathering_deg": math.degrees(self.offsets_rad[2])},
            "kinematics": {"frequency_hz": k.frequency_hz, "phi_amplitude_deg": math.degrees(k.phi_amplitude),
                           "phi_mean_deg": math.degrees(k.phi_mean), "eta_mean_deg": math.degrees(k.eta_mean),
                           "eta_amplitude_deg": math.degrees(k.eta_amplitude)},
            "residual": self.residual, "evaluations": self.evaluations, "wall_s": self.wall_s,
            "converged": self.converged,
        }


def trim_hover(averager: CycleAverager, hover: HoverKinematics | None = None, body_pitch_deg: float | None = None,
               stroke_plane_deg: float | None = None, seed: int = 1, max_offset_deg: float = 20.0) -> HoverTrim:
    """Offsets (dPhi, dphi_mean, deta_mean) that make the hover kinematics hover (section 5.2.3)."""
    from scipy.optimize import least_squares

    hk = averager.insect.hover_kinematics
    hover = hover or averager.insect.hover()
    chi = (hk.body_pitch_deg if body_pitch_deg is None else body_pitch_deg) * DEG
    sp = (hk.stroke_plane_deg if stroke_plane_deg is None else stroke_plane_deg) * DEG
    t0 = time.perf_counter()
    n0 = averager.evaluations

    def res(x):
        kl, kr = commanded_kinematics(hover, [x[0], x[1], 0.0, 0.0, x[2]])
        return residual_vector(averager, kl, kr, chi, sp)

    lim = max_offset_deg * DEG
    x_cma, _, _ = _cma(lambda x: float(np.sum(res(x) ** 2)), [0.0, 0.0, 0.0], 2 * DEG, [-lim] * 3, [lim] * 3,
                       seed, None, 1500, 1e-14)
    sol = least_squares(res, x_cma, bounds=([-lim] * 3, [lim] * 3), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    x = sol.x
    r = res(x)
    summ = residual_summary(r)
    kl, _ = commanded_kinematics(hover, [x[0], x[1], 0.0, 0.0, x[2]])
    ok = summ["force_rel"] <= FORCE_REL_TOL and summ["moment_rel"] <= MOMENT_REL_TOL
    return HoverTrim(tuple(float(v) for v in x), kl, summ, averager.evaluations - n0,
                     time.perf_counter() - t0, bool(ok))


@dataclass(frozen=True)
class ForwardTrim:
    """Result of a forward-flight trim (section 2.5.2)."""

    speed_m_s: float
    body_pitch_deg: float
    stroke_plane_deg: float
    frequency_hz: float
    phi_amplitude_deg: float
    eta_amplitude_deg: float
    phi_max_deg: float
    eta_min_deg: float
    eta_max_deg: float
    vary_feathering: str
    residual: dict
    evaluations: int
    wall_s: float
    converged: bool
    at_bound: tuple

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def trim_forward(averager: CycleAverager, speed_m_s: float, body_pitch_deg: float, stroke_plane_deg: float,
                 hover: HoverKinematics | None = None, seed: int = 1, popsize: int = 50,
                 maxfevals: int = 4000, vary_feathering: str = "downstroke") -> ForwardTrim:
    """CMA-ES trim of frequency, flapping and feathering amplitude at a forward speed (section 2.5.2)."""
    if not math.isfinite(speed_m_s) or speed_m_s < 0:
        raise ValueError(f"speed must be a finite non-negative number (m/s), got {speed_m_s!r}")
    if vary_feathering not in ("downstroke", "upstroke"):
        raise ValueError(f"vary_feathering must be 'downstroke' or 'upstroke', got {vary_feathering!r}")
    hover = hover or averager.insect.hover()
    phi_min = hover.phi_mean - hover.phi_amplitude / 2      # rear reversal, held
    eta_min = hover.eta_mean - hover.eta_amplitude / 2      # downstroke pitch
    eta_max = hover.eta_mean + hover.eta_amplitude / 2      # upstroke pitch
    down = vary_feathering == "downstroke"
    chi, sp = body_pitch_deg * DEG, stroke_plane_deg * DEG
    v_W = (speed_m_s, 0.0, 0.0)
    lo, hi = np.array(FORWARD_BOUNDS_LOW), np.array(FORWARD_BOUNDS_HIGH)
    t0 = time.perf_counter()
    n0 = averager.evaluations

    def kin(p):
        f, amp, eta_amp = p
        eta_mean = eta_max - eta_amp * DEG / 2 if down else eta_min + eta_amp * DEG / 2
        return hover.replace(frequency_hz=float(f), phi_amplitude=amp * DEG, phi_mean=phi_min + amp * DEG / 2,
                             eta_amplitude=eta_amp * DEG, eta_mean=eta_mean)

    def res_scaled(z):
        p = lo + np.asarray(z) * (hi - lo)
        k = kin(p)
        return residual_vector(averager, k, k, chi, sp, v_W)

    z0 = (np.array(FORWARD_START) - lo) / (hi - lo)
    z, fbest, _ = _cma(lambda z: float(np.sum(res_scaled(z) ** 2)), z0, 0.25, [0.0] * 3, [1.0] * 3, seed,
                       popsize, maxfevals, 1e-16)
    p = lo + z * (hi - lo)
    summ = residual_summary(res_scaled(z))
    ok = summ["force_rel"] <= FORCE_REL_TOL and summ["moment_rel"] <= MOMENT_REL_TOL
    at_bound = tuple(bool(min(zi, 1 - zi) < 1e-6) for zi in z)
    return ForwardTrim(float(speed_m_s), float(body_pitch_deg), float(stroke_plane_deg), float(p[0]), float(p[1]),
                       float(p[2]), math.degrees(phi_min) + float(p[1]),
                       math.degrees(eta_max) - float(p[2]) if down else math.degrees(eta_min),
                       math.degrees(eta_max) if down else math.degrees(eta_min) + float(p[2]),
                       vary_feathering, summ, averager.evaluations - n0, time.perf_counter() - t0, bool(ok),
                       at_bound)


#: Table 2.6 of the thesis: (body angle, stroke-plane angle) pairs trimmed at 1.005 m/s, and the
#: thesis' results (frequency Hz, flapping amplitude deg, feathering amplitude deg) printed there,
#: for side-by-side comparison only (never used as an output).
TABLE_2_6 = (
    (45, 0, 123, 135, 114), (45, 5, 127, 132, 121), (45, 10, 132, 130, 129),
    (40, 0, 130, 127, 114), (40, 5, 134, 124, 122), (40, 10, 140, 122, 129),
    (35, 0, 137, 120, 115), (35, 5, 142, 117, 122), (35, 10, 149, 114, 130),
    (25, 0, 153, 106, 116), (15, 0, 171, 94, 118),
)
