"""A :class:`flap_ros.core.bee_view.BeeScene` as ``visualization_msgs/MarkerArray`` (``msg_docs/markers.md``).

One array per drawn sample, frame ``world``, stamp = the sample time. Namespaces and ids are fixed, so each
array replaces the previous one in RViz / Foxglove:

| ns | id | type | what |
|---|---|---|---|
| ``body`` | 0 | SPHERE | inertia ellipsoid at the CoM pose (scale = its diameters) |
| ``wing`` | 0 / 1 | TRIANGLE_LIST | left / right wing in world coordinates (pose identity) |
| ``stroke_plane`` | 0 | TRIANGLE_LIST | the stroke-plane disc (translucent) |
| ``trail`` | 0 | LINE_STRIP | CoM trail |
| ``aero_force`` | 0 | ARROW | total aerodynamic force (weight = one wing length) |
| ``perturbation`` | 0..4 | ARROW | kick_linear, kick_angular, wind, wrench_force, wrench_torque while acting, else DELETE |

Every array has the same layout (marker count, point counts; a DELETE arrow keeps two points at the CoM), so
:class:`MarkerEncoder` can write it as CDR bytes without building message objects.
"""
from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from flap_ros.ros import conversions as cv

__all__ = ["marker_array", "PERTURBATION_IDS"]

#: perturbation arrow kind -> marker id in ns ``perturbation``
PERTURBATION_IDS = {"kick_linear": 0, "kick_angular": 1, "wind": 2, "wrench_force": 3, "wrench_torque": 4}

_COLORS = {"body": (0.95, 0.75, 0.1, 1.0), "wing": (0.6, 0.8, 1.0, 0.7), "stroke_plane": (0.7, 0.7, 0.7, 0.15),
           "trail": (0.9, 0.3, 0.2, 1.0), "aero_force": (0.1, 0.8, 0.2, 1.0), "kick_linear": (1.0, 0.0, 0.0, 1.0),
           "kick_angular": (1.0, 0.0, 1.0, 1.0), "wind": (0.0, 0.6, 1.0, 1.0), "wrench_force": (1.0, 0.5, 0.0, 1.0),
           "wrench_torque": (0.6, 0.3, 0.0, 1.0)}


def _points(a) -> list:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in np.asarray(a, float).reshape(-1, 3).tolist()]


def _marker(t_ns: int, ns: str, mid: int, mtype: int, color) -> Marker:
    m = Marker()
    cv.set_time(m.header.stamp, t_ns)
    m.header.frame_id = cv.WORLD
    m.ns, m.id, m.type, m.action = ns, int(mid), int(mtype), Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=color[3])
    m.frame_locked = False
    return m


def marker_array(sc, t_ns: int | None = None) -> MarkerArray:
    """The markers of scene ``sc`` (module docstring); stamp ``t_ns`` (default ``sc.t_s``)."""
    t_ns = int(round(sc.t_s * 1e9)) if t_ns is None else int(t_ns)
    L = float(2.0 * sc.body_semi_axes_m[0])
    out = []
    b = _marker(t_ns, "body", 0, Marker.SPHERE, _COLORS["body"])
    b.pose.position.x, b.pose.position.y, b.pose.position.z = (float(v) for v in sc.p_WB_W)
    w, x, y, z = (float(v) for v in sc.q_WB)
    b.pose.orientation.w, b.pose.orientation.x, b.pose.orientation.y, b.pose.orientation.z = w, x, y, z
    b.scale.x, b.scale.y, b.scale.z = (float(2.0 * v) for v in sc.body_semi_axes_m)
    out.append(b)
    for k, side in enumerate(("left", "right")):
        m = _marker(t_ns, "wing", k, Marker.TRIANGLE_LIST, _COLORS["wing"])
        m.points = _points(sc.wings[side])
        out.append(m)
    m = _marker(t_ns, "stroke_plane", 0, Marker.TRIANGLE_LIST, _COLORS["stroke_plane"])
    m.points = _points(sc.stroke_plane)
    out.append(m)
    m = _marker(t_ns, "trail", 0, Marker.LINE_STRIP, _COLORS["trail"])
    m.scale.x = 0.05 * L
    m.points = _points(sc.trail_W)
    out.append(m)
    kinds = {a.kind: a for a in sc.arrows}
    for ns, mid, kind in [("aero_force", 0, "aero_force")] + [("perturbation", i, k) for k, i in PERTURBATION_IDS.items()]:
        m = _marker(t_ns, ns, mid, Marker.ARROW, _COLORS[kind])
        a = kinds.get(kind)
        if a is None:                 # DELETE, with two points at the CoM (a fixed layout: MarkerEncoder)
            m.action = Marker.DELETE
            m.points = _points([sc.p_WB_W, sc.p_WB_W])
        else:
            m.points = _points([a.start_W, a.start_W + a.vector_W])
        m.scale.x, m.scale.y, m.scale.z = 0.06 * L, 0.12 * L, 0.2 * L       # shaft, head diameters, head length
        out.append(m)
    return MarkerArray(markers=out)


