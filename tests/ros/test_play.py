"""``flap-ros play`` into a real subscriber process over DDS (loopback profile).

A bag written by flap_ros' BagWriter (the synthetic flight of tests/analysis, with recorded offered
QoS) is played by ``flap-ros play`` in one process; another process subscribes and prints what it
decoded. Checked: every message arrives (count), in the recorded order, with the recorded values
(decoded, compared field by field with the bag and with the closed-form flight); /clock carries the
bag time from the first to the last message time, never backwards; the player's publishers offer
the QoS recorded in the bag; the schedule is not faster than recorded time / rate (a lower bound
only: no test fails on slowness). A second test loops a cut bag on one topic and stops the player
with SIGINT. Every process is stopped and reaped by the Launcher, also on failure.
"""
from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from flap_ros.bags import reader as br  # noqa: E402
from flap_ros.ros.launcher import Launcher, NodeSpec  # noqa: E402
from tests.bags.test_analyze_synthetic import COMMAND_NAMES, T_S, qos_dict, write_synthetic_flight  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
#: a DDS domain of this test run's own: a flap_ros run elsewhere on the machine (domain 47) publishes
#: the same topic names, and its messages must not reach this subscriber
DOMAIN_ID = 60 + os.getpid() % 100

SUBSCRIBER = f"""
import json, sys, time
sys.path.insert(0, {str(REPO)!r})
from flap_ros.ros.dds_env import apply_dds_environment
apply_dds_environment()
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from flap_ros.ros.raw_recorder import message_class
spec = json.loads(sys.argv[1])          # topic -> [type, reliability, expected count or 0]
timeout_s = float(sys.argv[2])
rclpy.init(args=sys.argv)
node = rclpy.create_node("play_test_sub")
got = {{t: [] for t in spec}}

def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec

def record(topic, m):
    now = time.monotonic()
    if topic == "/clock":
        v = {{"ns": m.clock.sec * 1_000_000_000 + m.clock.nanosec}}
    elif hasattr(m, "pose"):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        v = {{"ns": stamp(m.header), "frame": m.header.frame_id, "child": m.child_frame_id,
              "p": [p.x, p.y, p.z], "q": [q.x, q.y, q.z, q.w], "vx": m.twist.twist.linear.x}}
    elif hasattr(m, "name"):
        v = {{"ns": stamp(m.header), "name": list(m.name), "position": list(m.position),
              "velocity": list(m.velocity), "effort": list(m.effort)}}
    elif hasattr(m, "status"):
        v = {{"ns": stamp(m.header), "status": [[s.name, s.message, {{kv.key: kv.value for kv in s.values}}]
                                                for s in m.status]}}
    else:
        v = {{"ns": stamp(m.header)}}
    v["wall"] = now
    got[topic].append(v)

for topic, (type_name, rel, _n) in spec.items():
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE if rel == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(message_class(type_name), topic, lambda m, t=topic: record(t, m), qos)
print("READY", flush=True)
deadline = time.monotonic() + timeout_s
def done():
    return all(len(got[t]) >= n for t, (_ty, _r, n) in spec.items() if n)
while time.monotonic() < deadline and not done():
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.5            # the player's last /clock comes after the last message
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
qos = {{}}
for topic in spec:
    qos[topic] = [[i.node_name, i.qos_profile.reliability.name, i.qos_profile.durability.name]
                  for i in node.get_publishers_info_by_topic(topic)]
print("RESULT " + json.dumps({{"got": got, "qos": qos, "done": done()}}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def _result(proc) -> dict:
    m = proc.wait_for_output(r"RESULT (.*)\n", timeout_s=60)
    return json.loads(m.group(1))


def _player(launch, bag, *args, label="player"):
    cmd = [sys.executable, "-m", "flap_ros.cli.main", "play", str(bag), "--json", *args]
    return launch.start(NodeSpec(command=cmd, use_sim_time=None, label=label))


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    qos = {"/flap/state": qos_dict("reliable"), "/flap/wing_command": qos_dict("reliable", "transient_local"),
           "/flap/aero_wrench": qos_dict("best_effort"), "/flap/diagnostics": qos_dict("reliable"),
           "/clock": qos_dict("best_effort")}
    return write_synthetic_flight(tmp_path_factory.mktemp("play") / "run", strokes=20, samples_per_stroke=10,
                                  kick_stroke=5, offered_qos=qos, chunk_size_bytes=8 * 1024)


def test_play_into_a_subscriber_count_order_content_clock_qos(flight, tmp_path):
    with br.open_bag(flight.path) as bag:
        odom = br.odometry(bag, "/flap/state")
        cmd = br.joint_state(bag, "/flap/wing_command")
        diag = br.diagnostics(bag, "/flap/diagnostics")
        log_first, log_last = bag.start_time_ns, bag.end_time_ns
    n_state, n_cmd = len(odom), len(cmd)
    spec = {"/flap/state": ["nav_msgs/msg/Odometry", "reliable", n_state],
            "/flap/wing_command": ["sensor_msgs/msg/JointState", "reliable", n_cmd],
            "/flap/diagnostics": ["diagnostic_msgs/msg/DiagnosticArray", "reliable", len(diag)],
            "/flap/aero_wrench": ["geometry_msgs/msg/WrenchStamped", "best_effort", 0],
            "/clock": ["rosgraph_msgs/msg/Clock", "best_effort", 0]}
    rate = 0.5
    with Launcher(tmp_path / "logs", domain_id=DOMAIN_ID) as launch:
        sub = launch.start(NodeSpec(command=[sys.executable, "-c", SUBSCRIBER, json.dumps(spec), "45"],
                                    use_sim_time=None, label="subscriber"))
        sub.wait_for_output("READY", timeout_s=30)
        player = _player(launch, flight.path, "--rate", str(rate), "--wait-for-subscribers", "30")
        res = _result(sub)
        assert player.popen.wait(timeout=60) == 0, player.stderr()
        summary = json.loads(player.stdout().strip().splitlines()[-1])
    got = res["got"]
    assert res["done"], {t: len(v) for t, v in got.items()}
    # count and order: exactly the recorded messages, in the recorded order
    st = got["/flap/state"]
    assert [m["ns"] for m in st] == odom.stamp_ns.tolist()
    assert [m["ns"] for m in got["/flap/wing_command"]] == cmd.stamp_ns.tolist()
    assert [m["ns"] for m in got["/flap/diagnostics"]] == [d["stamp_ns"] for d in diag]
    # content: decoded values equal to the bag's and to the closed-form flight that was written
    np.testing.assert_array_equal([m["p"] for m in st], odom.position_m)
    np.testing.assert_array_equal([m["q"] for m in st], odom.quat_xyzw)
    np.testing.assert_array_equal([m["p"][0] for m in st], flight.values["x"])
    assert [m["vx"] for m in st] == [float(i) for i in range(n_state)]
    assert {(m["frame"], m["child"]) for m in st} == {("world", "body")}
    wc = got["/flap/wing_command"]
    assert all(m["name"] == list(COMMAND_NAMES) for m in wc)
    np.testing.assert_array_equal([m["position"] for m in wc], flight.command_rad)
    np.testing.assert_array_equal([m["velocity"] for m in wc], flight.command_unlimited_rad)
    assert [k for k, m in enumerate(wc) if any(m["effort"])] == sorted(flight.saturated)
    assert [s[0][2] for s in (m["status"] for m in got["/flap/diagnostics"])] == [d["values"] for d in diag]
    # /clock: the bag time, from the first to the last message time, never backwards
    clk = [m["ns"] for m in got["/clock"]]
    assert len(clk) >= 3
    assert clk[0] == log_first == 0 and clk[-1] == log_last >= round(20 * T_S * 1e9)
    assert all(b >= a for a, b in zip(clk, clk[1:]))
    # QoS offered by the player = the QoS recorded in the bag
    qos = {t: {(r, d) for _n, r, d in v if _n.startswith("flap_ros_player")} for t, v in res["qos"].items()}
    assert qos["/flap/state"] == {("RELIABLE", "VOLATILE")}
    assert qos["/flap/wing_command"] == {("RELIABLE", "TRANSIENT_LOCAL")}
    assert qos["/flap/aero_wrench"] == {("BEST_EFFORT", "VOLATILE")}
    assert qos["/clock"] == {("BEST_EFFORT", "VOLATILE")}
    # timing: never faster than the recorded times / rate (lower bound only)
    span_s = (odom.log_time_ns[-1] - odom.log_time_ns[0]) * 1e-9
    assert st[-1]["wall"] - st[0]["wall"] >= 0.9 * span_s / rate
    # the player's own account
    assert summary["messages"] == sum(flight.topics[t] for t in flight.topics if t != "/clock")
    assert summary["topics"]["/flap/state"] == n_state and "/clock" not in summary["topics"]
    assert summary["loops"] == 1 and summary["interrupted"] is False and summary["all_acknowledged"] is True
    assert summary["clock_first_ns"] == log_first and summary["clock_last_ns"] == log_last
    assert "recorded /clock is not replayed" in summary["notes"][0]


def test_play_loops_a_cut_bag_on_one_topic_until_sigint(flight, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = (flight.path / "run_0.mcap").read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    with br.open_bag(cut) as bag:
        stamps = br.odometry(bag, "/flap/state").stamp_ns.tolist()
        assert not bag.recovery.complete
    n = len(stamps)
    assert 0 < n < flight.topics["/flap/state"]
    spec = {"/flap/state": ["nav_msgs/msg/Odometry", "reliable", 2 * n],
            "/flap/wing_command": ["sensor_msgs/msg/JointState", "reliable", 0]}
    with Launcher(tmp_path / "logs", domain_id=DOMAIN_ID) as launch:
        sub = launch.start(NodeSpec(command=[sys.executable, "-c", SUBSCRIBER, json.dumps(spec), "45"],
                                    use_sim_time=None, label="subscriber"))
        sub.wait_for_output("READY", timeout_s=30)
        # real time (the recovered prefix is 0.1 s of flight): at 4x, 5700 messages a second, the subscriber lost a
        # run of about 24 messages at a loop boundary now and then (in CI and on a loaded machine)
        player = _player(launch, cut, "--topics", "/flap/state", "/not/in/bag", "--loop", "--rate", "1",
                         "--wait-for-subscribers", "30")
        res = _result(sub)
        player.send_signal(signal.SIGINT)
        assert player.popen.wait(timeout=30) == 0, player.stderr()
        summary = json.loads(player.stdout().strip().splitlines()[-1])
        err = player.stderr()
    got = [m["ns"] for m in res["got"]["/flap/state"]]
    assert got[:2 * n] == stamps + stamps            # the recovered prefix, twice, in order
    assert res["got"]["/flap/wing_command"] == []     # not selected
    assert summary["interrupted"] is True and summary["loops"] >= 2
    assert summary["topics"] == {"/flap/state": summary["topics"]["/flap/state"]}
    assert summary["topics"]["/flap/state"] >= 2 * n
    assert summary["missing_topics"] == ["/not/in/bag"] and "/not/in/bag" in err
    assert "recovered" in err and summary["recovery"]["complete"] is False
