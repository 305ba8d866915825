"""physics: owns simulated time; integrates the wing-body dynamics stroke by stroke in lockstep.

``ros2 run flap_ros physics --ros-args -p use_sim_time:=true -p scenario:=kick_wx``

Publishes ``/clock``, ``flap/state``, ``flap/wing_joints``, ``flap/aero_wrench`` (``samples_per_stroke``
samples per stroke), ``flap/stroke_power`` (per stroke), ``flap/applied/*`` and ``flap/diagnostics``;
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
insect : str ('' = shipped)         insect YAML
samples_per_stroke : int (10)       state/joint/wrench samples per stroke (divides the RK4 steps)
command_timeout_s : float (2.0)     wall time to wait for a stroke's command / horizon
wait_for_injector : bool (true)     also wait for the gust injector's horizon
start_barrier : string[] ([])       ``topic:publishers:subscribers`` the graph must show before t = 0
start_timeout_s : float (30.0)      give up waiting for the barrier (then start anyway, with a warning)
start_settle_s : float (0.5)        wall time after the barrier
max_position_deviation_m : float (1.0), max_attitude_deviation_rad : float (2.0)   divergence bounds
"""
from __future__ import annotations

import math
import sys
import time

from flap_ros.ros.node_common import run_node

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from flap_ros.core.closed_loop import sample_stamps_ns  # noqa: E402
from flap_ros.core.dynamics import SL  # noqa: E402
from flap_ros.core.exit_codes import EXIT_DIVERGED, EXIT_FAILED  # noqa: E402
from flap_ros.core.commands import N_COMMAND  # noqa: E402
from flap_ros.core.lockstep import LockstepGate, ns_to_s, s_to_ns, stroke_of_stamp, stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, load_node_inputs, parse_barrier, wait_all_acked, wait_for_graph,
)


