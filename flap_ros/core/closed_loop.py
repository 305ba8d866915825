r"""The lockstep loop of the ROS nodes, in one process: the nodes' cores and an independent reference.

The ROS nodes (``flap_ros/nodes``) only convert messages and call the classes here:

- :class:`LoopSensor` (haltere node): every state sample -> :class:`flap_ros.core.sensor.HaltereSensor`;
  at stroke boundaries (or every sample) a :class:`WireReading`: what ``/flap/haltere`` and
  ``/flap/vision`` carry (sensed rate, orientation integrated from it, delayed position/velocity).
- :class:`LoopController` (controller node): a :class:`WireReading` -> the reading the controller
  needs (attitude deviation recovered from the orientation, ``log(q_WB0^-1 q)``, with ``q_WB0`` and
  the reference position taken from the first reading) -> :class:`flap_ros.core.controller.
  HierarchicalPD` -> the command for that stroke.
- :class:`flap_ros.core.physics_stepper.PhysicsStepper` (physics node) and
  :class:`flap_ros.core.perturbation_player.PerturbationPlayer` (gust injector).

:func:`run_closed_loop` runs the same objects in the order the lockstep enforces, through the physics'
:class:`~flap_ros.core.lockstep.LockstepGate`, with times passed
through integer nanoseconds exactly as in the messages, so a ROS run and this function give
bit-identical states: the determinism test compares them.

Lockstep order per stroke ``n`` (``msg_docs/``): physics has published the states up to ``n T``
(and ``/clock`` ``n T``); the injector has promised the perturbations up to ``(n + 1 + L) T``; the
haltere turns the state at ``n T`` into the reading stamped ``n T``; the controller turns it into the
command stamped ``n T``; physics integrates stroke ``n`` with it.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from flap_ros.core.commands import N_COMMAND
from flap_ros.core.controller import ControllerOutput
from flap_ros.core.laws import load_gains, make_controller
from flap_ros.core.dynamics import SL
from flap_ros.core.lockstep import LockstepGate, ns_to_s, s_to_ns, stroke_of_stamp, stroke_stamp_ns
from flap_ros.core.sensor import (HaltereSensor, SensorConfig, SensorReading, quat_conj, quat_exp, quat_log,
                                  quat_mul)

__all__ = ["WireReading", "LoopSensor", "LoopController", "sample_stamps_ns", "sensor_inputs",
           "ClosedLoopResult", "run_closed_loop", "scenario_with_seed", "yaw_of", "DEFAULT_LOOKAHEAD_STROKES"]

DEFAULT_LOOKAHEAD_STROKES = 4


def yaw_of(q_wxyz) -> float:
    """Yaw (ZYX, about world z) of a quaternion (w, x, y, z), rad."""
    w, x, y, z = q_wxyz
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def sensor_inputs(v_B, q_WB):
    """World-frame CoM velocity ``v_WB_W = R(q_WB) v_B`` (m/s) from the state's body-frame velocity.

    ``R`` as :func:`flap_ros.core.frames.quat_to_R`, written out with scalars (this runs for every
    state sample in the haltere node; the test checks it against ``quat_to_R``).
    """
    w, x, y, z = (float(c) for c in q_WB)
    a, b, c = (float(u) for u in v_B)
    return np.array([(1 - 2 * (y * y + z * z)) * a + 2 * (x * y - w * z) * b + 2 * (x * z + w * y) * c,
                     2 * (x * y + w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z - w * x) * c,
                     2 * (x * z - w * y) * a + 2 * (y * z + w * x) * b + (1 - 2 * (x * x + y * y)) * c])


def sample_stamps_ns(t_s, stroke: int, period_s: float) -> np.ndarray:
    """Stamps (ns) of a stroke's samples: ``round(t * 1e9)``, the last one the exact boundary stamp."""
    st = np.array([s_to_ns(t) for t in t_s], dtype=np.int64)
    if st.size:
        st[-1] = stroke_stamp_ns(stroke + 1, period_s)
    return st


class WireReading(NamedTuple):
    """One haltere + vision reading as the messages carry it.

    t_ns : int, reading time (stamp), ns.
    w_B_rad_s : (3,) sensed body rate (delayed, biased, noisy).
    q_WB : (4,) orientation integrated from the sensed rate (w, x, y, z).
    p_W_m, v_W_m_s : (3,) delayed, noisy position and velocity of the CoM, world frame.
    """

    t_ns: int
    w_B_rad_s: np.ndarray
    q_WB: np.ndarray
    p_W_m: np.ndarray
    v_W_m_s: np.ndarray


