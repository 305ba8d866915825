"""The visualizer through real DDS and a real bag: one short kicked flight of ``flap-ros sim``'s runner, its
``flap/markers`` and ``flap/aero_wrench/{left,right}`` read back with the independent rosbags library (types from
the bag's own schema text).

- every state sample is drawn once, frame ``world``, stamped with the sample time;
- each wing's triangle corners are the planform points (the insect's blade-element outline) carried by the
  recorded joint angles and CoM pose, computed here from the frame definitions (eq. 2.4-2.11), to 1e-9 m;
- the body marker sits at the recorded CoM pose and its size is the inertia ellipsoid of Table 2.1;
- the kick arrow is there while the kick acts (one stroke from its stamp) and deleted otherwise;
- the wings' wrenches mirror each other before the kick (symmetric hover) and they plus the body's own
  aerodynamic load give the recorded total; ``flap-ros analyze``'s per-wing stroke means agree with means
  taken here from the decoded messages, and its per-wing powers with ``/flap/stroke_power``.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")
pytest.importorskip("rosbags")

from flap_ros.ros.sim import run_simulation  # noqa: E402

T = 1.0 / 139.0
DOMAIN = 160 + os.getpid() % 40
KICK_STROKE = 3


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _R_SW(side, phi, theta, eta):
    """frames.py's definition, written out: left Rz(-phi) Rx(theta) Ry(-eta); right Rz(phi) Rx(-theta) Ry(-eta) Rx(pi)."""
    if side == "left":
        return _rot("z", -phi) @ _rot("x", theta) @ _rot("y", -eta)
    return _rot("z", phi) @ _rot("x", -theta) @ _rot("y", -eta) @ _rot("x", math.pi)


def _R_quat(w, x, y, z):
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from rosbags.highlevel import AnyReader

    d = tmp_path_factory.mktemp("visualizer")
    sc = d / "kick.yaml"
    sc.write_text(yaml.safe_dump({"name": "viz_kick", "description": "test", "source": "tests/ros/test_visualizer.py",
                                  "strokes": 6, "seed": 1,
                                  "events": [{"kind": "velocity_kick", "at_stroke": KICK_STROKE,
                                              "delta_v_m_s": [0.03, 0.0, 0.0]}]}))
    r = run_simulation(str(sc), bag=d / "bag", domain_id=DOMAIN, view=True)
    assert r.exit_code == 0, r.report["reason"]
    out: dict[str, list] = {}
    with AnyReader([d / "bag"]) as reader:
        for c, t, raw in reader.messages():
            if c.topic in ("/flap/markers", "/flap/state", "/flap/wing_joints", "/flap/aero_wrench",
                           "/flap/aero_wrench/left", "/flap/aero_wrench/right", "/flap/applied/velocity_kick"):
                out.setdefault(c.topic, []).append(reader.deserialize(raw, c.msgtype))
    out["_bag"] = d / "bag"
    return out


def _ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _by_stamp(msgs):
    return {_ns(m.header.stamp): m for m in msgs}


def _markers(arr) -> dict:
    return {(m.ns, m.id): m for m in arr.markers}


def test_markers_are_state_samples_in_world_in_order(flight):
    arrays = flight["/flap/markers"]
    stamps = [_ns(a.markers[0].header.stamp) for a in arrays]
    assert len(stamps) > 0.5 * len(flight["/flap/state"])
    assert set(stamps) <= set(_by_stamp(flight["/flap/state"])) and stamps == sorted(set(stamps))
    for a in arrays:
        assert {m.header.frame_id for m in a.markers} == {"world"}
        assert len({_ns(m.header.stamp) for m in a.markers}) == 1


def test_every_state_sample_is_drawn_once(flight):
    stamps = [_ns(a.markers[0].header.stamp) for a in flight["/flap/markers"]]
    assert sorted(stamps) == sorted(_by_stamp(flight["/flap/state"]))


