r"""The lockstep loop of the ROS nodes, in one process: the nodes' cores and an independent reference.

The ROS nodes (``flap_ros/nodes``) only convert messages and call the classes here:

- :class:`LoopSensor` (haltere node): every state sample -> :class:`flap_ros.core.sensor_fast.FastHaltereSensor`
  (the compiled, bit-identical twin of :class:`flap_ros.core.sensor.HaltereSensor`, which ``reference=True``
  uses; a stroke of samples per call in the in-process loop, one per message in the node);
  at stroke boundaries (or every sample) a :class:`WireReading`: what ``/flap/haltere`` and
  ``/flap/vision`` carry (sensed rate, orientation integrated from it, delayed position/velocity).
- :class:`LoopController` (controller node): a :class:`WireReading` -> the reading the controller
  needs (attitude deviation recovered from the orientation, ``log(q_WB0^-1 q)``, with ``q_WB0`` and
  the reference position taken from the first reading) -> :class:`flap_ros.core.controller.
  HierarchicalPD` -> the command for that stroke.
- :class:`flap_ros.core.physics_stepper.PhysicsStepper` (physics node) and
  :class:`flap_ros.core.perturbation_player.PerturbationPlayer` (gust injector).

:func:`run_closed_loop` runs the same objects in the order the lockstep enforces (:class:`LoopRun`: the
physics, injector and haltere side one stroke at a time, which the Gymnasium environment drives too),
through the physics' :class:`~flap_ros.core.lockstep.LockstepGate`, with times passed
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
from flap_ros.core.sensor_fast import OUT_LAYOUT, FastHaltereSensor
from flap_ros.core.sensor import (HaltereSensor, SensorConfig, SensorReading, float_values, quat_conj, quat_exp,
                                  quat_log, quat_mul)

__all__ = ["WireReading", "LoopSensor", "LoopController", "LoopRun", "sample_stamps_ns", "sensor_inputs",
           "ClosedLoopResult", "run_closed_loop", "scenario_with_seed", "yaw_of", "DEFAULT_LOOKAHEAD_STROKES"]

DEFAULT_LOOKAHEAD_STROKES = 4


def yaw_of(q_wxyz) -> float:
    """Yaw (ZYX, about world z) of a quaternion (w, x, y, z), rad."""
    w, x, y, z = float_values(q_wxyz)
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
    t = np.asarray(t_s, dtype=float).reshape(-1) * 1e9
    # s_to_ns of each (round half to even, as np.rint); a non-finite time raises there
    st = np.rint(t).astype(np.int64) if np.isfinite(t).all() else np.array([s_to_ns(v) for v in t_s], dtype=np.int64)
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
    reference : bool
        Use the reference :class:`flap_ros.core.sensor.HaltereSensor` (one Python update per sample)
        instead of its compiled twin :class:`flap_ros.core.sensor_fast.FastHaltereSensor` (the default;
        bit-identical readings, ``tests/core/test_sensor_fast.py``).
    """

    def __init__(self, config: SensorConfig, period_s: float, seed: int = 0, publish_every_sample: bool = False,
                 reference: bool = False):
        config.validate()
        self.config = config
        self.period_s = float(period_s)
        self.seed = int(seed)
        self.publish_every_sample = bool(publish_every_sample)
        self.reference = bool(reference)
        self.sensor: HaltereSensor | FastHaltereSensor | None = None
        self.last_ns: int | None = None
        self._boundaries: dict[int, int | None] = {}

    def warm_up(self) -> None:
        """Load the compiled sensor's kernel now (numba's cache), not on the first sample of the run."""
        if not self.reference:
            from flap_ros.core.sensor_fast import warm_up
            warm_up(self.config)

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
        if self.reference:
            if self.sensor is None:
                self.sensor = HaltereSensor(self.config, self.period_s, self.seed, q_WB0=q / np.linalg.norm(q))
            r = self.sensor.update(ns_to_s(t_ns), w_B, p_W, sensor_inputs(v_B, q), q_WB=q)
            self.last_ns = t_ns
            if not (self.publish_every_sample or stroke_of_stamp(t_ns, self.period_s) is not None):
                return None
            return self.wire(t_ns, r)
        if self.sensor is None:
            self.sensor = FastHaltereSensor(self.config, self.period_s, self.seed, q_WB0=q / np.linalg.norm(q))
        # one sample straight to the compiled sensor (the haltere node's path: one per message)
        row = self.sensor._run(np.array([t_ns / 1e9]), np.array(w_B, float).reshape(1, 3),
                               np.array(q).reshape(1, 4), np.array(p_W, float).reshape(1, 3),
                               np.array(v_B, float).reshape(1, 3), True)[0]
        self.last_ns = t_ns
        if not (self.publish_every_sample or stroke_of_stamp(t_ns, self.period_s) is not None):
            return None
        L = OUT_LAYOUT
        return WireReading(t_ns, row[L["w"]].copy(), row[L["q_sel"]].copy(), row[L["p"]].copy(), row[L["v"]].copy())

    def on_states(self, t_ns, X) -> list[tuple[int, WireReading]]:
        """Many true state samples at once: stamps ``t_ns`` (M,) ns, states ``X`` (M, 25) (layout of
        :mod:`flap_ros.core.dynamics`); returns ``(index, reading)`` of the samples that publish (the
        stroke boundaries, or all with ``publish_every_sample``). The compiled sensor; same readings
        as :meth:`on_state` sample by sample.

        Raises
        ------
        ValueError
            As :meth:`on_state`; nothing of the call is taken then.
        """
        if self.reference:
            out = []
            for k, (t, x) in enumerate(zip(t_ns, X)):
                w = self.on_state(int(t), x[SL.p], x[SL.q], x[SL.v], x[SL.w])
                if w is not None:
                    out.append((k, w))
            return out
        st = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        if st.size == 0:
            return []
        if not ((st[1:] > st[:-1]).all() and (self.last_ns is None or st[0] > self.last_ns)):
            prev = self.last_ns
            for t in st.tolist():
                if prev is not None and t <= prev:
                    raise ValueError(f"state stamp {t} ns is not after the previous one ({prev} ns)")
                prev = t
        X = np.asarray(X, float).reshape(st.size, 25)
        if self.sensor is None:
            q = X[0, SL.q]
            self.sensor = FastHaltereSensor(self.config, self.period_s, self.seed, q_WB0=q / np.linalg.norm(q))
        rows = self.sensor.update_states(st / 1e9, X)      # ns_to_s, elementwise
        self.last_ns = int(st[-1])
        L = OUT_LAYOUT
        if self.publish_every_sample:
            pub = range(st.size)
        else:        # the samples stamped on a stroke boundary (stroke_of_stamp), among the few in range
            T = self.period_s
            n0, n1 = max(0, math.floor(int(st[0]) / 1e9 / T) - 1), math.ceil(int(st[-1]) / 1e9 / T) + 1
            bounds = {b for b in (self._boundary_ns(n) for n in range(n0, n1 + 1)) if b is not None}
            pub = [k for k, t in enumerate(st.tolist()) if t in bounds]
        out = []
        for k in pub:
            r = rows[k]
            out.append((k, WireReading(int(st[k]), r[L["w"]].copy(), r[L["q_sel"]].copy(), r[L["p"]].copy(),
                                       r[L["v"]].copy())))
        return out

    def _boundary_ns(self, n: int) -> int | None:
        """The stamp of stroke ``n``'s boundary when ``stroke_of_stamp`` takes it for a boundary, else None;
        remembered for the strokes just around the last asked for."""
        b = self._boundaries.get(n, False)
        if b is False:
            b = stroke_stamp_ns(n, self.period_s)
            b = b if stroke_of_stamp(b, self.period_s) is not None else None
            if len(self._boundaries) > 8:
                self._boundaries = {k: v for k, v in self._boundaries.items() if k >= n - 4}
            self._boundaries[n] = b
        return b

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


