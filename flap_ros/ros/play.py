"""Republish a recorded run with its timing and a /clock, like ``ros2 bag play --clock`` (``flap-ros play BAG``).

Every message of the selected topics is published, as the recorded CDR bytes (no re-serialisation),
at ``t_wall = t_wall0 + (log_time - log_time0) / rate``: the recorded receive times (in a flap_ros
bag: simulated time) set the timing. The player's clock is the bag time of that schedule; it is
published on ``/clock`` (rosgraph_msgs/Clock, best effort, depth 1, as ``rclcpp::ClockQoS``) at
``--clock-hz`` wall-clock rate, once before the first message and once at the last message's time,
so nodes started with ``use_sim_time:=true`` run on the recorded time. A ``/clock`` topic recorded
in the bag is then not replayed (two clocks would fight); with ``--clock-hz 0`` no clock is made
and a recorded ``/clock`` is replayed like any other topic.

QoS per topic comes from the bag's ``offered_qos_profiles`` (the first offer; reliability,
durability, liveliness, deadline, lifespan as recorded; :func:`flap_ros.ros.qos.rosbag2_to_qos`).
DDS does not propagate history and depth to a recorder (they are recorded as unknown / 0), so the
publishers keep the last ``--queue-depth`` messages (default 100: a reliable subscriber that falls
briefly behind still gets every message). A topic without recorded QoS gets reliable, volatile,
keep-last. At the end the player waits (``--ack-timeout``) until reliable subscribers have
acknowledged everything, so the last messages are not lost when it exits.

A damaged bag is played up to its last intact record (the reader's recovery report is printed on
stderr). The localhost-only DDS profile is applied before ``rclpy.init``
(:func:`flap_ros.ros.dds_env.apply_dds_environment`). SIGINT and SIGTERM stop the playback cleanly.

rclpy is imported by :func:`play_bag` (``flap-ros play``, :mod:`flap_ros.cli.play`, starts without it).
"""
from __future__ import annotations

import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

CLOCK_TOPIC = "/clock"


@dataclass
class PlayStats:
    """What a playback did."""

    published: dict = field(default_factory=dict)   # topic -> messages published
    clock_messages: int = 0
    loops: int = 0
    wall_s: float = 0.0
    bag_span_s: float = 0.0
    max_lag_s: float = 0.0                           # latest a message went out after its scheduled time
    interrupted: bool = False
    first_clock_ns: int | None = None
    last_clock_ns: int | None = None