def test_the_recorder_waits_for_the_visualizers_count(flight):
    """The visualizer's final ``run`` diagnostic counts its arrays; the recorder writes that count with the physics'
    into the bag and closes only once it holds them all: published == received == recorded for the markers."""
    import json

    meta = yaml.safe_load((flight["_bag"] / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    published = json.loads(custom["flap_ros.published_counts"])
    received = json.loads(custom["flap_ros.received_counts"])
    n = len(flight["/flap/markers"])
    assert published["/flap/markers"] == received["/flap/markers"] == n
    assert published["/flap/state"] == len(flight["/flap/state"])


def test_wing_triangles_are_the_planform_at_the_recorded_angles(flight):
    from flap_ros.core.insect_model import wing_geometry
    from flap_ros.core.params import load_insect

    insect = load_insect()
    m = insect.morphology
    wg = wing_geometry(insect, 12)                     # the visualizer's default wing_stations
    # the outline points of the strips, in the wing frame (bee_view's documented layout)
    pts = [(0.5 * (wg.x_le_m[0] + wg.x_te_m[0]), wg.root_m, 0.0)]
    for i in range(wg.r_m.size):
        pts += [(wg.x_le_m[i], wg.r_m[i], 0.0), (wg.x_te_m[i], wg.r_m[i], 0.0)]
    pts.append((0.5 * (wg.x_le_m[-1] + wg.x_te_m[-1]), wg.tip_m, 0.0))
    pts = np.array(pts)
    beta = math.radians(insect.hover_kinematics.body_pitch_deg + insect.hover_kinematics.stroke_plane_deg)
    R_BS = _rot("y", beta)
    states, joints = _by_stamp(flight["/flap/state"]), _by_stamp(flight["/flap/wing_joints"])
    checked = 0
    for arr in flight["/flap/markers"][::7]:
        mk = _markers(arr)
        t = _ns(arr.markers[0].header.stamp)
        po = states[t].pose.pose
        p = np.array([po.position.x, po.position.y, po.position.z])
        R_WB = _R_quat(po.orientation.w, po.orientation.x, po.orientation.y, po.orientation.z)
        ang = np.array(joints[t].position[:6])
        for k, side in enumerate(("left", "right")):
            h = np.array([m.hinge_B_m[0], (1 if side == "left" else -1) * m.hinge_B_m[1], m.hinge_B_m[2]])
            R_BW = R_BS @ _R_SW(side, *ang[3 * k:3 * k + 3])
            world = p + (h + pts @ R_BW.T) @ R_WB.T
            got = np.array([[q.x, q.y, q.z] for q in mk[("wing", k)].points]).reshape(-1, 3)
            assert mk[("wing", k)].type == 11                      # TRIANGLE_LIST
            assert got.shape[0] % 3 == 0 and got.shape[0] >= 3 * (2 * wg.r_m.size)
            # every corner is one of the planform points, and every planform point is used
            d = np.linalg.norm(got[:, None, :] - world[None, :, :], axis=2)
            assert d.min(axis=1).max() < 1e-9
            assert d.min(axis=0).max() < 1e-9
            checked += 1
    assert checked >= 10


def test_body_marker_sits_at_the_recorded_com_pose(flight):
    from flap_ros.core.params import load_insect

    m = load_insect().morphology
    Ixx, Iyy, Izz = m.body_inertia_B_kg_m2
    semi = np.sqrt(5 / (2 * m.body_mass_kg) * np.array([Iyy + Izz - Ixx, Ixx + Izz - Iyy, Ixx + Iyy - Izz]))
    states = _by_stamp(flight["/flap/state"])
    for arr in flight["/flap/markers"]:
        b = _markers(arr)[("body", 0)]
        po = states[_ns(b.header.stamp)].pose.pose
        assert b.type == 2                                            # SPHERE (scaled: the ellipsoid)
        assert [b.pose.position.x, b.pose.position.y, b.pose.position.z] == \
            pytest.approx([po.position.x, po.position.y, po.position.z], abs=1e-12)
        q = np.array([b.pose.orientation.w, b.pose.orientation.x, b.pose.orientation.y, b.pose.orientation.z])
        q0 = np.array([po.orientation.w, po.orientation.x, po.orientation.y, po.orientation.z])
        assert abs(abs(q @ q0) - 1.0) < 1e-12
        assert [b.scale.x, b.scale.y, b.scale.z] == pytest.approx(2 * semi, rel=1e-12)


def test_the_kick_arrow_shows_while_the_kick_acts(flight):
    (kick,) = flight["/flap/applied/velocity_kick"]
    t_k = _ns(kick.header.stamp)
    shown, hidden = [], []
    for arr in flight["/flap/markers"]:
        a = _markers(arr)[("perturbation", 0)]
        t = _ns(a.header.stamp)
        (shown if a.action == 0 else hidden).append(t)
        if a.action == 0:                                   # ADD: from the CoM along the kick (body x in world)
            p0, p1 = (np.array([q.x, q.y, q.z]) for q in a.points)
            assert np.linalg.norm(p1 - p0) == pytest.approx(0.0152, rel=1e-9)   # one wing length
    assert shown and hidden
    assert all(t_k <= t <= t_k + round(T * 1e9) for t in shown)
    assert all(not (t_k + 1 < t <= t_k + round(T * 1e9)) for t in hidden)
    assert len(shown) >= 10                                  # the whole stroke after the kick (10 samples + 1 ns one)


def test_each_wing_load_mirrors_the_other_in_hover_and_they_sum_to_the_total(flight):
    tot, left, right = (_by_stamp(flight[k]) for k in ("/flap/aero_wrench", "/flap/aero_wrench/left",
                                                       "/flap/aero_wrench/right"))
    assert set(tot) == set(left) == set(right)
    v = lambda m: np.array([m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,  # noqa: E731
                            m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z])
    mirror = np.array([1, -1, 1, -1, 1, -1])
    W = 3.85e-3
    for t in sorted(tot):
        assert left[t].header.frame_id == right[t].header.frame_id == "body"
        if t < KICK_STROKE * T * 1e9:                        # symmetric kinematics, no lateral motion
            assert v(left[t]) == pytest.approx(mirror * v(right[t]), abs=1e-9 * W)
        # what is not the wings' is the body's own load: small (a slow body) beside the wings'
        rest = v(tot[t]) - v(left[t]) - v(right[t])
        assert np.linalg.norm(rest[:3]) < 0.02 * W


def test_analyze_reports_each_wings_stroke_mean_lift_and_power(flight):
    from flap_ros.bags import reader as br
    from flap_ros.bags.metrics import analyze_bag

    with br.open_bag(flight["_bag"]) as bag:
        wl = analyze_bag(bag).report["wing_loads"]
    assert wl["strokes"] == 6
    states = _by_stamp(flight["/flap/state"])
    power = {round(_ns(m.header.stamp) / (T * 1e9)): m.vector for m in _stroke_power(flight)}
    for side in ("left", "right"):
        msgs = _by_stamp(flight[f"/flap/aero_wrench/{side}"])
        for row in wl["per_stroke"]:
            n = row["stroke"]
            # the stroke's 10 regular samples (n T, (n+1) T], world z of the force
            ts = [round((n + k / 10) * T * 1e9) for k in range(1, 11)]
            lift = []
            for t in ts:
                t_msg = min(msgs, key=lambda u: abs(u - t))        # (not the post-kick sample 1 ns later)
                assert abs(t_msg - t) <= 1
                po = states[t_msg].pose.pose.orientation
                f = msgs[t_msg].wrench.force
                lift.append((_R_quat(po.w, po.x, po.y, po.z) @ [f.x, f.y, f.z])[2])
            assert row[f"{side}_lift_N"] == pytest.approx(np.mean(lift), rel=1e-9)
            assert row[f"{side}_power_w"] == getattr(power[n], "x" if side == "left" else "y")
    both = wl["left"]["mean_lift_N"] + wl["right"]["mean_lift_N"]
    assert both == pytest.approx(3.85e-3, rel=0.05)           # the wings hold the weight up (a trimmed hover)


def _stroke_power(flight):
    from rosbags.highlevel import AnyReader

    with AnyReader([flight["_bag"]]) as reader:
        con = [c for c in reader.connections if c.topic == "/flap/stroke_power"]
        return [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=con)]


def test_the_encoder_writes_what_marker_array_builds():
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from flap_ros.core.bee_view import ActivePerturbations, BeeShape, scene
    from flap_ros.ros.markers import MarkerEncoder, marker_array

    shape = BeeShape.from_insect()
    rng = np.random.default_rng(4)
    pert = ActivePerturbations()
    pert.add_kick(0.01, [0.03, 0, 0], [0, 5.0, 0])
    pert.add_wind(0.0, [0.2, -0.1, 0.0])
    enc = None
    for t in (0.0, 0.0105, 0.05):                    # wind only; kick, wind; wind
        q = rng.normal(size=4)
        sc = scene(shape, t, rng.normal(size=3), q / np.linalg.norm(q), rng.normal(size=6),
                   aero_force_B=rng.normal(size=3) * 1e-3, trail_W=rng.normal(size=(50, 3)), perturbations=pert)
        enc = enc or MarkerEncoder(sc.wings["left"].size // 3, sc.stroke_plane.size // 3, 50)
        got = deserialize_message(enc.encode(sc), MarkerArray)
        ref = deserialize_message(serialize_message(marker_array(sc)), MarkerArray)
        assert got == ref
    with pytest.raises(ValueError, match="layout"):
        enc.encode(scene(shape, 0.0, np.zeros(3), [1, 0, 0, 0], np.zeros(6), trail_W=np.zeros((49, 3))))


_MARKER_SUB = f"""
import json, sys, time
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
from flap_ros.ros.dds_env import apply_dds_environment
apply_dds_environment()
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray
n, timeout_s = int(sys.argv[1]), float(sys.argv[2])
rclpy.init(args=sys.argv)
node = rclpy.create_node("marker_sub")
got = []
node.create_subscription(MarkerArray, "/flap/markers", lambda m: got.append(
    [m.markers[0].header.stamp.sec * 1_000_000_000 + m.markers[0].header.stamp.nanosec, len(m.markers),
     len(m.markers[1].points)]), QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
print("READY", flush=True)
end = time.monotonic() + timeout_s
while time.monotonic() < end and len(got) < n:
    rclpy.spin_once(node, timeout_sec=0.05)
print("RESULT " + json.dumps(got), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def test_flap_ros_play_republishes_the_markers(flight, tmp_path):
    import json
    import sys

    from flap_ros.ros.launcher import Launcher, NodeSpec

    rec = flight["/flap/markers"]
    want = [[_ns(a.markers[0].header.stamp), len(a.markers), len(a.markers[1].points)] for a in rec]
    with Launcher(tmp_path / "logs", domain_id=DOMAIN) as launch:
        sub = launch.start(NodeSpec(command=[sys.executable, "-c", _MARKER_SUB, str(len(want)), "90"],
                                    use_sim_time=None, label="subscriber"))
        sub.wait_for_output("READY", timeout_s=30)
        player = launch.start(NodeSpec(command=[sys.executable, "-m", "flap_ros.cli.main", "play", str(flight["_bag"]),
                                                "--json", "--topics", "/flap/markers", "--rate", "4",
                                                "--wait-for-subscribers", "30"], use_sim_time=None, label="player"))
        got = json.loads(sub.wait_for_output(r"RESULT (.*)\n", timeout_s=120).group(1))
        assert player.popen.wait(timeout=60) == 0, player.stderr()
    assert got == want                     # every recorded array, in order, with its markers