class LoopRun:
    """The physics, injector and haltere side of the in-process lockstep, one stroke at a time.

    What :func:`run_closed_loop` does around the controller, for callers that bring their own
    commands (the Gymnasium environment, :mod:`flap_ros.control.gym_env`): :attr:`wire` is the reading
    of the stroke boundary just reached (stamped ``n T``), :meth:`fly` integrates stroke ``n`` with a
    command after the injector has promised its perturbations up to ``(n + 1 + L) T``, then reads
    the new boundary. Same objects and order as the nodes (module docstring).

    Parameters are those of :func:`run_closed_loop` (``scenario`` a loaded Scenario, ``insect`` an
    InsectParams), and ``initial``: ``(state, command)`` at t = 0 (default the physics' start at rest; the
    periodic hover's for a periodic start, :mod:`flap_ros.core.periodic_hover`); ``wing_wrenches``: each stroke's
    result also carries each wing's wrench (the physics node publishes them; the in-process loop has no use for
    them, default off). ``keep=False``: :attr:`t_ns`, :attr:`x` and :attr:`delivered` keep nothing of the run (a
    consumer that takes each stroke as it comes, the flight node: a long run's memory stays flat).
    """

    def __init__(self, scenario, insect, *, samples_per_stroke: int = 10, wind_samples_per_stroke: int = 20,
                 lookahead_strokes: int = DEFAULT_LOOKAHEAD_STROKES, max_position_deviation_m: float = 1.0,
                 max_attitude_deviation_rad: float = 2.0, reference: bool = False, initial=None,
                 wing_wrenches: bool = False, keep: bool = True):
        from flap_ros.core.perturbation_player import PerturbationPlayer
        from flap_ros.core.physics_stepper import PhysicsStepper

        self.scenario = scenario
        self.stepper = PhysicsStepper.from_insect(insect, samples_per_stroke=samples_per_stroke,
                                                  max_position_deviation_m=max_position_deviation_m,
                                                  max_attitude_deviation_rad=max_attitude_deviation_rad,
                                                  wing_wrenches=wing_wrenches)
        if initial is not None:             # (state, command) at t = 0, e.g. the periodic hover's
            x0, u0 = initial
            self.stepper.x, self.stepper.x0 = np.array(x0, float), np.array(x0, float)
            self.stepper.u_prev = np.array(u0, float)
        T = self.period_s = self.stepper.period_s
        self.player = PerturbationPlayer(scenario.timeline(T), T, wind_samples_per_stroke)
        self.sensor = LoopSensor(scenario.sensor, T, scenario.seed_for("sensor"), reference=reference)
        self.lookahead_strokes = int(lookahead_strokes)
        self.gate = LockstepGate(T, N_COMMAND, wait_for_injector=False)   # the injector's horizon: deliver()
        self.t_ns: list[int] = [0]
        self.x: list[np.ndarray] = [self.stepper.x.copy()]
        x = self.stepper.x
        self.wire: WireReading | None = self.sensor.on_state(0, x[SL.p], x[SL.q], x[SL.v], x[SL.w])
        self.n = 0
        self.divergence = None
        self.last: object = None           # the StrokeResult of the last stroke flown
        self.delivered: list = []          # every injector message handed to the physics, in order
        self.keep = bool(keep)

    def deliver(self) -> list:
        """The injector's messages up to ``(n + 1 + L) T`` to the physics (on ``/clock`` ``n T``); returns
        ``[(message, (reason, late))]``: each :class:`~flap_ros.core.perturbation_player.Outgoing` in the order the
        injector publishes it, with what the physics answered (``PhysicsStepper.add_kick`` and its twins: a rejection
        reason or None, and whether it came after its time was integrated)."""
        T = self.period_s
        outs = self.player.advance(stroke_stamp_ns(self.n + 1 + self.lookahead_strokes, T))
        if self.keep:
            self.delivered.extend(outs)
        answers = []
        for o in outs:
            if o.kind == "velocity_kick":
                answers.append((o, self.stepper.add_kick(ns_to_s(o.t_ns), o.a, o.b, o.frame)))
            elif o.kind == "wind":
                answers.append((o, self.stepper.set_wind(ns_to_s(o.t_ns), o.a)))
            else:
                answers.append((o, self.stepper.set_wrench(ns_to_s(o.t_ns), o.a, o.b)))
        return answers

    def fly(self, command) -> bool:
        """Stroke ``n`` with ``command`` (5,) through the gate; False when it diverged (:attr:`divergence`
        set, the valid samples of the cut stroke kept), True otherwise (:attr:`wire` is the new reading)."""
        from flap_ros.core.physics_stepper import Divergence

        n, T = self.n, self.period_s
        self.gate.offer_command(stroke_stamp_ns(n, T), command)
        u, _missing = self.gate.take(n)
        try:
            res = self.stepper.integrate_stroke(u)
        except Divergence as exc:
            self.gate.stop(exc)
            self.divergence = exc
            if exc.partial is not None:
                for t, x in zip(exc.partial.t_s, exc.partial.x):     # stamps of a cut stroke: round(t * 1e9)
                    self.t_ns.append(s_to_ns(t))
                    self.x.append(x)
            self.wire = None
            return False
        stamps = sample_stamps_ns(res.t_s, n, T)
        if self.keep:
            self.t_ns.extend(stamps.tolist())
            self.x.extend(res.x)
        pub = self.sensor.on_states(stamps, res.x)
        self.wire = pub[-1][1] if pub else None
        self.last = res
        self.n = n + 1
        return True


