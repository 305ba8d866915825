r"""Reader for a WABBIT/FLUSI CFD case and the one mapping of its conventions to flap_ros's.

A case directory (e.g. the public bumblebee case ``cfd_bumblebee_forward_wabbit`` of adaptive-cfd/QSM-insects,
``example_CFD_data/``) holds ``kinematics.t``,
``forces_{left,right}wing.t``, ``forces_body.t``, ``moments_{left,right}wing.t``, ``aero_power.t``,
``meanflow.t``, ``PARAMS.ini`` and the wing shape named there (``WingShape=from_file::...``).
Quantities are normalised with rho = 1, wing length R = 1 and wingbeat frequency f = 1.

Conventions of the data (Engels et al. 2016, SISC), with *passive* elementary matrices
``P_x(a) = R_x(a)^T`` etc.:

    M_g2b       = P_x(psi) P_y(beta) P_z(gamma)
    M_b2s(left) = P_y(eta_s),        M_b2s(right) = P_x(pi) P_y(eta_s)
    M_b2w(left) = P_y(alpha) P_z(theta) P_x(phi) M_b2s
    M_b2w(right)= P_y(-alpha) P_z(theta) P_x(-phi) M_b2s

Their stroke frame has x along the stroke-plane normal. The body frame (x head, y left, z dorsal)
and the wing frame (x toward the leading edge, y span, z normal) are the same as ours. Equating
``R_BW = M_b2w^T`` with ours, ``R_BS(beta_B) R_SW(phi, theta, eta)`` (:mod:`flap_ros.core.frames`),
gives for both wings

    phi = -phi_wabbit,   theta = -theta_wabbit,   eta = pi/2 - alpha_wabbit,
    beta_B = pi/2 + eta_s   (body-relative stroke-plane angle),
    body pitch chi = -beta,  stroke-plane angle = beta_B - chi,

which :func:`to_flap_angles` implements and ``tests/fit/test_cfd_wabbit.py`` verifies against
the data's own matrices and angular velocities.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flap_ros.core import frames as F


class CfdDataError(ValueError):
    """A CFD case file is missing, malformed or incomplete; the message names the file and line."""


def read_table(path: Path, min_columns: int, header_lines: int | None = None) -> np.ndarray:
    """Read a whitespace table of floats (first column time); strict.

    Lines starting with ``%`` or ``#`` are headers/comments. Every data line must have at least
    ``min_columns`` finite numbers; otherwise :class:`CfdDataError` names the file and line.
    """
    path = Path(path)
    if not path.is_file():
        raise CfdDataError(f"{path}: file not found")
    rows = []
    width = None
    with path.open() as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s[0] in "%#":
                continue
            parts = s.split()
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise CfdDataError(f"{path}:{lineno}: not a number in {s[:80]!r}") from None
            if len(vals) < min_columns:
                raise CfdDataError(f"{path}:{lineno}: expected at least {min_columns} columns, got {len(vals)}")
            if width is None:
                width = len(vals)
            vals = vals[:width] if len(vals) >= width else vals
            if len(vals) != width:
                raise CfdDataError(f"{path}:{lineno}: expected {width} columns like the first line, got {len(vals)}")
            if not all(math.isfinite(v) for v in vals[:min_columns]):
                raise CfdDataError(f"{path}:{lineno}: non-finite value (NaN or inf)")
            rows.append(vals)
    if not rows:
        raise CfdDataError(f"{path}: no data lines")
    return np.array(rows)


def _read_params(path: Path) -> dict:
    """Key=value pairs of a WABBIT INI file (last value wins; comments after ';' stripped)."""
    out = {}
    section = ""
    for line in Path(path).read_text().splitlines():
        s = line.split(";")[0].strip()
        if not s or s.startswith("%") or s.startswith("#"):
            continue
        m = re.match(r"^\[(.*)\]$", s)
        if m:
            section = m.group(1).strip()
            continue
        if "=" in s:
            k, v = s.split("=", 1)
            out[k.strip()] = v.strip()
            out[f"{section}.{k.strip()}"] = v.strip()
    return out


def _vec3(params: dict, key: str, path: Path) -> np.ndarray:
    if key not in params:
        raise CfdDataError(f"{path}: missing key {key}")
    try:
        v = np.array([float(x) for x in params[key].split()])
    except ValueError:
        raise CfdDataError(f"{path}: key {key} is not three numbers: {params[key]!r}") from None
    if v.shape != (3,):
        raise CfdDataError(f"{path}: key {key} must hold three numbers, got {params[key]!r}")
    return v


# ----------------------------------------------------------------------------------------------
# conventions


def wabbit_R_GB(psi, beta, gamma) -> np.ndarray:
    """Body-to-global rotation of the data, ``M_g2b^T = R_z(gamma) R_y(beta) R_x(psi)``, (..., 3, 3)."""
    return F.rot_z(gamma) @ F.rot_y(beta) @ F.rot_x(psi)


def wabbit_R_BW(side: str, eta_s, alpha, phi, theta) -> np.ndarray:
    """Wing-to-body rotation ``M_b2w^T`` of the data for one wing, (..., 3, 3) (module docstring)."""
    if side == F.LEFT:
        return F.rot_y(eta_s) @ F.rot_x(phi) @ F.rot_z(theta) @ F.rot_y(alpha)
    if side == F.RIGHT:
        return F.rot_y(eta_s) @ F.rot_x(np.pi) @ F.rot_x(-phi) @ F.rot_z(theta) @ F.rot_y(-alpha)
    raise ValueError(f"side must be 'left' or 'right', got {side!r}")


def to_flap_angles(alpha, phi, theta):
    """Map one wing's data angles (rad) to ours ``(phi, theta, eta)`` (same for both wings)."""
    return -np.asarray(phi, float), -np.asarray(theta, float), 0.5 * np.pi - np.asarray(alpha, float)


