r"""Compiled (numba) RK4 integration of the wing-body dynamics: the fast twin of
:mod:`flap_ros.core.dynamics` + :mod:`flap_ros.core.integrator`.

The whole fixed-step RK4 loop is one compiled function (:func:`_integrate_kernel`); the right-hand
side does the arithmetic of :func:`flap_ros.core.dynamics.evaluate` (projected Newton-Euler, added mass
in the mass matrix, prescribed angles, tethered mode) with scalar loops and preallocated work arrays,
and calls the CDAM kernels of :mod:`flap_ros.core.cdam_fast` (one wing sample at zero acceleration;
the added-mass matrix in closed form from the element factors of eq. 2.17). ``tests/core/
test_dynamics_fast.py`` checks that trajectories agree with the reference to ~1e-10 relative.

What the compiled path supports (anything else: use the reference :func:`flap_ros.core.integrator.
integrate`, or an error says why):

- aerodynamics: :class:`flap_ros.core.loads.Vacuum` or :class:`flap_ros.core.loads.CdamAero`;
- wind: None, a constant (3,) vector, or a spatially uniform callable (an object with attribute
  ``spatially_uniform = True``; it is sampled at every RK4 stage time before the loop, at the body
  position of ``x0``);
- external wrench (``external_wrench_B``): None, a constant (6,) vector or a callable of time, sampled
  at every RK4 stage time before the loop.

What depends on the hinge angles and rates alone (each wing's frame and joint Jacobian, its inertia about the
hinge, its added mass, and so the wings' part of the mass matrix) is computed by :func:`_geometry` and used
again while those angles and rates are the same to the bit: with prescribed hinges the two half-step stages of
RK4 share them, and so do a step's end and the next step's start. The extended CDAM variant, whose added mass
moves with the air speed, computes it at every stage. The blade elements' normal forces are computed in a loop
of their own (which the compiler vectorises) and summed in element order after. Neither changes a bit of the
result.

Hover kinematics are tabulated before the loop at the 2N stage phases ``t0 + j h / 2`` of one period
(exact: the kinematics are T-periodic and h = T / N), so any kinematics object works at full speed.

Compilation is cached on disk (``cache=True``): the first call in a fresh environment compiles for a
few seconds, later processes load the cache.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from flap_ros.core import cdam, cdam_fast, frames
from flap_ros.core.dynamics import N_STATE, SL, DynamicsParams, wing_mass_properties
from flap_ros.core.hinges import pack_hinges
from flap_ros.core.integrator import IntegrationError, Trajectory, check_integration_args, prepare_commands
from flap_ros.core.loads import CdamAero, Vacuum

__all__ = ["integrate_fast", "FastDynamics", "DIAG_LAYOUT", "warm_up"]

#: columns of the per-sample diagnostics array of the kernel
DIAG_LAYOUT = {
    "nudot": slice(0, 12), "tau": slice(12, 18), "tau_elastic": slice(18, 24), "tau_damping": slice(24, 30),
    "tau_active": slice(30, 36), "aero_wrench_B": slice(36, 42), "tether_wrench_B": slice(42, 48),
    "F_aero_W": slice(48, 54), "M_aero_W": slice(54, 60), "p_aero": slice(60, 62), "p_inertial": slice(62, 64),
    "p_gravity": slice(64, 66), "p_elastic": slice(66, 68), "p_damping": slice(68, 70),
    "p_actuator": slice(70, 72),
}
N_DIAG = 72

_fast_njit = cdam_fast.fast_njit
_wing_trig = cdam_fast.wing_trig
_R_SW_trig = cdam_fast._R_SW_trig
_omega_rel_trig = cdam_fast._omega_rel_trig
_wing_sample_loads = cdam_fast.wing_sample_loads
_body_sample_loads = cdam_fast.body_sample_loads
_centre_of_pressure = cdam_fast.centre_of_pressure


@_fast_njit
def _joint_G(s, cb, sb, ce, se, G):
    """G (3, 3) with omega_rel_W = G qd (frames.wing_angular_velocity_W, columns phi, theta, eta), from
    cos/sin of ``s theta`` and of ``eta`` (cdam_fast.wing_trig)."""
    # phi column: -s (se cb, sb, ce cb); theta column: s (ce, 0, -se); eta column: (0, -1, 0)
    G[0, 0] = -s * se * cb
    G[1, 0] = -s * sb
    G[2, 0] = -s * ce * cb
    G[0, 1] = s * ce
    G[1, 1] = 0.0
    G[2, 1] = -s * se
    G[0, 2] = 0.0
    G[1, 2] = -1.0
    G[2, 2] = 0.0
    if s < 0:
        for j in range(3):
            G[1, j] = -G[1, j]
            G[2, j] = -G[2, j]


@_fast_njit
def _smoothstep(x):
    if x <= 0.0:
        x = 0.0
    elif x >= 1.0:
        x = 1.0
    s = x * x * x * (x * (6.0 * x - 15.0) + 10.0)
    ds = 30.0 * x * x * (x - 1.0) ** 2
    d2s = 60.0 * x * (2.0 * x - 1.0) * (x - 1.0)
    return s, ds, d2s


@_fast_njit
def _apply_cmd(u, off, sigma, phim, phia, hq, hqd, hqdd, q, qd, qdd):
    """commands._apply for u[off:off+5] (one wing)."""
    if phia > 0.0:
        a = (phia + u[off] + 0.5 * sigma * u[off + 2]) / phia
    else:
        a = 1.0
    dphi = u[off + 1]
    deta = u[off + 4] + 0.5 * sigma * u[off + 3]
    q[0] = phim + dphi + a * (hq[0] - phim)
    qd[0] = hqd[0] * a
    qdd[0] = hqdd[0] * a
    q[1] = hq[1]
    qd[1] = hqd[1]
    qdd[1] = hqdd[1]
    q[2] = hq[2] + deta
    qd[2] = hqd[2]
    qdd[2] = hqdd[2]


@_fast_njit
def _commanded(hov, jph, wing, u, sigma, phim, phia, t, T, q, qd, qdd, q0, qd0, qdd0):
    """commands.commanded_angles for one wing; hover values from the table hov[jph, wing]."""
    hq = hov[jph, wing, 0]
    hqd = hov[jph, wing, 1]
    hqdd = hov[jph, wing, 2]
    _apply_cmd(u, 5, sigma, phim, phia, hq, hqd, hqdd, q, qd, qdd)
    same = True
    for i in range(5):
        if u[i] != u[5 + i]:
            same = False
    if same:
        return
    x = t / T
    ph = x - math.floor(x)
    tau = 0.1 * T
    s, ds, d2s = _smoothstep(ph / 0.1)
    if s >= 1.0:
        return
    ds = ds / tau
    d2s = d2s / (tau * tau)
    _apply_cmd(u, 0, sigma, phim, phia, hq, hqd, hqdd, q0, qd0, qdd0)
    for i in range(3):
        dq = q[i] - q0[i]
        qn = (1 - s) * q0[i] + s * q[i]
        qdn = (1 - s) * qd0[i] + s * qd[i] + ds * dq
        qddn = (1 - s) * qdd0[i] + s * qdd[i] + 2 * ds * (qd[i] - qd0[i]) + d2s * dq
        q[i] = qn
        qd[i] = qdn
        qdd[i] = qddn


@_fast_njit
def _hinge(hrow, t, T, q, qd):
    """hinges.hinge_torque for one joint: returns (total, elastic, damping, active)."""
    mode = int(hrow[0])
    el = -hrow[1] * (q - hrow[3])
    c = hrow[2]
    act = 0.0
    if mode == 3:   # minimal_elevation
        x = t / T
        ph = x - math.floor(x)
        if ph >= hrow[8] and ph <= hrow[9]:
            c = hrow[5]
            act += hrow[7]
        else:
            act += hrow[6]
    dm = -c * qd
    if mode == 2:   # driven_spring
        sg = 1.0 if qd > 0.0 else (-1.0 if qd < 0.0 else 0.0)
        act += hrow[4] * sg
    return el + dm + act, el, dm, act


@_fast_njit
def _solve_inplace(A, b, n, piv):
    """Solve A[:n,:n] x = b[:n] by Gaussian elimination with partial pivoting (overwrites A, b)."""
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        akk = A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] / akk
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= A[k, j] * b[j]
        b[k] = acc / A[k, k]


@_fast_njit
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@_fast_njit
def _same_bits(a, b):
    """a and b the same double (a signed zero told from the other; NaN never the same)."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@_fast_njit