class LoopSensor:
    """The haltere node's core (module docstring).

    Parameters
    ----------
    config : SensorConfig
    period_s : float
    seed : int
    publish_every_sample : bool
        Also return a reading for samples between stroke boundaries.
    """

    def __init__(self, config: SensorConfig, period_s: float, seed: int = 0, publish_every_sample: bool = False):
        config.validate()
        self.config = config
        self.period_s = float(period_s)
        self.seed = int(seed)
        self.publish_every_sample = bool(publish_every_sample)
        self.sensor: HaltereSensor | None = None
        self.last_ns: int | None = None

    def declaration(self) -> dict:
        """What the sensor declares at start-up (the haltere node's ``sensor`` diagnostic): the delays it
        applies, in seconds and strokes (``rate_delay_s``, ``position_delay_s``, ``rate_delay_strokes``,
        ``position_delay_strokes``)."""
        rate, pos = self.config.rate_delay(self.period_s), self.config.position_delay(self.period_s)
        return {"rate_delay_s": rate, "position_delay_s": pos, "rate_delay_strokes": rate / self.period_s,
                "position_delay_strokes": pos / self.period_s}

    def on_state(self, t_ns: int, p_W, q_WB, v_B, w_B) -> WireReading | None:
        """Take one true state sample (stamp ns; position m, quaternion (w, x, y, z), body velocity
        m/s, body rate rad/s); return the reading to publish, or None.

        Raises
        ------
        ValueError
            A stamp not after the previous one, or a non-finite sample (the sensor's checks).
        """
        t_ns = int(t_ns)
        if self.last_ns is not None and t_ns <= self.last_ns:
            raise ValueError(f"state stamp {t_ns} ns is not after the previous one ({self.last_ns} ns)")
        q = np.asarray(q_WB, float)
        if self.sensor is None:
            self.sensor = HaltereSensor(self.config, self.period_s, self.seed, q_WB0=q / np.linalg.norm(q))
        r = self.sensor.update(ns_to_s(t_ns), w_B, p_W, sensor_inputs(v_B, q), q_WB=q)
        self.last_ns = t_ns
        if not (self.publish_every_sample or stroke_of_stamp(t_ns, self.period_s) is not None):
            return None
        return self.wire(t_ns, r)

    def wire(self, t_ns: int, r: SensorReading) -> WireReading:
        """The message content of a reading (orientation = the selected attitude estimate)."""
        if self.config.attitude_integration == "per_axis":
            q = quat_mul(self.sensor.q_WB0, quat_exp(r.attitude_B_rad))
        else:
            q = np.asarray(r.q_WB, float)
        return WireReading(int(t_ns), np.asarray(r.w_WB_B_rad_s, float).copy(), q, np.asarray(r.p_WB_W_m, float).copy(),
                           np.asarray(r.v_WB_W_m_s, float).copy())


