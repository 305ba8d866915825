"""Nothing recorded is lost without a word: a recorder made slow on purpose still records every lockstep message
(the gap is prevented), the bag says what was published and received, and a bag with messages taken out is
reported with the topic and the stroke range (flap_ros.bags.completeness)."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from flap_ros.bags import metrics as bm  # noqa: E402
from flap_ros.bags import reader as br  # noqa: E402
from flap_ros.bags.completeness import recording_check  # noqa: E402
from flap_ros.core.lockstep import stroke_stamp_ns  # noqa: E402
from flap_ros.ros.bag_writer import BagWriter  # noqa: E402
from flap_ros.ros.sim import run_simulation  # noqa: E402

DOMAIN = 100 + (os.getpid() + 37) % 100
T = 1.0 / 139.0
STROKES = 40


@pytest.fixture(scope="module")
def slow_run(tmp_path_factory):
    """A hover recorded by a recorder that sleeps 1 ms after every message (about 36 ms per stroke of work
    on top of its own, slower than the loop)."""
    tmp = tmp_path_factory.mktemp("slow")
    r = run_simulation("hover", strokes=STROKES, bag=tmp / "bag", domain_id=DOMAIN,
                       node_params={"recorder": {"write_delay_s": 0.001}})
    assert r.exit_code == 0, r.report["reason"]
    return r


def test_a_slow_recorder_loses_nothing(slow_run):
    rec = slow_run.report["recording"]
    assert rec["complete"] is True, rec["gaps"]
    assert rec["strokes"] == STROKES and rec["samples_per_stroke"] == 10
    rows = rec["topics"]
    assert rows["/flap/state"]["expected"] == 1 + STROKES * 10 == rows["/flap/state"]["recorded"]
    assert rows["/flap/state"]["published"] == rows["/flap/state"]["recorded"] == rows["/flap/state"]["received"]
    assert rows["/flap/stroke_power"]["recorded"] == STROKES
    assert rows["/flap/wing_command"]["recorded"] == STROKES + 1
    # the counts are in the bag's metadata, as an independent reader sees them
    from rosbags.rosbag2 import Reader

    import yaml

    custom = yaml.safe_load((Path(slow_run.bag) / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    with Reader(slow_run.bag) as reader:
        counts = {c.topic: sum(1 for _ in reader.messages([c])) for c in reader.connections}
    published = json.loads(custom["flap_ros.published_counts"])
    received = json.loads(custom["flap_ros.received_counts"])
    for topic in ("/flap/state", "/flap/wing_joints", "/flap/aero_wrench", "/flap/stroke_power"):
        assert published[topic] == received[topic] == counts[topic]


def test_a_recorder_far_behind_the_flight_node_loses_samples_and_says_so(tmp_path):
    """The flight node (``--fused``) waits for no reader: a recorder 1 ms a message behind it (about 60 ms a stroke
    against 3) falls behind by more than its readers and the writers hold (about 6000 samples of a topic: measured,
    strokes 583-599 of a 600-stroke run lost), and loses the samples beyond. Not silently: the run's report and
    notes name every topic and stroke range missing, and what was recorded is the run's start, in order."""
    n = 900
    r = run_simulation("hover", strokes=n, bag=tmp_path / "bag", domain_id=DOMAIN, fused=True, view=False,
                       node_params={"recorder": {"write_delay_s": 0.001}})
    assert r.exit_code == 0, r.report["reason"]
    rec = r.report["recording"]
    assert rec["complete"] is False
    gaps = {g["topic"]: g for g in rec["gaps"]}
    assert "/flap/state" in gaps and gaps["/flap/state"]["missing"] > 0
    first_missing = gaps["/flap/state"]["strokes"][0][0]
    assert 300 < first_missing < n                     # the start was recorded, the end is what is lost
    assert any(note.startswith("/flap/state: ") and "missing" in note for note in r.report["notes"]), r.report["notes"]
    row = rec["topics"]["/flap/state"]
    assert row["published"] == 1 + 10 * n and row["recorded"] == row["published"] - gaps["/flap/state"]["missing"]


