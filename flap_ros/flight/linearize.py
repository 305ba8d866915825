r"""Linearization of the cycle-averaged flight dynamics at the trimmed hover (thesis 5.2.1, 5.3.1).

The cycle-averaged dynamics of eq. 5.1-5.3 / 5.17 (wing inertia neglected, the insect a rigid body
of total mass m_t and body inertia I_b):

    a_W = F_W(v, w, u, attitude) / m_t,        alpha_B = I_b^{-1} M_B(v, w, u, attitude)

with the cycle means of :mod:`flap_ros.flight.cycle` at the trimmed hover (section 5.2.3). Their
derivatives by central finite differences give the damping matrix D and the effect matrix W of
eq. 5.6 (longitudinal) and 5.23 (the four directly controlled degrees of freedom), and the x/y
derivatives of eq. 5.21-5.22. A step-size study (steps halved four times) shows convergence.

Units: the thesis' nondimensional ones (length c_m, velocity U_ref, time c_m/U_ref), so
``D = d(a c_m/U_ref^2)/d(v/U_ref)``, angular accelerations ``alpha c_m^2/U_ref^2``, angular rates
``w c_m/U_ref``; wing-command inputs and attitude angles in rad.

Frames are ours (:mod:`flap_ros.core.frames`): world x forward, z up; body x head, y left, z dorsal;
body rates w_x (roll), w_y (pitch, positive nose DOWN), w_z (yaw) about the body axes. The thesis'
ground and body frames are ours turned by pi about z (its eq. 2.9 with chi = 45 deg puts the body x
axis backward and down; its hinge offset (-6.8, 2.6, 2.6) mm lies ahead of the CoM): world x and y,
body x and y change sign, so its v_x, a_x, v_y, a_y, roll and pitch rates are minus ours (its
chi' = -w_y, its rho' - psi'/sqrt2 = -w_x, its psi'/sqrt2 = w_z, eq. 5.16). :func:`to_thesis_signs`
flips those rows and columns for comparison with eq. 5.7 and 5.23. Wing commands follow
:mod:`flap_ros.core.commands` (right minus left for the differences); the thesis' positional angle
runs opposite to ours (:mod:`flap_ros.flight.trim`), so the mean-positional column of W compares
with a sign flip as well (``flip_inputs``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flap_ros.flight.cycle import CycleAverager, commanded_kinematics
from flap_ros.core import frames as F

LONGITUDINAL_STATES = ("v_x_W", "v_z_W", "w_y_B")
LONGITUDINAL_OUTPUTS = ("a_x_W", "a_z_W", "alpha_y_B")
LONGITUDINAL_INPUTS = ("amplitude", "mean_positional", "mean_feathering")
SIX_DOF_STATES = ("v_z_W", "w_x_B", "w_y_B", "w_z_B")
SIX_DOF_OUTPUTS = ("a_z_W", "alpha_x_B", "alpha_y_B", "alpha_z_B")
SIX_DOF_INPUTS = ("amplitude", "mean_positional", "amplitude_rl", "mean_feathering_rl")

# variables whose sign flips between our frames and the thesis': its ground and body frames are ours
# turned by pi about z (ground x backward, body x toward the tail, y to the right)
_FLIP = {"v_x_W", "v_y_W", "a_x_W", "a_y_W", "w_x_B", "w_y_B", "alpha_x_B", "alpha_y_B"}


@dataclass
class HoverLinearizer:
    """Nondimensional accelerations of the cycle-averaged dynamics around the trimmed hover."""

    averager: CycleAverager

    def __post_init__(self):
        ins = self.averager.insect
        m = ins.morphology
        self.hover = ins.hover()
        hk = ins.hover_kinematics
        self.chi0 = math.radians(hk.body_pitch_deg)
        self.R_BS = F.R_BS(self.chi0, math.radians(hk.stroke_plane_deg))
        self.c_m = m.mean_chord_m
        self.U = m.reference_velocity_m_s
        self.mass = m.total_mass_kg
        self.I_B = np.diag(m.body_inertia_B_kg_m2[:3]) if len(m.body_inertia_B_kg_m2) >= 3 else None
        self.g = m.gravity_m_s2

    def accelerations(self, v_W=(0.0, 0.0, 0.0), w_B=(0.0, 0.0, 0.0), u=None, d_pitch=0.0, d_roll=0.0,
                      theta_B=None):
        """(a_W (3,), alpha_B (3,)) nondimensional, gravity included, for dimensional inputs.

        ``d_pitch`` is a nose-up change of the body pitch chi and ``d_roll`` a rotation about the
        body x axis (rad); ``theta_B`` (3,) a further rotation vector in body axes (rad,
        ``R_WB (x) exp([theta_B]x)``); v_W in m/s, w_B in rad/s, u the wing command (rad).
        """
        kl, kr = commanded_kinematics(self.hover, u)
        R_WB = F.R_WB_pitch(self.chi0 + d_pitch) @ F.rot_x(d_roll)
        if theta_B is not None and np.any(theta_B):
            import scipy.linalg
            R_WB = R_WB @ scipy.linalg.expm(F.skew(np.asarray(theta_B, float)))
        loads = self.averager.loads(kl, kr, R_WB, self.R_BS, v_W=v_W, w_B=w_B)
        a_W = loads.F_W / self.mass + np.array([0.0, 0.0, -self.g])
        alpha_B = np.linalg.solve(self.I_B, loads.M_B)
        return a_W * self.c_m / self.U ** 2, alpha_B * self.c_m ** 2 / self.U ** 2

    # ---- one function of the nondimensional variables per block --------------------------------

    def _longitudinal(self, x, kind):
        """x: (v_x+, v_z+, w_y+) for kind 'state', (dPhi, dphi, deta) for 'input'."""
        if kind == "state":
            a, al = self.accelerations(v_W=(x[0] * self.U, 0.0, x[1] * self.U), w_B=(0.0, x[2] * self.U / self.c_m, 0.0))
        else:
            a, al = self.accelerations(u=[x[0], x[1], 0.0, 0.0, x[2]])
        return np.array([a[0], a[2], al[1]])

    def _six_dof(self, x, kind):
        """x: (v_z+, w_x+, w_y+, w_z+) for 'state', (dPhi, dphi, dPhi_RL, deta_RL) for 'input'."""
        if kind == "state":
            a, al = self.accelerations(v_W=(0.0, 0.0, x[0] * self.U), w_B=np.asarray(x[1:4]) * self.U / self.c_m)
        else:
            a, al = self.accelerations(u=[x[0], x[1], x[2], x[3], 0.0])
        return np.array([a[2], al[0], al[1], al[2]])

    def _xy(self, x, which):
        if which == "vx":
            return self.accelerations(v_W=(x * self.U, 0.0, 0.0))[0][0]
        if which == "pitch":
            return self.accelerations(d_pitch=x)[0][0]
        if which == "vy":
            return self.accelerations(v_W=(0.0, x * self.U, 0.0))[0][1]
        if which == "roll":
            return self.accelerations(d_roll=x)[0][1]
        raise ValueError(which)


def jacobian(fun, n: int, h: float) -> np.ndarray:
    """Central-difference Jacobian of ``fun`` (R^n -> R^m) at 0 with step h."""
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        cols.append((np.atleast_1d(fun(e)) - np.atleast_1d(fun(-e))) / (2 * h))
    return np.stack(cols, axis=-1)


def step_study(fun, n: int, h0: float, halvings: int = 4):
    """Jacobians for steps h0, h0/2, ...; the relative change between successive ones.

    Returns (steps, jacobians, rel_changes) with ``rel_change_k = max|J_k - J_{k-1}| / max|J_k|``.
    """
    steps = [h0 / 2 ** k for k in range(halvings + 1)]
    jac = [jacobian(fun, n, h) for h in steps]
    rel = [float(np.abs(jac[k] - jac[k - 1]).max() / max(np.abs(jac[k]).max(), 1e-300))
           for k in range(1, len(jac))]
    return steps, jac, rel


def linearize(averager: CycleAverager | None = None, h_state: float = 2e-3, h_input: float = 4e-3,
              halvings: int = 4, tol: float = 1e-3) -> dict:
    """D, W (eq. 5.6 and 5.23) and the x/y derivatives (5.21-5.22) at the trimmed hover.

    Returns a JSON-ready dict with ``longitudinal`` and ``six_dof`` blocks ({D, W, states, inputs,
    outputs}), ``xy`` derivatives, the ``step_study`` (steps, relative changes, ``converged``),
    the scales used and the thesis-sign versions for comparison.
    """
    averager = averager or CycleAverager.from_insect(n_samples=256)
    lin = HoverLinearizer(averager)
    out = {"units": {"length_m": lin.c_m, "velocity_m_s": lin.U, "time_s": lin.c_m / lin.U,
                     "note": "thesis nondimensional units; inputs and attitude angles in rad"}}
    study = {}
    blocks = {}
    for name, fun, ns, ni, states, inputs, outputs in (
            ("longitudinal", lin._longitudinal, 3, 3, LONGITUDINAL_STATES, LONGITUDINAL_INPUTS, LONGITUDINAL_OUTPUTS),
            ("six_dof", lin._six_dof, 4, 4, SIX_DOF_STATES, SIX_DOF_INPUTS, SIX_DOF_OUTPUTS)):
        sD, jD, rD = step_study(lambda x: fun(x, "state"), ns, h_state, halvings)
        sW, jW, rW = step_study(lambda x: fun(x, "input"), ni, h_input, halvings)
        k = len(jD) // 2
        blocks[name] = {"D": jD[k].tolist(), "W": jW[k].tolist(), "states": list(states),
                        "inputs": list(inputs), "outputs": list(outputs),
                        "step_state": sD[k], "step_input": sW[k]}
        study[name] = {"steps_state": sD, "rel_change_D": rD, "steps_input": sW, "rel_change_W": rW}
    xy = {}
    for key, which, h in (("dax_dvx", "vx", h_state), ("dax_dpitch", "pitch", h_input),
                          ("day_dvy", "vy", h_state), ("day_droll", "roll", h_input)):
        s, j, r = step_study(lambda x: np.array([lin._xy(float(x[0]), which)]), 1, h, halvings)
        xy[key] = float(j[len(j) // 2][0, 0])
        study[key] = {"steps": s, "rel_change": r}
    converged = all(min(v[key]) < tol for v in study.values() for key in v if key.startswith("rel_change"))
    out.update(blocks)
    out["xy"] = xy
    out["xy_note"] = ("dax_dpitch: d(a_x+)/d(chi) for a nose-up pitch change chi (rad); day_droll: "
                      "d(a_y+)/d(rotation about body x) (rad)")
    out["step_study"] = {"converged": bool(converged), "tolerance": tol, **study}
    out["thesis_signs"] = {name: to_thesis_signs(blocks[name]) for name in blocks}
    out["thesis_signs"]["xy"] = xy_to_thesis_signs(xy)
    trim = averager.insect.hover_trim
    out["hover_trim"] = dict(trim.offsets.__dict__) if trim else None
    return out


def to_thesis_signs(block: dict, flip_inputs=("mean_positional",)) -> dict:
    """D and W with the rows and columns of sign-flipped variables in the thesis' frames."""
    s_out = np.array([-1.0 if o in _FLIP else 1.0 for o in block["outputs"]])
    s_st = np.array([-1.0 if o in _FLIP else 1.0 for o in block["states"]])
    s_in = np.array([-1.0 if i in flip_inputs else 1.0 for i in block["inputs"]])
    D = np.asarray(block["D"]) * s_out[:, None] * s_st[None, :]
    W = np.asarray(block["W"]) * s_out[:, None] * s_in[None, :]
    return {"D": D.tolist(), "W": W.tolist()}