def to_flap_body_angles(beta, eta_s):
    """Map the data's body pitch and stroke angle (rad) to our (body_pitch, stroke_plane_angle)."""
    body_pitch = -np.asarray(beta, float)
    beta_B = 0.5 * np.pi + np.asarray(eta_s, float)
    return body_pitch, beta_B - body_pitch


# ----------------------------------------------------------------------------------------------
# the case


@dataclass(frozen=True)
class WingSeries:
    """Time series of one wing, data frame conventions mapped to ours.

    angles : (3, n) our (phi, theta, eta), rad
    R_BW : (n, 3, 3) wing-to-body rotation
    omega_W, omegadot_W : (n, 3) wing angular velocity relative to the body and its derivative,
        wing frame (rad per period, rad per period^2) as given in kinematics.t
    force_G : (n, 3) CFD aerodynamic force on the wing, global frame
    moment_pivot_G : (n, 3) CFD moment about the wing pivot, global frame
    pivot_B : (3,) pivot position in the body frame (units of R)
    """

    angles: np.ndarray
    R_BW: np.ndarray
    omega_W: np.ndarray
    omegadot_W: np.ndarray
    force_G: np.ndarray
    moment_pivot_G: np.ndarray
    pivot_B: np.ndarray


@dataclass(frozen=True)
class CfdCase:
    """One tethered CFD case (normalised units rho = R = f = 1)."""

    path: Path
    t: np.ndarray               # (n,) time in wingbeats
    R_GB: np.ndarray            # (n, 3, 3)
    body_pitch: np.ndarray      # (n,) our chi, rad
    stroke_plane: np.ndarray    # (n,) our stroke-plane angle, rad
    wings: dict                 # side -> WingSeries
    body_force_G: np.ndarray    # (n, 3)
    air_velocity_G: np.ndarray  # (n, 3) mean flow (air velocity; the insect is tethered)
    aero_power: np.ndarray      # (n,) both wings, positive when the wings work on the air
    wing_shape_path: Path
    nu: float

    @property
    def flight_velocity_G(self) -> np.ndarray:
        """Cycle-independent flight velocity of the insect relative to the air (-mean flow), global."""
        return -np.median(self.air_velocity_G, axis=0)

    def wingbeat_mask(self, k: int) -> np.ndarray:
        """Samples of wingbeat ``k`` (1-based: t in [k-1, k])."""
        return (self.t >= k - 1) & (self.t <= k)


