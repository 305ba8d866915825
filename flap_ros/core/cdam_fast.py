r"""Compiled (numba) evaluation of the whole-insect CDAM loads: the fast twin of :mod:`flap_ros.core.aero`.

The arithmetic is exactly that of :func:`flap_ros.core.aero.insect_loads` (frames of
:mod:`flap_ros.core.frames`, wing model of :mod:`flap_ros.core.cdam`), written as loops for numba;
``tests/core/test_cdam_fast.py`` checks both agree to round-off. Use :class:`FastInsectAero` from
Python; the dynamics integrator calls the per-sample kernels (:func:`wing_trig`, :func:`wing_sample_loads`,
:func:`body_sample_loads`) from its own compiled loop, which is why they allocate nothing (:func:`fast_njit`).

The compiled kernel is cached on disk (``cache=True``): the first call in a fresh environment
compiles for a few seconds, later processes load it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import intrinsic

from flap_ros.core import cdam

try:   # numba's private option: compile without NRT reference counting (see fast_njit)
    from numba.core.cpu import CPUTargetOptions as _CPUOpts
    _HAS_NRT_FLAG = hasattr(_CPUOpts, "_nrt")
except Exception:  # pragma: no cover - other numba versions
    _HAS_NRT_FLAG = False


def fast_njit(fn=None, *, nogil: bool = False):
    """njit for functions that allocate nothing: without NRT reference counting when numba offers it.

    Array views, array arguments and namedtuple members otherwise cost atomic incref/decref pairs at
    every call and view (in the integrator's loop they took about a fifth of its time; ``bench/dynamics.py``
    measures it). ``_nrt`` is a private numba option: when a numba version lacks it, plain ``njit`` is used
    (same results, slower). ``@fast_njit(nogil=True)``: the compiled function releases the GIL while it runs
    (the same code: another Python thread runs meanwhile, e.g. the flight node's publications).
    """
    if fn is None:
        return lambda f: fast_njit(f, nogil=nogil)
    opts = {"cache": True, "fastmath": False}
    if nogil:
        opts["nogil"] = True
    if _HAS_NRT_FLAG:
        return njit(**opts, _nrt=False)(fn)
    return njit(**opts)(fn)

@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM's ``llvm.fma.f64``; an FMA instruction where the CPU has one), for compiled
    code that must give the bits of a library computing that way (numpy's 3 x 3 ``matmul`` through OpenBLAS)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        return builder.fma(*args)
    return sig, codegen


#: layout of the coefficient vector passed to the kernel
COEFF_LAYOUT = cdam.WING_TERMS + ("cp_d0", "cp_d1", "C_tan", "C_tan_rot", "extended", "C_m_rd", "C_m_am")


def coefficient_vector(co: cdam.WingCoefficients) -> np.ndarray:
    """Kernel coefficient vector (see :data:`COEFF_LAYOUT`)."""
    return np.array([getattr(co, k) for k in cdam.WING_TERMS]
                    + [co.cp_d0, co.cp_d1, co.C_tan, co.C_tan_rot, 1.0 if co.variant == "extended" else 0.0,
                       co.C_m_rd, co.C_m_am])


@fast_njit
def wing_trig(s, phi, theta, eta):
    """The six sines and cosines a wing's frame and angular velocity need at one sample:
    ``(cos a, sin a, cos b, sin b, cos eta, sin eta)`` with ``a = -s phi``, ``b = s theta`` (frames.R_SW).

    Computed once per wing and sample and shared by :func:`_R_SW_trig`, :func:`_omega_rel_trig` and the
    integrator's joint matrix (``sin(-x) = -sin(x)`` and ``cos(-x) = cos(x)`` hold to the bit in libm).
    """
    a = -s * phi
    b = s * theta
    return math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(eta), math.sin(eta)


@fast_njit
def _R_SW_trig(s, ca, sa, cb, sb, ceta, seta, out):
    """frames.R_SW (stroke-plane from wing frame) from :func:`wing_trig`'s values."""
    ce = ceta             # cos(-eta)
    se = -seta            # sin(-eta)
    out[0, 0] = ca * ce - sa * sb * se
    out[0, 1] = -sa * cb
    out[0, 2] = ca * se + sa * sb * ce
    out[1, 0] = sa * ce + ca * sb * se
    out[1, 1] = ca * cb
    out[1, 2] = sa * se - ca * sb * ce
    out[2, 0] = -cb * se
    out[2, 1] = sb
    out[2, 2] = cb * ce
    if s < 0:
        for i in range(3):
            out[i, 1] = -out[i, 1]
            out[i, 2] = -out[i, 2]


@fast_njit
def _omega_rel_trig(s, cb, sb, ce, se, rat, acc, w, wd):
    """frames.wing_angular_velocity_W for one sample (see there), from :func:`wing_trig`'s values."""
    a_dot = -s * rat[0]
    b_dot = s * rat[1]
    deta = rat[2]
    a_dd = -s * acc[0]
    b_dd = s * acc[1]
    ddeta = acc[2]
    w[0] = se * cb * a_dot + ce * b_dot
    w[1] = sb * a_dot - deta
    w[2] = ce * cb * a_dot - se * b_dot
    wd[0] = ce * deta * cb * a_dot - se * sb * b_dot * a_dot + se * cb * a_dd - se * deta * b_dot + ce * b_dd
    wd[1] = cb * b_dot * a_dot + sb * a_dd - ddeta
    wd[2] = -se * deta * cb * a_dot - ce * sb * b_dot * a_dot + ce * cb * a_dd - ce * deta * b_dot - se * b_dd
    if s < 0:
        w[1] = -w[1]
        w[2] = -w[2]
        wd[1] = -wd[1]
        wd[2] = -wd[2]


@fast_njit
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@fast_njit
def centre_of_pressure(vx, speed, fl, ft, c, d0, d1):
    """Chordwise centre of pressure of the extended variant at one element (cdam.centre_of_pressure_basis).

    vx, speed: chordwise and normal-plane speed of the element relative to the air; fl, ft, c: its
    edges and chord; d0, d1: the fitted coefficients. Returns x_cp (m, wing frame).
    """
    cosal = vx / speed if speed > 0.0 else 1.0
    if cosal > 1.0:
        cosal = 1.0
    elif cosal < -1.0:
        cosal = -1.0
    alpha = math.acos(cosal)
    half_pi = 0.5 * math.pi
    if alpha <= half_pi:
        return fl - c * (d0 + d1 * alpha / half_pi)
    return ft + c * (d0 + d1 * (math.pi - alpha) / half_pi)


#: rows of the per-element factors of :func:`element_factors`
N_ELEMENT_FACTORS = 6


@fast_njit
def element_factors(dr, c, fl, ft, co, rho, K):
    """The constant factor of each of the six normal-force terms of one wing, per blade element: K (6, n).

    Each factor is the leading product of its term in :func:`wing_sample_loads` (eq. 2.12-2.17:
    translational, rotational, drag, rotational damping and the two added-mass terms), computed
    once per wing instead of at every sample. The terms are evaluated left to right, so
    ``K[0, j] * vx * vx * vz / |v|`` is the same number, to the bit, as the whole product written out.
    """
    kT, kR, kD, krd, kA1, kA2 = co[0], co[1], co[2], co[3], co[4], co[5]
    for j in range(c.shape[0]):
        cj = c[j]
        drj = dr[j]
        K[0, j] = -rho * cj * drj * kT
        K[1, j] = 0.5 * rho * cj * cj * drj * kR
        K[2, j] = 0.5 * rho * cj * drj * kD
        K[3, j] = (rho / 6.0) * (fl[j] ** 3 + ft[j] ** 3) * drj * krd
        K[4, j] = (math.pi * rho / 4.0) * cj * cj * drj * kA1
        K[5, j] = (math.pi * rho / 8.0) * (fl[j] + ft[j]) * cj * cj * drj * kA2


@fast_njit
def wing_sample_loads(r, dr, c, fl, ft, K, co, rho, v, a, w, wd, Fw, Mw, fN):
    """CDAM loads of one wing at one sample (wing frame): fills Fw (3,), Mw (3,) about the hinge.

    ``K``: the wing's per-element factors (:func:`element_factors` of the same ``dr, c, fl, ft, co, rho``);
    ``fN``: work array (n,), left holding each element's normal force. The element forces are computed in a
    loop of their own (independent elements: the compiler vectorises it) and summed in element order after,
    so every sum is the same sequence of additions as one loop doing both.
    """
    extended = co[10] > 0.5
    Fx = 0.0
    Fz = 0.0
    Mx = 0.0
    My = 0.0
    Mz = 0.0
    wy = w[1]
    wdy = wd[1]
    awy = abs(wy)
    n = r.shape[0]
    for j in range(n):
        rj = r[j]
        vx = v[0] - w[2] * rj
        vz = v[2] + w[0] * rj
        sp = math.sqrt(vx * vx + vz * vz)
        az = a[2] + (wd[0] + w[1] * w[2]) * rj
        inv = 1.0 / sp if sp > 0.0 else 0.0
        fN[j] = (K[0, j] * vx * vx * vz * inv
                 - K[1, j] * wy * vx
                 - K[2, j] * vz * vz * vz * inv
                 + K[3, j] * awy * wy
                 - K[4, j] * az
                 + K[5, j] * wdy)
    if not extended:
        for j in range(n):
            Fz += fN[j]
            Mx += r[j] * fN[j]
    else:
        g_rd = 0.0     # sum (f_l^4 + f_t^4) dr and sum c^2 (c^2/32 + x_m^2) dr (cdam.feathering_moment_factors)
        g_am = 0.0
        for j in range(n):
            rj = r[j]
            fNj = fN[j]
            Fz += fNj
            Mx += rj * fNj
            vx = v[0] - w[2] * rj
            vz = v[2] + w[0] * rj
            sp = math.sqrt(vx * vx + vz * vz)
            cj = c[j]
            drj = dr[j]
            xcp = centre_of_pressure(vx, sp, fl[j], ft[j], cj, co[6], co[7])
            My -= xcp * fNj
            sgn = 1.0 if vx > 0.0 else (-1.0 if vx < 0.0 else 0.0)
            fX = co[8] * (-0.5 * rho * cj * drj * sp * vx) + co[9] * (-rho * cj * cj * cj * drj * wy * wy * sgn)
            Fx += fX
            Mz -= rj * fX
            xm = 0.5 * (fl[j] + ft[j])
            g_rd += (fl[j] ** 4 + ft[j] ** 4) * drj
            g_am += cj * cj * (cj * cj / 32.0 + xm * xm) * drj
        My += co[11] * (-(rho / 8.0) * g_rd) * abs(wy) * wy + co[12] * (-(math.pi * rho / 4.0) * g_am) * wdy
    Fw[0] = Fx
    Fw[1] = 0.0
    Fw[2] = Fz
    Mw[0] = Mx
    Mw[1] = My
    Mw[2] = Mz


@fast_njit
def body_sample_loads(bc, rho, L, u, Fb, Mb):
    """Body model (cdam.body_loads) for one sample; bc = (C_L, C_D0, C_D90, x_p_hat, z_p_hat)."""
    sp2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    if sp2 <= 0.0:
        for i in range(3):
            Fb[i] = 0.0
            Mb[i] = 0.0
        return
    sp = math.sqrt(sp2)
    ux, uy, uz = u[0] / sp, u[1] / sp, u[2] / sp
    sin2 = max(1.0 - ux * ux, 0.0)
    k = rho * L * L * sp2
    a = -bc[0] * k * 2.0 * ux * math.sqrt(sin2)
    d = k * (bc[1] * ux * ux + bc[2] * sin2)
    f = a * ux - d
    Fb[0] = ux * f - a
    Fb[1] = uy * f
    Fb[2] = uz * f
    xp, zp = bc[3] * L, bc[4] * L
    Mb[0] = -zp * Fb[1]
    Mb[1] = zp * Fb[0] - xp * Fb[2]
    Mb[2] = xp * Fb[1]


@njit(cache=True, fastmath=False)
def insect_loads_kernel(r, dr, c, fl, ft, co, rho, bc, L, R_BS, hinge_left, angles, rates, accels,
                        v_B, w_B, wind_B, vdot_B, wdot_B, F_B, M_B, P):
    """Whole-insect loads at n samples (aero.insect_loads for two wings, left then right).

    angles, rates, accels : (2, 3, n) for (left, right) x (phi, theta, eta)
    v_B, w_B, wind_B, vdot_B, wdot_B : (n, 3) body frame
    bc : (5,) body coefficients, or an empty array for no body aerodynamics
    Outputs: F_B (n, 3), M_B (n, 3) about the centre of mass, P (2, n) aerodynamic power per wing.
    """
    n = angles.shape[2]
    K = np.empty((N_ELEMENT_FACTORS, c.shape[0]))
    element_factors(dr, c, fl, ft, co, rho, K)
    fN = np.empty(c.shape[0])
    RSW = np.empty((3, 3))
    RBW = np.empty((3, 3))
    wr = np.empty(3)
    wdr = np.empty(3)
    h = np.empty(3)
    tmp = np.empty(3)
    tmp2 = np.empty(3)
    vh = np.empty(3)
    ah = np.empty(3)
    vW = np.empty(3)
    aW = np.empty(3)
    wW = np.empty(3)
    wdW = np.empty(3)
    Fw = np.empty(3)
    Mw = np.empty(3)
    Fb = np.empty(3)
    Mb = np.empty(3)
    for i in range(n):
        for k in range(3):
            F_B[i, k] = 0.0
            M_B[i, k] = 0.0
        for side in range(2):
            s = 1.0 if side == 0 else -1.0
            ca, sa, cb, sb, ceta, seta = wing_trig(s, angles[side, 0, i], angles[side, 1, i], angles[side, 2, i])
            _R_SW_trig(s, ca, sa, cb, sb, ceta, seta, RSW)
            for p in range(3):
                for q in range(3):
                    RBW[p, q] = R_BS[p, 0] * RSW[0, q] + R_BS[p, 1] * RSW[1, q] + R_BS[p, 2] * RSW[2, q]
            _omega_rel_trig(s, cb, sb, ceta, seta, rates[side, :, i], accels[side, :, i], wr, wdr)
            h[0] = hinge_left[0]
            h[1] = s * hinge_left[1]
            h[2] = hinge_left[2]
            _cross(w_B[i], h, tmp)                      # w x h
            for k in range(3):
                vh[k] = v_B[i, k] + tmp[k] - wind_B[i, k]
            _cross(w_B[i], tmp, tmp2)                   # w x (w x h)
            for k in range(3):
                ah[k] = vdot_B[i, k] + tmp2[k]
            _cross(w_B[i], v_B[i], tmp)
            for k in range(3):
                ah[k] += tmp[k]
            _cross(wdot_B[i], h, tmp)
            for k in range(3):
                ah[k] += tmp[k]
            for q in range(3):
                vW[q] = RBW[0, q] * vh[0] + RBW[1, q] * vh[1] + RBW[2, q] * vh[2]
                aW[q] = RBW[0, q] * ah[0] + RBW[1, q] * ah[1] + RBW[2, q] * ah[2]
                wW[q] = RBW[0, q] * w_B[i, 0] + RBW[1, q] * w_B[i, 1] + RBW[2, q] * w_B[i, 2]
                wdW[q] = RBW[0, q] * wdot_B[i, 0] + RBW[1, q] * wdot_B[i, 1] + RBW[2, q] * wdot_B[i, 2]
            _cross(wr, wW, tmp)
            for k in range(3):
                wdW[k] += wdr[k] - tmp[k]
                wW[k] += wr[k]
            wing_sample_loads(r, dr, c, fl, ft, K, co, rho, vW, aW, wW, wdW, Fw, Mw, fN)
            P[side, i] = -(Mw[0] * wr[0] + Mw[1] * wr[1] + Mw[2] * wr[2])
            for p in range(3):
                fb = RBW[p, 0] * Fw[0] + RBW[p, 1] * Fw[1] + RBW[p, 2] * Fw[2]
                tmp[p] = fb
                F_B[i, p] += fb
                M_B[i, p] += RBW[p, 0] * Mw[0] + RBW[p, 1] * Mw[1] + RBW[p, 2] * Mw[2]
            _cross(h, tmp, tmp2)
            for k in range(3):
                M_B[i, k] += tmp2[k]
        if bc.shape[0] == 5:
            for k in range(3):
                tmp[k] = v_B[i, k] - wind_B[i, k]
            body_sample_loads(bc, rho, L, tmp, Fb, Mb)
            for k in range(3):
                F_B[i, k] += Fb[k]
                M_B[i, k] += Mb[k]


class FastInsectAero:
    """Python front end of :func:`insect_loads_kernel` for an :class:`~flap_ros.core.aero.InsectAeroModel`."""

    def __init__(self, model):
        g = model.geom
        self.arrays = tuple(np.ascontiguousarray(np.asarray(x, float))
                            for x in (g.r_m, g.dr_m, g.chord_m, g.x_le_m, g.x_te_m))
        self.co = coefficient_vector(model.wing)
        b = model.body
        self.bc = (np.array([b.c_lift, b.c_drag_0, b.c_drag_90, b.x_p_hat, b.z_p_hat]) if b is not None
                   else np.zeros(0))
        self.rho = float(model.rho_kg_m3)
        self.L = float(model.body_length_ref_m)
        self.hinge = np.asarray(model.hinge_left_B_m, float)

    def loads(self, R_BS, left, right, v_B=None, w_B=None, wind_B=None, vdot_B=None, wdot_B=None):
        """Loads for (angles, rates, accels) of the left and right wing, each (3, n).

        Returns F_B (n, 3), M_B (n, 3) about the centre of mass and power (2, n) (left, right).
        """
        ang = np.ascontiguousarray(np.stack([left[0], right[0]]), dtype=float)
        rat = np.ascontiguousarray(np.stack([left[1], right[1]]), dtype=float)
        acc = np.ascontiguousarray(np.stack([left[2], right[2]]), dtype=float)
        n = ang.shape[2]
        body = []
        for x in (v_B, w_B, wind_B, vdot_B, wdot_B):
            x = np.zeros(3) if x is None else np.asarray(x, float)
            body.append(np.ascontiguousarray(np.broadcast_to(x, (n, 3))))
        F_B = np.empty((n, 3))
        M_B = np.empty((n, 3))
        P = np.empty((2, n))
        insect_loads_kernel(*self.arrays, self.co, self.rho, self.bc, self.L, np.ascontiguousarray(R_BS, float),
                            self.hinge, ang, rat, acc, *body, F_B, M_B, P)
        return F_B, M_B, P


__all__ = ["fast_njit", "fma", "FastInsectAero", "insect_loads_kernel", "element_factors", "N_ELEMENT_FACTORS", "wing_sample_loads", "body_sample_loads", "centre_of_pressure",
           "coefficient_vector", "COEFF_LAYOUT"]
