"""Bag round trip through real DDS (loopback profile): one process publishes Odometry, Imu,
JointState, WrenchStamped and /clock; another records them with raw subscriptions into a
BagWriter and closes the bag on SIGINT. The bag is read back with flap_ros' reader and with the
independent rosbags library (rosbag2 directory Reader and AnyReader); counts, order and decoded
values must match what was published (values, not bytes: Fast CDR leaves padding unset).
"""
from __future__ import annotations

import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")

from flap_ros.bags.reader import open_bag  # noqa: E402
from flap_ros.ros.launcher import Launcher, NodeSpec  # noqa: E402
from flap_ros.ros.msg_definitions import type_hash  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
N = 200
RELIABLE_TOPICS = {
    "/test/odom": "nav_msgs/msg/Odometry",
    "/test/imu": "sensor_msgs/msg/Imu",
    "/test/joints": "sensor_msgs/msg/JointState",
    "/test/wrench": "geometry_msgs/msg/WrenchStamped",
}
TOPICS = {**RELIABLE_TOPICS, "/clock": "rosgraph_msgs/msg/Clock"}
JOINTS = ["phi_R", "theta_R", "eta_R", "phi_L", "theta_L", "eta_L"]


def make_messages(i: int) -> dict:
    """The messages of step ``i`` (shared by the publisher process and the checks)."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu, JointState

    sec, nsec = divmod(i * 1_000_000, 1_000_000_000)
    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = sec, nsec
    odom.header.frame_id, odom.child_frame_id = "world", "body"
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = 0.001 * i, 2.0, -float(i)
    a = 0.01 * i
    odom.pose.pose.orientation.y, odom.pose.pose.orientation.w = math.sin(a / 2), math.cos(a / 2)
    odom.pose.covariance[0], odom.pose.covariance[35] = float(i), -float(i)
    odom.twist.twist.linear.x, odom.twist.twist.linear.z = float(i), 0.5
    odom.twist.twist.angular.z = -0.01 * i
    imu = Imu()
    imu.header.stamp = odom.header.stamp
    imu.header.frame_id = "body"
    imu.angular_velocity.x = 0.1 * i
    imu.linear_acceleration.z = 9.81
    imu.orientation_covariance[0] = -1.0
    js = JointState()
    js.header.stamp = odom.header.stamp
    js.name = list(JOINTS)
    js.position = [0.01 * i * (k + 1) for k in range(6)]
    js.velocity = [float(k - i) for k in range(6)]
    wr = WrenchStamped()
    wr.header.stamp = odom.header.stamp
    wr.header.frame_id = "body"
    wr.wrench.force.z = 1e-3 * i
    wr.wrench.torque.x = -1e-7 * i
    clk = Clock()
    clk.clock.sec, clk.clock.nanosec = sec, nsec
    return {"/test/odom": odom, "/test/imu": imu, "/test/joints": js, "/test/wrench": wr, "/clock": clk}


PUBLISHER = f"""
import json, sys, time
sys.path.insert(0, {str(REPO)!r})
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from flap_ros.ros.launcher import wait_for_matched
from flap_ros.ros.raw_recorder import message_class
from tests.ros.test_bag_roundtrip import TOPICS, RELIABLE_TOPICS, make_messages
n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("bag_test_pub")
pubs = {{}}
for topic, type_name in TOPICS.items():
    qos = (QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE) if topic in RELIABLE_TOPICS
           else QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    pubs[topic] = node.create_publisher(message_class(type_name), topic, qos)
print("READY", flush=True)
wait_for_matched(pubs.values(), timeout_s=30)
time.sleep(0.3)
for i in range(n):
    for topic, msg in make_messages(i).items():
        pubs[topic].publish(msg)
    time.sleep(0.002)
print("DONE", flush=True)
try:
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""

RECORDER = f"""
import json, sys
sys.path.insert(0, {str(REPO)!r})
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from flap_ros.ros.bag_writer import BagWriter
from flap_ros.ros.launcher import wait_for_endpoints
from flap_ros.ros.raw_recorder import RawTopicRecorder
bag_path, topics = sys.argv[1], json.loads(sys.argv[2])
rclpy.init()
node = rclpy.create_node("bag_test_recorder")
wait_for_endpoints(node, publishers=list(topics), timeout_s=30)
writer = BagWriter(bag_path).open()
rec = RawTopicRecorder(node, writer, log_clock="system")
rec.add_many(topics)
node.create_timer(0.1, lambda: print("COUNTS " + json.dumps(rec.received), flush=True),
                  clock=Clock(clock_type=ClockType.STEADY_TIME))
print("READY", flush=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    writer.close()
    print("FINAL " + json.dumps(rec.received), flush=True)
"""


