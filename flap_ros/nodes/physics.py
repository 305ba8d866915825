"""physics: owns simulated time; integrates the wing-body dynamics stroke by stroke in lockstep.

``ros2 run flap_ros physics --ros-args -p use_sim_time:=true -p scenario:=kick_wx``

Publishes ``/clock``, ``flap/state``, ``flap/wing_joints``, ``flap/aero_wrench`` and each wing's share
``flap/aero_wrench/left``, ``/right`` (``samples_per_stroke`` samples per stroke), ``flap/stroke_power`` (per stroke), ``flap/applied/*`` and ``flap/diagnostics``;
subscribes to ``flap/wing_command`` and ``flap/perturbation/*`` (``msg_docs/``). The core is
:class:`flap_ros.core.physics_stepper.PhysicsStepper`; this node converts messages and runs the
lockstep:

1. (optional) start barrier: wait until the graph has the endpoints of ``start_barrier`` and this
   node's own endpoints are matched, then ``start_settle_s``;
2. publish ``/clock`` 0 and the state at t = 0 (so a lone physics node is seen to publish);
3. for each stroke n: wait for the command stamped ``n T`` and, with ``wait_for_injector``, for the
   injector's horizon ``>= (n + 2) T``; after ``command_timeout_s`` of wall time without them keep the
   last command, publish a ``lockstep`` diagnostic and go on; integrate; publish the samples, the
   stroke power, what was applied, then ``/clock`` ``(n+1) T``;
4. at the end (or on divergence: an ``ERROR`` ``divergence`` diagnostic) publish the ``run`` diagnostic,
   wait until subscribers acknowledged everything, exit (code 0; 3 after a divergence).

Parameters
----------
scenario : str (``hover``)          name of a shipped scenario or a path (length, seed)
strokes : int (0 = the scenario's)  run length
seed : int (-1 = the scenario's)    (physics draws no random numbers; reported in diagnostics)
insect : str ('' = the scenario's, else shipped)   insect YAML
gains_file : str ('' = the scenario's, else shipped)   the controller's gains (for the periodic start)
start : str ('' = the scenario's)   ``periodic`` (the periodic hover of the controlled insect,
                                    :mod:`flap_ros.core.periodic_hover`) or ``rest``
samples_per_stroke : int (10)       state/joint/wrench samples per stroke (divides the RK4 steps)
command_timeout_s : float (2.0)     wall time to wait for a stroke's command / horizon
wait_for_injector : bool (true)     also wait for the gust injector's horizon
start_barrier : string[] ([])       ``topic:publishers:subscribers`` the graph must show before t = 0
start_timeout_s : float (30.0)      give up waiting for the barrier (then start anyway, with a warning)
start_settle_s : float (0.5)        wall time after the barrier
max_position_deviation_m : float (1.0), max_attitude_deviation_rad : float (2.0)   divergence bounds
"""
from __future__ import annotations

import sys
import time

from flap_ros.ros.node_common import run_lockstep_driver

import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from flap_ros.core.commands import N_COMMAND  # noqa: E402
from flap_ros.core.exit_codes import EXIT_DIVERGED, EXIT_FAILED  # noqa: E402
from flap_ros.core.lockstep import LockstepGate, ns_to_s, stroke_of_stamp, stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.lockstep_roles import (  # noqa: E402
    another_physics, perturbation_status, publish_divergence, run_finished,
)
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, declare_parameters, load_node_inputs, parse_barrier, wait_all_acked, wait_for_graph,
)
from flap_ros.ros.physics_outputs import PhysicsOutputs  # noqa: E402


#: the node's parameters and their defaults (module docstring)
PARAMETERS = {"scenario": "hover", "strokes": 0, "seed": -1, "insect": "", "gains_file": "", "start": "",
              "samples_per_stroke": 10,
              "command_timeout_s": 2.0, "wait_for_injector": True, "start_barrier": [""], "start_timeout_s": 30.0,
              "start_settle_s": 0.5, "max_position_deviation_m": 1.0, "max_attitude_deviation_rad": 2.0}


