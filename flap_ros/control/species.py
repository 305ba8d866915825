"""Parameter sets of chapter 4 for other species (Table 4.1 inputs, ``config/species.yaml``)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


from flap_ros.control.delayed_pd.hawkmoth import HawkmothModel
from flap_ros.core.config import field_spec as _field_spec


# --------------------------------------------------------------------------------------------------
# Table 4.1 inputs (config/species.yaml)
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SpeciesCase:
    """One Table 4.1 row (nondimensional inputs; time in stroke periods)."""

    axis: str = _field_spec(doc="rotation axis of the perturbation (roll, yaw, pitch)")
    c_plus: float = _field_spec(minimum=-1e3, maximum=1e3, doc="c+ = c T / I")
    dt_plus: float = _field_spec(positive=True, doc="dt+ = dt / T (strokes)")
    source: str = _field_spec(doc="paper the inputs come from (as cited in the thesis)")
    kp_plus_measured: float | None = _field_spec(None, positive=True, doc="experimentally fitted kp+")
    lam_plus_measured: float | None = _field_spec(None, positive=True, doc="experimentally fitted lam+")
    species: str = _field_spec("", doc="Latin name")
    note: str = _field_spec("", doc="free text")

    def validate(self):
        if (self.kp_plus_measured is None) != (self.lam_plus_measured is None):
            raise ValueError("kp_plus_measured and lam_plus_measured must be given together")


@dataclass(frozen=True)
class HawkmothCase:
    """Section 4.6.2 inputs (SI) of the coupled hawkmoth model, with the Table 4.1 row."""

    source: str
    species: str
    inertia_kg_m2: float = _field_spec(positive=True)
    mass_kg: float = _field_spec(positive=True)
    m_theta_N_m_s: float = _field_spec(nonnegative=True, doc="pitch damping M_theta")
    kx_theta_N_s: float = _field_spec(doc="pitch moment per forward velocity k_x^theta")
    kx_N_s_per_m: float = _field_spec(nonnegative=True, doc="translational damping k_x")
    period_s: float = _field_spec(positive=True, doc="stroke period T")
    dt_angle_plus: float = _field_spec(nonnegative=True, doc="delay of the angle feedback (strokes)")
    dt_rate_plus: float = _field_spec(nonnegative=True, doc="delay of the rate feedback (strokes)")
    c_plus_table: float = _field_spec(doc="c+ printed in Table 4.1 (cross-check of the SI values)")
    kp_plus_measured: float = _field_spec(positive=True)
    lam_plus_measured: float = _field_spec(positive=True)
    g_m_s2: float = _field_spec(9.81, positive=True)
    note: str = ""

    def model(self) -> HawkmothModel:
        return HawkmothModel.from_physical(self.inertia_kg_m2, self.mass_kg, self.m_theta_N_m_s,
                                           self.kx_theta_N_s, self.kx_N_s_per_m, self.period_s,
                                           self.dt_angle_plus, self.dt_rate_plus, self.g_m_s2)


@dataclass(frozen=True)
class SpeciesTable:
    """``config/species.yaml``: the single-axis cases of Table 4.1 and the hawkmoth."""

    cases: dict[str, SpeciesCase]
    hawkmoth: HawkmothCase


def load_species(path: str | Path | None = None) -> SpeciesTable:
    """Load the Table 4.1 inputs strictly (:func:`flap_ros.core.config.load_config`).

    Raises
    ------
    flap_ros.core.config.ConfigError
        Unknown, missing, mistyped or non-physical entries, naming the file and the dotted key.
    """
    from flap_ros.core.config import load_config
    from flap_ros.core.paths import config_file

    return load_config(SpeciesTable, config_file("species.yaml") if path is None else path)