def _same(expected, got, path: str = "msg") -> None:
    """Compare a decoded message (mcap-ros2 or rosbags object) with the rclpy message, field by field."""
    if hasattr(expected, "get_fields_and_field_types"):
        for name in expected.get_fields_and_field_types():
            _same(getattr(expected, name), getattr(got, name), f"{path}.{name}")
    elif isinstance(expected, (str, bool, int)):
        assert got == expected, f"{path}: {got!r} != {expected!r}"
    elif isinstance(expected, float):
        assert got == expected, f"{path}: {got!r} != {expected!r}"
    else:  # arrays and sequences
        e, g = list(expected), list(got)
        assert len(e) == len(g), f"{path}: length {len(g)} != {len(e)}"
        if e and hasattr(e[0], "get_fields_and_field_types"):
            for k, (x, y) in enumerate(zip(e, g)):
                _same(x, y, f"{path}[{k}]")
        else:
            assert np.array_equal(np.asarray(g), np.asarray(e)), f"{path}: {g} != {e}"


def _last_counts(text: str) -> dict:
    found = re.findall(r"^COUNTS (.*)$", text, re.M)
    return json.loads(found[-1]) if found else {}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Run publisher + recorder once; returns (bag dir, recorder's final counts)."""
    tmp = tmp_path_factory.mktemp("roundtrip")
    bag_dir = tmp / "bag"
    with Launcher(tmp / "logs", sigint_timeout_s=10) as launch:
        pub = launch.start(NodeSpec(command=[sys.executable, "-c", PUBLISHER], arguments=[str(N)],
                                    label="publisher", use_sim_time=None))
        pub.wait_for_output(r"(?m)^READY", timeout_s=30)
        rec = launch.start(NodeSpec(command=[sys.executable, "-c", RECORDER],
                                    arguments=[str(bag_dir), json.dumps(TOPICS)], label="recorder",
                                    use_sim_time=None))
        rec.wait_for_output(r"(?m)^READY", timeout_s=30)
        pub.wait_for_output(r"(?m)^DONE", timeout_s=60)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            counts = _last_counts(rec.stdout())
            if all(counts.get(t) == N for t in RELIABLE_TOPICS):
                break
            time.sleep(0.05)
        time.sleep(0.3)
        rc = rec.stop(sigint_timeout_s=15)
        assert rec.stopped_by == "SIGINT" and rc == 0, rec.stderr()
        final = json.loads(rec.wait_for_output(r"(?m)^FINAL (.*)$", timeout_s=1).group(1).splitlines()[0])
    return bag_dir, final


def test_recorder_got_every_reliable_message(recorded):
    _bag, final = recorded
    assert {t: final[t] for t in RELIABLE_TOPICS} == {t: N for t in RELIABLE_TOPICS}
    assert 0.8 * N <= final["/clock"] <= N, "best-effort /clock lost more than 20 % on loopback"


def test_metadata_yaml_matches(recorded):
    bag_dir, final = recorded
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == sum(final.values())
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == final
    for name, t in topics.items():
        meta = t["topic_metadata"]
        assert meta["type"] == TOPICS[name]
        # the hash the graph reported for the publisher equals the one we derive from the .json
        assert meta["type_description_hash"] == type_hash(TOPICS[name])
        (qos,) = meta["offered_qos_profiles"]          # one publisher
        assert qos["reliability"] == ("reliable" if name in RELIABLE_TOPICS else "best_effort")
        assert qos["durability"] == "volatile" and qos["liveliness"] == "automatic"
        assert qos["history"] in ("unknown", "keep_last")


def _per_topic(messages) -> dict:
    out: dict = {}
    for topic, log_ns, msg in messages:
        out.setdefault(topic, []).append((log_ns, msg))
    return out


def _check(per_topic: dict, final: dict) -> None:
    assert {t: len(v) for t, v in per_topic.items()} == final
    for topic, items in per_topic.items():
        logs = [x[0] for x in items]
        assert logs == sorted(logs), f"{topic}: log times not in order"
        if topic == "/clock":
            steps = [round((m.clock.sec * 1_000_000_000 + m.clock.nanosec) / 1e6) for _l, m in items]
            assert steps == sorted(set(steps)) and set(steps) <= set(range(N))
            for s, (_l, m) in zip(steps, items):
                _same(make_messages(s)["/clock"], m, "/clock")
        else:
            for i, (_l, m) in enumerate(items):
                _same(make_messages(i)[topic], m, topic)


def test_flap_reader_round_trip(recorded):
    bag_dir, final = recorded
    with open_bag(bag_dir) as bag:
        assert bag.recovery.complete, bag.recovery.warning
        assert {t: i.type for t, i in bag.topics.items()} == TOPICS
        _check(_per_topic((m.topic, m.log_time_ns, m.message) for m in bag.messages()), final)


def test_rosbags_directory_reader_round_trip(recorded):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    deserialize_cdr = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr  # its own Jazzy type store
    bag_dir, final = recorded
    with Reader(bag_dir) as reader:
        assert reader.message_count == sum(final.values())
        assert {c.topic: c.msgcount for c in reader.connections} == final
        items = [(c.topic, t, deserialize_cdr(raw, c.msgtype)) for c, t, raw in reader.messages()]
    _check(_per_topic(items), final)


def test_rosbags_anyreader_round_trip(recorded):
    from rosbags.highlevel import AnyReader

    bag_dir, final = recorded
    for source in (bag_dir, next(bag_dir.glob("*.mcap"))):
        with AnyReader([source]) as reader:         # types from the bag's own schema text
            items = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
        _check(_per_topic(items), final)