def xy_to_thesis_signs(xy: dict) -> dict:
    """The x/y derivatives in the thesis' frames (x and y flip; its chi is our nose-up pitch, its
    rho a rotation about its tail-pointing x axis)."""
    return {"dax_dvx": xy["dax_dvx"], "dax_dpitch": -xy["dax_dpitch"], "day_dvy": xy["day_dvy"],
            "day_droll": xy["day_droll"]}


#: the thesis' printed matrices (eq. 5.7 and the 6-DoF block of 5.23), x 1e-4, in ITS frames; for
#: side-by-side comparison in reports and docs only.
THESIS_EQ_5_7 = {"D": [[-4.47, 2.28, -5.99], [-0.15, -9.37, -0.69], [-10.7, 3.62, -31.2]],
                 "W": [[0.29, -0.45, 6.55], [7.71, 0.00, -1.24], [1.66, -7.36, 9.84]]}
THESIS_EQ_5_23 = {"D": [[-2.39, 1.43, -0.688, 1.56], [0, -249, 0, -38], [3.62, 0.803, -31.2, 0.428],
                        [0, -32.0, 0, -80.7]],
                  "W": [[7.74, 0, 0.0916, -0.243], [0, 0, 17.5, 31.3], [1.66, -7.36, 0.0655, -0.0495],
                        [0, 0, 4.29, -6.76]],
                  "xy": {"dax_dvx": 22.8, "dax_dpitch": -4.48, "day_dvy": -16.1, "day_droll": -5.08}}