def _added_mass_W(amS, wing, AW):
    """The wing's added-mass matrix in wing components (eq. 2.17: dF_N,j = ... + amA_j (a_z + wdot_x r_j) +
    amB_j wdot_y), rows and columns (F, M) x (F, M); the extended variant's M_y row is set by the caller."""
    for a in range(6):
        for b in range(6):
            AW[a, b] = 0.0
    sA = amS[wing, 0]
    sAr = amS[wing, 1]
    sAr2 = amS[wing, 2]
    sB = amS[wing, 3]
    sBr = amS[wing, 4]
    AW[2, 2] = sA
    AW[2, 3] = sAr
    AW[2, 4] = sB
    AW[3, 2] = sAr
    AW[3, 3] = sAr2
    AW[3, 4] = sBr


@_fast_njit
def _added_mass_B(AW, R, wk, A):
    """A = R6 AW R6^T (body components; R6 = diag(R, R)) over AW's nonzero columns 2-4."""
    R6 = wk.R6
    for a in range(6):
        for b in range(6):
            R6[a, b] = 0.0
    for a in range(3):
        for b in range(3):
            R6[a, b] = R[a, b]
            R6[3 + a, 3 + b] = R[a, b]
    T6 = wk.T6
    for a in range(6):
        for b in range(6):
            acc = 0.0
            for kk in range(2, 5):
                acc += AW[a, kk] * R6[b, kk]      # (AW R6^T)[a, b]
            T6[a, b] = acc
    for a in range(6):
        for b in range(6):
            acc = 0.0
            for kk in range(2, 5):
                acc += R6[a, kk] * T6[kk, b]
            A[a, b] = acc


@_fast_njit
def _assemble_wing(wing, M6, A, h, RG, wk, M):
    """Adds the wing's effective inertia M6 - A, mapped by the wing's Jacobian J, into the mass matrix M."""
    Me = wk.Me
    for a in range(6):
        for b in range(6):
            Me[a, b] = M6[a, b] - A[a, b]
    # MJ = Me @ J over the nonzero columns of J: cols 0-2 (I), 3-5 (-[h]x ; I), joint (0 ; RG)
    MJ = wk.MJ      # (6, 9): cols 0-2 v, 3-5 w, 6-8 joint
    for a in range(6):
        for b in range(3):
            MJ[a, b] = Me[a, b]
        # Me[:, 0:3] @ (-[h]x) + Me[:, 3:6]
        m0, m1, m2 = Me[a, 0], Me[a, 1], Me[a, 2]
        # -[h]x = [[0, h2, -h1], [-h2, 0, h0], [h1, -h0, 0]]
        MJ[a, 3] = m1 * -h[2] + m2 * h[1] + Me[a, 3]
        MJ[a, 4] = m0 * h[2] + m2 * -h[0] + Me[a, 4]
        MJ[a, 5] = m0 * -h[1] + m1 * h[0] + Me[a, 5]
        for b in range(3):
            MJ[a, 6 + b] = Me[a, 3] * RG[0, b] + Me[a, 4] * RG[1, b] + Me[a, 5] * RG[2, b]
    # J^T MJ ; J^T rows: 0-2: rows 0-2 ; 3-5: [h]x rows 0-2 + rows 3-5 ; joint: RG^T rows 3-5
    jc = 6 + 3 * wing
    cols = wk.cols
    for b in range(9):
        cols[b] = b if b < 6 else jc + b - 6
    for b in range(9):
        cb_ = cols[b]
        x0_, x1_, x2_ = MJ[0, b], MJ[1, b], MJ[2, b]
        y0_, y1_, y2_ = MJ[3, b], MJ[4, b], MJ[5, b]
        M[0, cb_] += x0_
        M[1, cb_] += x1_
        M[2, cb_] += x2_
        # [h]x applied to (x0, x1, x2) = h x X
        M[3, cb_] += h[1] * x2_ - h[2] * x1_ + y0_
        M[4, cb_] += h[2] * x0_ - h[0] * x2_ + y1_
        M[5, cb_] += h[0] * x1_ - h[1] * x0_ + y2_
        for i in range(3):
            M[jc + i, cb_] += RG[0, i] * y0_ + RG[1, i] * y1_ + RG[2, i] * y2_


@_fast_njit
def _inertia_blocks(out, m, I):
    """``out`` (n, n) zeroed, then ``m`` on the diagonal of its rows and columns 0-2 and ``I`` (3, 3) in 3-5: a
    rigid body's mass matrix (about its centre of mass; the rest, e.g. the hinges' rows, left zero)."""
    n = out.shape[0]
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
    for i in range(3):
        out[i, i] = m
        for j in range(3):
            out[3 + i, 3 + j] = I[i, j]


