"""bag_reader: decoding, ordering, per-topic arrays, missing topics, reading without rclpy.

The bags here are written by mcap-ros2-support's own (pure Python, zstd) writer, independent of
flap_ros' writer, so the reader is checked against a second implementation; the schema text is
the rosbag2 concatenation built from the installed .msg files.
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from flap_ros.bags import reader as br

REPO = Path(__file__).resolve().parents[2]
N = 50
JOINTS = ["phi_R", "theta_R", "eta_R", "phi_L", "theta_L", "eta_L"]

TOPIC_TYPES = {
    "/flap/state": "nav_msgs/msg/Odometry",
    "/flap/haltere": "sensor_msgs/msg/Imu",
    "/flap/wing_angles": "sensor_msgs/msg/JointState",
    "/flap/aero_wrench": "geometry_msgs/msg/WrenchStamped",
    "/flap/wind": "geometry_msgs/msg/Vector3Stamped",
    "/flap/kick": "geometry_msgs/msg/TwistStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def _definition(type_name: str) -> str:
    try:
        from flap_ros.ros.msg_definitions import InterfaceNotFoundError, full_message_definition
    except ImportError as exc:  # pragma: no cover
        pytest.skip(f"message definitions unavailable: {exc}")
    try:
        return full_message_definition(type_name)
    except InterfaceNotFoundError as exc:
        pytest.skip(f"ROS interface files not installed: {exc}")


def _hdr(i: int, frame: str) -> dict:
    sec, nsec = divmod(i * 1_000_000, 1_000_000_000)
    return {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame}


def _v(x, y, z) -> dict:
    return {"x": float(x), "y": float(y), "z": float(z)}


def expected_odometry(i: int) -> dict:
    a = 0.01 * i
    return {"position": (0.01 * i, -0.02 * i, 0.5), "quat": (0.0, 0.0, math.sin(a / 2), math.cos(a / 2)),
            "linear": (0.1 * i, 0.2 * i, 0.3 * i), "angular": (-0.5 * i, 0.25, 0.0)}


def reference_messages(i: int) -> dict:
    """One message per topic for step ``i`` (as dicts for mcap_ros2's encoder)."""
    e = expected_odometry(i)
    cov = [0.0] * 36
    imu_cov = [-1.0 if i % 2 else 0.0] + [0.0] * 8
    names = JOINTS if i != 10 else JOINTS[:3]
    vel = [] if i == 20 else [0.1 * i + k for k in range(len(names))]
    return {
        "/flap/state": {"header": _hdr(i, "world"), "child_frame_id": "body",
                        "pose": {"pose": {"position": _v(*e["position"]),
                                          "orientation": dict(zip("xyzw", e["quat"]))}, "covariance": cov},
                        "twist": {"twist": {"linear": _v(*e["linear"]), "angular": _v(*e["angular"])},
                                  "covariance": cov}},
        "/flap/haltere": {"header": _hdr(i, "body"), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                          "orientation_covariance": imu_cov, "angular_velocity": _v(i, -i, 0.5 * i),
                          "angular_velocity_covariance": [0.0] * 9,
                          "linear_acceleration": _v(0, 0, 9.81), "linear_acceleration_covariance": [0.0] * 9},
        "/flap/wing_angles": {"header": _hdr(i, ""), "name": names,
                              "position": [0.01 * i * (k + 1) for k in range(len(names))],
                              "velocity": vel, "effort": []},
        "/flap/aero_wrench": {"header": _hdr(i, "body"),
                              "wrench": {"force": _v(0, 0, 1e-3 * i), "torque": _v(1e-6 * i, 0, 0)}},
        "/flap/wind": {"header": _hdr(i, "world"), "vector": _v(0.1 * i, 0, 0)},
        "/flap/kick": {"header": _hdr(i, "body"), "twist": {"linear": _v(0.03, 0, 0), "angular": _v(0, 5.0, 0)}},
        "/clock": {"clock": {"sec": 0, "nanosec": i * 1_000_000}},
        "/diagnostics": {"header": _hdr(i, ""), "status": [
            {"level": 0, "name": "physics", "message": "ok", "hardware_id": "sim",
             "values": [{"key": "step", "value": str(i)}]},
            {"level": 1 if i == 7 else 0, "name": "lockstep", "message": "timeout" if i == 7 else "",
             "hardware_id": "", "values": []}]},
    }


def write_reference_bag(path: Path, n: int = N, chunk_size: int = 1024 * 1024, compression: str = "zstd",
                        topics: dict | None = None) -> list[tuple[str, int, int]]:
    """Write an MCAP with mcap-ros2-support; returns the (topic, step, log_time) written, in order."""
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    topics = topics or TOPIC_TYPES
    comp = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE, "lz4": CompressionType.LZ4}[compression]
    written = []
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=comp)
        schemas = {t: w.register_msgdef(ty, _definition(ty)) for t, ty in topics.items()}
        for i in range(n):
            msgs = reference_messages(i)
            for k, topic in enumerate(topics):
                log = 1_000_000_000 + i * 1_000_000 + k
                w.write_message(topic, schemas[topic], msgs[topic], log_time=log, publish_time=log - 5,
                                sequence=i)
                written.append((topic, i, log))
        w.finish()
    return written


