r"""Frames and angles: the one place where flap_ros's conventions are defined (thesis eq. 2.4-2.11).

Frames (all right-handed; rotation matrices ``R_AB`` map coordinates in frame B to frame A,
``v_A = R_AB @ v_B``):

W  world: x forward (horizontal), y left, z up (REP-103 ``world``). Gravity is ``-g e_z``.
B  body: x toward the head along the body's long axis, y left, z dorsal (REP-103 ``body``).
S  stroke plane (shared by both wings, fixed to the body): s_x in the stroke plane pointing
   forward (toward the head side), s_y left, s_z the stroke-plane normal on the dorsal side.
   ``R_BS = Ry(beta_B)`` where ``beta_B = body_pitch + stroke_plane_angle`` is the angle between the
   body x axis and s_x (45 deg in hover: body pitch chi = 45 deg, stroke-plane angle 0).
WL, WR  left and right wing: x chordwise toward the leading edge, y spanwise from the hinge to the
   tip, z = x cross y the wing normal (dorsal for the left wing at zero angles, ventral for the right).
   The feathering (rotation) axis is the wing y axis; blade-element points lie at (0, r, 0).

Angles of one wing (thesis: positional phi, elevation theta, feathering eta):
- phi   positional angle, sweep in the stroke plane, positive toward the head;
- theta elevation (deviation) angle out of the stroke plane, positive toward s_z (dorsal);
- eta   feathering: angle of the chord (leading edge) above the stroke plane about the span,
        eta = 0 wing flat with the leading edge toward the head, 90 deg perpendicular to the
        stroke plane, positive leading edge up.

    R_S,WL = Rz(-phi) Rx(theta) Ry(-eta)
    R_S,WR = Rz(+phi) Rx(-theta) Ry(-eta) Rx(pi)      (the mirror image of the left wing)

Body attitude: body pitch chi is the angle of body x above the horizontal (nose up positive); a
nose-up attitude without roll and yaw is ``R_WB = Ry(-chi)``. In general the attitude is a unit
quaternion q = (q1, q2, q3, q4) = (w, x, y, z) with ``R_WB = R(q)`` and eq. 2.40 for its rate.
The stroke-plane angle is the inclination of the stroke plane to the horizontal, positive when its
front end is lower (normal tilted forward, as in forward flight).

Relation to the thesis (eq. 2.4-2.9): the thesis' stroke-plane and wing frames put x along the
stroke-plane normal, so its feathering angle is measured from the perpendicular position
(eta_thesis = 90 deg - eta) and its sweep is a rotation about that normal; we keep its order of
rotations (sweep, then elevation, then feathering about the span). The mapping of the public CFD
data's (WABBIT/FLUSI) angles lives in :mod:`flap_ros.fit.cfd_wabbit`.

Everything here is vectorised: angle arguments may be arrays of any shape ``(...)``, matrices come
back with shape ``(..., 3, 3)``.
"""
from __future__ import annotations

import numpy as np

LEFT = "left"
RIGHT = "right"
SIDES = (LEFT, RIGHT)

_EX = np.array([1.0, 0.0, 0.0])
_EY = np.array([0.0, 1.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])


def rot_x(a) -> np.ndarray:
    """Active rotation by angle ``a`` (rad) about x, shape ``(..., 3, 3)``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a) -> np.ndarray:
    """Active rotation by angle ``a`` (rad) about y, shape ``(..., 3, 3)``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a) -> np.ndarray:
    """Active rotation by angle ``a`` (rad) about z, shape ``(..., 3, 3)``."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def skew(v) -> np.ndarray:
    """Cross-product matrix ``[v]x`` with ``skew(v) @ u == cross(v, u)``, shape ``(..., 3, 3)``."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def side_sign(side: str) -> float:
    """+1 for the left wing, -1 for the right wing (the body-y sign of its hinge)."""
    if side == LEFT:
        return 1.0
    if side == RIGHT:
        return -1.0
    raise ValueError(f"wing side must be 'left' or 'right', got {side!r}")


