"""launcher: ros2run-style resolution, command lines, SIGINT->SIGTERM->SIGKILL, logs, DDS env,
reaping, discovery barriers, and the topic_probe node started through it."""
from __future__ import annotations

import json
import os
import signal
import stat
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from flap_ros.ros.dds_env import profile_path  # noqa: E402
from flap_ros.ros.launcher import (  # noqa: E402
    ExecutableNotFoundError,
    Launcher,
    MultipleExecutablesError,
    NodeExitedError,
    NodeSpec,
    format_param_value,
    resolve_executable,
    wait_for_endpoints,
    wait_for_matched,
)


def _fake_prefix(root: Path, package: str, executables: dict[str, bool]) -> Path:
    """An ament prefix with ``package`` indexed and ``{relative path: executable?}`` in lib/<pkg>."""
    marker = root / "share" / "ament_index" / "resource_index" / "packages" / package
    marker.parent.mkdir(parents=True)
    marker.write_text("")
    for rel, executable in executables.items():
        p = root / "lib" / package / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("#!/bin/sh\necho hi\n")
        if executable:
            p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return root


def test_resolve_like_ros2_run(tmp_path, monkeypatch):
    prefix = _fake_prefix(tmp_path / "ws", "fakepkg", {"probe": True, "data.txt": False,
                                                      ".hidden/probe2": True, "tools/probe3": True})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert resolve_executable("probe", "fakepkg") == prefix / "lib" / "fakepkg" / "probe"
    assert resolve_executable("probe3", "fakepkg") == prefix / "lib" / "fakepkg" / "tools" / "probe3"
    with pytest.raises(ExecutableNotFoundError, match="data.txt"):
        resolve_executable("data.txt", "fakepkg")           # not executable: not a match
    with pytest.raises(ExecutableNotFoundError):
        resolve_executable("probe2", "fakepkg")              # hidden directories are skipped


def test_two_matches_are_refused(tmp_path, monkeypatch):
    prefix = _fake_prefix(tmp_path / "ws", "fakepkg", {"probe": True, "sub/probe": True})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    with pytest.raises(MultipleExecutablesError, match="multiple executables"):
        resolve_executable("probe", "fakepkg")


def test_fallback_to_the_venv_bin(tmp_path, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(_fake_prefix(tmp_path / "ws", "otherpkg", {})))
    assert resolve_executable("python", "not_indexed_pkg") == Path(sys.prefix) / "bin" / "python"
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    with pytest.raises(ExecutableNotFoundError) as err:
        resolve_executable("no_such_exe_anywhere", "flap_ros")
    assert "ament prefix of flap_ros" in str(err.value) and str(Path(sys.prefix) / "bin") in str(err.value)
    with pytest.raises(ValueError, match="not a path"):
        resolve_executable("bin/python")


@pytest.mark.parametrize("value, text", [
    (True, "true"), (False, "false"), (3, "3"), (1.0, "1.0"), (2.5e-3, "0.0025"), (1e20, "1e+20"),
    ("/flap/state", "/flap/state"), ("nav_msgs/msg/Odometry", "nav_msgs/msg/Odometry"),
    ("1", "'1'"), ("true", "'true'"), ("", "''"), ("it's", "it's"), ("a: b", "'a: b'"),
    ([1.0, 2.0], "[1.0, 2.0]"), (["x", "y"], "[x, y]")])
def test_param_values(value, text):
    assert format_param_value(value) == text


def test_node_spec_command_line(tmp_path):
    spec = NodeSpec(command=["prog"], name="haltere", namespace="insect", remaps={"/flap/state": "/s"},
                    params={"delay_strokes": 1, "seed": "7"}, params_files=[tmp_path / "p.yaml"],
                    arguments=["--x"], log_level="warn")
    assert spec.argv() == ["prog", "--x", "--ros-args", "-r", "__node:=haltere", "-r", "__ns:=/insect",
                           "-p", "use_sim_time:=true", "-p", "delay_strokes:=1", "-p", "seed:='7'",
                           "--params-file", str(tmp_path / "p.yaml"), "-r", "/flap/state:=/s",
                           "--log-level", "warn"]
    assert NodeSpec(command=["p"], use_sim_time=None).argv() == ["p", "--ros-args"]


SIGNAL_SCRIPT = """
import signal, sys, time
mode = sys.argv[1]
if mode in ("ignore_int", "ignore_both"):
    signal.signal(signal.SIGINT, signal.SIG_IGN)
if mode == "ignore_both":
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
print("READY", flush=True)
try:
    while True:
        time.sleep(0.05)
except KeyboardInterrupt:
    print("clean exit", flush=True)
    sys.exit(0)
"""


@pytest.mark.parametrize("mode, how, code", [("obey", "SIGINT", 0), ("ignore_int", "SIGTERM", -signal.SIGTERM),
                                             ("ignore_both", "SIGKILL", -signal.SIGKILL)])
def test_stop_escalates_and_reaps(tmp_path, mode, how, code):
    with Launcher(tmp_path, sigint_timeout_s=0.5, sigterm_timeout_s=0.5) as launch:
        p = launch.start(NodeSpec(command=[sys.executable, "-c", SIGNAL_SCRIPT], arguments=[mode],
                                  label=mode, use_sim_time=None))
        p.wait_for_output(r"READY", timeout_s=20)
        t0 = time.monotonic()
        rc = p.stop(sigint_timeout_s=0.5, sigterm_timeout_s=0.5)
        assert time.monotonic() - t0 < 5
    assert (p.stopped_by, rc) == (how, code)
    assert p.returncode == code and not p.running
    if mode == "obey":
        assert "clean exit" in p.stdout()


