"""topic_probe: count the messages on one topic and print one JSON line per second of wall time.

A diagnostic for any flap_ros graph::

    ros2 run flap_ros topic_probe --ros-args -p topic:=/flap/state -p type:=nav_msgs/msg/Odometry

Parameters
----------
topic : str
    Topic to count (default ``/flap/state``; relative names resolve in the node's namespace).
type : str
    Its type, ``pkg/msg/Type`` (default ``nav_msgs/msg/Odometry``).
reliability : str
    ``best_effort`` (default: connects to reliable and best-effort publishers alike) or
    ``reliable``.
period_s : float
    Wall-clock seconds between report lines (default 1.0). The timer runs on the steady clock, so
    it reports even while simulated time stands still (``use_sim_time`` before the first /clock).

Each line on stdout is one JSON object::

    {"node": "/test/topic_probe", "topic": "/test/flap/state", "type": "nav_msgs/msg/Odometry",
     "count": 120, "new": 60, "rate_hz": 59.8, "bytes": 85920, "publishers": 1,
     "wall_s": 2.0, "sim_time_s": 1.25}

``count`` is the total since start, ``new`` the messages since the previous line, ``rate_hz`` their
rate over wall time, ``sim_time_s`` the node clock (simulated time under use_sim_time). A last
line with ``"final": true`` is printed on shutdown (SIGINT/SIGTERM). Messages are taken raw (not
deserialised), so the probe keeps up with high rates.
"""
from __future__ import annotations

import json
import os
import sys
import time

from flap_ros.ros.dds_env import apply_dds_environment

# before rclpy is imported: every flap_ros process stays on loopback, unless the user runs their own
# DDS set-up (FASTDDS_DEFAULT_PROFILES_FILE set), as every flap_ros node (flap_ros.ros.node_common)
if not os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
    apply_dds_environment()

import rclpy  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from flap_ros.ros.raw_recorder import message_class  # noqa: E402


class TopicProbe(Node):
    """Counts raw messages on ``topic`` and reports once per ``period_s`` of wall time."""

    def __init__(self, **kwargs):
        super().__init__("topic_probe", **kwargs)
        topic = self.declare_parameter("topic", "/flap/state").value
        type_name = self.declare_parameter("type", "nav_msgs/msg/Odometry").value
        reliability = self.declare_parameter("reliability", "best_effort").value
        period_s = float(self.declare_parameter("period_s", 1.0).value)
        if reliability not in ("best_effort", "reliable"):
            raise ValueError(f"parameter reliability must be best_effort or reliable, got {reliability!r}")
        if not period_s > 0:
            raise ValueError(f"parameter period_s must be > 0, got {period_s}")
        self.topic = self.resolve_topic_name(topic)
        self.type_name = type_name
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=(ReliabilityPolicy.BEST_EFFORT if reliability == "best_effort"
                                      else ReliabilityPolicy.RELIABLE))
        self.count = 0
        self.bytes = 0
        self._last_count = 0
        self._t0 = time.monotonic()
        self._last_t = self._t0
        self.create_subscription(message_class(type_name), self.topic, self._on_message, qos, raw=True)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(period_s, self.report, clock=self._wall)

    def _on_message(self, data: bytes) -> None:
        self.count += 1
        self.bytes += len(data)

    def _publisher_count(self) -> int | None:
        try:
            return self.count_publishers(self.topic)
        except Exception:  # noqa: BLE001 - context already shut down (final report)
            return None

    def report(self, final: bool = False) -> dict:
        """Print (and return) one JSON line."""
        now = time.monotonic()
        dt = now - self._last_t
        new = self.count - self._last_count
        line = {
            "node": self.get_fully_qualified_name(), "topic": self.topic, "type": self.type_name,
            "count": self.count, "new": new, "rate_hz": round(new / dt, 3) if dt > 0 else 0.0,
            "bytes": self.bytes, "publishers": self._publisher_count(),
            "wall_s": round(now - self._t0, 3),
            "sim_time_s": self.get_clock().now().nanoseconds * 1e-9,
        }
        if final:
            line["final"] = True
        self._last_t, self._last_count = now, self.count
        sys.stdout.write(json.dumps(line) + "\n")
        sys.stdout.flush()
        return line


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros topic_probe``."""
    rclpy.init(args=args)
    node = None
    try:
        node = TopicProbe()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, LookupError) as exc:
        sys.stderr.write(f"topic_probe: {exc}\n")
        return 2
    finally:
        if node is not None:
            node.report(final=True)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