@pytest.fixture(scope="module")
def ref_bag(tmp_path_factory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("ref") / "ref.mcap"
    return path, write_reference_bag(path)


def test_messages_in_log_time_order_with_content(ref_bag):
    path, written = ref_bag
    with br.open_bag(path) as bag:
        assert bag.recovery.complete and bag.recovery.warning is None
        assert bag.message_count == len(written)
        assert {t: i.type for t, i in bag.topics.items()} == TOPIC_TYPES
        assert all(i.message_count == N for i in bag.topics.values())
        got = [(m.topic, m.sequence, m.log_time_ns) for m in bag.messages(decode=False)]
        assert got == written
        assert [m.publish_time_ns for m in bag.messages("/clock")] == [x[2] - 5 for x in written if x[0] == "/clock"]
        window = list(bag.messages("/flap/wind", start_ns=1_010_000_000, end_ns=1_020_000_000))
        assert [m.sequence for m in window] == list(range(10, 20))
        assert bag.start_time_ns == written[0][2] and bag.end_time_ns == written[-1][2]


def test_odometry_arrays(ref_bag):
    with br.open_bag(ref_bag[0]) as bag:
        o = br.odometry(bag, "/flap/state")
    assert len(o) == N and (o.frame_id, o.child_frame_id) == ("world", "body") and o.notes == ()
    exp = [expected_odometry(i) for i in range(N)]
    np.testing.assert_allclose(o.position_m, [e["position"] for e in exp])
    np.testing.assert_allclose(o.quat_xyzw, [e["quat"] for e in exp])
    np.testing.assert_allclose(o.linear_m_s, [e["linear"] for e in exp])
    np.testing.assert_allclose(o.angular_rad_s, [e["angular"] for e in exp])
    np.testing.assert_array_equal(o.stamp_ns, np.arange(N) * 1_000_000)
    np.testing.assert_allclose(o.t_s, np.arange(N) * 1e-3)
    assert o.log_time_ns.dtype == np.int64 and o.log_time_ns[0] == 1_000_000_000


def test_imu_joint_wrench_vector_twist_clock_diagnostics(ref_bag):
    with br.open_bag(ref_bag[0]) as bag:
        imu = br.imu(bag, "/flap/haltere")
        js = br.joint_state(bag, "/flap/wing_angles")
        wr = br.wrench_stamped(bag, "/flap/aero_wrench")
        wind = br.vector3_stamped(bag, "/flap/wind")
        kick = br.twist_stamped(bag, "/flap/kick")
        clk = br.clock(bag)
        diag = br.diagnostics(bag)
        assert isinstance(br.extract(bag, "/flap/state"), br.OdometrySeries)
    i = np.arange(N)
    np.testing.assert_allclose(imu.angular_velocity_rad_s, np.c_[i, -i, 0.5 * i])
    assert np.isnan(imu.quat_xyzw[1::2]).all() and (imu.quat_xyzw[::2, 3] == 1.0).all()
    assert imu.frame_id == "body"
    assert js.names == tuple(JOINTS) and js.position.shape == (N, 6)
    assert np.isnan(js.position[10, 3:]).all() and np.isfinite(js.position[10, :3]).all()
    np.testing.assert_allclose(js.position[5], [0.05 * (k + 1) for k in range(6)])
    assert np.isnan(js.velocity[20]).all() and np.isnan(js.effort).all()
    assert js.column("eta_L") == 5
    with pytest.raises(KeyError, match="phi_X"):
        js.column("phi_X")
    np.testing.assert_allclose(wr.force_N[:, 2], 1e-3 * i)
    np.testing.assert_allclose(wr.torque_N_m[:, 0], 1e-6 * i)
    np.testing.assert_allclose(wind.vector[:, 0], 0.1 * i)
    assert wind.frame_id == "world" and kick.frame_id == "body"
    np.testing.assert_allclose(kick.angular_rad_s, np.tile([0, 5.0, 0], (N, 1)))
    np.testing.assert_array_equal(clk.stamp_ns, i * 1_000_000)
    assert len(diag) == 2 * N
    bad = [d for d in diag if d["level"] != 0]
    assert len(bad) == 1 and bad[0]["name"] == "lockstep" and bad[0]["message"] == "timeout"
    assert bad[0]["stamp_ns"] == 7_000_000
    assert diag[2 * 3]["values"] == {"step": "3"}


def test_missing_topics_are_named(ref_bag):
    with br.open_bag(ref_bag[0]) as bag:
        assert bag.missing(["/flap/state", "/flap/command", "/flap/power"]) == ["/flap/command", "/flap/power"]
        with pytest.raises(br.MissingTopicError) as err:
            bag.require(["/flap/state", "/flap/command"])
        assert err.value.missing == ["/flap/command"] and "/flap/state" in err.value.available
        assert "/flap/command" in str(err.value) and "available" in str(err.value)
        with pytest.raises(br.MissingTopicError, match="/flap/command"):
            br.odometry(bag, "/flap/command")
        with pytest.raises(br.MissingTopicError):
            list(bag.messages(["/flap/state", "/nope"]))
        arrays, missing = br.extract_topics(bag, ["/flap/state", "/flap/command"])
        assert list(arrays) == ["/flap/state"] and missing == ["/flap/command"]
        with pytest.raises(TypeError, match="carries nav_msgs/msg/Odometry"):
            br.imu(bag, "/flap/state")


def test_bag_directory_and_metadata_problems(tmp_path):
    d = tmp_path / "bag"
    d.mkdir()
    written = write_reference_bag(d / "bag_0.mcap", n=5, topics={"/flap/state": TOPIC_TYPES["/flap/state"]})
    with br.open_bag(d) as bag:          # no metadata.yaml, as a killed `ros2 bag record` leaves it
        assert bag.message_count == len(written)
        assert not bag.recovery.complete and "no metadata.yaml" in bag.recovery.warning
    (d / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap", "relative_file_paths": ["bag_0.mcap"],
        "message_count": 5}}))
    with br.open_bag(d) as bag:
        assert bag.recovery.complete and bag.metadata["message_count"] == 5


