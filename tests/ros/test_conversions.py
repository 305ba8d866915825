"""flap_ros.ros.conversions against rclpy's own (de)serialization: the fast CDR paths of the hot topics
are exact, and every contract field lands where msg_docs/ says."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from geometry_msgs.msg import Vector3Stamped, WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402

from flap_ros.core.closed_loop import WireReading  # noqa: E402
from flap_ros.core.commands import COMMAND_NAMES  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402

RNG = np.random.default_rng(11)


def test_templates_serialize_exactly_like_rclpy():
    st, jt, wt = cv.state_template(), cv.wing_joints_template(), cv.wrench_template()
    for _ in range(50):
        x, tau, t = RNG.normal(size=25), RNG.normal(size=6), int(RNG.integers(0, 10**13))
        assert deserialize_message(st.encode(t, x[:13]), Odometry) == cv.fill_state(cv.new_state_msg(), t, x)
        assert (deserialize_message(jt.encode(t, list(x[13:25]) + list(tau)), JointState)
                == cv.fill_wing_joints(cv.new_wing_joints_msg(), t, x, tau))
        assert deserialize_message(wt.encode(t, tau), WrenchStamped) == cv.fill_wrench(WrenchStamped(), t, tau)


@pytest.mark.parametrize("frame, child", [("world", "body"), ("", ""), ("w" * 7, "b" * 3), ("map", "base_link")])
def test_state_from_cdr_reads_what_deserialization_reads(frame, child):
    for _ in range(20):
        m = cv.fill_state(cv.new_state_msg(), int(RNG.integers(0, 10**13)), RNG.normal(size=25))
        m.header.frame_id, m.child_frame_id = frame, child
        m.pose.covariance = RNG.normal(size=36).tolist()
        got = cv.state_from_cdr(serialize_message(m))
        ref = cv.state_from_odometry(m)
        assert got[0] == ref[0] and all(np.array_equal(a, b) for a, b in zip(got[1:], ref[1:]))


def test_state_fields_follow_the_contract():
    x = np.arange(25, dtype=float)
    m = cv.fill_state(cv.new_state_msg(), 1_500_000_123, x)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 500_000_123)
    assert (m.header.frame_id, m.child_frame_id) == ("world", "body")
    o = m.pose.pose.orientation
    assert (o.w, o.x, o.y, o.z) == (3.0, 4.0, 5.0, 6.0)                # q_WB (w, x, y, z) = x[3:7]
    assert m.twist.twist.linear.x == 7.0 and m.twist.twist.angular.z == 12.0


def test_wing_command_round_trip_and_saturation_flags():
    applied = np.array([0.1, -0.349, 0.0, 0.01, 0.0])
    unlimited = np.array([0.1, -0.5, 0.0, 0.01, 0.0])
    m = cv.fill_wing_command(JointState(), 7194245, applied, unlimited)
    assert tuple(m.name) == COMMAND_NAMES and list(m.effort) == [0.0, 1.0, 0.0, 0.0, 0.0]
    t, u, reason = cv.wing_command_from_msg(deserialize_message(serialize_message(m), JointState))
    assert t == 7194245 and reason is None and np.array_equal(u, applied)
    m.name = list(COMMAND_NAMES[::-1])
    assert "names" in cv.wing_command_from_msg(m)[2]
    m.name, m.position = list(COMMAND_NAMES), [0.0, float("nan"), 0, 0, 0]
    assert "finite" in cv.wing_command_from_msg(m)[2]


def test_haltere_and_vision_round_trip_with_rep145_conventions():
    w = WireReading(14388489, RNG.normal(size=3), np.array([0.92, 0.01, -0.38, 0.02]), RNG.normal(size=3),
                    RNG.normal(size=3))
    imu = deserialize_message(serialize_message(cv.fill_imu(cv.new_imu_msg(), w, (0.1, 0.2, 0.3))), Imu)
    vis = deserialize_message(serialize_message(cv.fill_vision(cv.new_vision_msg((1e-3,) * 3), w)), Odometry)
    assert imu.linear_acceleration_covariance[0] == -1.0 and list(imu.orientation_covariance) == [0.0] * 9
    assert imu.angular_velocity_covariance[4] == pytest.approx(0.04)
    assert vis.child_frame_id == "world" and vis.pose.covariance[21] == -1.0 and vis.pose.covariance[0] == 1e-6
    back = cv.wire_from_msgs(imu, vis)
    assert back.t_ns == w.t_ns
    for a, b in zip(back[1:], w[1:]):
        assert np.array_equal(a, b)


def test_reading_templates_and_raw_readers_match_rclpy():
    """The haltere's pre-serialised readings are the bytes rclpy makes of the filled messages, and the
    controller's CDR readers get back what the message objects carry."""
    sig, ps, vs = (0.1, 0.2, 0.3), (1e-3, 2e-3, 3e-3), (4e-3,) * 3
    it, vt = cv.imu_template(sig), cv.vision_template(ps, vs)
    for _ in range(50):
        w = WireReading(int(RNG.integers(0, 10**13)), RNG.normal(size=3), RNG.normal(size=4), RNG.normal(size=3),
                        RNG.normal(size=3))
        imu, vis = cv.encode_imu(it, w), cv.encode_vision(vt, w)
        assert imu == bytes(serialize_message(cv.fill_imu(cv.new_imu_msg(), w, sig)))
        assert vis == bytes(serialize_message(cv.fill_vision(cv.new_vision_msg(ps, vs), w)))
        assert cv.cdr_stamp_ns(imu) == cv.cdr_stamp_ns(vis) == w.t_ns
        ref = cv.wire_from_msgs(deserialize_message(imu, Imu), deserialize_message(vis, Odometry))
        got = cv.wire_from_cdr(imu, vis)
        assert got.t_ns == ref.t_ns and all(np.array_equal(a, b) for a, b in zip(got[1:], ref[1:]))
    m = cv.fill_imu(cv.new_imu_msg(), w, sig)
    m.header.frame_id = "a_longer_frame"                  # another string length moves every field
    got, o = cv.imu_from_cdr(serialize_message(m)), m.orientation
    assert got[0] == w.t_ns and np.array_equal(got[1], cv._a3(m.angular_velocity))
    assert np.array_equal(got[2], [o.w, o.x, o.y, o.z])


