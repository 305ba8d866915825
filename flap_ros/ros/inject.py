"""Publish one perturbation on ``/flap/inject/*`` and wait for the gust injector's verdict.

What ``flap-ros inject`` does from another terminal while a run is going: the request is stamped with the
run's current sim time (the latest ``/clock``; ``at_s`` to choose), published reliably once the injector's
subscription is matched (the injector's among every reader on the graph, so that its acknowledgement is the
injector's too), and the verdict is the injector's ``perturbation`` status on ``/flap/diagnostics``
for that topic and stamp: accepted (and from when it applies) or rejected with the reason
(``msg_docs/diagnostics.md``). No injector listening within the timeout is an error too.
The localhost-only DDS profile is applied before rclpy is initialised.
"""
from __future__ import annotations

import time

from flap_ros.core.topics import TOPICS

__all__ = ["KINDS", "InjectError", "inject"]

#: the nodes that judge requests: the gust injector, or the flight node that plays it (:mod:`flap_ros.nodes.flight`)
INJECTOR_NODES = ("gust_injector", "flight")

#: request kind -> contract topic key
KINDS = {"wind": "inject_wind", "kick": "inject_velocity_kick", "wrench": "inject_wrench"}


class InjectError(RuntimeError):
    """No run listening, or no verdict within the timeout."""


def inject(kind: str, *, values: dict, frame: str, at_s: float | None = None, namespace: str = "",
           timeout_s: float = 10.0) -> dict:
    """Publish one request and return the verdict ``{"accepted", "message", "values", "topic", "stamp_s"}``.

    ``values``: ``velocity_W_m_s`` (wind), ``delta_v_m_s`` and ``delta_w_rad_s`` (kick), ``force_B_N`` and
    ``torque_B_N_m`` (wrench), each 3 numbers. Raises :class:`InjectError` when nobody subscribes to the
    request topic within ``timeout_s`` (wall seconds), or no verdict within ``timeout_s`` of the publication.
    """
    from flap_ros.ros.dds_env import apply_dds_environment

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
    apply_dds_environment()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from flap_ros.core.lockstep import ns_to_s, s_to_ns
    from flap_ros.ros import conversions as cv
    from flap_ros.ros.node_common import CLOCK_QOS, QOS

    key = KINDS[kind]
    ns = namespace.rstrip("/")
    topic = f"{ns}/{TOPICS[key]}" if ns else f"/{TOPICS[key]}"
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("flap_ros_inject", namespace=ns or None)
    try:
        clock_ns, verdicts = [None], []
        node.create_subscription(Clock, "/clock", lambda m: clock_ns.__setitem__(0, cv.time_ns(m.clock)), CLOCK_QOS)
        node.create_subscription(DiagnosticArray, TOPICS["diagnostics"],
                                 lambda m: verdicts.extend(cv.diagnostic_from_msg(m)), QOS["diagnostics"])
        cls = {"wind": Vector3Stamped, "kick": TwistStamped, "wrench": WrenchStamped}[kind]
        pub = node.create_publisher(cls, TOPICS[key], QOS[key])
        end = time.monotonic() + timeout_s

        def injector_matched() -> bool:
            # the gust injector's reader among the subscriptions on the graph, and every one of them matched by this
            # writer: a reliable writer then counts the injector among the readers that acknowledge the request
            # (another reader, e.g. the recorder's, matched first while the injector's is not yet: the request
            # would be acknowledged by the recorder alone and never reach the injector)
            infos = node.get_subscriptions_info_by_topic(topic)
            return (any(i.node_name in INJECTOR_NODES for i in infos)
                    and pub.get_subscription_count() >= max(1, len(infos)))

        while not injector_matched() or (at_s is None and clock_ns[0] is None):
            if time.monotonic() > end:
                raise InjectError(f"no run is listening on {topic} (no gust injector subscribed within "
                                  f"{timeout_s:g} s: is a run going, on this ROS_DOMAIN_ID and namespace?)")
            rclpy.spin_once(node, timeout_sec=0.05)
        settle = time.monotonic() + 1.0   # the injector must match this writer too: a volatile sample sent before is lost
        while time.monotonic() < settle:
            rclpy.spin_once(node, timeout_sec=0.05)
        t_ns = s_to_ns(at_s) if at_s is not None else clock_ns[0]
        if kind == "wind":
            msg = cv.fill_vector3(cls(), t_ns, frame, values["velocity_W_m_s"])
        elif kind == "kick":
            msg = cv.fill_twist(cls(), t_ns, frame, values["delta_v_m_s"], values["delta_w_rad_s"])
        else:
            msg = cv.fill_wrench(cls(), t_ns, list(values["force_B_N"]) + list(values["torque_B_N_m"]), frame)
        pub.publish(msg)
        from rclpy.duration import Duration

        # the verdict gets a timeout of its own, from the publication (finding the run may have used most of the first)
        end = time.monotonic() + timeout_s
        if not pub.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9))):
            raise InjectError(f"published on {topic}, but the gust injector did not acknowledge it within "
                              f"{timeout_s:g} s")
        stamp = repr(ns_to_s(t_ns))
        while time.monotonic() < end:
            for v in verdicts:
                if (v["name"] == "flap_ros/gust_injector/perturbation" and v["values"].get("topic") == TOPICS[key]
                        and v["values"].get("stamp_s") == stamp):
                    return {"accepted": v["level"] == 0, "message": v["message"], "values": v["values"],
                            "topic": topic, "stamp_s": ns_to_s(t_ns)}
            rclpy.spin_once(node, timeout_sec=0.05)
        seen = [v["values"] for v in verdicts if v["name"] == "flap_ros/gust_injector/perturbation"]
        last = (f" (its last verdict: {seen[-1].get('requests')} requests in all, the latest stamped "
                f"{seen[-1].get('stamp_s')} s)") if seen else " (no verdict from it at all)"
        raise InjectError(f"published on {topic} and acknowledged, but no verdict from the gust injector within "
                          f"{timeout_s:g} s{last}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