@_fast_njit
def _geometry(q6, qd6, mb, Ib, mw, IW, cW, hB, RBS, aero_on, amS, assemble, wk):
    """What the right-hand side needs of the hinge angles and rates alone, per wing: R (body from wing),
    R G (the joint Jacobian), the relative angular velocity and its bias in body components, the centre of
    mass and inertia about the hinge (the spatial inertia M6), and wk.Mg: the body's mass matrix plus, if
    ``assemble`` (the added mass does not depend on the air speed), each wing's M6 - A mapped by its Jacobian."""
    Mg = wk.Mg
    _inertia_blocks(Mg, mb, Ib)
    for wing in range(2):
        s = 1.0 if wing == 0 else -1.0
        R = wk.R[wing]
        G = wk.G
        RG = wk.RG[wing]
        ca, sa, cb, sb, ceta, seta = _wing_trig(s, q6[3 * wing], q6[3 * wing + 1], q6[3 * wing + 2])
        _R_SW_trig(s, ca, sa, cb, sb, ceta, seta, wk.RSW)
        for a in range(3):
            for b in range(3):
                R[a, b] = RBS[a, 0] * wk.RSW[0, b] + RBS[a, 1] * wk.RSW[1, b] + RBS[a, 2] * wk.RSW[2, b]
        qdw = qd6[3 * wing:3 * wing + 3]
        _joint_G(s, cb, sb, ceta, seta, G)
        _omega_rel_trig(s, cb, sb, ceta, seta, qdw, wk.zero3, wk.wrelW, wk.biasW2[wing])
        for a in range(3):
            for b in range(3):
                RG[a, b] = R[a, 0] * G[0, b] + R[a, 1] * G[1, b] + R[a, 2] * G[2, b]
        wrel = wk.wrel[wing]
        c = wk.c2[wing]
        for a in range(3):
            wrel[a] = R[a, 0] * wk.wrelW[0] + R[a, 1] * wk.wrelW[1] + R[a, 2] * wk.wrelW[2]
            c[a] = R[a, 0] * cW[wing, 0] + R[a, 1] * cW[wing, 1] + R[a, 2] * cW[wing, 2]
        # I_H in body frame: R IW R^T
        IH = wk.IH2[wing]
        RI = wk.RI
        for a in range(3):
            for b in range(3):
                RI[a, b] = R[a, 0] * IW[wing, 0, b] + R[a, 1] * IW[wing, 1, b] + R[a, 2] * IW[wing, 2, b]
        for a in range(3):
            for b in range(3):
                IH[a, b] = RI[a, 0] * R[b, 0] + RI[a, 1] * R[b, 1] + RI[a, 2] * R[b, 2]
        # spatial inertia M6 about H (body comps)
        M6 = wk.M6[wing]
        _inertia_blocks(M6, mw, IH)
        # -m [c]x in the upper right, m [c]x in the lower left
        M6[0, 4] = -mw * -c[2]
        M6[0, 5] = -mw * c[1]
        M6[1, 3] = -mw * c[2]
        M6[1, 5] = -mw * -c[0]
        M6[2, 3] = -mw * -c[1]
        M6[2, 4] = -mw * c[0]
        for a in range(3):
            for b in range(3):
                M6[3 + a, b] = -M6[a, 3 + b]
        if assemble:
            A = wk.A6[wing]
            for a in range(6):
                for b in range(6):
                    A[a, b] = 0.0
            if aero_on:
                _added_mass_W(amS, wing, wk.AW)
                _added_mass_B(wk.AW, R, wk, A)
            _assemble_wing(wing, M6, A, hB[wing], RG, wk, Mg)