def test_templates_hold_exactly_one_message():
    """A template is exactly a message's bytes, nothing after it: rclpy's serialize_message can return a buffer
    longer than the message (a JointState with an empty sequence: 8 bytes more than its publisher sends), which
    rosbags refuses in a bag ("CDR message size mismatch"). rosbags reads each template back."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    for tmpl, name in ((cv.state_template(), "nav_msgs/msg/Odometry"),
                       (cv.wing_joints_template(), "sensor_msgs/msg/JointState"),
                       (cv.wrench_template(), "geometry_msgs/msg/WrenchStamped"),
                       (cv.imu_template((0.1, 0.2, 0.3)), "sensor_msgs/msg/Imu"),
                       (cv.vision_template((1e-3,) * 3, (2e-3,) * 3), "nav_msgs/msg/Odometry"),
                       (cv.clock_template(), "rosgraph_msgs/msg/Clock"),
                       (cv.stroke_power_template(), "geometry_msgs/msg/Vector3Stamped"),
                       (cv.wing_command_template(), "sensor_msgs/msg/JointState")):
        ts.deserialize_cdr(tmpl.encode(123, RNG.normal(size=tmpl.n)), name)


def test_the_per_stroke_templates_are_the_filled_messages():
    """/clock and the horizon, /flap/stroke_power and the two wing commands pre-serialised read back as the messages
    the fill functions make (a saturated command's effort flags included)."""
    from rosgraph_msgs.msg import Clock

    clock, power, cmd = cv.clock_template(), cv.stroke_power_template(), cv.wing_command_template()
    for t in (0, 7194245, 10**13 + 17):
        assert deserialize_message(clock.encode(t, []), Clock) == cv.clock_msg(t)
        p = RNG.normal(size=3)
        assert (deserialize_message(cv.encode_stroke_power(power, t, p[:2], p[2]), Vector3Stamped)
                == cv.fill_stroke_power(Vector3Stamped(), t, p[:2], p[2]))
        applied = RNG.normal(size=5)
        unlimited = applied.copy()
        unlimited[[1, 3]] *= 1.5
        for enc, fill in ((cv.encode_wing_command, cv.fill_wing_command),
                          (cv.encode_wing_command_unlimited, cv.fill_wing_command_unlimited)):
            got = deserialize_message(enc(cmd, t, applied, unlimited), JointState)
            assert got == fill(JointState(), t, applied, unlimited)
            assert list(got.effort) == [0.0, 1.0, 0.0, 1.0, 0.0] and list(got.velocity) == []


@pytest.mark.parametrize("frame", ["body", "", "abcd", "abcde"])
def test_wrench_and_joint_readers_read_what_deserialization_reads(frame):
    for names in ([], ["a"], ["ab", "abcde", "x"], list(cv.WING_JOINT_NAMES)):
        for n in (0, 1, 6):
            w = cv.fill_wrench(WrenchStamped(), int(RNG.integers(0, 10**13)), RNG.normal(size=6), frame)
            got, ref = cv.wrench_from_cdr(serialize_message(w)), cv.wrench_from_msg(w)
            assert got[:2] == ref[:2] and np.array_equal(got[2], ref[2]) and np.array_equal(got[3], ref[3])
            j = JointState(name=names, position=RNG.normal(size=n).tolist(), effort=[1.0])
            j.header.frame_id = frame
            j.header.stamp.sec = 7
            t, p = cv.joint_positions_from_cdr(serialize_message(j))
            assert t == 7_000_000_000 and np.array_equal(p, np.array(j.position, float))


def test_encode_many_is_encode_per_message():
    for tmpl in (cv.state_template(), cv.wing_joints_template(), cv.wrench_template(), cv.imu_template()):
        for m in (1, 4, 11):
            t = RNG.integers(0, 10**13, size=m)
            t[0] = -1_000_000_001 if m > 1 else t[0]       # a stamp before t = 0: seconds -2, 999999999 ns
            v = RNG.normal(size=(m, tmpl.n)) * 10.0 ** RNG.integers(-300, 300, size=(m, tmpl.n))
            v[0, 0] = -0.0
            v[-1, -1] = np.nan
            got = tmpl.encode_many(t, v)
            assert got == [tmpl.encode(a, b) for a, b in zip(t.tolist(), v.tolist())]
            assert all(isinstance(g, bytes) and len(g) == len(tmpl.template) for g in got)


def test_diagnostics_round_trip():
    arr = cv.diagnostic_array(5, "physics", "lockstep", "warn", "timeout", {"stroke": 3, "missing": "wing_command"})
    (d,) = cv.diagnostic_from_msg(arr)
    assert d["name"] == "flap_ros/physics/lockstep" and d["level"] == 1 and d["values"]["stroke"] == "3"