class PhysicsNode(Node):
    """The physics node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("physics", **kwargs)
        from flap_ros.core.physics_stepper import PhysicsStepper

        g = declare_parameters(self, PARAMETERS)
        seed = int(g("seed"))
        self.scenario, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        self.stepper = PhysicsStepper.from_insect(
            insect, samples_per_stroke=int(g("samples_per_stroke")),
            max_position_deviation_m=float(g("max_position_deviation_m")),
            max_attitude_deviation_rad=float(g("max_attitude_deviation_rad")),
            wing_wrenches=False)            # each wing's wrench: computed by PhysicsOutputs, which publishes it
        from flap_ros.core.periodic_hover import periodic_hover, resolve_start

        self.start = resolve_start(self.scenario, g("start"))
        if self.start == "periodic":
            from flap_ros.core.controller import default_gains_path
            from flap_ros.core.laws import load_gains

            gains = load_gains(g("gains_file") or self.scenario.gains_path() or default_gains_path())
            ph = periodic_hover(insect, gains, samples_per_stroke=int(g("samples_per_stroke")),
                                enabled=self.scenario.controller.enabled)
            self.stepper.x, self.stepper.x0, self.stepper.u_prev = ph.x0.copy(), ph.x0.copy(), ph.command.copy()
        self.T = self.stepper.period_s
        self.n_strokes = int(g("strokes")) or self.scenario.strokes
        self.timeout_s = float(g("command_timeout_s"))
        if not (self.timeout_s > 0):
            raise ValueError(f"command_timeout_s must be > 0, got {self.timeout_s}")
        self.barrier = parse_barrier([e for e in (g("start_barrier") or []) if e])
        self.start_timeout_s = float(g("start_timeout_s"))
        self.start_settle_s = float(g("start_settle_s"))
        self.out = PhysicsOutputs(self, self.T, self.stepper.params.morphology)
        self.diag = Diagnostics(self, "physics", lambda t_ns: {"stroke": self.stepper.stroke, "t_s": repr(ns_to_s(t_ns))})
        # inputs
        self.gate = LockstepGate(self.T, N_COMMAND, wait_for_injector=bool(g("wait_for_injector")))
        self.create_subscription(JointState, TOPICS["wing_command"], self.on_command, QOS["wing_command"])
        self.create_subscription(TwistStamped, TOPICS["perturbation_velocity_kick"], self.on_kick,
                                 QOS["perturbation_velocity_kick"])
        self.create_subscription(Vector3Stamped, TOPICS["perturbation_wind"], self.on_wind, QOS["perturbation_wind"])
        self.create_subscription(WrenchStamped, TOPICS["perturbation_wrench"], self.on_wrench,
                                 QOS["perturbation_wrench"])
        self.create_subscription(Clock, TOPICS["perturbation_horizon"], self.on_horizon, QOS["perturbation_horizon"])
        self.rejected = 0
        self.wall_start: float | None = None
        self.wall_wait = self.wall_integrate = self.wall_publish = 0.0
        self.exit_code = 0
        self.loads0 = self.stepper.initial_loads()   # also compiles / loads the compiled kernels
        self.stepper.warm_up()

    # ------------------------------------------------------------------ helpers
    def another_physics(self) -> bool:
        """A second /clock publisher on this domain (:func:`flap_ros.ros.lockstep_roles.another_physics`)."""
        return another_physics(self, self.diag, self.now_ns())

    def now_ns(self) -> int:
        return stroke_stamp_ns(self.stepper.stroke, self.T)

    # ------------------------------------------------------------------ callbacks (convert, delegate)
    def on_command(self, msg: JointState) -> None:
        t_ns, u, reason = cv.wing_command_from_msg(msg)
        if reason is not None:
            self.diag(self.now_ns(), "lockstep", "warn", f"command ignored: {reason}", topic=TOPICS["wing_command"])
            return
        late = stroke_of_stamp(t_ns, self.T)
        reason = self.gate.offer_command(t_ns, u)
        if reason is not None and reason.startswith("late"):
            self.diag(self.now_ns(), "lockstep", "warn", reason, late_stroke=late)
        elif reason is not None:
            self.diag(self.now_ns(), "lockstep", "warn", f"command ignored: {reason}", topic=TOPICS["wing_command"])

    def _perturbation(self, topic: str, t_ns: int, result) -> None:
        self.rejected += perturbation_status(self.diag, self.now_ns(), topic, t_ns, *result)

    def _bad_stamp(self, topic: str, msg) -> bool:
        bad = cv.stamp_problem(msg.header.stamp)
        if bad is not None:
            self._perturbation(topic, cv.stamp_ns(msg), (bad, False))
        return bad is not None

    def on_kick(self, msg: TwistStamped) -> None:
        t_ns, frame, lin, ang = cv.twist_from_msg(msg)
        if self._bad_stamp(TOPICS["perturbation_velocity_kick"], msg):
            return
        self._perturbation(TOPICS["perturbation_velocity_kick"], t_ns,
                           self.stepper.add_kick(ns_to_s(t_ns), lin, ang, frame))

    def on_wind(self, msg: Vector3Stamped) -> None:
        t_ns, frame, v = cv.vector3_from_msg(msg)
        if self._bad_stamp(TOPICS["perturbation_wind"], msg):
            return
        if frame != cv.WORLD:
            self._perturbation(TOPICS["perturbation_wind"], t_ns, (f"wind: frame_id must be 'world', got {frame!r}", False))
            return
        self._perturbation(TOPICS["perturbation_wind"], t_ns, self.stepper.set_wind(ns_to_s(t_ns), v))

    def on_wrench(self, msg: WrenchStamped) -> None:
        t_ns, frame, f, m = cv.wrench_from_msg(msg)
        if self._bad_stamp(TOPICS["perturbation_wrench"], msg):
            return
        if frame != cv.BODY:
            self._perturbation(TOPICS["perturbation_wrench"], t_ns, (f"wrench: frame_id must be 'body', got {frame!r}", False))
            return
        self._perturbation(TOPICS["perturbation_wrench"], t_ns, self.stepper.set_wrench(ns_to_s(t_ns), f, m))

    def on_horizon(self, msg: Clock) -> None:
        self.gate.offer_horizon(cv.time_ns(msg.clock))

    # ------------------------------------------------------------------ the run
    def wait_start(self, executor) -> None:
        """The start barrier (module docstring); wall time, before the loop."""
        own = {self.resolve_topic_name(TOPICS[k]): p for k, p in self.out.pub.items() if k != "clock"}
        wait_for_graph(self, executor, self.barrier, own, self.start_timeout_s, self.start_settle_s)

    def run(self, executor) -> int:
        """Steps 2-4 of the module docstring; returns the exit code."""
        from flap_ros.core.physics_stepper import Divergence

        sp = self.stepper
        self.wall_start = time.monotonic()
        self.out.start(sp.x, *self.loads0, wing0=sp.initial_wing_wrench_B())
        self.diag(0, "run", "ok", "started", strokes=self.n_strokes, samples_per_stroke=sp.samples_per_stroke,
                  steps_per_stroke=sp.steps_per_stroke, scenario=self.scenario.name, seed=self.scenario.seed,
                  period_s=repr(self.T))
        for n in range(self.n_strokes):
            if not rclpy.ok():
                break
            if n % 10 == 0 and self.another_physics():
                self.exit_code = EXIT_FAILED
                break
            t_w = time.monotonic()
            # the first command may wait for kernels the other nodes compile or load on first use (a fresh
            # install): up to the start timeout, then the lockstep timeout per stroke
            deadline = t_w + (max(self.timeout_s, self.start_timeout_s) if n == 0 else self.timeout_s)
            while not self.gate.ready(n):
                rem = deadline - time.monotonic()
                if rem <= 0:
                    break
                executor.spin_once(timeout_sec=rem)
            u, missing = self.gate.take(n)
            if missing:
                self.diag(stroke_stamp_ns(n, self.T), "lockstep", "warn",
                          f"timeout: no {' and no '.join(missing)} for stroke {n} within {self.timeout_s:g} s; "
                          f"keeping the last command", missing=",".join(missing), waited_s=self.timeout_s,
                          kept_command=",".join(repr(float(v)) for v in u), stroke=n)
            t_i = time.monotonic()
            self.wall_wait += t_i - t_w
            try:
                res = sp.integrate_stroke(u)
            except Divergence as exc:
                publish_divergence(self.out, self.diag, n, exc)
                self.gate.stop(exc)
                self.exit_code = EXIT_DIVERGED
                break
            t_p = time.monotonic()
            self.wall_integrate += t_p - t_i
            # the states first: the haltere (the next link of the lockstep) starts on them while the
            # rest goes out
            self.out.stroke(n, res)
            self.wall_publish += time.monotonic() - t_p
        run_finished(self.diag, self.now_ns(), self.exit_code, sp.stroke, self.T, time.monotonic() - self.wall_start,
                     timeouts=self.gate.timeouts, rejected=self.rejected, late_commands=self.gate.late_commands,
                     wall_wait_s=self.wall_wait, wall_integrate_s=self.wall_integrate, wall_publish_s=self.wall_publish,
                     published=self.out.published())
        wait_all_acked(self.out.reliable() + [self.diag.pub], timeout_s=12.0)   # covers a resend at the next heartbeat
        return self.exit_code


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros physics``."""
    return run_lockstep_driver("physics", PhysicsNode, args)

if __name__ == "__main__":
    sys.exit(main())
