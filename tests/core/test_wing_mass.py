"""Mass properties of a flat wing from its planform (flap_ros/core/wing_mass.py) and the config key that
uses them (planform.wing_mass), against closed forms for a rectangular plate."""
from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from flap_ros.core.config import ConfigError
from flap_ros.core.params import load_insect
from flap_ros.core.wing_mass import planform_mass_properties

REPO = Path(__file__).resolve().parents[2]


def rect(R=0.015, c=0.004, le=0.3, r0=0.002, N=400):
    edges = np.linspace(r0, R, N + 1)
    ones = np.ones(N)
    return SimpleNamespace(r_m=0.5 * (edges[1:] + edges[:-1]), dr_m=np.diff(edges), chord_m=c * ones,
                           x_le_m=le * c * ones, x_te_m=-(1 - le) * c * ones)


def test_uniform_rectangle_matches_closed_forms():
    R, c, le, r0, m = 0.015, 0.004, 0.3, 0.002, 7.6e-7
    mp = planform_mass_properties(rect(R, c, le, r0), m)
    L, xm, ym = R - r0, (le - 0.5) * c, 0.5 * (R + r0)
    assert np.allclose(mp.cg_W_m, (xm, ym, 0.0), rtol=1e-12, atol=1e-15)
    Ixx, Iyy, Izz, Ixy = mp.inertia_cg_W_kg_m2
    assert np.isclose(Ixx, m * L ** 2 / 12, rtol=1e-5)           # midpoint strips: O(1/N^2)
    assert np.isclose(Iyy, m * c ** 2 / 12, rtol=1e-12)
    assert np.isclose(Izz, Ixx + Iyy, rtol=1e-12)                # flat plate
    assert abs(Ixy) < 1e-12 * m * c * L                          # a rectangle has no product about its CoM
    hIxx, hIyy, _, hIxy = mp.inertia_hinge_W_kg_m2
    assert np.isclose(hIyy, Iyy + m * xm ** 2, rtol=1e-12)
    assert np.isclose(hIxy, -m * xm * ym, rtol=1e-12)


def test_leading_edge_bias_moves_the_centre_of_mass_forward_and_keeps_the_mass():
    c, le = 0.004, 0.3
    base = planform_mass_properties(rect(c=c, le=le), 1e-6)
    for b in (0.3, 0.6):
        mp = planform_mass_properties(rect(c=c, le=le), 1e-6, b)
        # sigma ~ 1 + b (2 xi - 1): centroid at xi = 1/2 + b/6
        assert np.isclose(mp.cg_W_m[0], -(1 - le) * c + c * (0.5 + b / 6), rtol=1e-12)
        assert mp.cg_W_m[0] > base.cg_W_m[0]
    with pytest.raises(ValueError, match="leading_edge_bias"):
        planform_mass_properties(rect(), 1e-6, 1.0)
    with pytest.raises(ValueError, match="wing mass"):
        planform_mass_properties(rect(), 0.0)


def test_config_key_planform_wing_mass(tmp_path):
    d = yaml.safe_load((REPO / "config" / "bumblebee.yaml").read_text())
    for f in ("cdam_coefficients.yaml", "hover_trim.yaml"):
        (tmp_path / f).write_text((REPO / "config" / f).read_text())
    table = load_insect(REPO / "config" / "bumblebee.yaml")
    d2 = copy.deepcopy(d)
    d2["planform"]["wing_mass"] = "planform"
    p = tmp_path / "insect.yaml"
    p.write_text(yaml.safe_dump(d2))
    ins = load_insect(p)
    assert ins.morphology.wing_mass_kg == table.morphology.wing_mass_kg
    # the membrane's centre of mass lies behind the feathering axis (Table 2.1's is 0.9 mm ahead of it)
    assert ins.morphology.wing_cg_W_m[0] < 0 < table.morphology.wing_cg_W_m[0]
    d2["planform"]["wing_mass"] = "measured"
    p.write_text(yaml.safe_dump(d2))
    with pytest.raises(ConfigError, match="planform.wing_mass"):
        load_insect(p)
