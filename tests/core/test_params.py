"""Insect parameters: the shipped bumblebee loads in SI; bad input is rejected naming file and key."""
from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.core.config import ConfigError
from flap_ros.core.kinematics import HoverKinematics, rotation_fraction_from_sharpness
from flap_ros.core.params import (
    BodyAero, CdamSelection, HoverKinematicsParams, InsectParams, Morphology, PlanformParams,
    default_insect_path, load_insect,
)

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config" / "bumblebee.yaml"


@pytest.fixture(scope="module")
def shipped_data() -> dict:
    return yaml.safe_load(SHIPPED.read_text())


def write(tmp_path: Path, data: dict, name: str = "insect.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def mutated(data: dict, dotted: str, value=None, delete: bool = False) -> dict:
    d = copy.deepcopy(data)
    *head, last = dotted.split(".")
    node = d
    for k in head:
        node = node[k]
    if delete:
        del node[last]
    else:
        node[last] = value
    return d


# ---------------------------------------------------------------------------------------------------
# The shipped file
# ---------------------------------------------------------------------------------------------------
def test_shipped_file_loads_with_si_values_of_table_2_1():
    ins = load_insect(SHIPPED)
    m = ins.morphology
    assert isinstance(ins, InsectParams) and isinstance(m, Morphology)
    assert m.body_mass_kg == pytest.approx(3.9099e-4, rel=1e-12)
    assert m.wing_mass_kg == pytest.approx(0.76e-6, rel=1e-12)
    assert m.wing_inertia_W_kg_m2 == pytest.approx((4.1e-11, 1.3e-12, 4.2e-11, -2e-12))
    assert m.body_inertia_B_kg_m2 == pytest.approx((2.2e-9, 7.5e-9, 7.7e-9))
    assert m.wing_length_m == pytest.approx(15.2e-3) and m.body_length_m == pytest.approx(16.3e-3)
    assert m.mean_chord_m == pytest.approx(4.1e-3)
    assert m.flap_frequency_hz == 139.0 and m.reference_velocity_m_s == 10.05
    assert m.wing_cg_W_m == pytest.approx((0.9e-3, 8.0e-3, 0.0))
    # left hinge anterior, left and dorsal of the CoM (FLU body frame); right hinge mirrored
    np.testing.assert_allclose(m.hinge_position_B_m("left"), [6.8e-3, 2.6e-3, 2.6e-3])
    np.testing.assert_allclose(m.hinge_position_B_m("right"), [6.8e-3, -2.6e-3, 2.6e-3])
    assert m.air_density_kg_m3 == 1.225 and m.gravity_m_s2 == 9.81
    b = ins.body_aero
    assert (b.c_lift, b.c_drag_0, b.c_drag_90, b.x_p_hat, b.z_p_hat) == (0.0701, 0.0465, 0.1604, 0.3118, -0.0081)  # x flipped to our frame
    np.testing.assert_allclose(b.center_of_pressure_B_m(m.wing_length_m), [0.3118 * 0.0152, 0, -0.0081 * 0.0152])
    assert ins.planform.kind == "parametric" and ins.planform.n_elements >= 5
    hk = ins.hover_kinematics
    assert hk.body_pitch_deg == 45.0 and hk.stroke_plane_deg == 0.0
    assert ins.cdam.variant in ("thesis", "extended")
    assert Path(ins.cdam.coefficients_file) == SHIPPED.parent / "cdam_coefficients.yaml"


def test_derived_values():
    m = load_insect(SHIPPED).morphology
    assert m.total_mass_kg == pytest.approx(390.99e-6 + 2 * 0.76e-6)
    assert m.weight_N == pytest.approx((390.99e-6 + 2 * 0.76e-6) * 9.81)
    assert m.period_s == pytest.approx(1 / 139)
    assert m.wing_area_m2 == pytest.approx(15.2e-3 * 4.1e-3)
    T = m.wing_inertia_tensor_W
    assert T.shape == (3, 3) and np.allclose(T, T.T) and np.all(np.linalg.eigvalsh(T) > 0)
    assert T[0, 1] == -2e-12 and T[2, 2] == 4.2e-11
    assert np.allclose(np.diag(m.body_inertia_tensor_B), [2.2e-9, 7.5e-9, 7.7e-9])
    # thesis units (length c_m, velocity U_ref, force rho c_m^2 U_ref^2, torque rho c_m^3 U_ref^2)
    assert m.time_unit_s == pytest.approx(4.1e-3 / 10.05)
    assert m.force_unit_N == pytest.approx(1.225 * 4.1e-3 ** 2 * 10.05 ** 2)
    assert m.torque_unit_N_m == pytest.approx(m.force_unit_N * 4.1e-3)
    assert m.inertia_unit_kg_m2 == pytest.approx(1.225 * 4.1e-3 ** 5)


def test_u_ref_is_consistent_with_hover_amplitude():
    ins = load_insect(SHIPPED)
    # U_ref = 2 Phi f R (the thesis' usual definition): informative, not enforced
    assert abs(ins.u_ref_mismatch) < 0.01
    phi = math.radians(ins.hover_kinematics.phi_amplitude_deg)
    assert ins.morphology.stroke_velocity_m_s(phi) == pytest.approx(2 * phi * 139 * 0.0152)


def test_shipped_hover_kinematics_build_the_model():
    ins = load_insect(SHIPPED)
    hk = ins.hover(trimmed=False)
    assert isinstance(hk, HoverKinematics)
    # the default hover applies the trim offsets of config/hover_trim.yaml (section 5.2.3)
    o = ins.hover_trim.offsets
    assert ins.hover().phi_amplitude == pytest.approx(hk.phi_amplitude + math.radians(o.amplitude_deg))
    assert ins.hover().phi_mean == pytest.approx(hk.phi_mean + math.radians(o.mean_positional_deg))
    assert ins.hover().eta_mean == pytest.approx(hk.eta_mean + math.radians(o.mean_feathering_deg))
    p = ins.hover_kinematics
    assert hk.frequency_hz == p.frequency_hz
    assert hk.phi_amplitude == pytest.approx(math.radians(p.phi_amplitude_deg))
    assert hk.eta_downstroke == pytest.approx(math.radians(p.eta_mean_deg - p.eta_amplitude_deg / 2))
    assert rotation_fraction_from_sharpness(hk.rotation_sharpness) == pytest.approx(p.rotation_fraction)
    # mid-downstroke: leading edge first and up (0 < eta < 90 deg)
    assert 0 < hk.eta_angle(0.25 / hk.frequency_hz) < math.pi / 2


def test_every_value_in_the_shipped_file_carries_a_comment():
    missing = []
    for n, line in enumerate(SHIPPED.read_text().splitlines(), 1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        key, _, value = stripped.partition(":")
        value = value.split("#")[0].strip()
        if value and "#" not in line:          # a scalar or list value without its source
            missing.append(f"{n}: {line}")
    assert not missing, "values without a source comment:\n" + "\n".join(missing)


def test_default_path_is_the_shipped_file():
    assert default_insect_path() == SHIPPED
    assert load_insect() == load_insect(SHIPPED)


# ---------------------------------------------------------------------------------------------------
# Bad input: the error names the file and the dotted key
# ---------------------------------------------------------------------------------------------------
def assert_config_error(path: Path, key: str, pattern: str = ""):
    with pytest.raises(ConfigError) as info:
        load_insect(path)
    err = info.value
    assert err.source == str(path)
    assert err.key == key, str(err)
    msg = str(err)
    assert str(path) in msg and key in msg
    if pattern:
        assert re.search(pattern, msg), msg
    return err


@pytest.mark.parametrize("dotted, wrong", [
    ("morphology.body_mas_kg", 1.0),        # misspelt
    ("morphology.colour", "yellow"),        # unknown
    ("planform.n_element", 20),
    ("hover_kinematics.phi_amplitude", 130.0),
])
def test_unknown_or_misspelt_key(tmp_path, shipped_data, dotted, wrong):
    p = write(tmp_path, mutated(shipped_data, dotted, wrong))
    assert_config_error(p, dotted, "unknown key")


def test_unknown_section(tmp_path, shipped_data):
    p = write(tmp_path, mutated(shipped_data, "morphologie", {}))
    assert_config_error(p, "morphologie", "unknown key")


@pytest.mark.parametrize("dotted, wrong", [
    ("morphology.body_mass_kg", "0.39 mg"),
    ("morphology.body_mass_kg", True),
    ("morphology.flap_frequency_hz", "139"),
    ("hover_kinematics.phi_amplitude_deg", False),
    ("planform.n_elements", 20.5),
    ("planform.n_elements", True),
    ("body_aero.c_lift", [0.07]),
])
def test_wrong_type(tmp_path, shipped_data, dotted, wrong):
    p = write(tmp_path, mutated(shipped_data, dotted, wrong))
    assert_config_error(p, dotted, "expected")


def test_wrong_type_in_list(tmp_path, shipped_data):
    p = write(tmp_path, mutated(shipped_data, "morphology.hinge_B_m", [6.8e-3, "2.6 mm", 2.6e-3]))
    assert_config_error(p, "morphology.hinge_B_m[1]", "expected a number")
    p = write(tmp_path, mutated(shipped_data, "morphology.hinge_B_m", [6.8e-3, 2.6e-3]))
    assert_config_error(p, "morphology.hinge_B_m", "expected 3 items")


def test_yaml_exponent_without_dot_is_a_number(tmp_path, shipped_data):
    text = SHIPPED.read_text().replace("body_mass_kg: 3.9099e-4", "body_mass_kg: 39099e-8")
    p = tmp_path / "insect.yaml"
    p.write_text(text)
    assert load_insect(p).morphology.body_mass_kg == pytest.approx(3.9099e-4)


@pytest.mark.parametrize("dotted", [
    "morphology.body_mass_kg", "morphology.wing_inertia_W_kg_m2", "body_aero.x_p_hat",
    "hover_kinematics.frequency_hz", "planform.kind", "morphology",
])
def test_missing_required_key(tmp_path, shipped_data, dotted):
    p = write(tmp_path, mutated(shipped_data, dotted, delete=True))
    assert_config_error(p, dotted, "missing required key")


@pytest.mark.parametrize("dotted, bad, pattern", [
    ("morphology.body_mass_kg", -3.9e-4, "> 0"),
    ("morphology.body_mass_kg", 0.0, "> 0"),
    ("morphology.wing_length_m", 0.0, "> 0"),
    ("morphology.flap_frequency_hz", 0.0, "> 0"),
    ("hover_kinematics.frequency_hz", 0.0, "> 0"),
    ("hover_kinematics.frequency_hz", float("nan"), "finite"),
    ("morphology.body_inertia_B_kg_m2", [2.2e-9, -7.5e-9, 7.7e-9], "> 0"),
    ("planform.n_elements", 4, ">= 5"),
    ("planform.n_elements", 0, ">= 5"),
    ("planform.le_fraction", 1.5, "<= 1"),
    ("body_aero.c_drag_0", -0.01, ">= 0"),
    ("hover_kinematics.phi_amplitude_deg", 0.0, "> 0"),
    ("hover_kinematics.phi_amplitude_deg", 200.0, "<= 180"),
    ("hover_kinematics.rotation_fraction", 0.4, "<= 0.318"),
    ("hover_kinematics.rotation_fraction", -0.1, "> 0"),
    ("cdam.variant", "fancy", "not one of"),
    ("planform.kind", "spline", "not one of"),
])
def test_non_physical_values(tmp_path, shipped_data, dotted, bad, pattern):
    key = dotted if not isinstance(bad, list) else None
    p = write(tmp_path, mutated(shipped_data, dotted, bad))
    if key is None:
        i = next(i for i, v in enumerate(bad) if v <= 0)
        key = f"{dotted}[{i}]"
    assert_config_error(p, key, pattern)


@pytest.mark.parametrize("dotted, bad, section, pattern", [
    ("morphology.wing_inertia_W_kg_m2", [4.1e-11, 1.3e-12, 9.0e-11, -2.0e-12], "morphology", "triangle"),
    ("morphology.wing_inertia_W_kg_m2", [4.1e-11, -1.3e-12, 4.2e-11, 0.0], "morphology", "> 0"),
    ("morphology.wing_inertia_W_kg_m2", [4.1e-11, 1.3e-12, 4.2e-11, -8.0e-12], "morphology", "positive definite"),
    ("morphology.wing_cg_W_m", [9.0e-4, 0.02, 0.0], "morphology", "on the wing"),
    ("morphology.hinge_B_m", [6.8e-3, -2.6e-3, 2.6e-3], "morphology", "LEFT hinge"),
    ("planform.root_offset_hat", 0.6, "planform", "root_offset_hat"),
    ("hover_kinematics.rotation_sharpness", 2.0, "hover_kinematics", "exactly one"),
])
def test_cross_field_checks_name_the_section(tmp_path, shipped_data, dotted, bad, section, pattern):
    p = write(tmp_path, mutated(shipped_data, dotted, bad))
    assert_config_error(p, section, pattern)


def test_rotation_given_by_sharpness_or_fraction(tmp_path, shipped_data):
    d = mutated(shipped_data, "hover_kinematics.rotation_fraction", delete=True)
    assert_config_error(write(tmp_path, d), "hover_kinematics", "exactly one")
    d["hover_kinematics"]["rotation_sharpness"] = 2.0
    hk = load_insect(write(tmp_path, d)).hover_kinematics
    assert hk.sharpness == 2.0
    assert hk.rotation_duration_fraction == pytest.approx(math.tanh(2.0) / (2 * math.pi))
    assert hk.kinematics().rotation_sharpness == 2.0


def test_parametric_planform_needs_its_keys(tmp_path, shipped_data):
    p = write(tmp_path, mutated(shipped_data, "planform.r2_hat", delete=True))
    err = assert_config_error(p, "planform", "r2_hat")
    assert "planform.r2_hat" in str(err)


def test_not_a_mapping_and_bad_yaml(tmp_path, shipped_data):
    p = write(tmp_path, mutated(shipped_data, "morphology", [1, 2]))
    assert_config_error(p, "morphology", "expected a mapping")
    bad = tmp_path / "broken.yaml"
    bad.write_text("morphology: [1, 2\n")
    with pytest.raises(ConfigError, match="broken.yaml.*invalid YAML"):
        load_insect(bad)
    with pytest.raises(ConfigError, match="cannot read"):
        load_insect(tmp_path / "absent.yaml")


# ---------------------------------------------------------------------------------------------------
# Paths relative to the YAML file
# ---------------------------------------------------------------------------------------------------
def test_fourier_file_path_resolved_against_the_yaml_folder(tmp_path, shipped_data):
    sub = tmp_path / "insects"
    (sub / "wings").mkdir(parents=True)
    (sub / "wings" / "my_wing.ini").write_text("; placeholder: only its existence matters here\n")
    d = copy.deepcopy(shipped_data)
    d["planform"] = {"kind": "fourier_file", "path": "wings/my_wing.ini", "n_elements": 30}
    d["cdam"] = {"variant": "extended", "coefficients_file": "fits/cdam.yaml"}
    ins = load_insect(write(sub, d))
    assert Path(ins.planform.path) == (sub / "wings" / "my_wing.ini").resolve()
    assert ins.planform.length_m == ins.morphology.wing_length_m      # default: R of the morphology
    assert Path(ins.cdam.coefficients_file) == (sub / "fits" / "cdam.yaml").resolve()
    assert ins.cdam.variant == "extended"
    d["planform"]["length_m"] = 0.0132
    assert load_insect(write(sub, d)).planform.length_m == 0.0132
    # a missing wing file is reported at load time
    d["planform"]["path"] = "wings/absent.ini"
    assert_config_error(write(sub, d), "planform.path", "not found")
    del d["planform"]["path"]
    assert_config_error(write(sub, d), "planform", "planform.path")


def test_cdam_section_is_optional(tmp_path, shipped_data):
    d = mutated(shipped_data, "cdam", delete=True)
    ins = load_insect(write(tmp_path, d))
    assert ins.cdam.variant == "thesis"
    assert Path(ins.cdam.coefficients_file) == tmp_path.resolve() / "cdam_coefficients.yaml"


def test_dataclasses_are_frozen():
    ins = load_insect(SHIPPED)
    with pytest.raises(Exception):
        ins.morphology.body_mass_kg = 1.0
    for cls in (Morphology, BodyAero, PlanformParams, HoverKinematicsParams, CdamSelection, InsectParams):
        assert cls.__dataclass_params__.frozen


def test_yaml_1_2_exponent_floats_are_numbers(tmp_path):
    """1e-3 is a float (PyYAML alone would read it as a string)."""
    from flap_ros.core.config import load_yaml

    p = tmp_path / "n.yaml"
    p.write_text("a: 1e-3\nb: 2.5E+4\nc: 7\nd: -3e2\ne: word\n")
    assert load_yaml(p) == {"a": 0.001, "b": 25000.0, "c": 7, "d": -300.0, "e": "word"}


def test_yaml_documents_parsed_before_are_fresh_copies_and_edits_are_seen(tmp_path):
    """load_yaml keeps the documents it parsed (the runs of a batch load the same files): a caller that changes its
    document does not change the next load's, and an edited file is read as edited."""
    from flap_ros.core.config import ConfigError, load_yaml

    p = tmp_path / "d.yaml"
    p.write_text("a: {b: [1, 2]}\n")
    first = load_yaml(p)
    first["a"]["b"].append(3)
    second = load_yaml(p)                                  # from the parsed documents
    assert second == {"a": {"b": [1, 2]}}
    second["a"]["b"].append(4)
    assert load_yaml(p) == {"a": {"b": [1, 2]}}
    p.write_text("a: {b: [5]}\n")
    assert load_yaml(p) == {"a": {"b": [5]}}
    p.write_text("a: [\n")
    with pytest.raises(ConfigError, match="invalid YAML"):
        load_yaml(p)


def test_one_wingbeat_frequency(tmp_path, shipped_data):
    """The morphology's f and the hover kinematics' f are one quantity: a file that gives two is refused,
    naming both keys; the period every loop uses is 1/f."""
    p = write(tmp_path, mutated(shipped_data, "hover_kinematics.frequency_hz", 140.0))
    with pytest.raises(ConfigError) as e:
        load_insect(p)
    assert "hover_kinematics.frequency_hz" in str(e.value) and "morphology.flap_frequency_hz" in str(e.value)
    ins = load_insect()
    assert ins.period_s == 1.0 / ins.morphology.flap_frequency_hz == ins.hover().period_s
