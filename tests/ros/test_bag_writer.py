"""BagWriter: rosbag2 layout, schema text, type hashes, QoS metadata, flushing while recording.

Checked against independent readers: the ``mcap`` library's own reader, mcap-ros2-support's
decoder, rosbags (rosbag2 directory and single file), and the interface files themselves.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from mcap.reader import make_reader  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from flap_ros.bags.reader import open_bag  # noqa: E402
from flap_ros.ros.bag_writer import BagWriter  # noqa: E402
from flap_ros.ros.msg_definitions import (  # noqa: E402
    DEFINITION_DELIMITER,
    full_message_definition,
    interface_file,
    rihs01_from_type_description,
    type_hash,
)
from flap_ros.ros.qos import qos_to_rosbag2, rosbag2_to_qos  # noqa: E402

TYPES = ["nav_msgs/msg/Odometry", "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState",
         "geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Vector3Stamped",
         "geometry_msgs/msg/TwistStamped", "rosgraph_msgs/msg/Clock",
         "diagnostic_msgs/msg/DiagnosticArray"]


def _odom(i: int):
    from nav_msgs.msg import Odometry

    m = Odometry()
    m.header.frame_id = "world"
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
    m.child_frame_id = "body"
    m.pose.pose.position.x = 0.001 * i
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.angular.z = -0.5 * i
    return m


@pytest.mark.parametrize("type_name", TYPES)
def test_full_definition_layout(type_name):
    """Root text first, then each dependency once: 80 '=' line, 'MSG: pkg/Type', its .msg text."""
    text = full_message_definition(type_name)
    root = interface_file(type_name).read_text()
    assert text.startswith(root)
    sections = text[len(root):].split("\n" + DEFINITION_DELIMITER + "\n")
    assert sections[0] == ""
    names = []
    for sec in sections[1:]:
        head, _, body = sec.partition("\n")
        assert head.startswith("MSG: ") and head.count("/") == 1, head
        pkg, name = head[5:].split("/")
        assert body == interface_file(f"{pkg}/msg/{name}").read_text()
        names.append(head[5:])
    assert len(names) == len(set(names)), "a dependency was written twice"


def test_full_definition_of_odometry_order_and_parsers():
    """Depth-first, sorted per file, as rosbag2; both mcap-ros2-support and rosbags parse it."""
    text = full_message_definition("nav_msgs/msg/Odometry")
    heads = [ln[5:] for ln in text.splitlines() if ln.startswith("MSG: ")]
    assert heads == ["geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose", "geometry_msgs/Point",
                     "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance",
                     "geometry_msgs/Twist", "geometry_msgs/Vector3", "std_msgs/Header",
                     "builtin_interfaces/Time"]
    from mcap_ros2._dynamic import generate_dynamic

    decoders = generate_dynamic("nav_msgs/msg/Odometry", text)
    msg = decoders["nav_msgs/msg/Odometry"](serialize_message(_odom(7)))
    assert msg.pose.pose.position.x == pytest.approx(0.007) and msg.child_frame_id == "body"
    from rosbags.typesys import get_types_from_msg

    types = get_types_from_msg(text, "nav_msgs/msg/Odometry")
    assert "nav_msgs/msg/Odometry" in types and "geometry_msgs/msg/Vector3" in types


@pytest.mark.parametrize("type_name", TYPES)
def test_type_hash_recomputed_from_type_description(type_name):
    """The stored RIHS01 hash equals the REP-2011 hash we compute from the type description."""
    data = json.loads(interface_file(type_name, ".json").read_text())
    stored = type_hash(type_name)
    assert stored.startswith("RIHS01_") and len(stored) == 7 + 64
    assert rihs01_from_type_description(data["type_description_msg"]) == stored


def test_qos_round_trip_and_names():
    p = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
    d = qos_to_rosbag2(p)
    assert (d["history"], d["depth"], d["reliability"], d["durability"]) == \
        ("keep_last", 7, "best_effort", "transient_local")
    back = rosbag2_to_qos(d)
    assert (back.depth, back.reliability, back.durability) == (7, p.reliability, p.durability)
    # what rmw reports for a remote publisher: unknown history, infinite durations
    remote = {"history": 3, "depth": 0, "reliability": 1, "durability": 2,
              "deadline": {"sec": 9223372036, "nsec": 854775807},
              "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": 1,
              "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
              "avoid_ros_namespace_conventions": False}
    v9 = qos_to_rosbag2(remote)
    assert (v9["history"], v9["reliability"], v9["durability"], v9["liveliness"]) == \
        ("unknown", "reliable", "volatile", "automatic")
    with pytest.raises(ValueError, match="ReliabilityPolicy"):
        qos_to_rosbag2({**remote, "reliability": "sometimes"})


def _write_bag(path: Path, n: int = 300, **kw) -> dict:
    offered = [QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)]
    from rosgraph_msgs.msg import Clock

    with BagWriter(path, chunk_size_bytes=8 * 1024, custom_data={"scenario": "unit"}, **kw) as bag:
        bag.add_topic("/flap/state", "nav_msgs/msg/Odometry", offered)
        bag.add_topic("/clock", "rosgraph_msgs/msg/Clock",
                      [QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)])
        for i in range(n):
            bag.write("/flap/state", serialize_message(_odom(i)), log_time_ns=1_000 + 10 * i,
                      publish_time_ns=500 + 10 * i)
            if i % 3 == 0:
                c = Clock()
                c.clock.nanosec = i
                bag.write("/clock", c, log_time_ns=1_000 + 10 * i + 1)
    return {"/flap/state": n, "/clock": len(range(0, n, 3))}


def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    bag_dir = tmp_path / "run1"
    counts = _write_bag(bag_dir)
    text = (bag_dir / "metadata.yaml").read_text()
    assert "&" not in text and "*" not in text, "YAML anchors/aliases in metadata.yaml"
    info = yaml.safe_load(text)["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run1_0.mcap"] and (bag_dir / "run1_0.mcap").is_file()
    assert info["message_count"] == sum(counts.values())
    assert info["starting_time"]["nanoseconds_since_epoch"] == 1_000
    assert info["duration"]["nanoseconds"] == 10 * 299
    assert info["files"][0]["path"] == "run1_0.mcap" and info["files"][0]["message_count"] == info["message_count"]
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] == {"scenario": "unit"} and info["ros_distro"] == "jazzy"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == counts
    odom = topics["/flap/state"]["topic_metadata"]
    assert odom["type"] == "nav_msgs/msg/Odometry" and odom["serialization_format"] == "cdr"
    assert odom["type_description_hash"] == type_hash("nav_msgs/msg/Odometry")
    assert isinstance(odom["offered_qos_profiles"], list)
    assert odom["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/clock"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"


def test_metadata_text_is_the_dump_of_the_metadata_at_every_stage(tmp_path):
    """The cached metadata.yaml text (numbers put into a text dumped once) equals dump_yaml of the metadata, as
    topics, messages, flushes and custom data change it, recording and final."""
    from std_msgs.msg import String

    from flap_ros.ros.bag_writer import dump_yaml

    w = BagWriter(tmp_path / "b", flush_interval_s=None, custom_data={"scenario": "unit: quoted?", "n": "12"})

    def same():
        for final in (False, True):
            assert w.metadata_text(final) == dump_yaml({"rosbag2_bagfile_information": w._bag_metadata(final)})

    with w:
        same()
        w.add_topic("/a", "std_msgs/msg/String")
        same()
        w.add_topic("/flap/state", "nav_msgs/msg/Odometry",
                    [QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)])
        for i in range(7):
            w.write("/a", String(data="x"), log_time_ns=10**18 + 3 * i)
            w.write("/flap/state", _odom(i), log_time_ns=5 + i)
            same()
        w.flush()
        same()
        w.custom_data["flap_ros.published_counts"] = json.dumps({"/a": 7})
        same()
    assert yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text()) == {
        "rosbag2_bagfile_information": w._bag_metadata(True)}


def test_mcap_file_as_rosbag2_writes_it(tmp_path):
    """Read with the mcap library itself: profile, schemas, channels, QoS metadata, rosbag2 record."""
    bag_dir = tmp_path / "run2"
    counts = _write_bag(bag_dir)
    with open(bag_dir / "run2_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(counts.values())
        assert len(summary.chunk_indexes) > 5, "small chunks expected"
        by_topic = {c.topic: c for c in summary.channels.values()}
        for topic, type_name in (("/flap/state", "nav_msgs/msg/Odometry"), ("/clock", "rosgraph_msgs/msg/Clock")):
            ch = by_topic[topic]
            schema = summary.schemas[ch.schema_id]
            assert (schema.name, schema.encoding, ch.message_encoding) == (type_name, "ros2msg", "cdr")
            assert schema.data.decode() == full_message_definition(type_name)
            assert ch.metadata["topic_type_hash"] == type_hash(type_name)
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert isinstance(qos, list) and qos[0]["history"] == "keep_last"
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert len(records) == 2, "a rosbag2 record at open and one at close"
        final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
        assert final["version"] == 9 and final["message_count"] == sum(counts.values())
        logs = [(c.topic, m.log_time, m.publish_time) for _s, c, m in reader.iter_messages(log_time_order=False)]
    odom = [x for x in logs if x[0] == "/flap/state"]
    assert [x[1] for x in odom] == [1_000 + 10 * i for i in range(300)]
    assert [x[2] for x in odom] == [500 + 10 * i for i in range(300)]


def test_rosbags_reads_directory_and_file(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import Reader

    bag_dir = tmp_path / "run3"
    counts = _write_bag(bag_dir)
    with Reader(bag_dir) as r:
        assert r.message_count == sum(counts.values())
        conns = {c.topic: c for c in r.connections}
        assert conns["/flap/state"].digest == type_hash("nav_msgs/msg/Odometry")
        assert conns["/clock"].ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
    for source in (bag_dir, bag_dir / "run3_0.mcap"):
        with AnyReader([source]) as r:
            xs = [r.deserialize(raw, c.msgtype).pose.pose.position.x
                  for c, _t, raw in r.messages() if c.topic == "/flap/state"]
        assert xs == pytest.approx([0.001 * i for i in range(300)])


def test_write_rejects_bad_use(tmp_path):
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu

    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / "full").open()
    bag = BagWriter(tmp_path / "b").open()
    try:
        with pytest.raises(KeyError, match="add_topic"):
            bag.write("/nope", b"\x00\x01\x00\x00")
        bag.write("/odom", Odometry())                      # auto-registers from the object
        assert bag.topics() == {"/odom": "nav_msgs/msg/Odometry"}
        with pytest.raises(TypeError, match="carries nav_msgs/msg/Odometry"):
            bag.write("/odom", Imu())
        with pytest.raises(ValueError, match="already recorded as"):
            bag.add_topic("/odom", "sensor_msgs/msg/Imu")
        with pytest.raises(ValueError, match="fully qualified"):
            bag.add_topic("odom2", "sensor_msgs/msg/Imu")
    finally:
        bag.close()
    bag.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        bag.write("/odom", Odometry())


def test_messages_reach_the_file_while_recording(tmp_path):
    """The background flush puts messages on disk within flush_interval_s, and metadata.yaml
    lists them, while the writer is still open (no summary yet)."""
    bag_dir = tmp_path / "live"
    flushed = []
    bag = BagWriter(bag_dir, chunk_size_bytes=1 << 20, flush_interval_s=0.1, metadata_interval_s=0.1,
                    on_flush=flushed.append).open()
    try:
        bag.add_topic("/flap/state", "nav_msgs/msg/Odometry")
        for i in range(40):
            bag.write("/flap/state", _odom(i), log_time_ns=i)
        deadline = time.monotonic() + 5.0
        while bag.flushed_message_count < 40 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert bag.flushed_message_count == 40 and flushed[-1] == 40
        time.sleep(0.3)
        info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == 40
        with open_bag(bag_dir) as b:                       # readable mid-recording
            assert b.message_count == 40 and not b.recovery.complete
            assert "without summary" in b.recovery.warning
    finally:
        bag.close()
    with open_bag(bag_dir) as b:
        assert b.recovery.complete and b.message_count == 40


def test_repair_copies_everything_of_a_whole_bag(tmp_path):
    from flap_ros.ros.bag_writer import repair_bag

    src = tmp_path / "orig"
    _write_bag(src)
    report = repair_bag(src, tmp_path / "copy")
    assert report.complete
    with open_bag(src) as a, open_bag(tmp_path / "copy") as b:
        assert a.topics == b.topics
        assert all(a.schema(t) == b.schema(t) for t in a.topics)
        assert list(a.messages(decode=False)) == list(b.messages(decode=False))
        assert b.metadata["custom_data"]["scenario"] == "unit"
