"""flight: the whole lockstep in one node: the physics, haltere, controller and gust injector of the five-process
pipeline, played in one loop, with every topic of the four published as they publish it.

``ros2 run flap_ros flight --ros-args -p scenario:=kick_wx`` (``flap-ros sim --fused`` starts it with the
recorder, and the visualizer unless ``--no-view``)

Why. In the five-process pipeline each of a stroke's 59 messages costs the middleware and a reader's Python in
another process, and the lockstep's links (physics -> haltere -> controller -> physics) wait for each other across
processes: on two cores it flies at about a tenth of the compiled dynamics' speed alone (``docs/speed.md``). This
node runs the four cores in one loop, as :func:`flap_ros.core.closed_loop.run_closed_loop` does
(:class:`~flap_ros.core.closed_loop.LoopRun` and :class:`~flap_ros.core.closed_loop.LoopController`, the objects the
four nodes delegate to), and only publishes, from a thread of its own (:mod:`flap_ros.ros.deferred`): what
steps 1-3 and the previous stroke's 4-5 below queued is built and sent while stroke ``n`` integrates, in that order.
Whoever listens (the recorder, the visualizer, Foxglove, a subscriber of
your own) gets the same topics, messages and diagnostics as from the four nodes; the diagnostics carry the four roles'
names (``flap_ros/physics/run``, ``flap_ros/haltere/sensor``, ...), so the bag tools read its bags unchanged. Its bag
equals the five-process run's topic by topic and message by message (``tests/ros/test_flight_node.py``).

What it does not do: wait for its readers. A reader that falls more than its history and the writer's behind (a
recorder 1 ms a message behind the loop: near 5800 samples of a topic, ``tests/ros/test_recording_complete.py``)
loses the samples beyond, and the recording check reports them by topic and stroke range. Nor does it take a node's
place. Nothing between the four roles goes over DDS, so a controller of your
own on ``flap/haltere`` and ``flap/vision`` is not flown (run the five processes for that), and there is no
lockstep to time out. ``flap/inject/*`` requests are taken and judged as the gust injector does, before each stroke;
the loop does not spin its executor, so requests after the last stroke get no verdict, the injector's QoS-event
warnings are not logged and the node's parameter services do not answer during the run. The haltere's
``publish_every_sample`` is not offered.

Stroke ``n`` (the order of the nodes' lockstep):

1. the ``flap/inject/*`` requests queued so far are judged (the injector's verdicts);
2. the injector's messages up to ``(n + 1 + lookahead_strokes) T`` go to the physics and out on
   ``flap/perturbation/*``, then the horizon;
3. the controller's command for stroke ``n`` from the reading at ``n T`` goes out on ``flap/wing_command`` and
   ``flap/wing_command/unlimited``;
4. the physics integrates stroke ``n`` and publishes as the physics node does
   (:class:`flap_ros.ros.physics_outputs.PhysicsOutputs`: the samples, ``/clock`` ``(n + 1) T``, the rest);
5. the haltere's reading at ``(n + 1) T`` goes out on ``flap/haltere`` and ``flap/vision``.

Before stroke 0: the start barrier (as the physics node's; started by hand, without one, start it last, after the
recorder and the other readers, as the physics node), ``/clock`` 0 and the initial sample, the ``run`` and
``sensor`` statuses, the reading at t = 0. At the end, or on divergence, as the physics node: the ``run`` status
(its ``wall_wait_s``: the time the loop waited for its sender thread after a stroke's integration), the last
queued messages sent, every reliable message acknowledged, exit 0 (3 after a
divergence; 1 when another run's physics shares the domain).

Parameters
----------
The physics node's (``scenario``, ``strokes``, ``seed``, ``insect``, ``gains_file``, ``start``,
``samples_per_stroke``, ``start_barrier``, ``start_timeout_s``, ``start_settle_s``, ``max_position_deviation_m``,
``max_attitude_deviation_rad``) and the gust injector's (``lookahead_strokes``, ``wind_samples_per_stroke``), with
their defaults.
"""
from __future__ import annotations

import gc
import sys
import time

from flap_ros.ros.node_common import run_lockstep_driver

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES  # noqa: E402
from flap_ros.core.exit_codes import EXIT_DIVERGED, EXIT_FAILED  # noqa: E402
from flap_ros.core.lockstep import ns_to_s, stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.lockstep_roles import (  # noqa: E402
    BURST_DEPTH, CommandDiagnostics, InjectRequests, another_physics, declare_sensor, perturbation_publishers,
    perturbation_status, publish_command, publish_divergence, publish_perturbations, run_finished,
)
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, declare_parameters, latched, load_node_inputs, parse_barrier, wait_all_acked,
    wait_for_graph,
)
from flap_ros.ros.deferred import DeferredPublishing  # noqa: E402
from flap_ros.ros.physics_outputs import PhysicsOutputs  # noqa: E402

