"""The physics node's outputs: what a stroke of :class:`flap_ros.core.physics_stepper.PhysicsStepper` produced,
published as the topic contract says (``msg_docs/``): the state samples first (the haltere, the next link of
the lockstep, starts on them), then ``/clock``, then the wing joints and aerodynamic wrench, the stroke power and
what was applied. The per-sample messages, ``/clock`` and the stroke power are pre-serialised
(:class:`flap_ros.ros.conversions.CdrTemplate`): this is the node's hot path. Each wing's wrench is computed here,
for publishing (:func:`flap_ros.core.physics_stepper.stroke_wing_wrenches_B`, after the states went out); the
flight node's stroke is built by its sender thread (``sending``).
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from flap_ros.core.closed_loop import sample_stamps_ns
from flap_ros.core.dynamics import N_STATE, SL
from flap_ros.core.physics_stepper import stroke_wing_wrenches_B, wing_wrenches_B
from flap_ros.core.lockstep import s_to_ns, stroke_stamp_ns
from flap_ros.ros import conversions as cv
from flap_ros.ros.deferred import send
from flap_ros.ros.node_common import QOS, TOPICS

__all__ = ["PhysicsOutputs"]


class PhysicsOutputs:
    """The publishers of the physics node (module docstring); ``node`` creates them, ``period_s`` is T,
    ``morphology`` the insect's (:class:`flap_ros.core.dynamics.MassProperties`: each wing's wrench in the body frame,
    :func:`flap_ros.core.physics_stepper.stroke_wing_wrenches_B`). With ``sending`` (a
    :class:`flap_ros.ros.deferred.DeferredPublishing`) a stroke's messages are queued there, built (encoded, the wing
    wrenches computed) when the sender takes them, instead of sent (the flight node's)."""

    def __init__(self, node, period_s: float, morphology, sending=None):
        self.T = float(period_s)
        self.morphology = morphology
        self.sending = sending
        self.pub = {k: node.create_publisher(cls, TOPICS[k], QOS[k]) for k, cls in (
            ("clock", Clock), ("state", type(cv.new_state_msg())), ("wing_joints", JointState),
            ("aero_wrench", WrenchStamped), ("aero_wrench_left", WrenchStamped), ("aero_wrench_right", WrenchStamped),
            ("stroke_power", Vector3Stamped),
            ("applied_velocity_kick", TwistStamped), ("applied_wind", Vector3Stamped),
            ("applied_wrench", WrenchStamped))}
        self.enc_clock = cv.clock_template()
        self.enc_power = cv.stroke_power_template()
        self.enc_state = cv.state_template()
        self.enc_joints = cv.wing_joints_template()
        self.enc_wrench = cv.wrench_template()
        #: messages published per contract topic (the ``published`` value of the final ``run`` diagnostic)
        self.count = {k: 0 for k in self.pub}
        self._names = {k: node.resolve_topic_name(TOPICS[k]) for k in self.pub}
        # the compiled encoder and wing wrenches loaded now (numba's cache), not at the run's first stroke
        self.enc_state.encode_many([0], np.zeros((1, self.enc_state.n)))
        z = np.zeros((1, 2, 3))
        wing_wrenches_B(morphology, np.zeros((1, N_STATE)), z, z)

    def published(self) -> dict:
        """``{full topic name: messages published}`` (``/clock`` is best effort and left out)."""
        return {self._names[k]: n for k, n in self.count.items() if k != "clock"}

    def reliable(self) -> list:
        """The publishers whose messages must be acknowledged before the process exits (all but /clock)."""
        return [p for k, p in self.pub.items() if k != "clock"]

    def _emit(self, items: list) -> None:
        """Send ``[(publisher, message or bytes)]`` now, or queue them on ``sending``."""
        if self.sending is None:
            send(items)
        else:
            self.sending.put_many(items)

    def _item(self, key: str, msg) -> tuple:
        self.count[key] += 1
        return self.pub[key], msg

    def clock(self, t_ns: int) -> None:
        self._emit([self._clock(t_ns)])

    def _clock(self, t_ns: int) -> tuple:
        return self._item("clock", self.enc_clock.encode(t_ns, ()))

    def start(self, x0, tau0, aero0, wing0=None) -> None:
        """t = 0: /clock 0, the initial sample (so a lone physics node is seen to publish), no wind or wrench."""
        self._emit([self._clock(0)]
                   + self._samples(-1, [0.0], np.asarray(x0)[None, :], np.asarray(tau0)[None, :],
                                   np.asarray(aero0)[None, :], stamps=[0],
                                   wing=None if wing0 is None else np.asarray(wing0)[None, :])
                   + [self._item("applied_wind", cv.fill_vector3(Vector3Stamped(), 0, cv.WORLD, np.zeros(3))),
                      self._item("applied_wrench", cv.fill_wrench(WrenchStamped(), 0, np.zeros(6)))])

    def samples(self, stroke: int, t_s, x, tau, aero, stamps=None, wing=None) -> None:
        """States, then wing joints and aerodynamic wrench of the samples; with ``wing`` (N, 2, 6) also each wing's
        wrench (``flap/aero_wrench/left``, ``/right``)."""
        self._emit(self._samples(stroke, t_s, x, tau, aero, stamps, wing))

    def _samples(self, stroke: int, t_s, x, tau, aero, stamps=None, wing=None) -> list:
        st = self._stamps(stroke, t_s, stamps)
        x = np.asarray(x, float)
        return self._states(st, x) + self._aux(st, x, tau, aero, wing)

    def _stamps(self, stroke: int, t_s, stamps=None) -> np.ndarray:
        st = sample_stamps_ns(t_s, stroke, self.T) if stamps is None else stamps
        return np.array([int(v) for v in st], dtype=np.int64)

    def _states(self, st, x) -> list:
        return self._burst("state", self.enc_state.encode_many(st, x[:, SL.body]))

    def _aux(self, st, x, tau, aero, wing) -> list:
        ew = self.enc_wrench.encode_many
        joints = self.enc_joints.encode_many(st, np.concatenate([x[:, SL.joints], np.asarray(tau, float)], axis=1))
        items = self._burst(("wing_joints", "aero_wrench"), joints, ew(st, np.asarray(aero, float)))
        if wing is not None:
            w = np.asarray(wing, float)
            items += self._burst(("aero_wrench_left", "aero_wrench_right"), ew(st, w[:, 0]), ew(st, w[:, 1]))
        return items

    def _burst(self, keys, *columns) -> list:
        """Pre-serialised samples as they always went out: ``columns[j][i]`` on ``keys[j]``, sample by sample (i), the
        topics of a sample one after the other."""
        keys = (keys,) if isinstance(keys, str) else tuple(keys)
        pubs = [self.pub[k] for k in keys]
        for k, c in zip(keys, columns):
            self.count[k] += len(c)
        return [(p, b) for row in zip(*columns) for p, b in zip(pubs, row)]

    def stroke(self, n: int, res) -> None:
        """Everything of stroke ``n`` (a :class:`~flap_ros.core.physics_stepper.StrokeResult`), in the order of
        the module docstring: sent (the states and ``/clock`` before the rest is built), or queued to be built and
        sent by ``sending``'s thread."""
        if self.sending is None:
            for items in self._stroke_parts(n, res):
                send(items)
        else:
            self.sending.put_call(self.stroke_items, n, res)

    def stroke_items(self, n: int, res) -> list:
        """:meth:`stroke`'s messages ``[(publisher, message or bytes)]``, in their order."""
        return [item for part in self._stroke_parts(n, res) for item in part]

    def _stroke_parts(self, n: int, res):
        st = self._stamps(n, res.t_s)
        yield self._states(st, res.x) + [self._clock(stroke_stamp_ns(n + 1, self.T))]
        items = self._aux(st, res.x, res.tau_N_m, res.aero_wrench_B, stroke_wing_wrenches_B(self.morphology, res))
        items.append(self._item("stroke_power", cv.encode_stroke_power(
            self.enc_power, stroke_stamp_ns(n, self.T), res.power_aero_mean_W, res.power_positive_mean_W)))
        for k in res.kicks:
            items.append(self._item("applied_velocity_kick", cv.fill_twist(
                TwistStamped(), s_to_ns(k.t_s), cv.BODY, k.delta_v_B_m_s, k.delta_w_B_rad_s)))
        for t, v in res.wind_changes:
            items.append(self._item("applied_wind", cv.fill_vector3(Vector3Stamped(), s_to_ns(t), cv.WORLD, v)))
        for t, w in res.wrench_changes:
            items.append(self._item("applied_wrench", cv.fill_wrench(WrenchStamped(), s_to_ns(t), w)))
        yield items