@_fast_njit
def _rhs(t, x, jph, u, wind_B_world, ext, mb, Ib, mw, IW, cW, hB, RBS, g, hinges, presc, hov, phim, phia, T,
         aero_on, r, dr, ch, fl, ft, co, ek, amA, amB, amS, rho, bc, Lb, tethered, xdot, diag, want_diag, wk):
    """Right-hand side at (t, x); see dynamics.evaluate. Fills xdot (25,) and, if want_diag, diag (72,).
    Also writes the hinge angles/rates used into wk['qq'] (wk.qq = wk[0:12])."""
    # --- work arrays (views of wk) ---
    M = wk.M
    Q = wk.Q
    nud = wk.nud
    q6 = wk.q6
    qd6 = wk.qd6
    qdd6 = wk.qdd6
    R_WB = wk.RWB
    # body
    q0, q1, q2, q3 = x[3], x[4], x[5], x[6]
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    w_, xq, yq, zq = q0 / nq, q1 / nq, q2 / nq, q3 / nq
    R_WB[0, 0] = 1 - 2 * (yq * yq + zq * zq)
    R_WB[0, 1] = 2 * (xq * yq - w_ * zq)
    R_WB[0, 2] = 2 * (xq * zq + w_ * yq)
    R_WB[1, 0] = 2 * (xq * yq + w_ * zq)
    R_WB[1, 1] = 1 - 2 * (xq * xq + zq * zq)
    R_WB[1, 2] = 2 * (yq * zq - w_ * xq)
    R_WB[2, 0] = 2 * (xq * zq - w_ * yq)
    R_WB[2, 1] = 2 * (yq * zq + w_ * xq)
    R_WB[2, 2] = 1 - 2 * (xq * xq + yq * yq)
    v = x[7:10]
    w = x[10:13]
    gB = wk.gB
    windB = wk.windB
    for i in range(3):
        gB[i] = -g * R_WB[2, i]
        windB[i] = R_WB[0, i] * wind_B_world[0] + R_WB[1, i] * wind_B_world[1] + R_WB[2, i] * wind_B_world[2]
    # hinge angles: state or commanded kinematics
    for k in range(6):
        q6[k] = x[13 + k]
        qd6[k] = x[19 + k]
        qdd6[k] = 0.0
    for wing in range(2):
        anyp = presc[3 * wing] or presc[3 * wing + 1] or presc[3 * wing + 2]
        if anyp:
            sigma = -1.0 if wing == 0 else 1.0
            _commanded(hov, jph, wing, u, sigma, phim[wing], phia[wing], t, T, wk.cq, wk.cqd, wk.cqdd,
                       wk.cq0, wk.cqd0, wk.cqdd0)
            for i in range(3):
                if presc[3 * wing + i]:
                    q6[3 * wing + i] = wk.cq[i]
                    qd6[3 * wing + i] = wk.cqd[i]
                    qdd6[3 * wing + i] = wk.cqdd[i]
    # the mass matrix's wing parts depend on the hinge angles and rates alone (and the wing's added mass,
    # unless the extended variant's centre of pressure moves it with the air speed): computed again only
    # when those differ from the last call's (the RK4 stages at t + h/2, and at t + h and the next step's t,
    # share them whenever the hinges are prescribed), else taken as they are in wk
    extended = co[0, 10] > 0.5 or co[1, 10] > 0.5
    geo = wk.geo
    same = geo[0] == 1.0
    if same:
        for k in range(6):
            if not (_same_bits(q6[k], geo[1 + k]) and _same_bits(qd6[k], geo[7 + k])):
                same = False
                break
    if not same:
        _geometry(q6, qd6, mb, Ib, mw, IW, cW, hB, RBS, aero_on, amS, not extended, wk)
        for k in range(6):
            geo[1 + k] = q6[k]
            geo[7 + k] = qd6[k]
        geo[0] = 0.0 if extended else 1.0
    Mg = wk.Mg
    for i in range(12):
        Q[i] = 0.0
        for j in range(12):
            M[i, j] = Mg[i, j]
    # body loads
    tmp = wk.t3a
    tmp2 = wk.t3b
    Fb = wk.Fb
    Mb = wk.Mb
    if aero_on and bc.shape[0] == 5:
        for i in range(3):
            tmp[i] = v[i] - windB[i]
        _body_sample_loads(bc, rho, Lb, tmp, Fb, Mb)
    else:
        for i in range(3):
            Fb[i] = 0.0
            Mb[i] = 0.0
    _cross(w, v, tmp)
    for i in range(3):
        Iw_i = Ib[i, 0] * w[0] + Ib[i, 1] * w[1] + Ib[i, 2] * w[2]
        tmp2[i] = Iw_i
    Q[0] += Fb[0] + mb * gB[0] - mb * tmp[0] + ext[0]
    Q[1] += Fb[1] + mb * gB[1] - mb * tmp[1] + ext[1]
    Q[2] += Fb[2] + mb * gB[2] - mb * tmp[2] + ext[2]
    _cross(w, tmp2, tmp)
    for i in range(3):
        Q[3 + i] += Mb[i] - tmp[i] + ext[3 + i]
    # wings
    for wing in range(2):
        R = wk.R[wing]
        RG = wk.RG[wing]
        h = hB[wing]
        wrel = wk.wrel[wing]
        c = wk.c2[wing]
        IH = wk.IH2[wing]
        Om = wk.Om
        bias = wk.b6[wing]
        M6 = wk.M6[wing]
        for a in range(3):
            Om[a] = w[a] + wrel[a]
        # bias b = [w x v + w x (w x h); R bias_W + w x w_rel]
        _cross(w, v, tmp)
        _cross(w, h, tmp2)
        _cross(w, tmp2, wk.t3c)     # w x (w x h)
        for a in range(3):
            bias[a] = tmp[a] + wk.t3c[a]
        _cross(w, wrel, tmp)
        biasW = wk.biasW2[wing]
        for a in range(3):
            bias[3 + a] = R[a, 0] * biasW[0] + R[a, 1] * biasW[1] + R[a, 2] * biasW[2] + tmp[a]
        # gyroscopic g6
        g6 = wk.g6[wing]
        _cross(Om, c, tmp)
        _cross(Om, tmp, tmp2)
        for a in range(3):
            g6[a] = mw * tmp2[a]
            tmp[a] = IH[a, 0] * Om[0] + IH[a, 1] * Om[1] + IH[a, 2] * Om[2]
        _cross(Om, tmp, tmp2)
        for a in range(3):
            g6[3 + a] = tmp2[a]
        # aerodynamics of the wing at zero acceleration (and, extended, its added-mass matrix)
        A = wk.A6[wing]
        W0 = wk.W0[wing]
        for a in range(6):
            W0[a] = 0.0
        if extended:
            for a in range(6):
                for b in range(6):
                    A[a, b] = 0.0
        if aero_on:
            _cross(w, h, tmp)
            for a in range(3):
                tmp2[a] = v[a] + tmp[a] - windB[a]
            vW = wk.vW
            oW = wk.oW
            for a in range(3):
                vW[a] = R[0, a] * tmp2[0] + R[1, a] * tmp2[1] + R[2, a] * tmp2[2]
                oW[a] = R[0, a] * Om[0] + R[1, a] * Om[1] + R[2, a] * Om[2]
            cow = co[wing]
            _wing_sample_loads(r, dr, ch, fl, ft, ek[wing], cow, rho, vW, wk.zero3, oW, wk.zero3, wk.Fw, wk.Mw,
                               wk.fN)
            for a in range(3):
                W0[a] = R[a, 0] * wk.Fw[0] + R[a, 1] * wk.Fw[1] + R[a, 2] * wk.Fw[2]
                W0[3 + a] = R[a, 0] * wk.Mw[0] + R[a, 1] * wk.Mw[1] + R[a, 2] * wk.Mw[2]
            if extended:
                AW = wk.AW
                _added_mass_W(amS, wing, AW)
                if cow[10] > 0.5:
                    # extended: M_y = -sum x_cp,j dF_N,j with the centre of pressure of cdam
                    myA = 0.0
                    myAr = 0.0
                    myB = 0.0
                    g_am = 0.0
                    for j in range(r.shape[0]):
                        vx = vW[0] - oW[2] * r[j]
                        vz = vW[2] + oW[0] * r[j]
                        sp = math.sqrt(vx * vx + vz * vz)
                        xcp = _centre_of_pressure(vx, sp, fl[j], ft[j], ch[j], cow[6], cow[7])
                        myA -= xcp * amA[wing, j]
                        myAr -= xcp * amA[wing, j] * r[j]
                        myB -= xcp * amB[wing, j]
                        xm = 0.5 * (fl[j] + ft[j])
                        g_am += ch[j] * ch[j] * (ch[j] * ch[j] / 32.0 + xm * xm) * dr[j]
                    AW[4, 2] = myA
                    AW[4, 3] = myAr
                    # the added inertia about the feathering axis (cdam: C_m_am term)
                    AW[4, 4] = myB + cow[12] * (-(math.pi * rho / 4.0) * g_am)
                _added_mass_B(AW, R, wk, A)
        if extended:
            _assemble_wing(wing, M6, A, h, RG, wk, M)
        # applied wrench at zero acceleration: r6 = W0 + W_grav + A b - g6 - M6 b ; M6eff = M6 - A
        r6 = wk.r6
        _cross(c, gB, tmp)
        for a in range(3):
            r6[a] = W0[a] + mw * gB[a] - g6[a]
            r6[3 + a] = W0[3 + a] + mw * tmp[a] - g6[3 + a]
        for a in range(6):
            acc = 0.0
            for b in range(6):
                acc += (A[a, b] - M6[a, b]) * bias[b]
            r6[a] += acc
        jc = 6 + 3 * wing
        Q[0] += r6[0]
        Q[1] += r6[1]
        Q[2] += r6[2]
        Q[3] += h[1] * r6[2] - h[2] * r6[1] + r6[3]
        Q[4] += h[2] * r6[0] - h[0] * r6[2] + r6[4]
        Q[5] += h[0] * r6[1] - h[1] * r6[0] + r6[5]
        for i in range(3):
            Q[jc + i] += RG[0, i] * r6[3] + RG[1, i] * r6[4] + RG[2, i] * r6[5]
    # hinge torques
    tau = wk.tau
    tel = wk.tel
    tdm = wk.tdm
    tac = wk.tac
    for i in range(6):
        tt, el, dm, ac = _hinge(hinges[i], t, T, q6[i], qd6[i])
        tel[i] = el
        tdm[i] = dm
        if presc[i]:
            tau[i] = 0.0
            tac[i] = 0.0
        else:
            tau[i] = tt
            tac[i] = ac
            Q[6 + i] += tt
    # known / free accelerations
    known = wk.known
    for i in range(12):
        nud[i] = 0.0
        known[i] = False
    for i in range(6):
        if presc[i]:
            known[6 + i] = True
            nud[6 + i] = qdd6[i]
    if tethered:
        for i in range(6):
            known[i] = True
    fidx = wk.fidx
    nf = 0
    for i in range(12):
        if not known[i]:
            fidx[nf] = i
            nf += 1
    if nf > 0:
        Af = wk.Af
        bf = wk.bf
        for a in range(nf):
            ia = fidx[a]
            acc = Q[ia]
            for j in range(12):
                if known[j]:
                    acc -= M[ia, j] * nud[j]
            bf[a] = acc
            for b in range(nf):
                Af[a, b] = M[ia, fidx[b]]
        _solve_inplace(Af, bf, nf, wk.piv)
        for a in range(nf):
            nud[fidx[a]] = bf[a]
    # state derivative
    for i in range(3):
        xdot[i] = R_WB[i, 0] * v[0] + R_WB[i, 1] * v[1] + R_WB[i, 2] * v[2]
    xdot[3] = 0.5 * (-q1 * w[0] - q2 * w[1] - q3 * w[2])
    xdot[4] = 0.5 * (q0 * w[0] - q3 * w[1] + q2 * w[2])
    xdot[5] = 0.5 * (q3 * w[0] + q0 * w[1] - q1 * w[2])
    xdot[6] = 0.5 * (-q2 * w[0] + q1 * w[1] + q0 * w[2])
    for i in range(6):
        xdot[7 + i] = nud[i]
        xdot[13 + i] = qd6[i]
        xdot[19 + i] = nud[6 + i]
    if not want_diag:
        return
    # residual M nud - Q: torques of prescribed angles, tether wrench
    res = wk.res
    for i in range(12):
        acc = -Q[i]
        for j in range(12):
            acc += M[i, j] * nud[j]
        res[i] = acc
    for i in range(6):
        if presc[i]:
            tau[i] = res[6 + i]
            tac[i] = tau[i] - tel[i] - tdm[i]
    for i in range(12):
        diag[i] = nud[i]
    for i in range(6):
        diag[12 + i] = tau[i]
        diag[18 + i] = tel[i]
        diag[24 + i] = tdm[i]
        diag[30 + i] = tac[i]
        diag[42 + i] = res[i] if tethered else 0.0
    for i in range(3):
        diag[36 + i] = Fb[i]
        diag[39 + i] = Mb[i]
    accv = wk.acc6
    for wing in range(2):
        h = hB[wing]
        RG = wk.RG[wing]
        bias = wk.b6[wing]
        jc = 6 + 3 * wing
        # [a_H; Omega'] = J nud + b
        _cross(nud[3:6], h, tmp)          # J[0:3, 3:6] w' = -[h]x w' = w' x h
        for a in range(3):
            accv[a] = nud[a] + tmp[a] + bias[a]
            accv[3 + a] = (nud[3 + a] + RG[a, 0] * nud[jc] + RG[a, 1] * nud[jc + 1] + RG[a, 2] * nud[jc + 2]
                           + bias[3 + a])
        A = wk.A6[wing]
        W0 = wk.W0[wing]
        M6 = wk.M6[wing]
        g6 = wk.g6[wing]
        Wa = wk.Wa
        Wr = wk.Wr
        for a in range(6):
            s1 = W0[a]
            s2 = g6[a]
            for b in range(6):
                s1 += A[a, b] * accv[b]
                s2 += M6[a, b] * accv[b]
            Wa[a] = s1
            Wr[a] = s2
        R = wk.R[wing]
        for a in range(3):
            diag[48 + 3 * wing + a] = R[0, a] * Wa[0] + R[1, a] * Wa[1] + R[2, a] * Wa[2]
            diag[54 + 3 * wing + a] = R[0, a] * Wa[3] + R[1, a] * Wa[4] + R[2, a] * Wa[5]
        _cross(h, Wa[0:3], tmp)
        for a in range(3):
            diag[36 + a] += Wa[a]
            diag[39 + a] += tmp[a] + Wa[3 + a]
        wrel = wk.wrel[wing]
        # recompute c for gravity power: c = R cW
        for a in range(3):
            wk.cB[a] = R[a, 0] * cW[wing, 0] + R[a, 1] * cW[wing, 1] + R[a, 2] * cW[wing, 2]
        _cross(wk.cB, gB, tmp)
        pa = 0.0
        pi_ = 0.0
        pg = 0.0
        for a in range(3):
            pa -= Wa[3 + a] * wrel[a]
            pi_ += Wr[3 + a] * wrel[a]
            pg -= mw * tmp[a] * wrel[a]
        pe = 0.0
        pd = 0.0
        pac = 0.0
        for i in range(3):
            k = 3 * wing + i
            pe -= tel[k] * qd6[k]
            pd -= tdm[k] * qd6[k]
            pac += tac[k] * qd6[k]
        diag[60 + wing] = pa
        diag[62 + wing] = pi_
        diag[64 + wing] = pg
        diag[66 + wing] = pe
        diag[68 + wing] = pd
        diag[70 + wing] = pac