def _copy_without(src: Path, dst: Path, drop) -> None:
    with br.open_bag(src) as bag:
        custom = dict((bag.metadata or {}).get("custom_data") or {})
        with BagWriter(dst, custom_data=custom, flush_interval_s=None) as out:
            for name, info in bag.topics.items():
                schema = bag.schema(name)
                out.add_topic(name, info.type, list(info.offered_qos_profiles), message_definition=schema[2])
            for m, d in zip(bag.messages(decode=False), bag.messages(decode=True)):
                if not drop(m.topic, d.message):
                    out.write(m.topic, m.message, log_time_ns=m.log_time_ns, publish_time_ns=m.publish_time_ns)


def test_lost_messages_are_reported_with_topic_and_strokes(slow_run, tmp_path):
    def drop(topic, msg):
        if topic not in ("/flap/state", "/flap/wing_command"):
            return False
        t_ns = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if topic == "/flap/state":                     # every sample of strokes 10, 11, 12: (10 T, 13 T]
            return stroke_stamp_ns(10, T) < t_ns <= stroke_stamp_ns(13, T)
        return t_ns == stroke_stamp_ns(25, T)

    _copy_without(slow_run.bag, tmp_path / "cut", drop)
    with br.open_bag(tmp_path / "cut") as bag:
        runs = bm.diagnostic_events(bag, period_s=T)["run"]
        rec = recording_check(bag, T, bm.TOPICS, runs=runs, custom=bm.custom_data(bag))
    assert rec["complete"] is False
    gaps = {g["topic"]: g for g in rec["gaps"]}
    assert set(gaps) == {"/flap/state", "/flap/wing_command"}
    assert gaps["/flap/state"]["strokes"] == [[10, 12]] and gaps["/flap/state"]["missing"] == 30
    assert gaps["/flap/wing_command"]["strokes"] == [[25, 25]] and gaps["/flap/wing_command"]["missing"] == 1
    # analyze says so in its notes
    a = bm.analyze_bag(tmp_path / "cut")
    assert any(n.startswith("/flap/state: 30 of 401 messages missing from the bag (strokes 10-12)")
               for n in a.report["notes"]), a.report["notes"]


def test_every_injection_of_a_burst_gets_a_verdict(tmp_path):
    """2000 requests in one burst (1000 NaN winds, then 1000 valid tiny kicks), one kick stamped after the run
    (accepted, never applied: said at the end) and one with a non-normalised nanosec (rejected): the bag's
    requests and the injector's verdicts add up, and the last verdict carries the totals."""
    import rclpy
    from geometry_msgs.msg import TwistStamped, Vector3Stamped
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from flap_ros.ros import conversions as cv

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node("burst_test", context=ctx)
    deep = QoSProfile(depth=3000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    wind = node.create_publisher(Vector3Stamped, "/flap/inject/wind", deep)
    kick = node.create_publisher(TwistStamped, "/flap/inject/velocity_kick", deep)
    sent = []

    def burst(launch, procs, elapsed):
        if sent or not (wind.get_subscription_count() >= 2 and kick.get_subscription_count() >= 2):
            return
        t = stroke_stamp_ns(20, T)
        for _ in range(1000):
            wind.publish(cv.fill_vector3(Vector3Stamped(), t, "world", [float("nan"), 0.0, 0.0]))
        for _ in range(1000):
            kick.publish(cv.fill_twist(TwistStamped(), t, "body", [0.0, 0.0, 0.0], [1e-6, 0.0, 0.0]))
        kick.publish(cv.fill_twist(TwistStamped(), int(5e5 * 1e9), "body", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]))
        m = cv.fill_twist(TwistStamped(), t, "body", [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])
        m.header.stamp.nanosec = 4_000_000_000
        kick.publish(m)
        sent.append(time.monotonic())

    try:
        r = run_simulation("hover", strokes=60, bag=tmp_path / "bag", domain_id=DOMAIN, on_poll=burst,
                           node_params={"physics": {"start_settle_s": 3.0}})
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert sent and r.exit_code == 0, r.report["reason"]
    with br.open_bag(r.bag) as bag:
        requests = sum(bag.topics[t].message_count for t in ("/flap/inject/wind", "/flap/inject/velocity_kick"))
        verdicts = [d for d in br.diagnostics(bag, "/flap/diagnostics")
                    if d["name"] == "flap_ros/gust_injector/perturbation"]
    assert requests == 2002
    judged = [d for d in verdicts if "requests" in d["values"]]
    assert len(judged) == 2002, len(judged)
    last = judged[-1]["values"]
    assert int(last["requests"]) == len(judged)
    assert int(last["accepted_total"]) + int(last["rejected_total"]) == int(last["requests"])
    reasons = [d["values"]["reason"] for d in judged if "reason" in d["values"]]
    assert sum("finite" in x for x in reasons) == 1000
    assert sum("nanosec = 4000000000 is not normalised" in x for x in reasons) == 1
    # the burst came in long before stroke 20's horizon: every kick of it is judged against that horizon and
    # applies when stamped (the injector takes its queued requests before each move of the horizon)
    kicks = [d["values"] for d in judged if str(d["values"].get("topic")).endswith("inject/velocity_kick")
             and "applies_from_s" in d["values"] and float(d["values"]["stamp_s"]) < 1.0]
    assert len(kicks) == 1000
    assert all(k["applies_from_s"] == k["stamp_s"] for k in kicks), [k for k in kicks if k["applies_from_s"] != k["stamp_s"]][:3]
    # the kick stamped after the end was accepted, and the run says it was never applied
    (u,) = r.report["unapplied_perturbations"]
    assert u["applies_from_s"] == 5e5 and u["run_end_s"] == pytest.approx(60 * T)
    assert any("never applied" in n for n in r.report["notes"])