class LoopController:
    """The controller node's core (module docstring).

    Parameters
    ----------
    gains : ControllerGains or PredictiveGains
        Either law (:mod:`flap_ros.core.laws`).
    insect : InsectParams
    enabled : bool
        False: every command is zero (the open-loop runs of a scenario with ``controller.enabled: false``).
    reference_pose : (p_W (3,), q_WB (4,)), optional
        Position and attitude to hold. Default: taken from the first reading (a run that starts at rest
        at the reference). A run started on the periodic hover (:mod:`flap_ros.core.periodic_hover`)
        passes the pose the hover is held about, which the first reading is not (the PD's periodic
        hover sits off its reference by the PD's steady-state error).

    The delays of the readings are the ones the sensor declares (:meth:`declare_sensor`, from
    :meth:`LoopSensor.declaration`; the haltere node publishes it on ``/flap/diagnostics``): the controller
    compares them with its gains' design delays and notes a mismatch (:meth:`new_notes`).
    """

    def __init__(self, gains, insect, enabled: bool = True, reference_pose=None):
        self.pd = make_controller(gains, insect)
        self.period_s = insect.period_s
        self.rate_delay_s = math.nan
        self.position_delay_s = math.nan
        self.declared = False
        self.undeclared_noted = False
        self.enabled = bool(enabled)
        self.q_WB0: np.ndarray | None = None
        self.reference_t_ns: int | None = None
        self.n_notes = 0
        if reference_pose is not None:
            p, q = (np.asarray(a, float) for a in reference_pose)
            self.q_WB0 = q / np.linalg.norm(q)
            self.pd.set_reference(p)

    def declare_sensor(self, declaration) -> None:
        """The sensor's declaration (``rate_delay_s``, ``position_delay_s``): its delays are checked against
        the gains (once; a later declaration that differs is noted as well)."""
        rate, pos = float(declaration["rate_delay_s"]), float(declaration["position_delay_s"])
        if self.declared:
            if (rate, pos) != (self.rate_delay_s, self.position_delay_s):
                self.pd.notes.append(f"the sensor declared other delays ({rate:g} s, {pos:g} s) after "
                                     f"({self.rate_delay_s:g} s, {self.position_delay_s:g} s)")
            return
        self.rate_delay_s, self.position_delay_s, self.declared = rate, pos, True
        self.pd.check_sensor_delays(rate, pos)

    def reading(self, w: WireReading) -> SensorReading:
        """The controller's reading from a wire reading (the first one sets ``q_WB0`` and the reference position)."""
        q = np.asarray(w.q_WB, float)
        if self.reference_t_ns is None:
            self.reference_t_ns = int(w.t_ns)
        if self.q_WB0 is None:
            self.q_WB0 = q.copy()
            self.pd.set_reference(w.p_W_m)
        att = quat_log(quat_mul(quat_conj(self.q_WB0), q))
        return SensorReading(ns_to_s(w.t_ns), np.asarray(w.w_B_rad_s, float), att, q, att, yaw_of(q),
                             np.asarray(w.p_W_m, float), np.asarray(w.v_W_m_s, float), np.zeros(3),
                             self.rate_delay_s, self.position_delay_s)

    def on_reading(self, stroke: int, w: WireReading) -> ControllerOutput:
        """Command for ``stroke`` from its reading (stamped at the stroke's start)."""
        if not self.declared and stroke >= 1 and not self.undeclared_noted:
            self.undeclared_noted = True            # (the declaration comes with the first reading, on its own topic)
            self.pd.notes.append("the sensor has not declared its delays: they are not checked against the "
                                 "gains' design delays until it does")
        r = self.reading(w)
        if not self.enabled:
            z = np.zeros(N_COMMAND)
            from flap_ros.core.commands import Saturation
            nan = np.full(4, np.nan)
            return ControllerOutput(z, z.copy(), Saturation(False, False, False, False), False, 0, 0.0, 0.0, nan, nan,
                                    True, "", stroke)
        return self.pd.update(r, stroke)

    def new_notes(self) -> list[str]:
        """Notes of the controller (delay mismatches) not returned before."""
        notes = self.pd.notes[self.n_notes:]
        self.n_notes = len(self.pd.notes)
        return list(notes)


def scenario_with_seed(scenario, seed: int | None):
    """The scenario with its seed replaced (``--seed``), keeping its file."""
    if seed is None or int(seed) == scenario.seed:
        return scenario
    sc = dataclasses.replace(scenario, seed=int(seed))
    object.__setattr__(sc, "file", scenario.file)
    return sc


@dataclasses.dataclass
class ClosedLoopResult:
    """Output of :func:`run_closed_loop`.

    Attributes
    ----------
    t_ns : (M,) stamps of the state samples (t = 0 first), ns.
    x : (M, 25) states.
    commands : (K, 5) applied commands, one per integrated stroke.
    commands_unlimited : (K, 5)
    divergence : Divergence or None
    period_s : float
    notes : tuple of str
        The controller's notes (a sensor delay that differs from the gains' design), as the controller node
        publishes them on ``/flap/diagnostics``.
    """

    t_ns: np.ndarray
    x: np.ndarray
    commands: np.ndarray
    commands_unlimited: np.ndarray
    divergence: object
    period_s: float
    notes: tuple = ()


