"""controller: the hierarchical PD of thesis section 5.3, once per stroke.

``ros2 run flap_ros controller --ros-args -p use_sim_time:=true -p scenario:=kick_wx``

Subscribes to ``flap/haltere`` and ``flap/vision``; when both readings stamped ``n T`` are in
(:class:`flap_ros.core.lockstep.StrokePairer`), publishes
the command for stroke n on ``flap/wing_command`` stamped ``n T`` (``msg_docs/wing_command.md``), then the
law's command before the limits on ``flap/wing_command/unlimited`` (``msg_docs/wing_command_unlimited.md``). The
core is :class:`flap_ros.core.closed_loop.LoopController` around
:class:`flap_ros.core.controller.HierarchicalPD` (direct loop on z, roll, pitch, yaw; indirect loop on
x, y through desired pitch and roll; limits of section 5.3.3; gains from
``config/controller_gains.yaml`` or the scenario's ``controller.gains_file``). Diagnostics: a limit
becoming active or released (``saturation``), an unusable reading (``reading``), delays that differ
from the design (``config``): the delays are the ones the haltere declares on ``flap/diagnostics``
(its ``sensor`` status), not the scenario's.

Parameters
----------
scenario : str (``hover``)       controller overrides (enabled, gains file)
gains_file : str ('' = the scenario's, else the shipped one)   either law (``law:``, :mod:`flap_ros.core.laws`)
insect : str ('' = the scenario's, else shipped)
start : str ('' = the scenario's)   ``periodic``: hold the nominal pose the periodic hover is solved about
                                    (not the first reading's, :mod:`flap_ros.core.periodic_hover`); ``rest``
"""
from __future__ import annotations

import sys

from flap_ros.ros.node_common import run_node

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from flap_ros.core.closed_loop import LoopController  # noqa: E402
from flap_ros.core.lockstep import StrokePairer, ns_to_s  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.lockstep_roles import CommandDiagnostics, publish_command  # noqa: E402
from flap_ros.ros.node_common import (  # noqa: E402
    QOS, TOPICS, Diagnostics, barrier_subscribers, load_node_inputs, wait_matched,
)


class ControllerNode(Node):
    """The controller node (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__("controller", **kwargs)
        from flap_ros.core.controller import default_gains_path
        from flap_ros.core.laws import load_gains
        from flap_ros.core.periodic_hover import nominal_pose, resolve_start

        self.declare_parameter("scenario", "hover")
        self.declare_parameter("gains_file", "")
        self.declare_parameter("insect", "")
        self.declare_parameter("start", "")
        self.declare_parameter("start_barrier", [""])
        g = lambda n: self.get_parameter(n).value  # noqa: E731
        sc, insect = load_node_inputs(g("scenario"), g("insect"))
        gains = load_gains(g("gains_file") or sc.gains_path() or default_gains_path())
        pose = nominal_pose(insect) if resolve_start(sc, g("start")) == "periodic" else None
        self.core = LoopController(gains, insect, sc.controller.enabled, reference_pose=pose)
        self.T = self.core.period_s
        self.pub_cmd = self.create_publisher(JointState, TOPICS["wing_command"], QOS["wing_command"])
        self.pub_unlimited = self.create_publisher(JointState, TOPICS["wing_command_unlimited"],
                                                   QOS["wing_command_unlimited"])
        self.enc_cmd = cv.wing_command_template()      # both commands pre-serialised
        self.pairer = StrokePairer(self.T, ("haltere", "vision"))
        self.diag = Diagnostics(self, "controller", lambda t_ns: {"stroke": self.pairer.last_stroke,
                                                                  "t_s": repr(ns_to_s(t_ns))})
        self.said = CommandDiagnostics(self.diag, self.core)
        self.need = barrier_subscribers(self, g("start_barrier"))     # readers its first command waits for
        # raw: the readings' few fields are read from the CDR bytes (cv.wire_from_cdr), no message objects
        self.create_subscription(Imu, TOPICS["haltere"], self.on_imu, QOS["haltere"], raw=True)
        self.create_subscription(Odometry, TOPICS["vision"], self.on_vision, QOS["vision"], raw=True)
        self.create_subscription(DiagnosticArray, TOPICS["diagnostics"], self.on_diagnostics, QOS["diagnostics"])

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The haltere's ``sensor`` declaration: the delays its readings carry (checked against the gains)."""
        for st in cv.diagnostic_from_msg(msg):
            if st["name"] == "flap_ros/haltere/sensor":
                self.core.declare_sensor(st["values"])
                self.said.notes(st["t_ns"])

    def on_imu(self, data: bytes) -> None:
        self._offer("haltere", data)

    def on_vision(self, data: bytes) -> None:
        self._offer("vision", data)

    def _offer(self, channel: str, data: bytes) -> None:
        paired = self.pairer.offer(channel, cv.cdr_stamp_ns(data), data)
        if paired is not None:
            n, t_ns, got = paired
            self.step(n, t_ns, got["haltere"], got["vision"])

    def step(self, n: int, t_ns: int, imu: bytes, vision: bytes) -> None:
        """Stroke ``n``'s command from the CDR bytes of its haltere and vision readings."""
        first = self.core.reference_t_ns is None
        out = self.core.on_reading(n, cv.wire_from_cdr(imu, vision))
        if first:                       # the first command: not into a reader the writer has not matched yet
            wait_matched(self, {self.pub_cmd: 1, self.pub_unlimited: 0}, expected=self.need)   # the physics, the barrier's
        publish_command(self.pub_cmd, self.pub_unlimited, self.enc_cmd, t_ns, out)
        if first and t_ns != 0:
            self.diag(t_ns, "config", "warn", f"reference attitude and position taken from the reading at "
                      f"{t_ns / 1e9:.6g} s, not t = 0 (the controller started late)")
        self.said.after(t_ns, out)


def main(args=None) -> int:
    """Entry point of ``ros2 run flap_ros controller``."""
    return run_node("controller", ControllerNode, args)

if __name__ == "__main__":
    sys.exit(main())
