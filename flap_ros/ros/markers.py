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
        if a is None:
            m.action = Marker.DELETE
        else:
            m.points = _points([a.start_W, a.start_W + a.vector_W])
            m.scale.x, m.scale.y, m.scale.z = 0.06 * L, 0.12 * L, 0.2 * L   # shaft, head diameters, head length
        out.append(m)
    return MarkerArray(markers=out)
