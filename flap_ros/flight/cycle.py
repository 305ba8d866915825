r"""Cycle-averaged aerodynamics of the whole insect: the function trim and linearization share.

One evaluation: both wings with their own parametric kinematics (a :class:`HoverKinematics` per
wing, e.g. the hover kinematics with a constant wing command applied), a rigid body moving with a
steady velocity and angular velocity, the CDAM of :mod:`flap_ros.core.aero` (compiled twin
:mod:`flap_ros.core.cdam_fast`), averaged over one wingbeat sampled uniformly (the periodic
trapezoid rule, spectrally accurate for these smooth periodic loads).

Frames: world W (x forward, z up), body B (x head, z dorsal); the attitude is ``R_WB``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flap_ros.core import aero
from flap_ros.core.cdam_fast import FastInsectAero
from flap_ros.core.insect_model import cycle_aero_model
from flap_ros.core.kinematics import HoverKinematics
from flap_ros.core.params import InsectParams, load_insect


class CycleLoads(NamedTuple):
    """Cycle means: force in the world frame (N), moment about the CoM in the body frame (N m),
    aerodynamic power per wing (W, left then right)."""

    F_W: np.ndarray
    M_B: np.ndarray
    power_W: np.ndarray


@dataclass
class CycleAverager:
    """Evaluates :class:`CycleLoads` for given wing kinematics and body motion."""

    insect: InsectParams
    model: aero.InsectAeroModel
    n_samples: int = 128

    def __post_init__(self):
        if self.n_samples < 16:
            raise ValueError(f"n_samples must be >= 16, got {self.n_samples}")
        self._fast = FastInsectAero(self.model)
        self.evaluations = 0

    @classmethod
    def from_insect(cls, insect: InsectParams | None = None, n_samples: int = 128, n_elements: int | None = None,
                    variant: str | None = None) -> "CycleAverager":
        insect = insect or load_insect()
        return cls(insect, cycle_aero_model(insect, n_elements, variant), n_samples)

    @property
    def weight_N(self) -> float:
        return self.insect.morphology.weight_N

    def loads(self, kin_left: HoverKinematics, kin_right: HoverKinematics, R_WB, R_BS, v_W=(0.0, 0.0, 0.0),
              w_B=(0.0, 0.0, 0.0), wind_W=(0.0, 0.0, 0.0)) -> CycleLoads:
        """Cycle means for a steady body motion (v_W world frame, w_B body frame, m/s and rad/s)."""
        if kin_left.frequency_hz != kin_right.frequency_hz:
            raise ValueError("both wings must flap at the same frequency")
        t = np.arange(self.n_samples) / (self.n_samples * kin_left.frequency_hz)
        R_WB = np.asarray(R_WB, float)
        v_B = R_WB.T @ np.asarray(v_W, float)
        wind_B = R_WB.T @ np.asarray(wind_W, float)
        F_B, M_B, P = self._fast.loads(R_BS, kin_left.evaluate(t), kin_right.evaluate(t), v_B=v_B, w_B=w_B,
                                       wind_B=wind_B)
        self.evaluations += 1
        return CycleLoads(R_WB @ F_B.mean(axis=0), M_B.mean(axis=0), P.mean(axis=1))


def commanded_kinematics(hover: HoverKinematics, u) -> tuple[HoverKinematics, HoverKinematics]:
    """Left and right wing kinematics under a constant wing command ``u`` (flap_ros.core.commands layout).

    ``u = (dPhi, dphi, dPhi_RL, deta_RL[, deta])`` in rad: each wing's amplitude
    ``Phi_h + dPhi -/+ dPhi_RL/2`` (left/right), mean positional angle ``phi_m + dphi``, mean feathering
    ``eta_m + deta -/+ deta_RL/2``. For the parametric hover model this equals the command rule of
    :mod:`flap_ros.core.commands` (which scales the positional excursion and offsets the feathering).
    """
    u = np.zeros(5) if u is None else np.asarray(u, float)
    if u.shape not in ((4,), (5,)):
        raise ValueError(f"wing command must have 4 or 5 entries, got shape {u.shape}")
    d_amp, d_phi, d_amp_rl, d_eta_rl = u[:4]
    d_eta = u[4] if u.shape[0] == 5 else 0.0
    out = []
    for sigma in (-1.0, 1.0):   # left, right
        amp = hover.phi_amplitude + d_amp + sigma * d_amp_rl / 2
        if amp <= 0:
            raise ValueError(f"commanded amplitude {np.degrees(amp):.2f} deg is not positive")
        out.append(hover.replace(phi_amplitude=amp, phi_mean=hover.phi_mean + d_phi,
                           eta_mean=hover.eta_mean + d_eta + sigma * d_eta_rl / 2))
    return out[0], out[1]