def run_closed_loop(scenario, *, strokes: int | None = None, seed: int | None = None, insect=None,
                    samples_per_stroke: int = 10, wind_samples_per_stroke: int = 20,
                    lookahead_strokes: int = DEFAULT_LOOKAHEAD_STROKES, gains=None,
                    max_position_deviation_m: float = 1.0, max_attitude_deviation_rad: float = 2.0,
                    start: str | None = None) -> ClosedLoopResult:
    """Run a scenario through the nodes' cores in one process (module docstring).

    Parameters
    ----------
    scenario : Scenario, name or path
    strokes : int, optional
        Run length (default the scenario's).
    seed : int, optional
        Replaces the scenario seed.
    insect : InsectParams or path, optional
    samples_per_stroke, wind_samples_per_stroke, lookahead_strokes : int
        As the node parameters.
    gains : ControllerGains or PredictiveGains, optional
        Default the scenario's gains file, else the shipped one.
    insect : InsectParams or path, optional
        Default the scenario's ``insect``, else the shipped one.
    start : {'periodic', 'rest'}, optional
        Default the scenario's ``start`` (:mod:`flap_ros.core.periodic_hover`).
    """
    from flap_ros.core.params import load_insect
    from flap_ros.core.perturbation_player import PerturbationPlayer
    from flap_ros.core.physics_stepper import Divergence, PhysicsStepper
    from flap_ros.core.scenario import load_scenario

    if not hasattr(scenario, "events"):
        scenario = load_scenario(scenario)
    scenario = scenario_with_seed(scenario, seed)
    if insect is None:
        insect = scenario.insect_path()
    if insect is None or not hasattr(insect, "morphology"):
        insect = load_insect(insect)
    from flap_ros.core.periodic_hover import resolve_start

    start = resolve_start(scenario, start)
    n_strokes = int(strokes if strokes is not None else scenario.strokes)
    stepper = PhysicsStepper.from_insect(insect, samples_per_stroke=samples_per_stroke,
                                         max_position_deviation_m=max_position_deviation_m,
                                         max_attitude_deviation_rad=max_attitude_deviation_rad)
    T = stepper.period_s
    player = PerturbationPlayer(scenario.timeline(T), T, wind_samples_per_stroke)
    sensor = LoopSensor(scenario.sensor, T, scenario.seed_for("sensor"))
    if gains is None:
        gains = load_gains(scenario.gains_path())
    pose = None
    if start == "periodic":
        from flap_ros.core.periodic_hover import periodic_hover

        ph = periodic_hover(insect, gains, samples_per_stroke=samples_per_stroke, enabled=scenario.controller.enabled)
        stepper.x, stepper.x0, stepper.u_prev = ph.x0.copy(), ph.x0.copy(), ph.command.copy()
        pose = (ph.reference_p_W_m, ph.reference_q_WB)
    ctrl = LoopController(gains, insect, scenario.controller.enabled, reference_pose=pose)
    ctrl.declare_sensor(sensor.declaration())           # the haltere node's start-up diagnostic

    def deliver(outs):
        for o in outs:
            if o.kind == "velocity_kick":
                stepper.add_kick(ns_to_s(o.t_ns), o.a, o.b, o.frame)
            elif o.kind == "wind":
                stepper.set_wind(ns_to_s(o.t_ns), o.a)
            else:
                stepper.set_wrench(ns_to_s(o.t_ns), o.a, o.b)

    def state_msg(t_ns, x):
        return sensor.on_state(t_ns, x[SL.p], x[SL.q], x[SL.v], x[SL.w])

    gate = LockstepGate(T, N_COMMAND, wait_for_injector=False)     # the injector's horizon: advance() above
    t_list, x_list, cmds, cmds_u = [0], [stepper.x.copy()], [], []
    wire = state_msg(0, stepper.x)
    div = None
    for n in range(n_strokes):
        deliver(player.advance(stroke_stamp_ns(n + 1 + lookahead_strokes, T)))   # on /clock n T
        out = ctrl.on_reading(n, wire)
        cmds.append(out.command)
        cmds_u.append(out.command_unlimited)
        gate.offer_command(stroke_stamp_ns(n, T), out.command)
        u, _missing = gate.take(n)
        try:
            res = stepper.integrate_stroke(u)
        except Divergence as exc:
            gate.stop(exc)
            div = exc
            if exc.partial is not None:
                for t, x in zip(exc.partial.t_s, exc.partial.x):     # stamps of a cut stroke: round(t * 1e9)
                    t_list.append(s_to_ns(t))
                    x_list.append(x)
            break
        wire = None
        for t_ns, x in zip(sample_stamps_ns(res.t_s, n, T), res.x):
            t_list.append(int(t_ns))
            x_list.append(x)
            w = state_msg(int(t_ns), x)
            if w is not None:
                wire = w
    return ClosedLoopResult(np.array(t_list, dtype=np.int64), np.array(x_list), np.array(cmds).reshape(-1, N_COMMAND),
                            np.array(cmds_u).reshape(-1, N_COMMAND), div, T, tuple(ctrl.pd.notes))
