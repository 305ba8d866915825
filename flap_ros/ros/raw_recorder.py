"""Record topics of an rclpy node into a :class:`~flap_ros.ros.bag_writer.BagWriter`.

Raw subscriptions (``raw=True``) hand the CDR bytes straight to the writer: no deserialisation in
the recorder, which keeps up with the physics' publishing rate this way. The subscription QoS is
adapted to the publishers present when the topic is added, as rosbag2 does (RELIABLE only if
every publisher is reliable, TRANSIENT_LOCAL only if every publisher is), with a deep queue; their
offered profiles go into the bag.

``log_time`` (MCAP) / ``recv_timestamp`` (rosbag2) is the receive time, from one of:

* ``"node"`` (default): the node's clock, i.e. simulated time under ``use_sim_time`` (what
  ``ros2 bag record --use-sim-time`` writes; 0 until the first /clock message);
* ``"system"``: wall-clock time at the callback;
* ``"received"``: the middleware's reception timestamp (wall clock, set before the executor).

``publish_time`` is the publisher's source timestamp (DDS, wall clock).
"""
from __future__ import annotations

import time
from typing import Callable, Mapping

from rclpy.node import Node

from flap_ros.ros.bag_writer import BagWriter
from flap_ros.ros.msg_definitions import normalize_type_name
from flap_ros.ros.qos import adapt_request_to_offers, qos_to_rosbag2

_LOG_CLOCKS = ("node", "system", "received")


def message_class(type_name: str):
    """The generated class for ``pkg/msg/Type`` (``importlib.import_module("pkg.msg").Type``)."""
    import importlib

    pkg, ns, name = normalize_type_name(type_name).split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    except (ImportError, AttributeError) as exc:
        raise LookupError(f"message type {type_name} is not installed ({exc})") from None