def _aligned(t_ref: np.ndarray, table: np.ndarray, path: Path) -> np.ndarray:
    if table.shape[0] != t_ref.shape[0] or not np.allclose(table[:, 0], t_ref, rtol=0, atol=1e-9):
        raise CfdDataError(f"{path}: time column does not match kinematics.t "
                           f"({table.shape[0]} vs {t_ref.shape[0]} samples)")
    return table


def load_case(directory) -> CfdCase:
    """Load a WABBIT/FLUSI tethered case directory (see module docstring); strict."""
    d = Path(directory)
    if not d.is_dir():
        raise CfdDataError(f"{d}: not a directory")
    kin = read_table(d / "kinematics.t", 26)
    t = kin[:, 0]
    if kin.shape[0] < 10:
        raise CfdDataError(f"{d / 'kinematics.t'}: only {kin.shape[0]} samples")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise CfdDataError(f"{d / 'kinematics.t'}: time not increasing at data row {i + 2}")
    psi, beta, gamma, eta_s = kin[:, 4], kin[:, 5], kin[:, 6], kin[:, 7]
    params_path = d / "PARAMS.ini"
    params = _read_params(params_path)
    pivots = {F.LEFT: _vec3(params, "x_pivot_l", params_path), F.RIGHT: _vec3(params, "x_pivot_r", params_path)}
    shape = params.get("WingShape", "")
    if not shape.startswith("from_file::"):
        raise CfdDataError(f"{params_path}: WingShape must be from_file::<ini>, got {shape!r}")
    wing_shape_path = d / shape.split("::", 1)[1].strip()
    if not wing_shape_path.is_file():
        raise CfdDataError(f"{params_path}: wing shape file {wing_shape_path.name} not found in {d}")
    nu = float(params.get("nu", "nan").split()[0]) if "nu" in params else float("nan")
    cols = {F.LEFT: (8, 9, 10, 14, 20), F.RIGHT: (11, 12, 13, 17, 23)}
    wings = {}
    for side, (ia, ip, it, iw, iwd) in cols.items():
        name = "leftwing" if side == F.LEFT else "rightwing"
        f = _aligned(t, read_table(d / f"forces_{name}.t", 4), d / f"forces_{name}.t")
        m = _aligned(t, read_table(d / f"moments_{name}.t", 4), d / f"moments_{name}.t")
        alpha, phi, theta = kin[:, ia], kin[:, ip], kin[:, it]
        angles = np.stack(to_flap_angles(alpha, phi, theta))
        wings[side] = WingSeries(
            angles=angles,
            R_BW=wabbit_R_BW(side, eta_s, alpha, phi, theta),
            omega_W=kin[:, iw:iw + 3].copy(),
            omegadot_W=kin[:, iwd:iwd + 3].copy(),
            force_G=f[:, 1:4].copy(),
            moment_pivot_G=m[:, 1:4].copy(),
            pivot_B=pivots[side],
        )
    body = _aligned(t, read_table(d / "forces_body.t", 4), d / "forces_body.t")
    flow = _aligned(t, read_table(d / "meanflow.t", 4), d / "meanflow.t")
    power = _aligned(t, read_table(d / "aero_power.t", 2), d / "aero_power.t")
    chi, sp = to_flap_body_angles(beta, eta_s)
    return CfdCase(path=d, t=t, R_GB=wabbit_R_GB(psi, beta, gamma), body_pitch=chi, stroke_plane=sp,
                   wings=wings, body_force_G=body[:, 1:4].copy(), air_velocity_G=flow[:, 1:4].copy(),
                   aero_power=power[:, 1].copy(), wing_shape_path=wing_shape_path, nu=nu)