def test_each_perturbation_is_analysed_in_its_own_window(tmp_path, capsys):
    """A roll kick at stroke 5 and a yaw kick at stroke 25: two events, each measured from its own start up to the
    next (the yaw kick is not measured from the roll kick); `analyze --event 1` prints only the second; an event
    the bag does not have is refused."""
    import yaml

    from flap_ros.cli.main import main

    sc = tmp_path / "two_kicks.yaml"
    sc.write_text(yaml.safe_dump({
        "name": "two_kicks", "description": "test", "source": "tests/ros/test_recording_complete.py",
        "strokes": 45, "seed": 0, "events": [
            {"kind": "angular_velocity_kick", "at_stroke": 5, "delta_w_B_rad_s": [5.0, 0.0, 0.0]},
            {"kind": "angular_velocity_kick", "at_stroke": 25, "delta_w_B_rad_s": [0.0, 0.0, 5.0]}]}))
    r = run_simulation(str(sc), bag=tmp_path / "bag", domain_id=DOMAIN)
    assert r.exit_code == 0, r.report["reason"]
    a = bm.analyze_bag(r.bag)
    ev = a.report["events"]
    assert [e["index"] for e in ev] == [0, 1]
    assert [round(e["stroke"], 6) for e in ev] == [5.0, 25.0]
    assert ev[0]["t_window_end_s"] == ev[1]["t_s"] and ev[1]["t_window_end_s"] is None
    # event 0's window ends before the yaw kick: its yaw is the roll kick's coupling alone; event 1's yaw peak
    # is the yaw kick's, measured from stroke 25
    assert abs(ev[1]["dofs"]["yaw"]["peak"]) > 5 * abs(ev[0]["dofs"]["yaw"]["peak"])
    assert ev[0]["dofs"]["roll"] == a.report["dofs"]["roll"]
    assert ev[0]["dofs"]["yaw"]["t_end_s"] < (20 + 1e-6) * T                 # the window: strokes 5 .. 25
    one = bm.analyze_bag(r.bag, event=1)
    assert [e["index"] for e in one.report["events"]] == [1]
    assert one.report["dofs"] == ev[1]["dofs"] and one.report["perturbation"]["t_s"] == ev[1]["t_s"]
    capsys.readouterr()
    assert main(["analyze", str(r.bag), "--event", "1"]) == 0
    out = capsys.readouterr().out
    assert "event 1: t = " in out and "event 0:" not in out
    assert main(["analyze", str(r.bag), "--event", "2"]) == 2
    assert "--event 2: the bag has 2 perturbation event(s) (0..1)" in capsys.readouterr().err
