"""What the lockstep's nodes say and take beside their data, shared by each node and by the ``flight`` node that
plays all four roles in one process (:mod:`flap_ros.nodes.flight`).

- :class:`InjectRequests`: the gust injector's ``flap/inject/*`` subscriptions, the requests taken from them
  before each move of the horizon, and the verdict of each (a ``perturbation`` status with the running totals);
- :func:`perturbation_publishers` and :func:`publish_perturbations`: the injector's ``flap/perturbation/*``
  writers and what it sends on them;
- :class:`CommandDiagnostics`: the controller's statuses after each command (its notes, an unusable reading,
  the command limits taking or releasing hold);
- :func:`declare_sensor`: the haltere's ``sensor`` status, the delays its readings carry (the controller checks
  them against the gains);
- :func:`publish_command`: the controller's two writers' messages for one command;
- :func:`perturbation_status`, :func:`another_physics`, :func:`publish_divergence`, :func:`run_finished`: the
  physics' status on a perturbation it rejects or applies late, its check for a second run on its domain, what it
  publishes when the state diverges, and its final ``run`` status.

The contract is ``msg_docs/``; the statuses are ``msg_docs/diagnostics.md``.
"""
from __future__ import annotations

import functools

from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock

import json
import math

from flap_ros.core.exit_codes import EXIT_DIVERGED
from flap_ros.core.lockstep import ns_to_s, s_to_ns
from flap_ros.core.physics_stepper import stroke_wing_wrenches_B
from flap_ros.ros import conversions as cv
from flap_ros.ros.node_common import QOS, TOPICS, reliable

__all__ = ["BURST_DEPTH", "InjectRequests", "perturbation_publishers", "publish_perturbations", "CommandDiagnostics",
           "declare_sensor", "publish_command", "perturbation_status", "another_physics", "publish_divergence",
           "run_finished"]

#: the injector's queue of injected requests: a burst this long waits in its reader (beyond it, the oldest are
#: overwritten by the middleware)
BURST_DEPTH = 10000


class InjectRequests:
    """The injector's side of ``flap/inject/*``: ``node``'s three subscriptions (keep-last :data:`BURST_DEPTH`),
    each request validated by ``player`` (:class:`flap_ros.core.perturbation_player.PerturbationPlayer`) and
    answered on ``diag`` (a :class:`flap_ros.ros.node_common.Diagnostics` named ``gust_injector``)."""

    def __init__(self, node, player, diag, period_s: float):
        self.player, self.diag, self.T = player, diag, float(period_s)
        self.totals = {"requests": 0, "accepted": 0, "rejected": 0}
        self.subscriptions = [node.create_subscription(cls, TOPICS[key], cb, reliable(BURST_DEPTH))
                              for key, cls, cb in (("inject_velocity_kick", TwistStamped, self.on_kick),
                                                   ("inject_wind", Vector3Stamped, self.on_wind),
                                                   ("inject_wrench", WrenchStamped, self.on_wrench))]

    def take_queued(self) -> None:
        """Take and judge every request already in the readers, before the horizon moves: a request that came
        in before a tick is judged against the horizon it was sent for, however long the queue."""
        for sub in self.subscriptions:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                sub.callback(got[0])

    def _counts(self) -> dict:
        return {f"{k}_total" if k != "requests" else k: v for k, v in self.totals.items()}

    def _result(self, topic: str, t_ns: int, reason: str | None) -> None:
        now = self.player.horizon_ns
        self.totals["requests"] += 1
        self.totals["rejected" if reason is not None else "accepted"] += 1
        at = {"stroke": int(round(now / 1e9 / self.T)), "t_s": repr(ns_to_s(now)), "topic": topic,
              "stamp_s": repr(ns_to_s(t_ns)), **self._counts()}
        if reason is not None:
            self.diag(now, "perturbation", "warn", f"rejected perturbation on {topic}: {reason}", **at, reason=reason)
        else:
            eff = max(t_ns, now)
            self.diag(now, "perturbation", "ok", f"accepted perturbation on {topic}",
                      **at, applies_from_s=repr(ns_to_s(eff)))

    def on_kick(self, msg: TwistStamped) -> None:
        t_ns, frame, lin, ang = cv.twist_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_velocity_kick"], t_ns,
                     bad or self.player.inject_kick(ns_to_s(t_ns), lin, ang, frame))

    def on_wind(self, msg: Vector3Stamped) -> None:
        t_ns, frame, v = cv.vector3_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_wind"], t_ns, bad or self.player.inject_wind(ns_to_s(t_ns), v, frame))

    def on_wrench(self, msg: WrenchStamped) -> None:
        t_ns, frame, f, m = cv.wrench_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_wrench"], t_ns, bad or self.player.inject_wrench(ns_to_s(t_ns), f, m, frame))