_WORK_SHAPES = {
    "M": (12, 12), "Q": (12,), "nud": (12,), "q6": (6,), "qd6": (6,), "qdd6": (6,), "RWB": (3, 3),
    "gB": (3,), "windB": (3,), "cq": (3,), "cqd": (3,), "cqdd": (3,), "cq0": (3,), "cqd0": (3,), "cqdd0": (3,),
    "t3a": (3,), "t3b": (3,), "t3c": (3,), "Fb": (3,), "Mb": (3,), "R": (2, 3, 3), "G": (3, 3), "RG": (2, 3, 3),
    "RSW": (3, 3), "zero3": (3,), "wrelW": (3,), "wrel": (2, 3), "cB": (3,), "Om": (3,),
    "b6": (2, 6), "RI": (3, 3), "M6": (2, 6, 6), "g6": (2, 6), "A6": (2, 6, 6), "W0": (2, 6),
    "vW": (3,), "oW": (3,), "Fw": (3,), "Mw": (3,), "AW": (6, 6), "R6": (6, 6), "T6": (6, 6), "r6": (6,),
    "Me": (6, 6), "MJ": (6, 9), "tau": (6,), "tel": (6,), "tdm": (6,), "tac": (6,), "Af": (12, 12),
    "bf": (12,), "res": (12,), "acc6": (6,), "Wa": (6,), "Wr": (6,),
    # _geometry's: the mass matrix of the last hinge angles and rates, its key (valid flag, q6, qd6), per wing
    "Mg": (12, 12), "geo": (13,), "c2": (2, 3), "IH2": (2, 3, 3), "biasW2": (2, 3),
    # the RK4 loop's own (_integrate_kernel): state, stage state, stage derivatives, commands, wind, wrench
    "kx": (25,), "kxs": (25,), "kK": (4, 25), "ku": (10,), "kwind": (3,), "kext": (6,), "kdiag": (72,),
}
_WORK_INT = {"cols": (9,), "fidx": (12,), "piv": (12,)}
_WORK_BOOL = {"known": (12,)}

import collections as _collections  # noqa: E402

Work = _collections.namedtuple("Work", list(_WORK_SHAPES) + ["fN"] + list(_WORK_INT) + list(_WORK_BOOL))


def _make_work(n_elements: int) -> Work:
    """The kernel's work arrays; ``fN`` holds one wing's blade-element normal forces (cdam_fast.wing_sample_loads)."""
    arrs = [np.zeros(s) for s in _WORK_SHAPES.values()] + [np.zeros(max(1, int(n_elements)))]
    arrs += [np.zeros(s, dtype=np.int64) for s in _WORK_INT.values()]
    arrs += [np.zeros(s, dtype=np.bool_) for s in _WORK_BOOL.values()]
    return Work(*arrs)


@_fast_njit
def _u_pair(t, T, table, m0, u):
    m = int(math.floor(t / T))
    i = m - m0 + 1
    if i < 1:
        i = 1
    if i > table.shape[0] - 1:
        i = table.shape[0] - 1
    for k in range(5):
        u[k] = table[i - 1, k]
        u[5 + k] = table[i, k]


@_fast_njit
def _check(x, max_w, max_qd, max_v):
    """0 ok, 1 non-finite, 2 body rate, 3 hinge-angle rate, 4 speed (integrator.check_sample)."""
    for i in range(x.shape[0]):
        if not math.isfinite(x[i]):
            return 1
    if math.sqrt(x[10] ** 2 + x[11] ** 2 + x[12] ** 2) > max_w:
        return 2
    for i in range(19, 25):
        if abs(x[i]) > max_qd:
            return 3
    if math.sqrt(x[7] ** 2 + x[8] ** 2 + x[9] ** 2) > max_v:
        return 4
    return 0


