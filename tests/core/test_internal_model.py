"""The physics as the predictive law's internal model (core/internal_model.py, ``model.kind: physics_one_stroke``):
its prediction against the physics node's own next stroke, model mismatch, the file key that names its insect, and
the law's fixed point with it."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.core import frames as F
from flap_ros.core.config import ConfigError
from flap_ros.core.dynamics import SL
from flap_ros.core.internal_model import OneStrokeModel
from flap_ros.core.laws import gains_from_data, load_gains, make_controller
from flap_ros.core.params import load_insect
from flap_ros.core.periodic_hover import periodic_hover
from flap_ros.core.physics_stepper import PhysicsStepper
from flap_ros.core.predictive import PredictiveController, reduced_deviation
from flap_ros.core.sensor import SensorReading

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config" / "controller_gains_predictive.yaml"


@pytest.fixture(scope="module")
def insect():
    return load_insect(None)


def _physics_data(**model):
    data = yaml.safe_load(SHIPPED.read_text())
    data["model"] = dict(data["model"], kind="physics_one_stroke", **model)
    return data


def _body(x):
    q = x[SL.q] / np.linalg.norm(x[SL.q])
    return x[SL.p], q, F.quat_to_R(q) @ x[SL.v], x[SL.w]


def test_the_prediction_is_the_physics_next_stroke(insect):
    """From the physics' boundary state and the commands it flew, the model gives its next boundary state: after a
    kick, with changing commands, many strokes into the run."""
    st = PhysicsStepper.from_insect(insect, wing_wrenches=False)
    model = OneStrokeModel(insect)
    rng = np.random.default_rng(3)
    st.add_kick(0.0, (0.0, 0.02, 0.01), (3.0, 0.0, -2.0), "world")
    worst = 0.0
    for n in range(25):
        x0, u_before = st.x.copy(), st.u_prev.copy()
        u = rng.normal(0.0, 0.02, 5)
        x1 = st.integrate_stroke(u).x[-1]
        if n == 0:           # the kick is applied in stroke 0: the model predicts the strokes after it
            continue
        pred = model.predict(*_body(x0), u_before, u)
        for a, b in zip(pred, _body(x1)):
            worst = max(worst, float(np.max(np.abs(np.asarray(a) - b) / (1e-3 + np.abs(b)))))
    assert worst < 1e-9


def test_another_insect_is_mismatch_the_model_is_the_gains_insect(insect, tmp_path):
    """A heavier insect flown: the controller's model stays the gains' (nominal) insect, so it predicts a different
    next state than the heavy insect's own physics."""
    cfg = REPO / "config"
    ins = yaml.safe_load((cfg / "bumblebee.yaml").read_text())          # the nominal hover trim kept (mismatch)
    ins["morphology"]["body_mass_kg"] = float(ins["morphology"]["body_mass_kg"]) * 1.1
    ins["cdam"]["coefficients_file"] = str(cfg / ins["cdam"]["coefficients_file"])
    ins["hover_trim_file"] = str(cfg / ins["hover_trim_file"])
    if isinstance(ins.get("planform"), dict) and ins["planform"].get("path"):
        ins["planform"]["path"] = str(cfg / ins["planform"]["path"])
    (tmp_path / "heavy.yaml").write_text(yaml.safe_dump(ins))
    heavy = load_insect(tmp_path / "heavy.yaml")
    g = gains_from_data(_physics_data(), source=str(SHIPPED), base_dir=SHIPPED.parent)
    ctrl = make_controller(g, heavy)
    assert ctrl.internal_model.insect.morphology.body_mass_kg == insect.morphology.body_mass_kg
    st = PhysicsStepper.from_insect(heavy, wing_wrenches=False)
    x0, u = st.x.copy(), np.zeros(5)
    x1 = st.integrate_stroke(u).x[-1]
    vz_true = _body(x1)[2][2]
    vz_nominal = ctrl.internal_model.predict(*_body(x0), u, u)[2][2]
    vz_heavy = OneStrokeModel(heavy).predict(*_body(x0), u, u)[2][2]
    assert vz_heavy == pytest.approx(vz_true, rel=1e-9, abs=1e-12)
    assert abs(vz_nominal - vz_true) > 1e3 * abs(vz_heavy - vz_true) + 1e-6