def R_BS(body_pitch_rad, stroke_plane_rad=0.0) -> np.ndarray:
    """Stroke-plane frame in the body frame: ``Ry(body_pitch + stroke_plane)``, shape ``(..., 3, 3)``."""
    return rot_y(np.asarray(body_pitch_rad, float) + np.asarray(stroke_plane_rad, float))


def R_WB_pitch(body_pitch_rad) -> np.ndarray:
    """Body attitude for a nose-up pitch ``chi`` (rad) without roll or yaw: ``Ry(-chi)``."""
    return rot_y(-np.asarray(body_pitch_rad, float))


def R_SW(side: str, phi, theta, eta) -> np.ndarray:
    """Wing frame in the stroke-plane frame for wing angles (rad), shape ``(..., 3, 3)``.

    Left: ``Rz(-phi) Rx(theta) Ry(-eta)``; right: ``Rz(phi) Rx(-theta) Ry(-eta) Rx(pi)``
    (evaluated in closed form; ``tests/core/test_frames.py`` checks it against the product).
    """
    s = side_sign(side)
    a = -s * np.asarray(phi, float)
    b = s * np.asarray(theta, float)
    e = -np.asarray(eta, float)
    ca, sa, cb, sb, ce, se = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(e), np.sin(e)
    out = np.empty(np.broadcast(a, b, e).shape + (3, 3))
    # Rz(a) Rx(b) Ry(e)
    out[..., 0, 0] = ca * ce - sa * sb * se
    out[..., 0, 1] = -sa * cb
    out[..., 0, 2] = ca * se + sa * sb * ce
    out[..., 1, 0] = sa * ce + ca * sb * se
    out[..., 1, 1] = ca * cb
    out[..., 1, 2] = sa * se - ca * sb * ce
    out[..., 2, 0] = -cb * se
    out[..., 2, 1] = sb
    out[..., 2, 2] = cb * ce
    if s < 0:  # right multiplication by Rx(pi) flips columns y and z
        out[..., :, 1:] *= -1.0
    return out


