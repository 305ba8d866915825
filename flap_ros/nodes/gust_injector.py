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
start_barrier : string[] ([])     ``topic:publishers:subscribers`` (the physics' barrier): the first tick waits (at most
                                  5 s) until its writers are matched by that many readers
"""
from __future__ import annotations

import sys

from flap_ros.ros.node_common import run_node

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402

from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES  # noqa: E402
from flap_ros.core.lockstep import stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.lockstep_roles import (  # noqa: E402
    BURST_DEPTH, InjectRequests, perturbation_publishers, publish_perturbations,
)
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, barrier_subscribers, load_node_inputs, wait_matched,
)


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
        self.declare_parameter("start_barrier", [""])
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        seed = int(g("seed"))
        sc, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        self.T = insect.period_s
        self.lookahead = int(g("lookahead_strokes"))
        if self.lookahead < 1:
            raise ValueError(f"lookahead_strokes must be >= 1, got {self.lookahead}")
        self.player = PerturbationPlayer(sc.timeline(self.T), self.T, int(g("wind_samples_per_stroke")))
        # no QoS-event handlers on its own lockstep endpoints (module docstring)
        self.pub = perturbation_publishers(self, event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))
        self.diag = Diagnostics(self, "gust_injector", depth=BURST_DEPTH)   # a burst's verdicts go out at once
        self.create_subscription(Clock, TOPICS["clock"], self.on_clock, QOS["clock"],
                                 event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.requests = InjectRequests(self, self.player, self.diag, self.T)
        self.need = barrier_subscribers(self, g("start_barrier"))     # readers its first tick waits for
        self.matched = False

    # ------------------------------------------------------------------ the timeline
    def on_clock(self, msg: Clock) -> None:
        t_ns = cv.time_ns(msg.clock)
        n = int(round(t_ns / 1e9 / self.T))
        h = stroke_stamp_ns(n + 1 + self.lookahead, self.T)
        if h <= self.player.horizon_ns:
            return
        self.requests.take_queued()
        if not self.matched:            # the first tick: not into readers its writers have not matched yet
            wait_matched(self, list(self.pub.values()), expected=self.need)
            self.matched = True
        publish_perturbations(self.pub, self.player.advance(h), h)


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros gust_injector``."""
    return run_node("gust_injector", GustInjectorNode, args, executor="single")

if __name__ == "__main__":
    sys.exit(main())
