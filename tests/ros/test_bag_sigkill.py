"""SIGKILL of a process that is writing a bag: every message it had flushed is still readable.

The writer process records Odometry messages (position.x = log_time = i) with small chunks and a
0.2 s background flush, and prints how many messages are on disk after each flush. The test
kills it with SIGKILL mid-recording and reads the bag directory it leaves (no summary, no footer).
"""
from __future__ import annotations

import re
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rclpy")

from flap_ros.bags.reader import odometry, open_bag  # noqa: E402
from flap_ros.ros.bag_writer import repair_bag  # noqa: E402
from flap_ros.ros.launcher import Launcher, NodeSpec  # noqa: E402

REPO = Path(__file__).resolve().parents[2]

WRITER = f"""
import sys, time
sys.path.insert(0, {str(REPO)!r})
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from flap_ros.ros.bag_writer import BagWriter
bag = BagWriter(sys.argv[1], chunk_size_bytes=8 * 1024, flush_interval_s=0.2, metadata_interval_s=0.2,
                on_flush=lambda n: print("FLUSHED", n, flush=True)).open()
bag.add_topic("/flap/state", "nav_msgs/msg/Odometry")
m = Odometry()
m.header.frame_id, m.child_frame_id = "world", "body"
t_end = time.monotonic() + 60
i = 0
while time.monotonic() < t_end:
    m.pose.pose.position.x = float(i)
    m.header.stamp.nanosec = i
    bag.write("/flap/state", serialize_message(m), log_time_ns=i)
    i += 1
    if i % 10 == 0:
        time.sleep(0.002)
"""


def _metadata_count(bag_dir: Path) -> int:
    try:
        return yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["message_count"]
    except (OSError, TypeError, KeyError):
        return 0


def _flushed(text: str) -> list[int]:
    return [int(x) for x in re.findall(r"^FLUSHED (\d+)$", text, re.M)]


def test_sigkill_leaves_flushed_messages_readable(tmp_path):
    bag_dir = tmp_path / "killed"
    with Launcher(tmp_path / "logs") as launch:
        w = launch.start(NodeSpec(command=[sys.executable, "-c", WRITER], arguments=[str(bag_dir)],
                                  label="writer", use_sim_time=None))
        w.wait_for_output(r"(?m)^FLUSHED ([3-9]\d\d|\d{4,})$", timeout_s=30)  # >= 300 on disk
        deadline = time.monotonic() + 20     # and metadata.yaml rewritten with a count, mid-run
        while _metadata_count(bag_dir) == 0 and time.monotonic() < deadline:
            time.sleep(0.02)
        w.send_signal(signal.SIGKILL)
        assert w.popen.wait(timeout=10) == -signal.SIGKILL
    reported = _flushed(w.stdout())
    assert reported == sorted(reported) and reported[-1] >= 300
    with open_bag(bag_dir) as bag:
        rec = bag.recovery
        odom = odometry(bag, "/flap/state")
        logs = [m.log_time_ns for m in bag.messages(decode=False)]
    n = len(odom)
    assert n >= reported[-1], f"only {n} of the {reported[-1]} flushed messages are readable"
    # exactly the first n messages, in order, with their content
    assert logs == list(range(n))
    assert (odom.position_m[:, 0] == range(n)).all() and odom.frame_id == "world"
    f = rec.files[0]
    assert not rec.complete and "without summary" in f.problem and f.lost_bytes == 0
    assert f.salvaged_from_partial_chunk == 0, "the writer only ever writes whole chunks"
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["topics_with_message_count"][0]["topic_metadata"]["name"] == "/flap/state"
    assert 0 < info["message_count"] <= n, "metadata.yaml may lag the file but never claims more"
    assert rec.messages_expected == info["message_count"] and rec.expected_source == "metadata.yaml"

    # rosbags refuses the unclosed file; repaired, every tool reads all n messages
    from rosbags.highlevel import AnyReader

    fixed = tmp_path / "repaired"
    report = repair_bag(bag_dir, fixed)
    assert report.messages == n and not report.complete
    with open_bag(fixed) as bag:
        assert bag.recovery.complete and bag.message_count == n
        assert "flap_ros.recovery" in bag.metadata["custom_data"]
    with AnyReader([fixed]) as reader:
        xs = [reader.deserialize(raw, c.msgtype).pose.pose.position.x for c, _t, raw in reader.messages()]
    assert xs == [float(i) for i in range(n)]
    # the same through the command line: `flap-ros repair BAG` (default BAG.repaired), JSON report
    from flap_ros.cli.main import main

    assert main(["repair", str(bag_dir), "--json"]) == 0
    with AnyReader([tmp_path / "killed.repaired"]) as reader:
        assert sum(1 for _ in reader.messages()) == n
    assert main(["repair", str(bag_dir)]) == 2                       # it will not write over a bag
