"""haltere: delayed, noisy body rates (sensor_msgs/Imu), integrated attitude and delayed vision.

``ros2 run flap_ros haltere --ros-args -p use_sim_time:=true -p scenario:=kick_wx``

Subscribes to ``flap/state``; publishes ``flap/haltere`` and ``flap/vision`` (``msg_docs/``) at the
stroke boundaries (every state sample with ``publish_every_sample``). The samples between two readings are kept
and go through the sensor in one call when the sample that publishes arrives (``LoopSensor.on_states``, the
in-process loop's path: the same readings as sample by sample, with a tenth of the Python calls); a batch with a
sample the sensor refuses goes sample by sample instead, so that one is named in a ``reading`` diagnostic and the
others are taken. The readings go out pre-serialised (:func:`flap_ros.ros.conversions.imu_template`,
:func:`~flap_ros.ros.conversions.vision_template`: the bytes rclpy makes of the filled messages). The core is
:class:`flap_ros.core.closed_loop.LoopSensor` around :class:`flap_ros.core.sensor_fast.FastHaltereSensor`
(the compiled twin of :class:`flap_ros.core.sensor.HaltereSensor`, bit-identical; delay default one stroke;
noise and bias seeded and configured by the scenario's ``sensor`` section). Its first reading waits (at most 5 s,
wall) until its writers are matched by the controller and every subscription the graph shows
(:func:`flap_ros.ros.node_common.wait_matched`); the controller does the same with its first command.

Parameters
----------
scenario : str (``hover``)        sensor configuration and seed come from it
seed : int (-1 = the scenario's)  replaces the scenario seed (the sensor seed is derived from it)
insect : str ('' = shipped)       for the stroke period
publish_every_sample : bool (false)
start_barrier : string[] ([])     ``topic:publishers:subscribers`` (the physics' barrier): the first reading waits
                                  (at most 5 s) until its writers are matched by that many readers
"""
from __future__ import annotations

import sys

from flap_ros.ros.node_common import run_node

import numpy as np  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from flap_ros.core.closed_loop import LoopSensor  # noqa: E402
from flap_ros.core.dynamics import SL  # noqa: E402
from flap_ros.core.lockstep import stroke_of_stamp  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.lockstep_roles import declare_sensor  # noqa: E402
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, barrier_subscribers, load_node_inputs, wait_matched,
)


class HaltereNode(Node):
    """The haltere node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("haltere", **kwargs)

        self.declare_parameter("scenario", "hover")
        self.declare_parameter("seed", -1)
        self.declare_parameter("insect", "")
        self.declare_parameter("publish_every_sample", False)
        self.declare_parameter("start_barrier", [""])
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        seed = int(g("seed"))
        sc, insect = load_node_inputs(g("scenario"), g("insect"), seed)
        T = insect.period_s
        cfg = sc.sensor
        self.core = LoopSensor(cfg, T, sc.seed_for("sensor"), bool(g("publish_every_sample")))
        self.core.warm_up()             # the compiled sensor's kernel loaded before t = 0, not on the first sample
        self.sigma = cfg.rate_noise_sigma_rad_s
        self.pub_imu = self.create_publisher(Imu, TOPICS["haltere"], QOS["haltere"])
        self.pub_vision = self.create_publisher(Odometry, TOPICS["vision"], QOS["vision"])
        self.diag = Diagnostics(self, "haltere")
        self.declared = False
        self.matched = False
        # pre-serialised readings (the bytes rclpy would make of cv.fill_imu / cv.fill_vision)
        self.enc_imu = cv.imu_template(self.sigma)
        self.enc_vision = cv.vision_template(cfg.position_noise_sigma_m, cfg.velocity_noise_sigma_m_s)
        self.T = T
        self.pending: list = []         # samples since the last one that published
        self.need = barrier_subscribers(self, g("start_barrier"))     # readers its first reading waits for
        # raw: every state sample comes here; only stamp, pose and twist are read from the bytes
        self.create_subscription(Odometry, TOPICS["state"], self.on_state, QOS["state"], raw=True)

    def on_state(self, data: bytes) -> None:
        """Keep the sample; at a sample that publishes (a stroke boundary, or every one with
        ``publish_every_sample``) run the sensor on the samples kept (module docstring)."""
        sample = cv.state_from_cdr(data)
        self.pending.append(sample)
        if not (self.core.publish_every_sample or stroke_of_stamp(sample[0], self.T) is not None):
            return
        batch, self.pending = self.pending, []
        if len(batch) == 1:
            self._one(*batch[0])
            return
        X = np.zeros((len(batch), 25))
        for k, (_t, p, q, v_B, w_B) in enumerate(batch):
            X[k, SL.p], X[k, SL.q], X[k, SL.v], X[k, SL.w] = p, q, v_B, w_B
        try:
            readings = self.core.on_states([b[0] for b in batch], X)
        except ValueError:              # nothing taken: sample by sample, the bad one named and left out
            for b in batch:
                self._one(*b)
            return
        self._declare(batch[0][0])
        for _k, wire in readings:
            self._publish(wire)

    def _one(self, t_ns, p, q, v_B, w_B) -> None:
        try:
            wire = self.core.on_state(t_ns, p, q, v_B, w_B)
        except ValueError as exc:
            self.diag(t_ns, "reading", "warn", f"state sample ignored: {exc}", t_s=t_ns / 1e9)
            return
        self._declare(t_ns)
        if wire is not None:
            self._publish(wire)

    def _declare(self, t_ns: int) -> None:
        if not self.declared:           # the delays it applies, before its first reading (the controller checks them)
            declare_sensor(self.diag, self.core, t_ns)
            self.declared = True

    def _publish(self, wire) -> None:
        if not self.matched:            # the first reading: not into a reader the writer has not matched yet
            wait_matched(self, {self.pub_imu: 1, self.pub_vision: 1}, expected=self.need)   # the controller, the barrier's
            self.matched = True
        self.pub_imu.publish(cv.encode_imu(self.enc_imu, wire))
        self.pub_vision.publish(cv.encode_vision(self.enc_vision, wire))


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros haltere``."""
    return run_node("haltere", HaltereNode, args)

if __name__ == "__main__":
    sys.exit(main())