def perturbation_publishers(node, **kwargs) -> dict:
    """The injector's writers: ``{"velocity_kick", "wind", "wrench", "horizon": publisher}`` (``kwargs`` go to
    every ``create_publisher``, e.g. the event callbacks)."""
    return {
        "velocity_kick": node.create_publisher(TwistStamped, TOPICS["perturbation_velocity_kick"],
                                               QOS["perturbation_velocity_kick"], **kwargs),
        "wind": node.create_publisher(Vector3Stamped, TOPICS["perturbation_wind"], QOS["perturbation_wind"], **kwargs),
        "wrench": node.create_publisher(WrenchStamped, TOPICS["perturbation_wrench"], QOS["perturbation_wrench"],
                                        **kwargs),
        "horizon": node.create_publisher(Clock, TOPICS["perturbation_horizon"], QOS["perturbation_horizon"],
                                         **kwargs),
    }


@functools.lru_cache(maxsize=1)
def _clock_template():
    return cv.clock_template()


def publish_perturbations(pubs: dict, outs, horizon_ns: int) -> None:
    """What the injector sends on a tick: every message ``outs`` (``Outgoing``, time-ordered) on its topic, then the
    horizon ``horizon_ns`` it promised (pre-serialised)."""
    for o in outs:
        if o.kind == "velocity_kick":
            pubs["velocity_kick"].publish(cv.fill_twist(TwistStamped(), o.t_ns, o.frame, o.a, o.b))
        elif o.kind == "wind":
            pubs["wind"].publish(cv.fill_vector3(Vector3Stamped(), o.t_ns, o.frame, o.a))
        else:
            pubs["wrench"].publish(cv.fill_wrench(WrenchStamped(), o.t_ns, list(o.a) + list(o.b), o.frame))
    pubs["horizon"].publish(_clock_template().encode(horizon_ns, ()))


class CommandDiagnostics:
    """The controller's statuses after a command (:meth:`after`), on ``diag`` (named ``controller``), from its
    :class:`flap_ros.core.closed_loop.LoopController` ``core``."""

    def __init__(self, diag, core):
        self.diag, self.core = diag, core
        self.saturated = False

    def notes(self, t_ns: int) -> None:
        """The controller's new notes (e.g. a sensor delay that differs from the gains' design)."""
        for note in self.core.new_notes():
            self.diag(t_ns, "config", "warn", note)

    def after(self, t_ns: int, out) -> None:
        """After the command ``out`` (``ControllerOutput``) stamped ``t_ns``: notes, an unusable reading, a change
        of the command limits' hold."""
        self.notes(t_ns)
        if not out.valid:
            self.diag(t_ns, "reading", "warn", f"unusable reading, last command held: {out.reason}",
                      reason=out.reason)
        if out.saturated != self.saturated:
            s = out.saturation
            flags = [k for k, v in (("amplitude_left", s.amplitude_left), ("amplitude_right", s.amplitude_right),
                                    ("mean_positional", s.mean_positional), ("mean_feathering", s.mean_feathering))
                     if v] or (["desired_attitude"] if out.saturated else [])
            self.diag(t_ns, "saturation", "warn" if out.saturated else "ok",
                      "command limit active: " + ", ".join(flags) if out.saturated else "command limits released",
                      flags=",".join(flags), consecutive=out.consecutive_saturated)
            self.saturated = out.saturated


def publish_command(pub_cmd, pub_unlimited, template, t_ns: int, out) -> None:
    """The controller's command ``out`` (``ControllerOutput``) stamped ``t_ns``: the applied one on ``pub_cmd``
    (``flap/wing_command``), the law's before the limits on ``pub_unlimited``, both pre-serialised (``template``:
    :func:`flap_ros.ros.conversions.wing_command_template`)."""
    pub_cmd.publish(cv.encode_wing_command(template, t_ns, out.command, out.command_unlimited))
    pub_unlimited.publish(cv.encode_wing_command_unlimited(template, t_ns, out.command, out.command_unlimited))