@_fast_njit(nogil=True)     # the GIL released: the flight node publishes while a stroke integrates
def _integrate_kernel(x0, t0, h, n_steps, n_per, T, cmd, m0, wind_mode, wind_const, wind_tab,
                      ext_mode, ext_const, ext_tab,
                      mb, Ib, mw, IW, cW, hB, RBS, g, hinges, presc, hov, phim, phia,
                      aero_on, r, dr, ch, fl, ft, co, ek, amA, amB, amS, rho, bc, Lb, tethered,
                      max_w, max_qd, max_v, want_diag, wk, T_out, X_out, D_out, status, x_bad):
    """The RK4 loop. Fills T_out (n+1,), X_out (n+1, 25), D_out (n+1, 72) (if want_diag); status =
    (code, sample) with code 0 ok, 1-4 see _check, 5 non-finite derivative; x_bad the offending sample."""
    x = wk.kx           # the kernel allocates nothing (compiled without reference counting: _fast_njit)
    for i in range(25):
        x[i] = x0[i]
    xs = wk.kxs
    K = wk.kK
    u = wk.ku
    wind = wk.kwind
    ext = wk.kext
    for i in range(3):
        wind[i] = 0.0
    for i in range(6):
        ext[i] = 0.0
    dummy = wk.kdiag
    wk.geo[0] = 0.0     # the mass matrix of _geometry: computed afresh at the first stage
    twoN = 2 * n_per
    status[0] = 0
    status[1] = -1
    nq = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + x[6] ** 2)
    if math.isfinite(nq) and nq > 0:
        for i in range(3, 7):
            x[i] /= nq
    for n in range(n_steps + 1):
        t = t0 + n * h
        code = _check(x, max_w, max_qd, max_v)
        if code != 0:
            status[0] = code
            status[1] = n
            for i in range(25):
                x_bad[i] = x[i]
            return
        # the four RK4 stages through a single call site of the right-hand side (keeps the compiled
        # code, and the compile time, small: 11 s instead of 26 s with four call sites)
        for stage in range(4):
            if stage == 0:
                ts = t
                for i in range(25):
                    xs[i] = x[i]
            elif stage == 3:
                ts = t + h
                for i in range(25):
                    xs[i] = x[i] + h * K[2, i]
            else:
                ts = t + 0.5 * h
                for i in range(25):
                    xs[i] = x[i] + 0.5 * h * K[stage - 1, i]
            wstage = 0 if stage == 0 else (2 if stage == 3 else 1)
            _u_pair(ts, T, cmd, m0, u)
            if wind_mode == 1:
                for i in range(3):
                    wind[i] = wind_const[i]
            elif wind_mode == 2:
                for i in range(3):
                    wind[i] = wind_tab[n, wstage, i]
            if ext_mode == 1:
                for i in range(6):
                    ext[i] = ext_const[i]
            elif ext_mode == 2:
                for i in range(6):
                    ext[i] = ext_tab[n, wstage, i]
            jph = (2 * n + wstage) % twoN
            first = stage == 0
            if first and want_diag:
                drow = D_out[n]
            else:
                drow = dummy
            _rhs(ts, xs, jph, u, wind, ext, mb, Ib, mw, IW, cW, hB, RBS, g, hinges, presc, hov, phim, phia, T,
                 aero_on, r, dr, ch, fl, ft, co, ek, amA, amB, amS, rho, bc, Lb, tethered, K[stage], drow, first, wk)
            if first:
                for i in range(6):
                    if presc[i]:
                        x[13 + i] = wk.q6[i]
                        x[19 + i] = wk.qd6[i]
                code = _check(x, max_w, max_qd, max_v)
                if code == 0:
                    for i in range(25):
                        if not math.isfinite(K[0, i]):
                            code = 5
                if code != 0:
                    status[0] = code
                    status[1] = n
                    for i in range(25):
                        x_bad[i] = x[i]
                    return
                T_out[n] = t
                for i in range(25):
                    X_out[n, i] = x[i]
                if n == n_steps:
                    return
        for i in range(25):
            x[i] = x[i] + (h / 6.0) * (K[0, i] + 2.0 * K[1, i] + 2.0 * K[2, i] + K[3, i])
        nq = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + x[6] ** 2)
        if math.isfinite(nq) and nq > 0:
            for i in range(3, 7):
                x[i] /= nq


@_fast_njit
def _rhs_once(t, x, u, wind, ext, mb, Ib, mw, IW, cW, hB, RBS, g, hinges, presc, hov, phim, phia, T,
              aero_on, r, dr, ch, fl, ft, co, ek, amA, amB, amS, rho, bc, Lb, tethered, wk, xdot, diag):
    """One right-hand-side evaluation with its diagnostics (hover kinematics in hov[0])."""
    _rhs(t, x, 0, u, wind, ext, mb, Ib, mw, IW, cW, hB, RBS, g, hinges, presc, hov, phim, phia, T,
         aero_on, r, dr, ch, fl, ft, co, ek, amA, amB, amS, rho, bc, Lb, tethered, xdot, diag, True, wk)


def _added_mass_sums(r, amA, amB) -> np.ndarray:
    """Per wing (sum amA, sum amA r, sum amA r^2, sum amB, sum amB r) with the element loops of the kernel's order."""
    out = np.zeros((2, 5))
    for w in range(2):
        sA = sAr = sAr2 = sB = sBr = 0.0
        for j in range(r.shape[0]):
            aj, bj = float(amA[w, j]), float(amB[w, j])
            sA += aj
            sAr += aj * r[j]
            sAr2 += aj * r[j] * r[j]
            sB += bj
            sBr += bj * r[j]
        out[w] = (sA, sAr, sAr2, sB, sBr)
    return out


