r"""Mass properties of a flat wing from its planform and a documented areal mass distribution.

Used where the wing's inertia must belong to the planform that carries the aerodynamics (the hinge
study on a digitized wing, :mod:`flap_ros.studies.hinge_study`): Table 2.1's centre of mass and
inertia describe the thesis' wing about its own (unstated) axes, not a planform digitized with its
leading and trailing edges relative to the feathering axis.

Model. The wing is a flat plate in its wing frame (x chordwise toward the leading edge, y spanwise
from the hinge, z normal; :mod:`flap_ros.core.frames`) of total mass ``m`` whose areal density varies linearly across the chord,

    sigma(xi, r) = sigma_0 (1 + b (2 xi - 1)),    xi = (x - x_te(r)) / c(r) in [0, 1]

(``xi`` from the trailing (0) to the leading edge (1)). ``b = leading_edge_bias = 0`` is a uniform
membrane (the default: constant thickness, the usual assumption for wings without a measured mass
distribution, e.g. Ellington 1984, Phil. Trans. B 305); ``b`` in (0, 1) puts more mass on the
leading-edge veins while each strip keeps the mass ``sigma_0 c dr``.

The planform is cut into thin spanwise strips (``r``, ``dr``, edges ``f_l > f_t`` relative to the
feathering axis x = 0: :func:`flap_ros.core.wing_geometry.blade_elements`); integrals over each strip's
chord are exact for the linear density. About the hinge (origin), with ``dm = sigma dx dr``:

    I_xx = int r^2 dm,   I_yy = int x^2 dm,   I_zz = I_xx + I_yy (flat plate),
    I_xy (tensor element) = -int x r dm,      x_cg = int x dm / m,   y_cg = int r dm / m,

and about the centre of mass by the parallel-axis theorem (what ``morphology.wing_inertia_W_kg_m2``
holds: ``(Ixx, Iyy, Izz, Ixy)`` about the wing's own centre of mass).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["WingMassProperties", "planform_mass_properties"]


@dataclass(frozen=True)
class WingMassProperties:
    """Mass properties of one (left) wing, wing frame, SI.

    Attributes
    ----------
    mass_kg : float
    cg_W_m : tuple (x, y, z)
        Centre of mass from the hinge (z = 0: flat wing).
    inertia_cg_W_kg_m2 : tuple (Ixx, Iyy, Izz, Ixy)
        About the centre of mass (the layout of ``morphology.wing_inertia_W_kg_m2``).
    inertia_hinge_W_kg_m2 : tuple (Ixx, Iyy, Izz, Ixy)
        About the hinge point.
    distribution : str
        The mass distribution used (for reports).
    """

    mass_kg: float
    cg_W_m: tuple
    inertia_cg_W_kg_m2: tuple
    inertia_hinge_W_kg_m2: tuple
    distribution: str


def planform_mass_properties(geometry, mass_kg: float, leading_edge_bias: float = 0.0) -> WingMassProperties:
    """Centre of mass and inertia of a flat wing of mass ``mass_kg`` on the strips of ``geometry``.

    Parameters
    ----------
    geometry : WingGeometry
        Spanwise strips: ``r_m, dr_m, chord_m, x_le_m, x_te_m`` (N,), metres (use many strips, e.g.
        200, for the integrals; the CDAM's element count is unrelated).
    mass_kg : float
        Total wing mass (> 0), e.g. Table 2.1's 0.76 mg.
    leading_edge_bias : float
        ``b`` of the module docstring, in [0, 1): 0 is a uniform membrane.

    Returns
    -------
    WingMassProperties
    """
    m = float(mass_kg)
    b = float(leading_edge_bias)
    if not (np.isfinite(m) and m > 0):
        raise ValueError(f"wing mass must be finite and > 0, got {mass_kg!r}")
    if not (np.isfinite(b) and 0.0 <= b < 1.0):
        raise ValueError(f"leading_edge_bias must be in [0, 1), got {leading_edge_bias!r}")
    r = np.asarray(geometry.r_m, float)
    dr = np.asarray(geometry.dr_m, float)
    fl = np.asarray(geometry.x_le_m, float)
    ft = np.asarray(geometry.x_te_m, float)
    c = fl - ft
    # density along the chord: sigma = s0 (1 - b + 2 b (x - ft)/c); moments of it over [ft, fl]
    # int sigma dx = s0 c;  int x sigma dx and int x^2 sigma dx by exact polynomial integration
    def chord_moment(k):
        # int_ft^fl x^k (1 - b + 2 b (x - ft)/c) dx
        a0 = (1.0 - b) - 2.0 * b * ft / c
        a1 = 2.0 * b / c
        return a0 * (fl ** (k + 1) - ft ** (k + 1)) / (k + 1) + a1 * (fl ** (k + 2) - ft ** (k + 2)) / (k + 2)
    m0 = chord_moment(0) * dr          # = c dr
    s0 = m / float(m0.sum())
    dm = s0 * m0
    mx = s0 * chord_moment(1) * dr
    mxx = s0 * chord_moment(2) * dr
    x_cg = float(mx.sum() / m)
    y_cg = float((dm * r).sum() / m)
    Ixx = float((dm * r * r).sum())
    Iyy = float(mxx.sum())
    Ixy = -float((mx * r).sum())
    hinge = (Ixx, Iyy, Ixx + Iyy, Ixy)
    # parallel axis to the centre of mass (z_cg = 0)
    cIxx = Ixx - m * y_cg ** 2
    cIyy = Iyy - m * x_cg ** 2
    cIxy = Ixy + m * x_cg * y_cg
    cg = (cIxx, cIyy, cIxx + cIyy, cIxy)
    dist = "uniform areal density" if b == 0 else f"areal density linear across the chord, leading-edge bias {b:g}"
    return WingMassProperties(m, (x_cg, y_cg, 0.0), cg, hinge, dist)