def test_the_model_insect_key_is_resolved_against_the_gains_file_and_checked(tmp_path):
    cfg = REPO / "config"
    data = _physics_data(insect="bumblebee.yaml")
    path = cfg / "controller_gains_predictive.yaml"
    g = gains_from_data(data, source=str(path), base_dir=cfg)
    assert Path(g.model.insect) == (cfg / "bumblebee.yaml").resolve()
    out = tmp_path / "gains.yaml"
    out.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"model\.insect.*not found"):
        load_gains(out)                            # relative to its own folder, where there is no bumblebee.yaml
    with pytest.raises(ConfigError, match=r"model\.kind"):
        gains_from_data(_physics_data() | {"model": dict(_physics_data()["model"], kind="neural")}, source="g")


def test_the_physics_law_needs_its_model_and_settles_on_the_periodic_hover(insect):
    g = gains_from_data(_physics_data(), source=str(SHIPPED), base_dir=SHIPPED.parent)
    c = make_controller(g, insect)
    with pytest.raises(ValueError, match="internal model"):
        PredictiveController(g, c.units, c.hover_amplitude_rad)
    ph = periodic_hover(insect, g)
    assert ph.residual < 1e-12
    # on the orbit the prediction is the reading itself and the command the one held: the law's update keeps it
    p, q, v, w = _body(ph.x0)
    r = SensorReading(0.0, w, np.zeros(3), q, np.zeros(3), 0.0, p, v, np.zeros(3), insect.period_s, insect.period_s)
    ctrl = make_controller(g, insect, ph.reference_p_W_m)
    ctrl.last_command = ph.command.copy()
    ctrl.prev_command = ph.command.copy()
    for n in range(3):
        out = ctrl.update(r, n)
        np.testing.assert_allclose(out.command_unlimited, ph.command, atol=1e-10)
    np.testing.assert_allclose(ctrl.steady_command(r), ph.command, atol=1e-12)


def test_the_physics_correction_is_bounded_like_the_linear_one(insect):
    """The correction the physics predicts is used in full within the bound and scaled to it beyond (the contractive
    file: one static feedback at every size; the shipped file schedules it, tests/control/test_predictive.py)."""
    from tests.control.test_predictive import _reading

    g = load_gains(SHIPPED.with_name("controller_gains_predictive_contractive.yaml"))
    assert g.model.kind == "physics_one_stroke"
    _, _, _, G = g.arrays()
    scale = np.array(g.prediction.state_scale)
    r = g.prediction.max_correction
    T = insect.period_s
    for size, full in ((0.2, True), (30.0, False)):
        s = np.zeros(12)
        s[9] = size * scale[9]                       # a roll-rate deviation
        ctrl = make_controller(g, insect)
        ctrl.fallback = None
        rd = _reading(s, ctrl, T)
        nxt = ctrl.internal_model.predict(rd.p_WB_W_m, rd.q_WB, rd.v_WB_W_m_s, rd.w_WB_B_rad_s, ctrl.u_h, ctrl.u_h)
        c = reduced_deviation(*nxt, ctrl.p_ref_W_m, g.hover) - ctrl.deviation(rd)
        c_size = np.max(np.abs(c / scale))
        out = ctrl.update(rd, 0)
        u_expect = ctrl.u_h - G @ (ctrl.deviation(rd) + min(1.0, r / c_size) * c)
        np.testing.assert_allclose(out.command_unlimited, u_expect, rtol=1e-9, atol=1e-12)
        assert (ctrl.last_correction_scale == 1.0) == full