class FastDynamics:
    """Packed, compiled dynamics for one :class:`~flap_ros.core.dynamics.DynamicsParams`.

    Pack once, integrate many times (e.g. stroke by stroke in the physics node)::

        fd = FastDynamics(params)
        tr = fd.integrate(x0, t0, n_steps, commands)

    Raises ``TypeError`` for an aerodynamic model or wind the compiled path does not support.
    """

    def __init__(self, params: DynamicsParams):
        self.params = params
        morph = params.morphology
        aero = params.aero
        if isinstance(aero, Vacuum):
            self.aero_on = False
            geom_arrays = tuple(np.zeros(1) for _ in range(5))
            co = np.zeros((2, 11))
            amA = np.zeros((2, 1))
            amB = np.zeros((2, 1))
            bc = np.zeros(0)
            rho, Lb = 0.0, 1.0
        elif isinstance(aero, CdamAero):
            self.aero_on = True
            gm = aero.geometry
            geom_arrays = tuple(np.array(a, dtype=float) for a in (gm.r_m, gm.dr_m, gm.chord_m, gm.x_le_m, gm.x_te_m))
            rho = float(aero.rho_kg_m3)
            co = np.stack([cdam_fast.coefficient_vector(aero.coeffs(s)) for s in frames.SIDES])
            f_A, f_B = cdam.added_mass_factors(gm, rho)
            amA = np.stack([f_A * aero.coeffs(s).A_1 for s in frames.SIDES])
            amB = np.stack([f_B * aero.coeffs(s).A_2 for s in frames.SIDES])
            b = aero.body_coeffs if aero.body else None
            bc = (np.array([b.c_lift, b.c_drag_0, b.c_drag_90, b.x_p_hat, b.z_p_hat]) if b is not None
                  else np.zeros(0))
            Lb = float(aero.length_m)
        else:
            raise TypeError(f"the compiled integrator supports Vacuum and CdamAero aerodynamics, not "
                            f"{type(aero).__name__}; use flap_ros.core.integrator.integrate")
        wind = params.wind
        if wind is None:
            self.wind_mode = 0
        elif isinstance(wind, np.ndarray):
            self.wind_mode = 1
        elif callable(wind) and getattr(wind, "spatially_uniform", False):
            self.wind_mode = 2
        else:
            raise TypeError("the compiled integrator supports no wind, a constant wind or a spatially uniform "
                            "wind callable (attribute spatially_uniform = True); use "
                            "flap_ros.core.integrator.integrate for a general wind field")
        # the blade elements' constant factors of each wing (cdam_fast.element_factors), once per insect
        ek = np.zeros((2, cdam_fast.N_ELEMENT_FACTORS, geom_arrays[0].size))
        for k in range(2):
            cdam_fast.element_factors(geom_arrays[1], geom_arrays[2], geom_arrays[3], geom_arrays[4],
                                      np.ascontiguousarray(co[k]), rho, ek[k])
        props = [wing_mass_properties(morph, s) for s in frames.SIDES]
        w_ = lambda a: np.array(a, dtype=float)   # noqa: E731  (writable, C-contiguous: one numba specialization)
        self._static = dict(
            mb=morph.body_mass_kg, Ib=w_(morph.body_inertia_B_kg_m2), mw=morph.wing_mass_kg,
            IW=np.ascontiguousarray(np.stack([p[2] for p in props])),
            cW=np.ascontiguousarray(np.stack([p[1] for p in props])),
            hB=np.ascontiguousarray(np.stack([p[3] for p in props])),
            RBS=w_(morph.R_BS), g=float(params.gravity_m_s2),
            hinges=w_(pack_hinges(*params.hinges)), presc=np.array(params.prescribed_mask, dtype=np.bool_),
            phim=np.array([hr.phi_mean for hr in params.hover]), phia=np.array([hr.phi_amplitude for hr in params.hover]),
            aero_on=self.aero_on, r=geom_arrays[0], dr=geom_arrays[1], ch=geom_arrays[2], fl=geom_arrays[3],
            ft=geom_arrays[4], co=np.ascontiguousarray(co), ek=ek, amA=np.ascontiguousarray(amA),
            amB=np.ascontiguousarray(amB), amS=_added_mass_sums(geom_arrays[0], amA, amB), rho=rho, bc=bc, Lb=Lb, tethered=bool(params.tethered),
        )
        self._hov_cache = {}
        self._work = _make_work(geom_arrays[0].size)

    def hover_table(self, t0: float) -> np.ndarray:
        """Hover angles, rates, accelerations at the 2N stage phases ``t0 + j h/2``, shape (2N, 2, 3, 3)."""
        p = self.params
        N = p.steps_per_stroke
        T = p.period_s
        key = round((t0 / T - math.floor(t0 / T)) * 2 * N * 1e6)
        tab = self._hov_cache.get(key)
        if tab is None:
            ts = t0 + np.arange(2 * N) * (0.5 * p.step_s)
            tab = np.empty((2 * N, 2, 3, 3))
            for k in range(2):
                ang, rat, acc = (np.asarray(a, float) for a in p.kinematics[k].evaluate(ts))
                tab[:, k, 0, :] = ang.T
                tab[:, k, 1, :] = rat.T
                tab[:, k, 2, :] = acc.T
            if len(self._hov_cache) > 8:
                self._hov_cache.clear()
            self._hov_cache[key] = tab
        return tab

    def f(self, t: float, x, u=None, wind_W=None) -> np.ndarray:
        """Compiled ``flap_ros.core.dynamics.f(t, x, u, params)`` (same result to round-off), for fast
        finite-difference linearization. ``wind_W`` (3,) overrides the wind at this instant (needed for a
        spatially uniform callable wind, which is otherwise sampled from ``params.wind(t, p)``)."""
        return self.evaluate(t, x, u, wind_W)[0]

    def evaluate(self, t: float, x, u=None, wind_W=None):
        """``(xdot (25,), diag (72,))`` at ``(t, x, u)``; ``diag`` columns: :data:`DIAG_LAYOUT`."""
        from flap_ros.core.commands import as_command_pair
        p = self.params
        x = np.array(x, dtype=float).reshape(N_STATE)
        u = np.concatenate(as_command_pair(u)).astype(float)
        if wind_W is None:
            w = p.wind
            wind_W = np.zeros(3) if w is None else (np.array(w, float) if isinstance(w, np.ndarray)
                                                    else np.array(w(float(t), x[SL.p]), float))
        hov = np.empty((1, 2, 3, 3))
        for k in range(2):
            ang, rat, acc = (np.asarray(a, float).reshape(3) for a in p.kinematics[k].evaluate(float(t)))
            hov[0, k, 0], hov[0, k, 1], hov[0, k, 2] = ang, rat, acc
        xdot = np.empty(N_STATE)
        diag = np.empty(N_DIAG)
        st = self._static
        e = p.external_wrench_B
        ext = np.zeros(6) if e is None else (np.array(e, float) if isinstance(e, np.ndarray)
                                             else np.array(e(float(t)), float).reshape(6))
        _rhs_once(float(t), x, u, np.array(wind_W, dtype=float), ext, st["mb"], st["Ib"], st["mw"], st["IW"], st["cW"],
                  st["hB"], st["RBS"], st["g"], st["hinges"], st["presc"], hov, st["phim"], st["phia"], p.period_s,
                  st["aero_on"], st["r"], st["dr"], st["ch"], st["fl"], st["ft"], st["co"], st["ek"], st["amA"], st["amB"],
                  st["amS"], st["rho"], st["bc"], st["Lb"], st["tethered"], self._work, xdot, diag)
        return xdot, diag

    def integrate(self, x0, t0: float = 0.0, n_steps: int | None = None, commands=None, u_before=None,
                  diagnostics: bool = True) -> Trajectory:
        """Same contract as :func:`flap_ros.core.integrator.integrate` (see there).

        ``diagnostics=False`` skips the per-sample torques/loads/powers (their arrays are NaN).
        """
        p = self.params
        x, n_steps = check_integration_args(p, x0, n_steps)
        m0, table, sats = prepare_commands(p, t0, n_steps, commands, u_before)
        T_out, X_out, D_out = self.integrate_raw(x, t0, n_steps, m0, table, diagnostics, sats)
        return _trajectory(T_out, X_out, D_out if diagnostics else None, table, sats, m0, p.steps_per_stroke)

    def integrate_raw(self, x, t0: float, n_steps: int, m0: int, table, diagnostics: bool = True, sats=None):
        """The kernel's own arrays ``(T_out (n+1,), X_out (n+1, 25), D_out (n+1, 72))`` (``D_out``: columns
        :data:`DIAG_LAYOUT`; one NaN row when ``diagnostics`` is False) for an already prepared command
        ``table`` (:func:`flap_ros.core.integrator.prepare_commands`: row 0 the command before stroke ``m0``)
        from a (25,) float state ``x``: :meth:`integrate` without building a :class:`Trajectory`, for callers
        that integrate stroke by stroke (:class:`flap_ros.core.physics_stepper.PhysicsStepper`). Raises
        :class:`IntegrationError` as :meth:`integrate` does, with the arrays up to the last valid sample
        as its ``raw`` attribute (``sats``: the table's saturation flags for its partial trajectory)."""
        p = self.params
        h = p.step_s
        wind_const = np.zeros(3)
        wind_tab = np.zeros((1, 3, 3))
        wind_mode = 0 if _held_nothing(p.wind) else self.wind_mode
        if wind_mode == 1:
            wind_const = np.array(p.wind, dtype=float)
        elif wind_mode == 2:
            ts = t0 + np.arange(n_steps + 1) * h
            if hasattr(p.wind, "table"):        # a held signal: all stage times at once (same values)
                wind_tab = np.ascontiguousarray(p.wind.table(ts[:, None] + np.array([0.0, 0.5 * h, h])[None, :]))
            else:
                wind_tab = np.empty((n_steps + 1, 3, 3))
                p0 = x[SL.p].copy()
                for n, tn in enumerate(ts):
                    for s_, dt in enumerate((0.0, 0.5 * h, h)):
                        wind_tab[n, s_] = np.asarray(p.wind(tn + dt, p0), float)
        ext_mode, ext_const, ext_tab = 0, np.zeros(6), np.zeros((1, 3, 6))
        e = None if _held_nothing(p.external_wrench_B) else p.external_wrench_B
        if isinstance(e, np.ndarray):
            ext_mode, ext_const = 1, np.array(e, dtype=float)
        elif e is not None and hasattr(e, "table"):
            ext_mode = 2
            tn = t0 + np.arange(n_steps + 1) * h
            ext_tab = np.ascontiguousarray(e.table(np.stack([tn, tn + 0.5 * h, tn + h], axis=1)))
        elif e is not None:
            ext_mode = 2
            ext_tab = np.empty((n_steps + 1, 3, 6))
            for n in range(n_steps + 1):
                tn = t0 + n * h
                for s_, tt in enumerate((tn, tn + 0.5 * h, tn + h)):
                    ext_tab[n, s_] = np.asarray(e(tt), float).reshape(6)
        T_out = np.full(n_steps + 1, np.nan)
        X_out = np.full((n_steps + 1, N_STATE), np.nan)
        D_out = np.full((n_steps + 1 if diagnostics else 1, N_DIAG), np.nan)
        status = np.zeros(2, dtype=np.int64)
        x_bad = np.zeros(N_STATE)
        st = self._static
        _integrate_kernel(x, float(t0), float(h), n_steps, p.steps_per_stroke, p.period_s,
                          np.ascontiguousarray(table), int(m0), wind_mode, wind_const, wind_tab,
                          ext_mode, ext_const, ext_tab,
                          st["mb"], st["Ib"], st["mw"], st["IW"], st["cW"], st["hB"], st["RBS"], st["g"],
                          st["hinges"], st["presc"], self.hover_table(t0), st["phim"], st["phia"],
                          st["aero_on"], st["r"], st["dr"], st["ch"], st["fl"], st["ft"], st["co"], st["ek"], st["amA"],
                          st["amB"], st["amS"], st["rho"], st["bc"], st["Lb"], st["tethered"],
                          p.max_body_rate_rad_s, p.max_wing_rate_rad_s, p.max_speed_m_s, bool(diagnostics),
                          self._work, T_out, X_out, D_out, status, x_bad)
        code, n_bad = int(status[0]), int(status[1])
        if code != 0:
            from flap_ros.core.integrator import check_sample
            tr = _trajectory(T_out, X_out, D_out if diagnostics else None, table,
                             list(sats) if sats is not None else [None] * (len(table) - 1), m0, p.steps_per_stroke)
            t_bad = t0 + n_bad * h
            bad = check_sample(t_bad, x_bad, p) if code != 5 else None
            if bad is None:
                bad = ("dx/dt", float("nan"), "non-finite derivative")
            raise IntegrationError(t_bad, *bad, trajectory=tr.truncated(n_bad),
                                   raw=(T_out[:n_bad], X_out[:n_bad], D_out[:n_bad] if diagnostics else D_out))
        return T_out, X_out, D_out


