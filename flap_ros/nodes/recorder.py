"""recorder: records every flap_ros topic and /clock into a rosbag2-compatible MCAP bag directory.

``ros2 run flap_ros recorder --ros-args -p use_sim_time:=true -p bag:=runs/kick_wx``

Raw subscriptions (no deserialisation, :class:`flap_ros.ros.raw_recorder.RawTopicRecorder`) write into
a crash-safe :class:`flap_ros.ros.bag_writer.BagWriter` (small chunks flushed as it goes,
``metadata.yaml`` rewritten while recording: a SIGKILL loses at most the last unflushed chunk). The
bag closes on SIGINT/SIGTERM, or by itself once the physics' ``run`` diagnostic said the scenario finished or
stopped (``stop_on_finish``), it has received every message that diagnostic says the physics published (a
sample lost in transport is resent at the writer's next heartbeat, seconds later), and then no message came for
``finish_grace_s`` (wall time; at most ``finish_max_s`` after the diagnostic): what was still queued (a backlog on
a busy machine) is recorded, not cut. When a visualizer publishes markers, the recorder also waits for its own
final ``run`` diagnostic and the markers it counts there (drawn a stroke late, the last ones come after the
physics' end). On exit one JSON line goes to
stdout: ``{"bag": ..., "messages": {topic: count}, "wall_s": ...}``.

The bag's ``custom_data`` carries ``flap_ros.scenario``, ``flap_ros.seed``, ``flap_ros.stroke_period_s``
(read by :mod:`flap_ros.bags.metrics`), and at the close ``flap_ros.received_counts`` (JSON ``{topic: messages
received}``) and ``flap_ros.published_counts`` (the physics' own counts, from its final ``run`` diagnostic, and
the visualizer's), which
:mod:`flap_ros.bags.completeness` checks against the bag and the stroke grid.

Nothing is dropped on the recorder's side: its subscriptions to the reliable topics are keep-all (a recorder
behind the run holds the backlog in its readers), and after the physics' final diagnostic it closes only once
no message arrived for ``finish_grace_s``. Before the bag closes it takes what its readers still hold without the
executor (:meth:`flap_ros.ros.raw_recorder.RawTopicRecorder.drain`; a warning names what it took): the EventsExecutor
now and then never called a subscription's callback for messages the reader had acknowledged (a slow recorder lost
every ``/flap/wing_command`` of a run that way).

Parameters
----------
bag : str ('' = ``flap_ros_<scenario>_<date-time>`` in the working directory; must not exist)
scenario : str (``hover``), seed : int (-1), insect : str ('')   for custom_data
stop_on_finish : bool (true)
finish_grace_s : float (1.0)       quiet time after the finish diagnostic before the bag closes
finish_max_s : float (10.0)        the bag closes at the latest this long after it (flap-ros sim waits 15 s)
chunk_size_bytes : int (32768)
write_delay_s : float (0.0)   fault injection: sleep this long (wall time) after each message written, a
                              recorder made slow on purpose (the overrun test)
"""
from __future__ import annotations

import json
import sys
import time

from flap_ros.ros.node_common import run_node

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.node import Node  # noqa: E402

from flap_ros.bags.completeness import json_counts  # noqa: E402
from flap_ros.ros.bag_writer import BagWriter  # noqa: E402
from flap_ros.ros.node_common import (QOS, TOPIC_TYPES, TOPICS, best_effort, keep_all_like,  # noqa: E402
                                      load_node_inputs, spin)
from flap_ros.ros.raw_recorder import RawTopicRecorder  # noqa: E402