#: the node's parameters and their defaults (module docstring)
PARAMETERS = {"scenario": "hover", "strokes": 0, "seed": -1, "insect": "", "gains_file": "", "start": "",
              "samples_per_stroke": 10, "start_barrier": [""], "start_timeout_s": 30.0, "start_settle_s": 0.5,
              "max_position_deviation_m": 1.0, "max_attitude_deviation_rad": 2.0,
              "lookahead_strokes": DEFAULT_LOOKAHEAD_STROKES, "wind_samples_per_stroke": 20}


class FlightNode(Node):
    """The flight node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("flight", **kwargs)
        from flap_ros.core.closed_loop import LoopController, LoopRun, loop_start
        from flap_ros.core.controller import default_gains_path
        from flap_ros.core.laws import load_gains
        from flap_ros.core.periodic_hover import resolve_start

        g = declare_parameters(self, PARAMETERS)
        self.scenario, insect = load_node_inputs(g("scenario"), g("insect"), int(g("seed")))
        sc = self.scenario
        sps = int(g("samples_per_stroke"))
        lookahead = int(g("lookahead_strokes"))
        if lookahead < 1:
            raise ValueError(f"lookahead_strokes must be >= 1, got {lookahead}")
        gains = load_gains(g("gains_file") or sc.gains_path() or default_gains_path())
        self.start = resolve_start(sc, g("start"))
        initial, pose = loop_start(self.start, insect, gains, sps, sc.controller.enabled)
        self.run_core = LoopRun(sc, insect, samples_per_stroke=sps,
                                wind_samples_per_stroke=int(g("wind_samples_per_stroke")), lookahead_strokes=lookahead,
                                max_position_deviation_m=float(g("max_position_deviation_m")),
                                max_attitude_deviation_rad=float(g("max_attitude_deviation_rad")), initial=initial,
                                keep=False)
        self.ctrl = LoopController(gains, insect, sc.controller.enabled, reference_pose=pose)
        self.T = self.run_core.period_s
        self.n_strokes = int(g("strokes")) or sc.strokes
        self.barrier = parse_barrier([e for e in (g("start_barrier") or []) if e])
        self.start_timeout_s = float(g("start_timeout_s"))
        self.start_settle_s = float(g("start_settle_s"))
        # the four roles' writers: the physics' (PhysicsOutputs), the haltere's, the controller's, the injector's;
        # one diagnostics writer, each role's statuses under its own name
        # every publication queued and sent while the next stroke integrates (flap_ros.ros.deferred)
        self.sending = DeferredPublishing()
        wrap = self.sending.wrap
        self.out = PhysicsOutputs(self, self.T, self.run_core.stepper.params.morphology, sending=self.sending)
        self.pub_imu = wrap(self.create_publisher(Imu, TOPICS["haltere"], QOS["haltere"]))
        self.pub_vision = wrap(self.create_publisher(Odometry, TOPICS["vision"], QOS["vision"]))
        cfg = sc.sensor
        self.enc_imu = cv.imu_template(cfg.rate_noise_sigma_rad_s)
        self.enc_vision = cv.vision_template(cfg.position_noise_sigma_m, cfg.velocity_noise_sigma_m_s)
        self.pub_cmd = wrap(self.create_publisher(JointState, TOPICS["wing_command"], QOS["wing_command"]))
        self.pub_unlimited = wrap(self.create_publisher(JointState, TOPICS["wing_command_unlimited"],
                                                        QOS["wing_command_unlimited"]))
        self.enc_cmd = cv.wing_command_template()      # both commands pre-serialised
        self.pub_pert = {k: wrap(p) for k, p in perturbation_publishers(self).items()}
        diag_pub = wrap(self.create_publisher(DiagnosticArray, TOPICS["diagnostics"], latched(BURST_DEPTH)))
        # the stroke each role's statuses carry: the physics' strokes integrated, the controller's stroke commanded
        self.diag = Diagnostics(self, "physics", lambda t_ns: {"stroke": self.run_core.stepper.stroke,
                                                               "t_s": repr(ns_to_s(t_ns))}, publisher=diag_pub)
        self.diag_haltere = Diagnostics(self, "haltere", publisher=diag_pub)
        self.commanded = -1             # the controller's last stroke commanded (its node's StrokePairer.last_stroke)
        self.diag_controller = Diagnostics(self, "controller", lambda t_ns: {"stroke": self.commanded,
                                                                             "t_s": repr(ns_to_s(t_ns))},
                                           publisher=diag_pub)
        self.diag_injector = Diagnostics(self, "gust_injector", publisher=diag_pub)
        self.requests = InjectRequests(self, self.run_core.player, self.diag_injector, self.T)
        self.said = CommandDiagnostics(self.diag_controller, self.ctrl)
        self.rejected = 0
        self.wall_start: float | None = None
        self.wall_integrate = self.wall_publish = 0.0
        self.exit_code = 0
        sp = self.run_core.stepper
        self.loads0 = sp.initial_loads()        # also compiles / loads the compiled kernels
        sp.warm_up()                            # (the sensor's kernel: loaded by LoopRun's reading at t = 0)

    def reliable(self) -> list:
        """Every writer whose messages must be acknowledged before the process exits (all but /clock)."""
        return self.out.reliable() + [self.pub_imu, self.pub_vision, self.pub_cmd, self.pub_unlimited,
                                      *self.pub_pert.values(), self.diag.pub]

    def now_ns(self) -> int:
        return stroke_stamp_ns(self.run_core.stepper.stroke, self.T)

    def another_physics(self) -> bool:
        """A second /clock publisher on this domain: stop, as the physics node does."""
        return another_physics(self, self.diag, self.now_ns())

    # ------------------------------------------------------------------ the run
    def wait_start(self, executor) -> None:
        """The start barrier (as the physics node's); wall time, before the loop."""
        own = {p.topic_name: p for p in self.reliable()}
        wait_for_graph(self, executor, self.barrier, own, self.start_timeout_s, self.start_settle_s)

    def _reading(self) -> None:
        w = self.run_core.wire
        if w is not None:
            self.pub_imu.publish(cv.encode_imu(self.enc_imu, w))
            self.pub_vision.publish(cv.encode_vision(self.enc_vision, w))

    def _tick(self, n: int) -> list:
        """The injector on ``/clock`` ``n T``: the requests queued so far judged, its messages up to
        ``(n + 1 + L) T`` handed to the physics and published, then the horizon; returns the physics' answers."""
        run = self.run_core
        self.requests.take_queued()
        answers = run.deliver()
        publish_perturbations(self.pub_pert, [o for o, _ in answers],
                              stroke_stamp_ns(n + 1 + run.lookahead_strokes, self.T))
        return answers

    def _command(self, n: int):
        """The controller on the reading at ``n T``: stroke ``n``'s command published, its statuses; returns it."""
        t_ns = stroke_stamp_ns(n, self.T)
        self.commanded = n
        out = self.ctrl.on_reading(n, self.run_core.wire)
        publish_command(self.pub_cmd, self.pub_unlimited, self.enc_cmd, t_ns, out)
        self.said.after(t_ns, out)
        return out

    def run(self, executor) -> int:
        """The loop of the module docstring; returns the exit code."""
        run, T = self.run_core, self.T
        sp = run.stepper
        # what the start-up made (rclpy, numba, numpy, the kernels' tables) is never collected: Python's full
        # collections during the run then walk only the run's own objects
        gc.freeze()
        self.wall_start = time.monotonic()
        self.out.start(sp.x, *self.loads0, wing0=sp.initial_wing_wrench_B())
        self.diag(0, "run", "ok", "started", strokes=self.n_strokes, samples_per_stroke=sp.samples_per_stroke,
                  steps_per_stroke=sp.steps_per_stroke, scenario=self.scenario.name, seed=self.scenario.seed,
                  period_s=repr(T))
        self.ctrl.declare_sensor(declare_sensor(self.diag_haltere, run.sensor, 0))
        self.said.notes(0)
        self._reading()
        for n in range(self.n_strokes):
            if not rclpy.ok():
                break
            if n % 10 == 0 and self.another_physics():
                self.exit_code = EXIT_FAILED
                break
            t_p = time.monotonic()
            for o, (reason, late) in self._tick(n):       # the physics' statuses on what the injector sent
                self.rejected += perturbation_status(self.diag, self.now_ns(), TOPICS[f"perturbation_{o.kind}"],
                                                     o.t_ns, reason, late)
            out = self._command(n)
            t_i = time.monotonic()
            self.wall_publish += t_i - t_p
            flown = self.sending.during(run.fly, out.command)     # what was queued goes out meanwhile
            t_p = time.monotonic()
            self.wall_integrate += t_p - t_i
            if not flown:
                publish_divergence(self.out, self.diag, n, run.divergence)
                self.exit_code = EXIT_DIVERGED
                break
            self.out.stroke(n, run.last)
            self._reading()
            self.wall_publish += time.monotonic() - t_p
        if self.exit_code == 0 and sp.stroke == self.n_strokes:
            # the injector's and the controller's answers to the last /clock and reading (the physics, done, takes
            # no more perturbations: no statuses of its own on them)
            self._tick(sp.stroke)
            self._command(sp.stroke)
        self.sending.flush()
        run_finished(self.diag, self.now_ns(), self.exit_code, sp.stroke, T, time.monotonic() - self.wall_start,
                     timeouts=0, rejected=self.rejected, late_commands=0, wall_wait_s=self.sending.wait_s,
                     wall_integrate_s=self.wall_integrate - self.sending.wait_s, wall_publish_s=self.wall_publish,
                     published=self.out.published())
        self.sending.flush()
        self.sending.close()
        wait_all_acked(self.reliable(), timeout_s=12.0)
        return self.exit_code


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros flight``."""
    return run_lockstep_driver("flight", FlightNode, args)


if __name__ == "__main__":
    sys.exit(main())