@pytest.mark.parametrize("content", [b"", b"\x89MCA", b"not an mcap file at all", b"\x89MCAP0\r\n",
                                     b"\x89MCAP0\r\n\x01\xff\x00\x00\x00\x00\x00\x00\x00"])
def test_nothing_readable_raises(tmp_path, content):
    p = tmp_path / "x.mcap"
    p.write_bytes(content)
    with pytest.raises(br.BagReadError):
        br.open_bag(p)


def test_missing_paths_raise(tmp_path):
    with pytest.raises(br.BagReadError, match="no such bag"):
        br.open_bag(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(br.BagReadError, match="no .mcap"):
        br.open_bag(tmp_path / "empty")


def test_reader_works_without_rclpy(ref_bag):
    """Reading and extraction import neither rclpy nor any *_msgs package."""
    script = textwrap.dedent(f"""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                top = name.split('.')[0]
                if top in ('rclpy', 'rosidl_runtime_py', 'ament_index_python') or top.endswith('_msgs') \\
                        or top.endswith('_interfaces'):
                    raise ImportError('blocked: ' + name)
                return None
        sys.meta_path.insert(0, Block())
        sys.path.insert(0, {str(REPO)!r})
        from flap_ros.bags.reader import open_bag, odometry, diagnostics
        with open_bag({str(ref_bag[0])!r}) as bag:
            o = odometry(bag, '/flap/state')
            print(bag.message_count, len(o), len(diagnostics(bag)))
        print(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy' or m.endswith('_msgs')))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    counts, mods = out.stdout.strip().splitlines()
    assert counts == f"{len(ref_bag[1])} {N} {2 * N}" and mods == "[]"