class RecorderNode(Node):
    """The recorder node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)

        self.declare_parameter("bag", "")
        self.declare_parameter("scenario", "hover")
        self.declare_parameter("seed", -1)
        self.declare_parameter("insect", "")
        self.declare_parameter("stop_on_finish", True)
        self.declare_parameter("finish_grace_s", 1.0)
        self.declare_parameter("finish_max_s", 10.0)
        self.declare_parameter("chunk_size_bytes", 32 * 1024)
        self.declare_parameter("write_delay_s", 0.0)
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        seed = int(g("seed"))
        sc, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        T = insect.period_s
        path = g("bag") or f"flap_ros_{sc.name}_{time.strftime('%Y%m%d-%H%M%S')}"
        self.writer = BagWriter(path, chunk_size_bytes=int(g("chunk_size_bytes")),
                                custom_data={"flap_ros.scenario": sc.name, "flap_ros.scenario_file": sc.file,
                                             "flap_ros.seed": str(sc.seed), "flap_ros.stroke_period_s": repr(T)})
        self.writer.open()
        import os
        events = os.environ.get("FLAP_ROS_EXECUTOR", "events") != "single"
        delay = float(g("write_delay_s"))
        self.rec = RawTopicRecorder(self, self.writer, log_clock="node", message_info=not events,
                                    on_message=self._slow(delay) if delay > 0 else None)
        for key, topic in TOPICS.items():
            # /clock is best effort: take it with a deep queue (compatible) so a burst is not dropped
            # the others: reliable keep-all, so a recorder behind the run never drops from its own queue
            sub_qos = best_effort(1000) if key == "clock" else keep_all_like(QOS[key])
            self.rec.add(topic, TOPIC_TYPES[key], qos=sub_qos, offered_fallback=QOS[key])
        self.stop_on_finish = bool(g("stop_on_finish"))
        self.grace_s = float(g("finish_grace_s"))
        self.max_s = float(g("finish_max_s"))
        self.finished = False
        self.t0 = time.monotonic()
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self._expected: dict = {}
        self._physics_counts: dict = {}
        self._view_counts: dict | None = None
        self._await_view = False
        self.create_subscription(DiagnosticArray, TOPICS["diagnostics"], self.on_diagnostics, QOS["diagnostics"])

    @staticmethod
    def _slow(delay_s: float):
        def on_message(_topic: str) -> None:
            time.sleep(delay_s)
        return on_message

    @staticmethod
    def _counts(st) -> dict:
        return json_counts(next((kv.value for kv in st.values if kv.key == "published"), None))

    def _set_expected(self) -> None:
        self._expected = {**(self._view_counts or {}), **self._physics_counts}
        if self._expected:
            self.writer.custom_data["flap_ros.published_counts"] = json.dumps(self._expected)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.endswith("/visualizer/run") and self._view_counts is None:
                self._view_counts = self._counts(st)
                self._set_expected()
        if self._timer is not None:
            return
        for st in msg.status:
            if st.name.endswith("/physics/run") and st.message != "started":
                self._physics_counts = self._counts(st)
                self._set_expected()
                # a visualizer on the graph sends its own final count: wait for it too
                self._await_view = self.count_publishers(self.resolve_topic_name(TOPICS["markers"])) > 0
                if not self.stop_on_finish:
                    return
                self.get_logger().info(f"physics: {st.message}; closing the bag after {self.grace_s:g} s without "
                                       f"messages")
                # wall-clock checks after the end of the loop (sim time stands still by then)
                self._t_finish = self._t_quiet = time.monotonic()
                self._count = sum(self.rec.received.values())
                self._timer = self.create_timer(min(0.1, self.grace_s), self._finish, clock=self._wall)

    def _finish(self) -> None:
        # drain: a recorder behind the run (busy, slow disk) still holds messages in its readers; close only
        # after ``finish_grace_s`` without any message (at most ``finish_max_s`` after the finish diagnostic)
        now = time.monotonic()
        n = sum(self.rec.received.values())
        if n != self._count:
            self._count, self._t_quiet = n, now
        # everything the physics says it published must be in (a sample lost in transport comes back only with
        # the writer's next heartbeat, seconds later), then a quiet ``finish_grace_s`` for the other topics
        behind = [t for t, k in self._expected.items() if self.rec.received.get(t, 0) < k]
        if self._await_view and self._view_counts is None:
            behind.append("the visualizer's final count")
        if (not behind and now - self._t_quiet >= self.grace_s) or now - self._t_finish >= self.max_s:
            self.finished = True
            self._timer.cancel()

    def close(self) -> dict:
        """Close the bag (idempotent) and return the summary."""
        late = self.rec.drain()            # what the executor left in the readers (RawTopicRecorder.drain)
        if late:
            self.get_logger().warning("recorded at the close what the executor had not delivered: "
                                      + ", ".join(f"{t} {n}" for t, n in late.items()))
        self.rec.destroy()
        self.writer.custom_data["flap_ros.received_counts"] = json.dumps(self.rec.received)
        self.writer.close()
        return {"bag": str(self.writer.path), "messages": dict(self.rec.received),
                "wall_s": round(time.monotonic() - self.t0, 3), "finished": self.finished}


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros recorder``."""
    def finish(node):
        sys.stdout.write(json.dumps(node.close()) + "\n")
        sys.stdout.flush()

    return run_node("recorder", RecorderNode, args, body=lambda node, ex: spin(ex, stop=lambda: node.finished),
                    finish=finish)

if __name__ == "__main__":
    sys.exit(main())
