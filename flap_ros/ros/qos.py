"""QoS profiles <-> the rosbag2 (metadata version 9) representation, and the recorder's QoS choice.

rosbag2 stores, per topic, the QoS profiles *offered* by the publishers it recorded (as rmw reports
them: Fast DDS does not propagate history/depth, so those come back as ``unknown``/0). Version 9
writes the policies as lower-case strings (``keep_last``, ``reliable``, ``volatile``,
``automatic``...) and durations as ``{sec, nsec}``; an infinite duration is
``{sec: 9223372036, nsec: 854775807}`` (RMW_DURATION_INFINITE). In ``metadata.yaml`` the profiles
are a YAML list of dicts; in the MCAP channel metadata ``offered_qos_profiles`` they are the same
list dumped to a YAML string.
"""
from __future__ import annotations

from typing import Mapping, Sequence

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

#: RMW_DURATION_INFINITE in nanoseconds (rmw_time_t {9223372036, 854775807})
INFINITE_NS = 9223372036854775807

_ENUMS = {
    "history": HistoryPolicy,
    "reliability": ReliabilityPolicy,
    "durability": DurabilityPolicy,
    "liveliness": LivelinessPolicy,
}

#: /clock as rclpy's time source subscribes to it (best effort, depth 1, as rclcpp::ClockQoS)
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)


def _policy_name(enum_cls, value) -> str:
    try:
        return enum_cls(int(value)).name.lower()
    except ValueError:
        return "unknown"


def _policy_value(enum_cls, value):
    if isinstance(value, int):
        return enum_cls(value)
    try:
        return enum_cls[str(value).upper()]
    except KeyError:
        raise ValueError(f"unknown {enum_cls.__name__} {value!r}; expected one of "
                         f"{[m.name.lower() for m in enum_cls]}") from None


def _duration_dict(d) -> dict:
    ns = d.nanoseconds if hasattr(d, "nanoseconds") else int(d)
    if ns >= INFINITE_NS:
        ns = INFINITE_NS
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _duration_from_dict(d: Mapping) -> Duration:
    ns = int(d["sec"]) * 1_000_000_000 + int(d["nsec"])
    return Duration(nanoseconds=min(ns, INFINITE_NS))


def qos_to_rosbag2(profile: QoSProfile | Mapping) -> dict:
    """One QoS profile as the rosbag2 version-9 dict (key order as rosbag2 writes it).

    Parameters
    ----------
    profile : rclpy.qos.QoSProfile or mapping
        A profile (e.g. ``TopicEndpointInfo.qos_profile``), or an already converted dict (checked
        and normalised).
    """
    if isinstance(profile, Mapping):
        return _normalise_dict(profile)
    return {
        "history": _policy_name(HistoryPolicy, profile.history),
        "depth": int(profile.depth),
        "reliability": _policy_name(ReliabilityPolicy, profile.reliability),
        "durability": _policy_name(DurabilityPolicy, profile.durability),
        "deadline": _duration_dict(profile.deadline),
        "lifespan": _duration_dict(profile.lifespan),
        "liveliness": _policy_name(LivelinessPolicy, profile.liveliness),
        "liveliness_lease_duration": _duration_dict(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def _normalise_dict(d: Mapping) -> dict:
    """Check a rosbag2 QoS dict and return it in version-9 form (policies as names)."""
    missing = [k for k in ("history", "depth", "reliability", "durability", "deadline", "lifespan",
                           "liveliness", "liveliness_lease_duration") if k not in d]
    if missing:
        raise ValueError(f"QoS dict lacks {missing}: {dict(d)}")
    out = {}
    for key in ("history", "depth", "reliability", "durability", "deadline", "lifespan",
                "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions"):
        value = d.get(key, False)
        if key in _ENUMS:
            value = _policy_value(_ENUMS[key], value).name.lower()
        elif key == "depth":
            value = int(value)
        elif key == "avoid_ros_namespace_conventions":
            value = bool(value)
        else:
            value = {"sec": int(value["sec"]), "nsec": int(value["nsec"])}
        out[key] = value
    return out


def rosbag2_to_qos(d: Mapping) -> QoSProfile:
    """Inverse of :func:`qos_to_rosbag2` (accepts version-8 integers too).

    An ``unknown`` history (what rmw reports for remote publishers) becomes KEEP_LAST with the
    recorded depth, or depth 10 when that is 0, like rosbag2's ``default_history()`` on playback.
    """
    history = _policy_value(HistoryPolicy, d.get("history", "keep_last"))
    depth = int(d.get("depth", 0))
    if history == HistoryPolicy.UNKNOWN or history == HistoryPolicy.SYSTEM_DEFAULT:
        history, depth = HistoryPolicy.KEEP_LAST, (depth or 10)
    if history == HistoryPolicy.KEEP_LAST and depth <= 0:
        depth = 10
    kwargs = dict(history=history, depth=depth)
    for key in ("reliability", "durability", "liveliness"):
        value = _policy_value(_ENUMS[key], d.get(key, "system_default"))
        if value.name == "UNKNOWN":
            value = _ENUMS[key].SYSTEM_DEFAULT
        kwargs[key] = value
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if key in d:
            dur = _duration_from_dict(d[key])
            kwargs[key] = Duration() if dur.nanoseconds >= INFINITE_NS else dur
    kwargs["avoid_ros_namespace_conventions"] = bool(d.get("avoid_ros_namespace_conventions", False))
    return QoSProfile(**kwargs)


def adapt_request_to_offers(offers: Sequence[QoSProfile | Mapping], depth: int = 1000) -> QoSProfile:
    """The subscription QoS a recorder should request to connect to every publisher.

    rosbag2's rule: RELIABLE only if every publisher offers RELIABLE (else BEST_EFFORT, which
    matches both); TRANSIENT_LOCAL only if every publisher offers it (else VOLATILE). History is
    KEEP_LAST with a deep queue, so that a slow Python callback does not drop messages.
    With no publisher known yet, RELIABLE + VOLATILE (rosbag2's default request).
    """
    profiles = [rosbag2_to_qos(o) if isinstance(o, Mapping) else o for o in offers]
    reliability = ReliabilityPolicy.RELIABLE
    durability = DurabilityPolicy.VOLATILE
    if profiles:
        if not all(p.reliability == ReliabilityPolicy.RELIABLE for p in profiles):
            reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in profiles):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)
