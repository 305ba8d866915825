"""The insect's models built from its parameters: one builder for the physics and the cycle-averaged tools.

From an :class:`~flap_ros.core.params.InsectParams` (``config/bumblebee.yaml``):

- :func:`wing_geometry`: the blade elements of its planform (parametric from R and c_m, or a digitized
  Fourier-radius planform scaled to ``planform.length_m``, default the morphology's wing length);
- :func:`insect_wing_coefficients`, :func:`body_coefficients`: the CDAM coefficients of the wing (eq. 2.12-2.23,
  the config's variant and table) and of the body (eq. 2.24-2.27, Table 2.5);
- :func:`params_from_insect`: the :class:`~flap_ros.core.dynamics.DynamicsParams` of the nonlinear wing-body
  dynamics with the CDAM loads (:class:`~flap_ros.core.loads.CdamAero`), which the physics node, the in-process
  loop and the hinge study integrate;
- :func:`cycle_aero_model`: the same CDAM as the :class:`~flap_ros.core.aero.InsectAeroModel` that the
  cycle-averaged tools (trim, linearization) evaluate.

Both models take their geometry and coefficients from the same two functions, so the simulation and the
design tools cannot disagree on the insect. Pure Python + numpy; no ROS import.
"""
from __future__ import annotations

from pathlib import Path

from flap_ros.core import cdam
from flap_ros.core import wing_geometry as wg
from flap_ros.core.dynamics import DynamicsParams, DynamicsSettings, MassProperties
from flap_ros.core.aero import InsectAeroModel
from flap_ros.core.loads import CdamAero, Vacuum
from flap_ros.core.params import load_insect

__all__ = ["wing_geometry", "insect_wing_coefficients", "body_coefficients", "params_from_insect",
           "cycle_aero_model"]


def wing_geometry(insect, n_elements: int | None = None):
    """Blade elements of the insect's planform (its ``planform`` section); ``n_elements`` default: the config's."""
    pf = insect.planform
    m = insect.morphology
    n = int(n_elements if n_elements is not None else pf.n_elements)
    if pf.kind == "parametric":
        return wg.parametric_planform(m.wing_length_m, m.mean_chord_m, r2_hat=pf.r2_hat, le_fraction=pf.le_fraction,
                                      root_offset_hat=pf.root_offset_hat, n_elements=n)
    return wg.blade_elements(wg.load_fourier_wing(pf.path), n, length_m=pf.length_m or m.wing_length_m)


def insect_wing_coefficients(insect, variant: str | None = None, coefficients_file: str | Path | None = None):
    """The wing's CDAM coefficients: ``variant`` (default the config's ``cdam.variant``) of
    ``coefficients_file`` (default the config's ``cdam.coefficients_file``)."""
    sel = insect.cdam
    return cdam.load_wing_coefficients(coefficients_file or sel.coefficients_file, variant or sel.variant)


def body_coefficients(insect) -> cdam.BodyCoefficients:
    """The body model's coefficients (``body_aero`` section, Table 2.5)."""
    b = insect.body_aero
    return cdam.BodyCoefficients(b.c_lift, b.c_drag_0, b.c_drag_90, b.x_p_hat, b.z_p_hat)


def cycle_aero_model(insect, n_elements: int | None = None, variant: str | None = None,
                     coefficients_file: str | Path | None = None) -> InsectAeroModel:
    """The insect's :class:`~flap_ros.core.aero.InsectAeroModel` (the cycle-averaged tools' CDAM)."""
    m = insect.morphology
    return InsectAeroModel(wing_geometry(insect, n_elements), insect_wing_coefficients(insect, variant, coefficients_file),
                           body_coefficients(insect), tuple(m.hinge_B_m), m.air_density_kg_m3, m.wing_length_m)


def params_from_insect(insect=None, *, hinges=None, aerodynamics: bool = True, variant: str | None = None,
                       wing_coefficients=None, n_elements: int | None = None, body_aerodynamics: bool = True,
                       kinematics=None, settings: DynamicsSettings | None = None, **overrides) -> DynamicsParams:
    """:class:`DynamicsParams` of an insect config (default: the shipped bumblebee).

    Parameters
    ----------
    insect : InsectParams, path or None
        :func:`flap_ros.core.params.load_insect` result or its YAML path.
    hinges : WingHinges or (left, right), optional
        Default: all angles prescribed.
    aerodynamics : bool
        CDAM (:class:`flap_ros.core.loads.CdamAero`) or vacuum.
    variant : {'thesis', 'extended'}, optional
        CDAM variant (default: the config's ``cdam.variant``); coefficients from its
        ``cdam.coefficients_file`` unless ``wing_coefficients`` is given.
    n_elements : int, optional
        Blade elements (default: the config's).
    kinematics : optional
        Hover kinematics (default: the config's parametric hover).
    settings : DynamicsSettings, optional
        Step count, bounds, tethering, limits and hinges (default: the insect's ``dynamics`` section
        when it has one, else the defaults); explicit keywords win over it.
    **overrides
        Any other :class:`DynamicsParams` field (``wind``, ``tethered``, ``steps_per_stroke``, ...).
    """
    if insect is None or not hasattr(insect, "morphology"):
        insect = load_insect(insect)
    morph = MassProperties.from_insect(insect)
    if settings is None:
        settings = getattr(insect, "dynamics", None)
    skw = settings.params_kwargs() if settings is not None else {}
    if n_elements is None and settings is not None:
        n_elements = settings.n_elements
    kin = kinematics if kinematics is not None else insect.hover()
    aero = Vacuum()
    if aerodynamics:
        wc = wing_coefficients if wing_coefficients is not None else insect_wing_coefficients(insect, variant)
        aero = CdamAero(wing_geometry(insect, n_elements), wc, body_coefficients(insect),
                        insect.morphology.air_density_kg_m3, insect.morphology.wing_length_m,
                        body=body_aerodynamics)
    kw = dict(gravity_m_s2=insect.morphology.gravity_m_s2)
    kw.update(skw)
    kw.update(overrides)
    if hinges is not None:
        kw["hinges"] = hinges
    return DynamicsParams(morph, kin, aero=aero, **kw)
