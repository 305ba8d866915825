"""visualizer: the insect in 3D, as ``visualization_msgs/MarkerArray`` on ``flap/markers`` (frame ``world``).

``ros2 run flap_ros visualizer --ros-args -p use_sim_time:=true -p marker_scale:=50.0``

Subscribes to ``flap/state``, ``flap/wing_joints``, ``flap/aero_wrench``, ``flap/applied/*`` and
``flap/diagnostics``; publishes one MarkerArray per drawn state sample (``msg_docs/markers.md``): the body,
both wings as triangle lists of the insect's planform at the recorded joint angles, the stroke plane, the CoM
trail, the aerodynamic force and each perturbation while it acts. The core (pairing by stamp, drawing a stroke
late so that the stroke's applied perturbations are in, the geometry) is
:class:`flap_ros.core.bee_view.SceneFeed`; :class:`flap_ros.ros.markers.MarkerEncoder` writes the arrays as CDR
bytes (no message objects: about 0.1 ms per array instead of 8). Not part of the lockstep: the
physics never waits for it. At the physics' ``run`` diagnostic (finished or stopped) it draws what it holds, and
from then on each sample as soon as it is complete. Once it has received every state, joints and force sample that
diagnostic says the physics published (or ``finish_wait_s`` after it), it draws the rest and says so in its own
``run`` diagnostic (``finished``), whose ``published`` value is ``{markers topic: arrays published}``: the recorder
waits for that count before it closes the bag, so the last stroke's markers are not cut off.

Parameters
----------
insect : str ('' = shipped)          insect YAML (planform, hinges, body)
marker_scale : float (1.0)           body-fixed geometry drawn this many times its size (positions in metres)
trail_length : int (100)             CoM trail: the position at the end of each of the last N strokes
publish_every : int (1)              draw every n-th state sample
kick_display_s : float (-1 = one stroke)  how long a kick's arrow shows
wing_stations : int (12)             spanwise strips of the drawn planform
finish_wait_s : float (10.0)         after the physics' final diagnostic, the longest wait (wall) for its samples
nice : int (0)                       raise the process' niceness by this much (0: leave it): the markers come a
                                     stroke late anyway, so under CPU contention the lockstep processes go first
"""
from __future__ import annotations

import json
import sys
import time

from flap_ros.ros.node_common import run_node

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from flap_ros.bags.completeness import json_counts  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.markers import MarkerEncoder  # noqa: E402
from flap_ros.ros.node_common import QOS, TOPICS, Diagnostics, declare_parameters  # noqa: E402

#: the node's parameters and their defaults (module docstring)
PARAMETERS = {"insect": "", "marker_scale": 1.0, "trail_length": 100, "publish_every": 1, "kick_display_s": -1.0,
              "wing_stations": 12, "finish_wait_s": 10.0, "nice": 0}