class PhysicsNode(Node):
    """The physics node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("physics", **kwargs)
        from flap_ros.core.physics_stepper import PhysicsStepper

        self.declare_parameter("scenario", "hover")
        self.declare_parameter("strokes", 0)
        self.declare_parameter("seed", -1)
        self.declare_parameter("insect", "")
        self.declare_parameter("samples_per_stroke", 10)
        self.declare_parameter("command_timeout_s", 2.0)
        self.declare_parameter("wait_for_injector", True)
        self.declare_parameter("start_barrier", [""])
        self.declare_parameter("start_timeout_s", 30.0)
        self.declare_parameter("start_settle_s", 0.5)
        self.declare_parameter("max_position_deviation_m", 1.0)
        self.declare_parameter("max_attitude_deviation_rad", 2.0)
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        seed = int(g("seed"))
        self.scenario, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        self.stepper = PhysicsStepper.from_insect(
            insect, samples_per_stroke=int(g("samples_per_stroke")),
            max_position_deviation_m=float(g("max_position_deviation_m")),
            max_attitude_deviation_rad=float(g("max_attitude_deviation_rad")))
        self.T = self.stepper.period_s
        self.n_strokes = int(g("strokes")) or self.scenario.strokes
        self.timeout_s = float(g("command_timeout_s"))
        if not (self.timeout_s > 0):
            raise ValueError(f"command_timeout_s must be > 0, got {self.timeout_s}")
        self.barrier = parse_barrier([e for e in (g("start_barrier") or []) if e])
        self.start_timeout_s = float(g("start_timeout_s"))
        self.start_settle_s = float(g("start_settle_s"))
        # publishers
        self.pub = {k: self.create_publisher(cls, TOPICS[k], QOS[k]) for k, cls in (
            ("clock", Clock), ("state", type(cv.new_state_msg())), ("wing_joints", JointState),
            ("aero_wrench", WrenchStamped), ("stroke_power", Vector3Stamped),
            ("applied_velocity_kick", TwistStamped), ("applied_wind", Vector3Stamped),
            ("applied_wrench", WrenchStamped))}
        self.diag = Diagnostics(self, "physics", lambda t_ns: {"stroke": self.stepper.stroke, "t_s": repr(ns_to_s(t_ns))})
        self.m_clock = Clock()
        self.enc_state = cv.state_template()
        self.enc_joints = cv.wing_joints_template()
        self.enc_wrench = cv.wrench_template()
        self.m_power = Vector3Stamped()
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
        """A second /clock publisher on this domain is another run's physics: the two runs' lockstep messages
        would mix, so this one stops with the reason (an ERROR ``run`` diagnostic) instead of flying on."""
        clock = self.resolve_topic_name(TOPICS["clock"])
        n = self.count_publishers(clock)
        if n > 1:
            self.diag(self.now_ns(), "run", "error", f"another physics publishes {clock} on this ROS_DOMAIN_ID "
                      f"({n} publishers): two runs would mix their messages; stopping (give each run its own "
                      f"--domain-id or namespace)", clock_publishers=n)
        return n > 1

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
        reason, late = result
        if reason is not None:
            self.rejected += 1
            self.diag(self.now_ns(), "perturbation", "warn", f"rejected perturbation on {topic}: {reason}",
                      topic=topic, reason=reason, stamp_s=repr(ns_to_s(t_ns)))
        elif late:
            self.diag(self.now_ns(), "perturbation", "warn",
                      f"perturbation on {topic} stamped {ns_to_s(t_ns):.6g} s arrived after that time was "
                      f"integrated; applied from {ns_to_s(self.now_ns()):.6g} s",
                      topic=topic, stamp_s=repr(ns_to_s(t_ns)), applied_at_s=repr(ns_to_s(self.now_ns())))

    def on_kick(self, msg: TwistStamped) -> None:
        t_ns, frame, lin, ang = cv.twist_from_msg(msg)
        self._perturbation(TOPICS["perturbation_velocity_kick"], t_ns,
                           self.stepper.add_kick(ns_to_s(t_ns), lin, ang, frame))

    def on_wind(self, msg: Vector3Stamped) -> None:
        t_ns, frame, v = cv.vector3_from_msg(msg)
        if frame != cv.WORLD:
            self._perturbation(TOPICS["perturbation_wind"], t_ns, (f"wind: frame_id must be 'world', got {frame!r}", False))
            return
        self._perturbation(TOPICS["perturbation_wind"], t_ns, self.stepper.set_wind(ns_to_s(t_ns), v))

    def on_wrench(self, msg: WrenchStamped) -> None:
        t_ns, frame, f, m = cv.wrench_from_msg(msg)
        if frame != cv.BODY:
            self._perturbation(TOPICS["perturbation_wrench"], t_ns, (f"wrench: frame_id must be 'body', got {frame!r}", False))
            return
        self._perturbation(TOPICS["perturbation_wrench"], t_ns, self.stepper.set_wrench(ns_to_s(t_ns), f, m))

    def on_horizon(self, msg: Clock) -> None:
        self.gate.offer_horizon(cv.time_ns(msg.clock))

    # ------------------------------------------------------------------ publishing
    def publish_samples(self, stroke: int, t_s, x, tau, aero, stamps=None, what=("state", "aux")) -> None:
        """States (``"state"``) and/or wing joints + aerodynamic wrench (``"aux"``) of the samples
        (pre-serialized with :class:`flap_ros.ros.conversions.CdrTemplate`: the node's hot path)."""
        st = sample_stamps_ns(t_s, stroke, self.T) if stamps is None else stamps
        st = [int(v) for v in st]
        x = np.asarray(x, float)
        if "state" in what:
            ps, enc = self.pub["state"], self.enc_state.encode
            for t_ns, row in zip(st, x[:, SL.body].tolist()):
                ps.publish(enc(t_ns, row))
        if "aux" in what:
            pj, pw = self.pub["wing_joints"], self.pub["aero_wrench"]
            ej, ew = self.enc_joints.encode, self.enc_wrench.encode
            rows = np.concatenate([x[:, SL.joints], np.asarray(tau, float)], axis=1).tolist()
            for t_ns, jr, wr in zip(st, rows, np.asarray(aero, float).tolist()):
                pj.publish(ej(t_ns, jr))
                pw.publish(ew(t_ns, wr))

    def publish_applied(self, res) -> None:
        for k in res.kicks:
            self.pub["applied_velocity_kick"].publish(cv.fill_twist(TwistStamped(), s_to_ns(k.t_s), cv.BODY,
                                                                    k.delta_v_B_m_s, k.delta_w_B_rad_s))
        for t, v in res.wind_changes:
            self.pub["applied_wind"].publish(cv.fill_vector3(Vector3Stamped(), s_to_ns(t), cv.WORLD, v))
        for t, w in res.wrench_changes:
            self.pub["applied_wrench"].publish(cv.fill_wrench(WrenchStamped(), s_to_ns(t), w))

    def publish_clock(self, t_ns: int) -> None:
        self.pub["clock"].publish(cv.clock_msg(t_ns, self.m_clock))

    # ------------------------------------------------------------------ the run
    def wait_start(self, executor) -> None:
        """The start barrier (module docstring); wall time, before the loop."""
        own = {self.resolve_topic_name(TOPICS[k]): p for k, p in self.pub.items() if k != "clock"}
        wait_for_graph(self, executor, self.barrier, own, self.start_timeout_s, self.start_settle_s)

    def run(self, executor) -> int:
        """Steps 2-4 of the module docstring; returns the exit code."""
        from flap_ros.core.physics_stepper import Divergence

        sp = self.stepper
        self.wall_start = time.monotonic()
        self.publish_clock(0)
        tau0, aero0 = self.loads0
        self.publish_samples(-1, [0.0], sp.x[None, :], tau0[None, :], aero0[None, :], stamps=[0])
        self.pub["applied_wind"].publish(cv.fill_vector3(Vector3Stamped(), 0, cv.WORLD, np.zeros(3)))
        self.pub["applied_wrench"].publish(cv.fill_wrench(WrenchStamped(), 0, np.zeros(6)))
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
            deadline = t_w + self.timeout_s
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
                if exc.partial is not None and len(exc.partial.t_s):
                    p = exc.partial
                    self.publish_samples(n, p.t_s, p.x, p.tau_N_m, p.aero_wrench_B,
                                         stamps=[s_to_ns(t) for t in p.t_s])
                self.diag(s_to_ns(max(exc.t_s, 0.0)), "divergence", "error", f"physics stopped: {exc}",
                          quantity=exc.quantity, value=repr(exc.value), reason=exc.reason, stroke=n)
                self.gate.stop(exc)
                self.exit_code = EXIT_DIVERGED
                break
            t_p = time.monotonic()
            self.wall_integrate += t_p - t_i
            # the states first: the haltere (the next link of the lockstep) starts on them while the
            # rest goes out
            self.publish_samples(n, res.t_s, res.x, res.tau_N_m, res.aero_wrench_B, what=("state",))
            self.publish_clock(stroke_stamp_ns(n + 1, self.T))
            self.publish_samples(n, res.t_s, res.x, res.tau_N_m, res.aero_wrench_B, what=("aux",))
            self.pub["stroke_power"].publish(cv.fill_stroke_power(self.m_power, stroke_stamp_ns(n, self.T),
                                                                  res.power_aero_mean_W, res.power_positive_mean_W))
            self.publish_applied(res)
            self.wall_publish += time.monotonic() - t_p
        wall = time.monotonic() - self.wall_start
        sim = sp.stroke * self.T
        self.diag(self.now_ns(), "run", "ok" if self.exit_code == 0 else "error",
                  "finished" if self.exit_code == 0 else ("stopped after divergence" if self.exit_code == EXIT_DIVERGED
                                                          else "stopped: another run on this domain"),
                  strokes=sp.stroke, wall_s=repr(wall), real_time_factor=repr(sim / wall if wall > 0 else math.inf),
                  timeouts=self.gate.timeouts, rejected=self.rejected, late_commands=self.gate.late_commands,
                  wall_wait_s=repr(self.wall_wait), wall_integrate_s=repr(self.wall_integrate),
                  wall_publish_s=repr(self.wall_publish))
        wait_all_acked([p for k, p in self.pub.items() if k != "clock"] + [self.diag.pub])
        return self.exit_code


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros physics``."""
    def body(node, ex):
        node.wait_start(ex)
        return node.run(ex)

    return run_node("physics", PhysicsNode, args, body=body, on_interrupt=lambda node: node.exit_code)

if __name__ == "__main__":
    sys.exit(main())