class MarkerEncoder:
    """:func:`marker_array` straight to CDR bytes, for a fixed layout (the node's hot path).

    The layout is fixed when the wing and stroke-plane triangle counts and the trail length are (a
    :class:`~flap_ros.core.bee_view.SceneFeed` trail always has ``trail_length`` points), and when every arrow
    marker always carries two points (a DELETE one: zero length, ignored by viewers). The array is serialized
    once with a distinct sentinel in each double, stamp and action slot; :meth:`encode` writes a scene's values
    into a copy at the sentinels' offsets (as :class:`flap_ros.ros.conversions.CdrTemplate`). The bytes equal
    ``serialize_message(marker_array(sc))`` decoded (``tests/ros/test_visualizer.py`` checks it) and go to
    ``Publisher.publish`` as a serialized message.
    """

    def __init__(self, n_wing_corners: int, n_disc_corners: int, trail_length: int):
        import struct

        from rclpy.serialization import serialize_message

        from flap_ros.core.bee_view import Arrow, BeeScene

        self.n_wing, self.n_disc, self.n_trail = int(n_wing_corners), int(n_disc_corners), int(trail_length)
        self.n_markers = 6 + len(PERTURBATION_IDS)
        z = np.zeros(3)
        dummy = BeeScene(0.0, z, np.array([1.0, 0, 0, 0]), np.ones(3),
                         {s: np.zeros((self.n_wing // 3, 3, 3)) for s in ("left", "right")},
                         np.zeros((self.n_disc // 3, 3, 3)), np.zeros((self.n_trail, 3)),
                         [Arrow(k, z, np.ones(3)) for k in ["aero_force"] + list(PERTURBATION_IDS)])
        msg = marker_array(dummy, 0)
        n_d = self._n_doubles()
        sentinels = [float((i + 1) * 2.0 ** 900) for i in range(n_d)]
        self._fill_doubles(msg, sentinels)
        for k, m in enumerate(msg.markers):
            m.header.stamp.sec, m.header.stamp.nanosec = 0x1234000 + k, 0x0ABCDEF0
        for k, m in enumerate(msg.markers[5:]):
            m.action = 0x5A5A00 + k
        data = bytes(serialize_message(msg))

        def find(pat: bytes) -> int:
            i = data.find(pat)
            if i < 0 or data.find(pat, i + 1) >= 0:
                raise ValueError("a marker slot was not found exactly once in the serialized template")
            return i

        self.template = data
        offs = [find(struct.pack("<d", v)) for v in sentinels]
        runs = []
        for k, off in enumerate(offs):
            if runs and off == runs[-1][0] + 8 * runs[-1][2] and k == runs[-1][1] + runs[-1][2]:
                runs[-1][2] += 1
            else:
                runs.append([off, k, 1])
        self._runs = [tuple(r) for r in runs]
        self._stamps = [find(struct.pack("<iI", 0x1234000 + k, 0x0ABCDEF0)) for k in range(self.n_markers)]
        self._actions = [find(struct.pack("<i", 0x5A5A00 + k)) for k in range(self.n_markers - 5)]
        self._stamp = struct.Struct("<iI")
        self._i32 = struct.Struct("<i")

    def _n_doubles(self) -> int:
        return 11 + 3 * (2 * self.n_wing + self.n_disc + self.n_trail) + (1 + len(PERTURBATION_IDS)) * 9

    def _values(self, sc) -> tuple[np.ndarray, list]:
        """The doubles in slot order and the arrow actions (0 ADD, 2 DELETE) of scene ``sc``."""
        L = float(2.0 * sc.body_semi_axes_m[0])
        parts = [np.asarray(sc.p_WB_W, float), np.asarray(sc.q_WB, float), 2.0 * np.asarray(sc.body_semi_axes_m)]
        parts += [np.asarray(sc.wings["left"], float).ravel(), np.asarray(sc.wings["right"], float).ravel(),
                  np.asarray(sc.stroke_plane, float).ravel(), np.asarray(sc.trail_W, float).ravel(),
                  np.array([0.05 * L])]
        kinds = {a.kind: a for a in sc.arrows}
        actions = []
        p = np.asarray(sc.p_WB_W, float)
        for kind in ["aero_force"] + list(PERTURBATION_IDS):
            a = kinds.get(kind)
            start, end = (p, p) if a is None else (a.start_W, a.start_W + a.vector_W)
            parts += [np.asarray(start, float), np.asarray(end, float), np.array([0.06 * L, 0.12 * L, 0.2 * L])]
            actions.append(Marker.DELETE if a is None else Marker.ADD)
        v = np.concatenate(parts)
        if v.size != self._n_doubles():
            raise ValueError(f"scene does not fit the encoder's layout ({v.size} doubles, expected "
                             f"{self._n_doubles()}): wing, stroke-plane or trail sizes changed")
        return v, actions

    def _fill_doubles(self, msg, vals) -> None:
        """Write ``vals`` into ``msg`` in the encoder's slot order (pose, scale, points, arrows)."""
        it = iter(vals)
        nxt = lambda: float(next(it))  # noqa: E731
        b = msg.markers[0]
        b.pose.position.x, b.pose.position.y, b.pose.position.z = nxt(), nxt(), nxt()
        b.pose.orientation.w, b.pose.orientation.x, b.pose.orientation.y, b.pose.orientation.z = \
            nxt(), nxt(), nxt(), nxt()
        b.scale.x, b.scale.y, b.scale.z = nxt(), nxt(), nxt()
        for m in msg.markers[1:5]:
            for q in m.points:
                q.x, q.y, q.z = nxt(), nxt(), nxt()
        msg.markers[4].scale.x = nxt()                                       # the trail's width
        for m in msg.markers[5:]:
            for q in m.points:
                q.x, q.y, q.z = nxt(), nxt(), nxt()
            m.scale.x, m.scale.y, m.scale.z = nxt(), nxt(), nxt()

    def encode(self, sc, t_ns: int | None = None) -> bytes:
        """The serialized MarkerArray of scene ``sc`` (stamp ``t_ns``, default ``sc.t_s``)."""
        t_ns = int(round(sc.t_s * 1e9)) if t_ns is None else int(t_ns)
        v, actions = self._values(sc)
        buf = bytearray(self.template)
        raw = v.astype("<f8").tobytes()
        for off, first, cnt in self._runs:
            buf[off:off + 8 * cnt] = raw[8 * first:8 * (first + cnt)]
        st = self._stamp.pack(*divmod(t_ns, 1_000_000_000))
        for off in self._stamps:
            buf[off:off + 8] = st
        for off, a in zip(self._actions, actions):
            buf[off:off + 4] = self._i32.pack(a)
        return bytes(buf)