class RawTopicRecorder:
    """Raw subscriptions of ``node`` that write every message into ``writer``.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the subscriptions (its executor runs the callbacks).
    writer : BagWriter
        An open writer. The recorder never closes it.
    log_clock : {"node", "system", "received"}
        Source of the message log time (see the module docstring).
    depth : int
        Subscription queue depth (KEEP_LAST).
    on_message : callable, optional
        ``on_message(topic)`` after each write (counting, progress).
    message_info : bool
        Ask rclpy for the message info (``source_timestamp`` -> publish time, ``received_timestamp``
        for ``log_clock="received"``). ``rclpy.experimental.EventsExecutor`` does not pass it: use
        False there (the publish time is then the log time).
    """

    def __init__(self, node: Node, writer: BagWriter, log_clock: str = "node", depth: int = 1000,
                 on_message: Callable[[str], None] | None = None, message_info: bool = True):
        if log_clock not in _LOG_CLOCKS:
            raise ValueError(f"log_clock must be one of {_LOG_CLOCKS}, got {log_clock!r}")
        if log_clock == "received" and not message_info:
            raise ValueError("log_clock='received' needs message_info=True")
        self.message_info = bool(message_info)
        self.node = node
        self.writer = writer
        self.log_clock = log_clock
        self.depth = int(depth)
        self._on_message = on_message
        self._subs: dict[str, object] = {}
        self.received: dict[str, int] = {}

    def add(self, topic: str, type_name: str | None = None, qos=None, offered_fallback=None) -> None:
        """Record ``topic``.

        Parameters
        ----------
        topic : str
            Topic name (resolved against the node's namespace; the bag stores the full name).
        type_name : str, optional
            ``pkg/msg/Type``; taken from the graph when omitted (the topic must then be known).
        qos : rclpy.qos.QoSProfile, optional
            Subscription QoS; adapted to the current publishers when omitted.
        offered_fallback : rclpy.qos.QoSProfile, optional
            Written to the bag as the offered profile when no publisher is present yet (a recorder
            that starts before the publishers and knows their contract).
        """
        full = self.node.resolve_topic_name(topic)
        if full in self._subs:
            return
        infos = self.node.get_publishers_info_by_topic(full)
        if type_name is None:
            types = sorted({i.topic_type for i in infos})
            if len(types) != 1:
                raise LookupError(f"cannot infer the type of {full}: publishers offer {types or 'nothing'}")
            type_name = types[0]
        type_name = normalize_type_name(type_name)
        offers = [i.qos_profile for i in infos if normalize_type_name(i.topic_type) == type_name]
        thash = next((str(i.topic_type_hash) for i in infos
                      if str(i.topic_type_hash).startswith("RIHS01_")), None)
        offered = offers if offers or offered_fallback is None else [offered_fallback]
        self.writer.add_topic(full, type_name, [qos_to_rosbag2(q) for q in offered],
                              type_description_hash=thash)
        request = qos if qos is not None else adapt_request_to_offers(offers, depth=self.depth)
        self.received[full] = 0
        self._subs[full] = self.node.create_subscription(
            message_class(type_name), full, self._callback(full), request, raw=True)

    def add_many(self, topics: Mapping[str, str | None]) -> None:
        """``add`` every ``{topic: type or None}``."""
        for topic, type_name in topics.items():
            self.add(topic, type_name)

    def _callback(self, topic: str):
        writer, received = self.writer, self.received
        # the node clock's rcl handle: Clock.now() without building an rclpy Time per message (same value)
        clock_now = self.node.get_clock().handle.get_now
        mode = self.log_clock
        notify = self._on_message

        def on_raw(data: bytes, info: dict) -> None:
            if mode == "node":
                log_ns = clock_now().nanoseconds
            elif mode == "system":
                log_ns = time.time_ns()
            else:
                log_ns = int(info.get("received_timestamp") or time.time_ns())
            pub_ns = int(info.get("source_timestamp") or log_ns)
            writer.write(topic, data, log_time_ns=log_ns, publish_time_ns=pub_ns)
            received[topic] += 1
            if notify is not None:
                notify(topic)

        def on_raw_only(data: bytes) -> None:
            log_ns = clock_now().nanoseconds if mode == "node" else time.time_ns()
            writer.write(topic, data, log_time_ns=log_ns, publish_time_ns=log_ns)
            received[topic] += 1
            if notify is not None:
                notify(topic)

        return on_raw if self.message_info else on_raw_only

    def drain(self) -> dict[str, int]:
        """Take and record what each reader still holds, without the executor; returns ``{topic: messages}``
        taken this way (topics with none left out).

        The EventsExecutor now and then never calls a subscription's callback for messages its reader has
        acknowledged (they stay in the reader; a slow recorder lost every ``/flap/wing_command`` of a run that
        way): called before the bag closes, this records them. A subscription whose handle is gone (the
        context shut down by a signal) is skipped."""
        from rclpy.exceptions import InvalidHandle
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        from flap_ros.ros.conversions import cdr_stamp_ns

        taken: dict[str, int] = {}
        now = self.node.get_clock().handle.get_now
        for full, sub in self._subs.items():
            stamped = "header" in sub.msg_type.get_fields_and_field_types()
            n = 0
            try:
                with sub.handle:
                    while True:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                        if got is None:
                            break
                        data, info = got
                        # logged at its own stamp (sim time when it was published), not at the close
                        log_ns = cdr_stamp_ns(data) if stamped else now().nanoseconds
                        self.writer.write(full, data, log_time_ns=log_ns,
                                          publish_time_ns=int(info.get("source_timestamp") or log_ns))
                        self.received[full] += 1
                        n += 1
            except (InvalidHandle, _rclpy.RCLError):  # the subscription or the context is gone (a signal): nothing to take
                pass
            if n:
                taken[full] = n
        return taken

    def destroy(self) -> None:
        """Destroy the subscriptions (the writer stays open)."""
        for sub in self._subs.values():
            self.node.destroy_subscription(sub)
        self._subs.clear()