class VisualizerNode(Node):
    """The visualizer node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("visualizer", **kwargs)
        from flap_ros.core.bee_view import BeeShape, SceneFeed
        from flap_ros.core.params import load_insect

        g = declare_parameters(self, PARAMETERS)
        shape = BeeShape.from_insect(load_insect(g("insect") or None), int(g("wing_stations")))
        kd = float(g("kick_display_s"))
        self.feed = SceneFeed(shape, float(g("marker_scale")), int(g("trail_length")), int(g("publish_every")),
                              kd if kd >= 0 else None)
        self.pub = self.create_publisher(MarkerArray, TOPICS["markers"], QOS["markers"])
        self.create_subscription(Odometry, TOPICS["state"], self.on_state, QOS["state"], raw=True)
        # raw, as the states: the few fields it draws read from the CDR bytes (no message objects, 20 a stroke)
        self.create_subscription(JointState, TOPICS["wing_joints"], self.on_joints, QOS["wing_joints"], raw=True)
        self.create_subscription(WrenchStamped, TOPICS["aero_wrench"], self.on_aero, QOS["aero_wrench"], raw=True)
        self.create_subscription(TwistStamped, TOPICS["applied_velocity_kick"], self.on_kick,
                                 QOS["applied_velocity_kick"])
        self.create_subscription(Vector3Stamped, TOPICS["applied_wind"], self.on_wind, QOS["applied_wind"])
        self.create_subscription(WrenchStamped, TOPICS["applied_wrench"], self.on_wrench, QOS["applied_wrench"])
        self.create_subscription(DiagnosticArray, TOPICS["diagnostics"], self.on_diagnostics, QOS["diagnostics"])
        self.drawn = 0
        self.finishing = False
        self.announced = False
        self.diag = Diagnostics(self, "visualizer")
        self.inputs = {k: self.resolve_topic_name(TOPICS[k]) for k in ("state", "wing_joints", "aero_wrench")}
        self.received = {k: 0 for k in self.inputs}
        self.expected: dict[str, int] = {}
        self.finish_wait_s = float(g("finish_wait_s"))
        self._t_finish = 0.0
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.enc = None          # MarkerEncoder, made at the first scene (its layout)
        nice = int(g("nice"))
        if nice:                 # not in the lockstep: under CPU contention the loop goes first
            import os

            os.nice(nice)

    def _publish(self, scenes) -> None:
        for sc in scenes:
            if self.enc is None:
                self.enc = MarkerEncoder(sc.wings["left"].size // 3, sc.stroke_plane.size // 3, len(sc.trail_W))
            self.pub.publish(self.enc.encode(sc))
            self.drawn += 1

    def on_state(self, data: bytes) -> None:
        t_ns, p, q, _v, _w = cv.state_from_cdr(data)
        self.received["state"] += 1
        self._publish(self.feed.on_state(t_ns, p, q))
        self._after_input()

    def on_joints(self, data: bytes) -> None:
        t_ns, position = cv.joint_positions_from_cdr(data)
        self.received["wing_joints"] += 1
        self._publish(self.feed.on_joints(t_ns, position[:6]))
        self._after_input()

    def on_aero(self, data: bytes) -> None:
        t_ns, _frame, f, _m = cv.wrench_from_cdr(data)
        self.received["aero_wrench"] += 1
        self._publish(self.feed.on_aero(t_ns, f))
        self._after_input()

    def _after_input(self) -> None:
        if not self.finishing:
            return
        self._publish(self.feed.drain())   # samples still queued when the run ended: drawn as they complete
        if not self.announced and all(self.received[k] >= n for k, n in self.expected.items()):
            self._announce()

    def _announce(self) -> None:
        """Draw what is left and publish the final count (module docstring)."""
        self._publish(self.feed.flush())
        self.announced = True
        short = {self.inputs[k]: f"{self.received[k]} of {n}" for k, n in self.expected.items() if self.received[k] < n}
        self.diag(self.feed_stamp_ns, "run", "warn" if short else "ok",
                  "finished" + (f", inputs missing after {self.finish_wait_s:g} s: "
                                + ", ".join(f"{t} {c}" for t, c in short.items()) if short else ""),
                  published=json.dumps({self.resolve_topic_name(TOPICS["markers"]): self.drawn}), drawn=self.drawn,
                  received=json.dumps({self.inputs[k]: v for k, v in self.received.items()}))

    def _check_wait(self) -> None:
        if not self.announced and time.monotonic() - self._t_finish >= self.finish_wait_s:
            self._announce()
        if self.announced:
            self._timer.cancel()

    def on_kick(self, msg: TwistStamped) -> None:
        t_ns, _frame, lin, ang = cv.twist_from_msg(msg)
        self.feed.on_kick(t_ns, lin, ang)

    def on_wind(self, msg: Vector3Stamped) -> None:
        t_ns, _frame, v = cv.vector3_from_msg(msg)
        self.feed.on_wind(t_ns, v)

    def on_wrench(self, msg: WrenchStamped) -> None:
        t_ns, _frame, f, m = cv.wrench_from_msg(msg)
        self.feed.on_wrench(t_ns, list(f) + list(m))

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if not (st.name.endswith("/physics/run") and st.message != "started") or self.finishing:
                continue
            self.finishing = True
            self.feed_stamp_ns = cv.stamp_ns(msg)
            published = json_counts(next((kv.value for kv in st.values if kv.key == "published"), None))
            self.expected = {k: published[t] for k, t in self.inputs.items() if t in published}
            self._t_finish = time.monotonic()
            self._timer = self.create_timer(0.1, self._check_wait, clock=self._wall)
            self._after_input()


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros visualizer``."""
    return run_node("visualizer", VisualizerNode, args)

if __name__ == "__main__":
    sys.exit(main())