def declare_sensor(diag, sensor, t_ns: int) -> dict:
    """The haltere's ``sensor`` status (named ``haltere``): the delays of ``sensor``'s readings
    (:meth:`flap_ros.core.closed_loop.LoopSensor.declaration`), before its first reading; returns the declaration."""
    d = sensor.declaration()
    diag(t_ns, "sensor", "ok", f"rate delay {d['rate_delay_strokes']:.6g} strokes, position delay "
         f"{d['position_delay_strokes']:.6g} strokes", **{k: repr(v) for k, v in d.items()})
    return d


def perturbation_status(diag, now_ns: int, topic: str, t_ns: int, reason: str | None, late: bool) -> bool:
    """The physics' status on a perturbation stamped ``t_ns`` on ``topic``: rejected with ``reason``, or applied from
    ``now_ns`` because it came after its time was integrated (``late``); nothing when neither. Returns whether it was
    rejected."""
    if reason is not None:
        diag(now_ns, "perturbation", "warn", f"rejected perturbation on {topic}: {reason}",
             topic=topic, reason=reason, stamp_s=repr(ns_to_s(t_ns)))
    elif late:
        diag(now_ns, "perturbation", "warn",
             f"perturbation on {topic} stamped {ns_to_s(t_ns):.6g} s arrived after that time was "
             f"integrated; applied from {ns_to_s(now_ns):.6g} s",
             topic=topic, stamp_s=repr(ns_to_s(t_ns)), applied_at_s=repr(ns_to_s(now_ns)))
    return reason is not None


def another_physics(node, diag, now_ns: int) -> bool:
    """A second /clock publisher on this domain is another run's physics: the two runs' lockstep messages would mix,
    so the physics stops with the reason (an ERROR ``run`` status on ``diag``) instead of flying on."""
    clock = node.resolve_topic_name(TOPICS["clock"])
    n = node.count_publishers(clock)
    if n > 1:
        diag(now_ns, "run", "error", f"another physics publishes {clock} on this ROS_DOMAIN_ID "
             f"({n} publishers): two runs would mix their messages; stopping (give each run its own "
             f"--domain-id or namespace)", clock_publishers=n)
    return n > 1


def publish_divergence(out, diag, stroke: int, exc) -> None:
    """The physics' answer to a diverging state in ``stroke`` (:class:`flap_ros.core.physics_stepper.Divergence`):
    the valid samples of the cut stroke on ``out`` (:class:`flap_ros.ros.physics_outputs.PhysicsOutputs`), then the
    ``divergence`` status."""
    if exc.partial is not None and len(exc.partial.t_s):
        p = exc.partial
        out.samples(stroke, p.t_s, p.x, p.tau_N_m, p.aero_wrench_B, stamps=[s_to_ns(t) for t in p.t_s],
                    wing=stroke_wing_wrenches_B(out.morphology, p))
    diag(s_to_ns(max(exc.t_s, 0.0)), "divergence", "error", f"physics stopped: {exc}",
         quantity=exc.quantity, value=repr(exc.value), reason=exc.reason, stroke=stroke)


def run_finished(diag, now_ns: int, exit_code: int, strokes: int, period_s: float, wall_s: float, *, timeouts: int,
                 rejected: int, late_commands: int, wall_wait_s: float, wall_integrate_s: float, wall_publish_s: float,
                 published: dict) -> None:
    """The physics' final ``run`` status (``msg_docs/diagnostics.md``): how the run ended, the strokes flown, the
    real-time factor and the wall time's split, the lockstep's timeouts and late commands, the rejected
    perturbations, and ``published`` (``{topic: messages}``, the recording check's reference)."""
    diag(now_ns, "run", "ok" if exit_code == 0 else "error",
         "finished" if exit_code == 0 else ("stopped after divergence" if exit_code == EXIT_DIVERGED
                                            else "stopped: another run on this domain"),
         strokes=strokes, wall_s=repr(wall_s),
         real_time_factor=repr(strokes * period_s / wall_s if wall_s > 0 else math.inf),
         timeouts=timeouts, rejected=rejected, late_commands=late_commands, wall_wait_s=repr(wall_wait_s),
         wall_integrate_s=repr(wall_integrate_s), wall_publish_s=repr(wall_publish_s), published=json.dumps(published))