ENV_SCRIPT = """
import json, os, sys
keys = ["FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_AUTOMATIC_DISCOVERY_RANGE",
        "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION", "ROS_LOCALHOST_ONLY", "EXTRA"]
print(json.dumps({k: os.environ.get(k) for k in keys}), flush=True)
print("to stderr", file=sys.stderr, flush=True)
print(json.dumps(sys.argv[1:]), flush=True)
"""


def test_logs_and_localhost_dds_environment(tmp_path):
    base = dict(os.environ, ROS_LOCALHOST_ONLY="1", ROS_DOMAIN_ID="99")
    with Launcher(tmp_path / "logs", env=base) as launch:
        p = launch.start(NodeSpec(command=[sys.executable, "-c", ENV_SCRIPT], label="env probe",
                                  env={"EXTRA": "yes"}, namespace="/test"))
        p.wait_for_output(r"\]\s*$", timeout_s=20)
        p.popen.wait(timeout=20)
    env_line, argv_line = p.stdout().splitlines()[:2]
    env = json.loads(env_line)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(profile_path())
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["ROS_LOCALHOST_ONLY"] is None and env["ROS_DOMAIN_ID"] == "99" and env["EXTRA"] == "yes"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert json.loads(argv_line) == ["--ros-args", "-r", "__ns:=/test", "-p", "use_sim_time:=true"]
    assert p.stderr().strip() == "to stderr"
    assert p.stdout_path == tmp_path / "logs" / "env_probe.stdout.log"


def test_context_manager_reaps_on_error_and_check_names_dead(tmp_path):
    launch = Launcher(tmp_path)
    with pytest.raises(RuntimeError, match="boom"):
        with launch:
            sleeper = launch.start(NodeSpec(command=[sys.executable, "-c", "import time; time.sleep(60)"],
                                            label="sleeper", use_sim_time=None))
            quitter = launch.start(NodeSpec(command=[sys.executable, "-c", "import sys; sys.exit(3)"],
                                            label="quitter", use_sim_time=None))
            quitter.popen.wait(timeout=20)
            with pytest.raises(NodeExitedError, match=r"quitter \(pid \d+\) exited with 3"):
                launch.check()
            raise RuntimeError("boom")
    assert sleeper.returncode is not None and sleeper.stopped_by == "SIGINT"
    with pytest.raises(ProcessLookupError):
        os.kill(sleeper.pid, 0)


@pytest.fixture
def ros_node():
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("launcher_test", context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_wait_for_endpoints_and_matched(ros_node):
    from std_msgs.msg import String

    pub = ros_node.create_publisher(String, "/launcher_test/a", 10)
    sub = ros_node.create_subscription(String, "/launcher_test/a", lambda m: None, 10)
    status = wait_for_endpoints(ros_node, publishers=["/launcher_test/a"],
                                subscribers={"/launcher_test/a": 1}, timeout_s=5)
    assert status["publishers"]["/launcher_test/a"] == 1 and status["subscribers"]["/launcher_test/a"] == 1
    assert wait_for_matched([pub, sub], timeout_s=5) < 5
    with pytest.raises(TimeoutError, match=r"/launcher_test/none: 0 of 2 publisher"):
        wait_for_endpoints(ros_node, publishers={"/launcher_test/none": 2}, timeout_s=0.2)
    lonely = ros_node.create_publisher(String, "/launcher_test/lonely", 10)
    with pytest.raises(TimeoutError, match="/launcher_test/lonely: 0 of 1 matched"):
        wait_for_matched([lonely], timeout_s=0.2)


def test_topic_probe_counts_what_it_receives(tmp_path, ros_node):
    """The probe (module form; the colcon-installed executable is tested in test_ament_layout)."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    with Launcher(tmp_path) as launch:
        probe = launch.start(NodeSpec(command=[sys.executable, "-m", "flap_ros.nodes.topic_probe"],
                                      label="probe", namespace="/test",
                                      params={"topic": "flap/state", "period_s": 0.2}))
        pub = ros_node.create_publisher(Odometry, "/test/flap/state", 10)
        wait_for_matched([pub], timeout_s=20)
        time.sleep(0.2)
        for _ in range(25):
            pub.publish(Odometry())
            time.sleep(0.005)
        probe.wait_for_output(r'"count": 25,', timeout_s=10)
        rc = probe.stop()
    assert rc == 0 and probe.stopped_by == "SIGINT"
    lines = [json.loads(x) for x in probe.stdout().splitlines()]
    assert lines[-1]["final"] is True and lines[-1]["count"] == 25
    first = lines[0]
    assert first["node"] == "/test/topic_probe" and first["topic"] == "/test/flap/state"
    assert first["type"] == "nav_msgs/msg/Odometry" and first["sim_time_s"] == 0.0  # use_sim_time, no /clock
    assert sum(x["new"] for x in lines) == 25
    assert lines[-1]["bytes"] == 25 * len(serialize_message(Odometry()))


def test_topic_probe_rejects_bad_parameters(tmp_path):
    with Launcher(tmp_path) as launch:
        probe = launch.start(NodeSpec(command=[sys.executable, "-m", "flap_ros.nodes.topic_probe"],
                                      label="bad", params={"reliability": "sometimes"}))
        assert probe.popen.wait(timeout=30) == 2
    assert "reliability must be best_effort or reliable" in probe.stderr()