def loop_start(start: str, insect, gains, samples_per_stroke: int, enabled: bool, periodic_solver: str = "chord"):
    """``(initial, reference_pose)`` of a run's start: for ``periodic`` the periodic hover's state and command at
    t = 0 and the pose the controller holds (:func:`flap_ros.core.periodic_hover.periodic_hover`, solved by
    ``periodic_solver``); for ``rest`` ``(None, None)`` (the physics' start at rest, the controller's first reading
    as its reference)."""
    if start != "periodic":
        return None, None
    from flap_ros.core.periodic_hover import periodic_hover

    ph = periodic_hover(insect, gains, samples_per_stroke=samples_per_stroke, enabled=enabled, solver=periodic_solver)
    return (ph.x0, ph.command), (ph.reference_p_W_m, ph.reference_q_WB)


def run_closed_loop(scenario, *, strokes: int | None = None, seed: int | None = None, insect=None,
                    samples_per_stroke: int = 10, wind_samples_per_stroke: int = 20,
                    lookahead_strokes: int = DEFAULT_LOOKAHEAD_STROKES, gains=None,
                    max_position_deviation_m: float = 1.0, max_attitude_deviation_rad: float = 2.0,
                    reference: bool = False, start: str | None = None,
                    periodic_solver: str = "chord", settle=None) -> ClosedLoopResult:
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
    reference : bool
        The reference path: the Python sensor fed one sample at a time (as before the compiled
        sensor); the default path gives bit-identical results (``tests/core/test_sensor_fast.py``).
    insect : InsectParams or path, optional
        Default the scenario's ``insect``, else the shipped one.
    start : {'periodic', 'rest'}, optional
        Default the scenario's ``start`` (:mod:`flap_ros.core.periodic_hover`).
    periodic_solver : {'chord', 'linearised'}
        How the periodic start is solved (:func:`flap_ros.core.periodic_hover.periodic_hover` ``solver``; the
        nodes' is ``'chord'``; ``'linearised'`` costs a few strokes per new gains, the tuning's candidates).
    settle : OrbitSettled, optional
        Stop the run once it has settled after its perturbation (:class:`flap_ros.core.settle.OrbitSettled`:
        only for a run that starts on its periodic loop; the restoring times are those of the full run).
        The result then has fewer strokes than asked for.
    """
    from flap_ros.core.params import load_insect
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
    if settle is not None and start != "periodic":
        raise ValueError("run_closed_loop: settle= tests the deviation from the run's first stroke, the periodic "
                         f"hover's orbit; it needs a periodic start, not {start!r}")
    n_strokes = int(strokes if strokes is not None else scenario.strokes)
    if gains is None:
        gains = load_gains(scenario.gains_path())
    initial, pose = loop_start(start, insect, gains, samples_per_stroke, scenario.controller.enabled, periodic_solver)
    run = LoopRun(scenario, insect, samples_per_stroke=samples_per_stroke,
                  wind_samples_per_stroke=wind_samples_per_stroke, lookahead_strokes=lookahead_strokes,
                  max_position_deviation_m=max_position_deviation_m,
                  max_attitude_deviation_rad=max_attitude_deviation_rad, reference=reference, initial=initial)
    ctrl = LoopController(gains, insect, scenario.controller.enabled, reference_pose=pose)
    ctrl.declare_sensor(run.sensor.declaration())           # the haltere node's start-up diagnostic
    cmds, cmds_u = [], []
    poses = None
    if settle is not None:
        from flap_ros.core.settle import RunPoses
        poses = RunPoses()
    for n in range(n_strokes):
        run.deliver()                                       # on /clock n T
        out = ctrl.on_reading(n, run.wire)
        cmds.append(out.command)
        cmds_u.append(out.command_unlimited)
        if not run.fly(out.command):
            break
        if settle is not None and settle.due(n + 1) and settle.settled(run.t_ns, run.x, n + 1, samples_per_stroke,
                                                                        poses):
            break
    return ClosedLoopResult(np.array(run.t_ns, dtype=np.int64), np.array(run.x),
                            np.array(cmds).reshape(-1, N_COMMAND), np.array(cmds_u).reshape(-1, N_COMMAND),
                            run.divergence, run.period_s, tuple(ctrl.pd.notes))