def cross3(a, b) -> np.ndarray:
    """Cross product of (..., 3) arrays (faster than ``np.cross`` for small arrays)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], -1)


def wing_angular_velocity_W(side: str, angles, rates, accels=None):
    """Angular velocity (and acceleration) of a wing relative to the body, in its wing frame.

    Parameters
    ----------
    side : 'left' or 'right'
    angles, rates, accels : array_like, shape (3, ...)
        (phi, theta, eta) in rad, their rates in rad/s and second derivatives in rad/s^2.

    Returns
    -------
    omega_W : ndarray, shape (..., 3)
        Relative angular velocity of the wing w.r.t. the body, wing-frame components (rad/s).
    omegadot_W : ndarray, shape (..., 3)
        Time derivative of ``omega_W``'s components (rad/s^2); only when ``accels`` is given.
        (Because d/dt of a vector's components in its own rotating frame differ from the inertial
        derivative only by omega x omega = 0, this is also the relative angular acceleration.)

    Notes
    -----
    Thesis eq. 2.10 and 2.41-2.42 in our conventions. With ``R_SW = Rz(a) Rx(b) Ry(-eta) C``,
    ``a = -s phi``, ``b = s theta`` (s = +1 left, -1 right) and ``C`` = I or Rx(pi):
    ``omega_W = C^T [Ry(eta) Rx(-b) (a' e_z) + Ry(eta) (b' e_x) - eta' e_y]``.
    """
    s = side_sign(side)
    phi, theta, eta = (np.asarray(v, float) for v in angles)
    dphi, dtheta, deta = (np.asarray(v, float) for v in rates)
    a_dot, b, b_dot = -s * dphi, s * theta, s * dtheta
    ce, se = np.cos(eta), np.sin(eta)
    cb, sb = np.cos(b), np.sin(b)
    # Rx(-b) e_z = (0, sin b, cos b); Ry(eta) (x, y, z) = (ce x + se z, y, -se x + ce z)
    u = np.stack([se * cb * a_dot, sb * a_dot, ce * cb * a_dot], -1)       # Ry(eta) Rx(-b) e_z a'
    w = np.stack([ce * b_dot, np.zeros_like(b_dot), -se * b_dot], -1)        # Ry(eta) e_x b'
    omega = u + w
    omega[..., 1] -= deta
    if s < 0:  # C = Rx(pi): (x, y, z) -> (x, -y, -z)
        omega = omega * np.array([1.0, -1.0, -1.0])
    if accels is None:
        return omega
    ddphi, ddtheta, ddeta = (np.asarray(v, float) for v in accels)
    a_dd, b_dd = -s * ddphi, s * ddtheta
    # derivatives of the components above
    du = np.stack([
        ce * deta * cb * a_dot - se * sb * b_dot * a_dot + se * cb * a_dd,
        cb * b_dot * a_dot + sb * a_dd,
        -se * deta * cb * a_dot - ce * sb * b_dot * a_dot + ce * cb * a_dd,
    ], -1)
    dw = np.stack([-se * deta * b_dot + ce * b_dd, np.zeros_like(b_dd), -ce * deta * b_dot - se * b_dd], -1)
    omegadot = du + dw
    omegadot[..., 1] -= ddeta
    if s < 0:
        omegadot = omegadot * np.array([1.0, -1.0, -1.0])
    return omega, omegadot


# ----------------------------------------------------------------------------------------------
# quaternions (scalar first), eq. 2.40


def quat_to_R(q) -> np.ndarray:
    """Rotation matrix ``R_WB`` of unit quaternion(s) ``q = (w, x, y, z)``, shape ``(..., 3, 3)``."""
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def R_to_quat(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (single matrix)."""
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        S = np.sqrt(tr + 1.0) * 2
        q = np.array([0.25 * S, (R[2, 1] - R[1, 2]) / S, (R[0, 2] - R[2, 0]) / S, (R[1, 0] - R[0, 1]) / S])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        S = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = np.array([(R[2, 1] - R[1, 2]) / S, 0.25 * S, (R[0, 1] + R[1, 0]) / S, (R[0, 2] + R[2, 0]) / S])
    elif R[1, 1] > R[2, 2]:
        S = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = np.array([(R[0, 2] - R[2, 0]) / S, (R[0, 1] + R[1, 0]) / S, 0.25 * S, (R[1, 2] + R[2, 1]) / S])
    else:
        S = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = np.array([(R[1, 0] - R[0, 1]) / S, (R[0, 2] + R[2, 0]) / S, (R[1, 2] + R[2, 1]) / S, 0.25 * S])
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quat_rate(q, w_WB_B) -> np.ndarray:
    """Quaternion derivative for body angular velocity ``w_WB_B`` (body frame, rad/s), eq. 2.40."""
    q = np.asarray(q, float)
    wx, wy, wz = (np.asarray(w_WB_B, float)[..., i] for i in range(3))
    q1, q2, q3, q4 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return 0.5 * np.stack([
        -q2 * wx - q3 * wy - q4 * wz,
        q1 * wx - q4 * wy + q3 * wz,
        q4 * wx + q1 * wy - q2 * wz,
        -q3 * wx + q2 * wy + q1 * wz,
    ], -1)


def quat_to_euler_rpy(q) -> np.ndarray:
    """Roll, pitch, yaw (rad; ZYX, REP-103) of quaternion(s) ``q``, shape ``(..., 3)``.

    Note REP-103 pitch is positive nose *down*; the thesis' body pitch chi is ``-pitch``.
    """
    q = np.asarray(q, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], -1)


def euler_rpy_to_quat(roll, pitch, yaw) -> np.ndarray:
    """Quaternion (w, x, y, z) of ZYX roll, pitch, yaw (rad)."""
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], -1)


def hinge_B(side: str, hinge_left_B) -> np.ndarray:
    """Hinge position of the given wing in the body frame, from the left hinge (mirror y -> -y)."""
    h = np.array(hinge_left_B, float)
    h[1] *= side_sign(side)
    return h
