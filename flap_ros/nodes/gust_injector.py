"""gust_injector: plays the scenario's perturbation timeline and forwards injected requests.

``ros2 run flap_ros gust_injector --ros-args -p use_sim_time:=true -p scenario:=gust_1cos``

On every ``/clock`` tick ``n T`` it publishes on ``flap/perturbation/{velocity_kick,wind,wrench}``
everything due before ``(n + 1 + lookahead_strokes) T`` and then that horizon on
``flap/perturbation/horizon`` (``msg_docs/perturbation_*.md``): scenario kicks, wind (steady, step,
1-cos, seeded Dryden turbulence; sampled ``wind_samples_per_stroke`` per stroke at the interval
midpoints), wrench pulses, plus whatever anyone publishes on ``flap/inject/*`` (validated; rejected
with a logged reason and a ``perturbation`` diagnostic otherwise). The core is
:class:`flap_ros.core.perturbation_player.PerturbationPlayer`.

Every request the injector receives gets a verdict on ``flap/diagnostics`` (``perturbation``: accepted, or
rejected with the reason), each carrying the running totals ``requests``, ``accepted`` and ``rejected``. Its
subscriptions keep the last :data:`BURST_DEPTH` requests, so a burst waits in the reader instead of overwriting
itself. Before each move of the horizon it takes and judges every request already queued, so a burst is judged
against the horizon it was sent for, not after the run has moved on. It spins a single-threaded executor, not the EventsExecutor the other nodes use: its traffic is one
``/clock`` tick a stroke and the requests, and with the EventsExecutor a request the reader had acknowledged was
now and then never delivered to its callback (no verdict; with a DDS message-lost event handler more often).
That executor rebuilds its wait set at every spin from every entity of the node, rclpy's QoS-event handlers
(waitables) included: the injector's own lockstep endpoints (its publishers and its ``/clock`` subscription) are
created without them; the ``flap/inject/*`` subscriptions keep them (an injecting tool with an incompatible QoS
is warned about in the log).

Parameters
----------
scenario : str (``hover``)        the timeline
seed : int (-1 = the scenario's)  replaces the scenario seed (turbulence streams derive from it)
insect : str ('' = shipped)       for the stroke period
lookahead_strokes : int (4)
wind_samples_per_stroke : int (20)
"""
from __future__ import annotations

import sys

from flap_ros.ros.node_common import run_node

from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped  # noqa: E402
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES  # noqa: E402
from flap_ros.core.lockstep import ns_to_s, stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.node_common import QOS, TOPICS, Diagnostics, load_node_inputs, reliable  # noqa: E402


#: the injector's queue of injected requests: a burst this long waits in its reader (beyond it, the oldest are
#: overwritten by the middleware)
BURST_DEPTH = 10000


class GustInjectorNode(Node):
    """The gust injector node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("gust_injector", **kwargs)
        from flap_ros.core.perturbation_player import PerturbationPlayer

        self.declare_parameter("scenario", "hover")
        self.declare_parameter("seed", -1)
        self.declare_parameter("insect", "")
        self.declare_parameter("lookahead_strokes", DEFAULT_LOOKAHEAD_STROKES)
        self.declare_parameter("wind_samples_per_stroke", 20)
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        seed = int(g("seed"))
        sc, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        self.T = insect.period_s
        self.lookahead = int(g("lookahead_strokes"))
        if self.lookahead < 1:
            raise ValueError(f"lookahead_strokes must be >= 1, got {self.lookahead}")
        self.player = PerturbationPlayer(sc.timeline(self.T), self.T, int(g("wind_samples_per_stroke")))
        # no QoS-event handlers on its own lockstep endpoints (module docstring)
        quiet = {"event_callbacks": PublisherEventCallbacks(use_default_callbacks=False)}
        self.pub = {
            "velocity_kick": self.create_publisher(TwistStamped, TOPICS["perturbation_velocity_kick"],
                                                   QOS["perturbation_velocity_kick"], **quiet),
            "wind": self.create_publisher(Vector3Stamped, TOPICS["perturbation_wind"], QOS["perturbation_wind"], **quiet),
            "wrench": self.create_publisher(WrenchStamped, TOPICS["perturbation_wrench"], QOS["perturbation_wrench"],
                                            **quiet),
        }
        self.pub_horizon = self.create_publisher(Clock, TOPICS["perturbation_horizon"], QOS["perturbation_horizon"],
                                                 **quiet)
        self.diag = Diagnostics(self, "gust_injector", depth=BURST_DEPTH)   # a burst's verdicts go out at once
        self.create_subscription(Clock, TOPICS["clock"], self.on_clock, QOS["clock"],
                                 event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.totals = {"requests": 0, "accepted": 0, "rejected": 0}
        self.requests = [self.create_subscription(cls, TOPICS[key], cb, reliable(BURST_DEPTH))
                         for key, cls, cb in (("inject_velocity_kick", TwistStamped, self.on_inject_kick),
                                              ("inject_wind", Vector3Stamped, self.on_inject_wind),
                                              ("inject_wrench", WrenchStamped, self.on_inject_wrench))]

    def _judge_queued_requests(self) -> None:
        """Take and judge every request already in the readers, before the horizon moves: a request that came
        in before a tick is judged against the horizon it was sent for, however long the queue."""
        for sub in self.requests:
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                sub.callback(got[0])

    # ------------------------------------------------------------------ the timeline
    def on_clock(self, msg: Clock) -> None:
        t_ns = cv.time_ns(msg.clock)
        n = int(round(t_ns / 1e9 / self.T))
        h = stroke_stamp_ns(n + 1 + self.lookahead, self.T)
        if h <= self.player.horizon_ns:
            return
        self._judge_queued_requests()
        for o in self.player.advance(h):
            if o.kind == "velocity_kick":
                self.pub["velocity_kick"].publish(cv.fill_twist(TwistStamped(), o.t_ns, o.frame, o.a, o.b))
            elif o.kind == "wind":
                self.pub["wind"].publish(cv.fill_vector3(Vector3Stamped(), o.t_ns, o.frame, o.a))
            else:
                self.pub["wrench"].publish(cv.fill_wrench(WrenchStamped(), o.t_ns, list(o.a) + list(o.b), o.frame))
        self.pub_horizon.publish(cv.clock_msg(h))

    # ------------------------------------------------------------------ injected requests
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

    def on_inject_kick(self, msg: TwistStamped) -> None:
        t_ns, frame, lin, ang = cv.twist_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_velocity_kick"], t_ns,
                     bad or self.player.inject_kick(ns_to_s(t_ns), lin, ang, frame))

    def on_inject_wind(self, msg: Vector3Stamped) -> None:
        t_ns, frame, v = cv.vector3_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_wind"], t_ns, bad or self.player.inject_wind(ns_to_s(t_ns), v, frame))

    def on_inject_wrench(self, msg: WrenchStamped) -> None:
        t_ns, frame, f, m = cv.wrench_from_msg(msg)
        bad = cv.stamp_problem(msg.header.stamp)
        self._result(TOPICS["inject_wrench"], t_ns, bad or self.player.inject_wrench(ns_to_s(t_ns), f, m, frame))


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros gust_injector``."""
    return run_node("gust_injector", GustInjectorNode, args, executor="single")

if __name__ == "__main__":
    sys.exit(main())