def _held_nothing(signal) -> bool:
    """Whether ``signal`` is a held signal (:class:`flap_ros.core.lockstep.HeldSignal`: a ``table`` and a length)
    that holds no sample yet, so zero at every time: the kernel then runs without its table (the same zeros)."""
    return hasattr(signal, "table") and hasattr(signal, "__len__") and len(signal) == 0


def _trajectory(T_out, X_out, D_out, table, sats, m0, spst) -> Trajectory:
    n = T_out.size
    if D_out is None:
        D_out = np.full((n, N_DIAG), np.nan)
    L = DIAG_LAYOUT
    power = {k[2:]: D_out[:, L[k]].copy() for k in ("p_aero", "p_inertial", "p_gravity", "p_elastic",
                                                     "p_damping", "p_actuator")}
    return Trajectory(t=T_out, x=X_out, nudot=D_out[:, L["nudot"]].copy(), tau=D_out[:, L["tau"]].copy(),
                      tau_elastic=D_out[:, L["tau_elastic"]].copy(), tau_damping=D_out[:, L["tau_damping"]].copy(),
                      tau_active=D_out[:, L["tau_active"]].copy(), aero_wrench_B=D_out[:, L["aero_wrench_B"]].copy(),
                      tether_wrench_B=D_out[:, L["tether_wrench_B"]].copy(),
                      F_aero_W=D_out[:, L["F_aero_W"]].reshape(n, 2, 3).copy(),
                      M_aero_W=D_out[:, L["M_aero_W"]].reshape(n, 2, 3).copy(), power=power,
                      commands=table[1:].copy(), saturation=sats, first_stroke=m0, steps_per_stroke=spst)


def integrate_fast(params: DynamicsParams, x0, t0: float = 0.0, n_steps: int | None = None, commands=None,
                   u_before=None, diagnostics: bool = True) -> Trajectory:
    """Compiled equivalent of :func:`flap_ros.core.integrator.integrate` (packs ``params`` each call;
    keep a :class:`FastDynamics` to integrate repeatedly)."""
    return FastDynamics(params).integrate(x0, t0, n_steps, commands, u_before, diagnostics)


def warm_up() -> float:
    """Compile (or load from the cache) the kernel on a tiny problem; returns the seconds it took."""
    import time
    from flap_ros.core.dynamics import MassProperties, initial_state
    from flap_ros.core.kinematics import HoverKinematics
    t = time.perf_counter()
    hk = HoverKinematics.from_degrees(139.0, 135.0, 0.0, 90.0, 100.0, rotation_fraction=0.2)
    par = DynamicsParams(MassProperties.bumblebee(), hk.wing_kinematics(), steps_per_stroke=4)
    FastDynamics(par).integrate(initial_state(par), 0.0, 2)
    return time.perf_counter() - t


def kernels_cached() -> bool:
    """Whether the compiled integrator is in numba's on-disk cache already (False: the first run in this
    environment compiles it, which takes tens of seconds; a caller may say so). True when it cannot tell."""
    try:
        return Path(_integrate_kernel._cache._cache_file._index_path).is_file()
    except AttributeError:          # another numba's internals: assume nothing to say
        return True