class BagPlayer:
    """Publishes the messages of an opened bag through an rclpy node (see the module docstring).

    Parameters
    ----------
    bag : flap_ros.bags.reader.Bag
        The opened bag.
    node : rclpy.node.Node
        Node that owns the publishers.
    topics : list of str
        Topics to replay (present in the bag, types installed).
    rate : float
        Speed factor (> 0).
    clock_hz : float
        Wall-clock rate of the synthesized /clock (0: none).
    queue_depth : int
        Publisher history depth.
    """

    def __init__(self, bag, node, topics, rate: float = 1.0, clock_hz: float = 100.0, queue_depth: int = 100):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock

        from flap_ros.ros.qos import CLOCK_QOS, rosbag2_to_qos
        from flap_ros.ros.raw_recorder import message_class

        if not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"rate must be a positive finite number, got {rate}")
        self.bag, self.node, self.rate = bag, node, float(rate)
        self.topics = list(topics)
        self.clock_period_s = (1.0 / clock_hz) if clock_hz and clock_hz > 0 else None
        self.publishers = {}
        self.qos = {}
        for topic in self.topics:
            info = bag.topics[topic]
            offers = list(info.offered_qos_profiles)
            if offers:
                qos = rosbag2_to_qos(offers[0])
            else:
                qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)
            qos.history = HistoryPolicy.KEEP_LAST
            qos.depth = max(int(qos.depth), int(queue_depth))
            self.qos[topic] = qos
            self.publishers[topic] = node.create_publisher(message_class(info.type), topic, qos)
        self._clock_msg = Clock
        self.clock_publisher = (node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
                                if self.clock_period_s else None)
        self.stop_event = threading.Event()
        self.stats = PlayStats(published={t: 0 for t in self.topics})

    # -- clock
    def _publish_clock(self, bag_ns: int) -> None:
        if self.clock_publisher is None:
            return
        msg = self._clock_msg()
        msg.clock.sec, msg.clock.nanosec = divmod(int(bag_ns), 1_000_000_000)
        self.clock_publisher.publish(msg)
        st = self.stats
        st.clock_messages += 1
        if st.first_clock_ns is None:
            st.first_clock_ns = int(bag_ns)
        st.last_clock_ns = int(bag_ns)

    def _wait_until(self, wall_target: float, wall0: float, bag0_ns: int, next_clock: list, cap_ns: int) -> bool:
        """Sleep until ``wall_target`` (monotonic), publishing /clock when due. False if stopped.

        The clock is the bag time of the schedule, capped at ``cap_ns`` (the time of the message
        waited for: a late player does not run its clock ahead of the messages) and never
        decreasing within a pass.
        """
        while True:
            if self.stop_event.is_set():
                return False
            now = time.monotonic()
            if self.clock_period_s and now >= next_clock[0]:
                bag_ns = min(cap_ns, bag0_ns + int(round((now - wall0) * self.rate * 1e9)))
                if self.stats.last_clock_ns is None or bag_ns > self.stats.last_clock_ns:
                    self._publish_clock(bag_ns)
                next_clock[0] = now + self.clock_period_s
            if now >= wall_target:
                return True
            until = wall_target if not self.clock_period_s else min(wall_target, next_clock[0])
            self.stop_event.wait(max(0.0, until - now))

    # -- playback
    def wait_for_subscribers(self, timeout_s: float, settle_s: float = 0.3) -> bool:
        """Wait until the played topics have subscribers and every one of them is matched.

        Done when at least one subscription is matched and, on every played topic, each
        subscription the graph shows is matched, for ``settle_s`` in a row (a subscriber process
        announces its subscriptions one by one). Returns False when that did not happen within
        ``timeout_s``.
        """
        deadline = time.monotonic() + timeout_s
        stable_since = None
        while not self.stop_event.is_set():
            now = time.monotonic()
            matched = {t: p.get_subscription_count() for t, p in self.publishers.items()}
            seen = {t: self.node.count_subscribers(p.topic_name) for t, p in self.publishers.items()}
            ok = any(matched.values()) and all(matched[t] >= seen[t] for t in matched)
            stable_since = (stable_since or now) if ok else None
            if ok and now - stable_since >= settle_s:
                return True
            if now >= deadline:
                return False
            time.sleep(0.05)
        return False

    def play_once(self) -> bool:
        """One pass over the bag. Returns False when stopped before the end."""
        start, end = self.bag.start_time_ns, self.bag.end_time_ns
        msgs = self.bag.messages(self.topics, decode=False)
        first = None
        next_clock = [0.0]
        wall0 = time.monotonic()
        last_ns = None
        for m in msgs:
            if first is None:
                first = m.log_time_ns
                wall0 = time.monotonic()
                self.stats.last_clock_ns = None        # a new pass starts the clock again
                self._publish_clock(first)
                next_clock[0] = wall0 + (self.clock_period_s or 0.0)
            target = wall0 + (m.log_time_ns - first) * 1e-9 / self.rate
            if not self._wait_until(target, wall0, first, next_clock, m.log_time_ns):
                self.stats.interrupted = True
                return False
            self.publishers[m.topic].publish(bytes(m.message))
            self.stats.published[m.topic] += 1
            lag = time.monotonic() - target
            if lag > self.stats.max_lag_s:
                self.stats.max_lag_s = lag
            last_ns = m.log_time_ns
        if last_ns is not None:
            if self.stats.last_clock_ns != last_ns:
                self._publish_clock(last_ns)
            self.stats.bag_span_s = max(self.stats.bag_span_s, (last_ns - first) * 1e-9)
        elif start is not None:
            self.stats.bag_span_s = (end - start) * 1e-9
        self.stats.loops += 1
        return True

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Wait until reliable subscribers acknowledged every message (True if all did in time)."""
        from rclpy.duration import Duration

        ok = True
        deadline = time.monotonic() + max(0.0, timeout_s)
        for p in self.publishers.values():
            left = max(0.0, deadline - time.monotonic())
            ok = p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
        return ok


def select_topics(bag, wanted, clock_hz: float) -> tuple[list[str], list[str], list[str]]:
    """(topics to play, missing requested topics, notes)."""
    notes = []
    present = [t for t, i in bag.topics.items() if i.message_count > 0]
    if wanted:
        missing = [t for t in wanted if t not in present]
        chosen = [t for t in dict.fromkeys(wanted) if t in present]
    else:
        missing, chosen = [], list(present)
    if clock_hz and clock_hz > 0 and CLOCK_TOPIC in chosen:
        chosen.remove(CLOCK_TOPIC)
        notes.append("the recorded /clock is not replayed: the player publishes the bag time on /clock "
                     "(--clock-hz 0 replays the recorded one instead)")
    return chosen, missing, notes


def play_bag(bag, topics, *, rate: float = 1.0, clock_hz: float = 100.0, queue_depth: int = 100,
             loop: bool = False, delay_s: float = 0.0, wait_for_subscribers_s: float | None = None,
             ack_timeout_s: float = 5.0, ros_args: list[str] | None = None) -> dict:
    """Play ``topics`` of an open bag (:func:`flap_ros.bags.reader.open_bag`) in this process, as described
    above; returns the summary (``topics``: messages published per topic, ``messages``, ``clock_*``,
    ``loops``, ``bag_span_s``, ``wall_s``, ``max_lag_s``, ``interrupted``, ``all_acknowledged``,
    ``no_subscriber``, ``qos``). SIGINT and SIGTERM stop it cleanly. Raises ValueError (or LookupError)
    when a recorded QoS or type cannot be used. Call :func:`flap_ros.ros.dds_env.apply_dds_environment`
    before (rclpy is initialised here, with ``ros_args`` as a node's ``--ros-args``)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    ros_argv = ["flap-ros-play", "--ros-args", *ros_args] if ros_args is not None else None
    rclpy.init(args=ros_argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("flap_ros_player")
    player = None
    previous = {}

    def stop(_signum, _frame):
        if player is not None:
            player.stop_event.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, stop)
    t0 = time.monotonic()
    lonely: list[str] = []
    acked = None
    try:
        player = BagPlayer(bag, node, topics, rate=rate, clock_hz=clock_hz, queue_depth=queue_depth)
        if wait_for_subscribers_s:
            if not player.wait_for_subscribers(wait_for_subscribers_s):
                sys.stderr.write(f"flap-ros: warning: subscribers not all matched after {wait_for_subscribers_s} "
                                 f"s; playing anyway\n")
            lonely = [t for t, p in player.publishers.items() if p.get_subscription_count() < 1]
        if delay_s > 0:
            player.stop_event.wait(delay_s)
        sys.stderr.write(f"flap-ros: playing {bag.path} ({len(topics)} topics, rate {rate:g}"
                         f"{', loop' if loop else ''}{', /clock at %g Hz' % clock_hz if clock_hz else ''})\n")
        t0 = time.monotonic()
        while not player.stop_event.is_set():
            if not player.play_once() or not loop:
                break
        player.stats.interrupted = player.stats.interrupted or player.stop_event.is_set()
        acked = player.wait_for_acks(ack_timeout_s)
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
        wall = time.monotonic() - t0
        node.destroy_node()
        rclpy.try_shutdown()
    st = player.stats
    st.wall_s = wall
    result = {
        "bag": str(bag.path), "topics": st.published, "messages": sum(st.published.values()),
        "clock_messages": st.clock_messages, "clock_first_ns": st.first_clock_ns, "clock_last_ns": st.last_clock_ns,
        "loops": st.loops, "rate": rate, "bag_span_s": st.bag_span_s, "wall_s": st.wall_s,
        "max_lag_s": st.max_lag_s, "interrupted": st.interrupted, "all_acknowledged": acked,
        "no_subscriber": lonely,
        "qos": {t: {"reliability": q.reliability.name.lower(), "durability": q.durability.name.lower(),
                    "depth": q.depth} for t, q in player.qos.items()},
    }
    if not bag.recovery.complete:
        result["recovery"] = bag.recovery.as_dict()
    return result
