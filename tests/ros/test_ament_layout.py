"""The ament_python layout, proven end to end: build the package with colcon into a temporary
workspace, resolve the executables through ament_index_python exactly as ``ros2 run`` does, and
run the installed topic_probe with ``--ros-args -p use_sim_time:=true -r __ns:=/test``.

colcon's console output is kept out of the test log unless the build fails.
"""
from __future__ import annotations

import ast
import filecmp
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from flap_ros.ros.launcher import Launcher, NodeSpec, resolve_executable, wait_for_matched  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PACKAGE = "flap_ros"


def node_executables() -> dict[str, str]:
    """NODE_EXECUTABLES of setup.py, read without running setup.py."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "NODE_EXECUTABLES":
            return ast.literal_eval(node.value)
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "NODE_EXECUTABLES" for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError("NODE_EXECUTABLES not found in setup.py")


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> dict:
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        pytest.skip("colcon not in the venv (pip install colcon-common-extensions 'setuptools<80')")
    ws = tmp_path_factory.mktemp("colcon_ws")
    env = dict(os.environ, COLCON_HOME=str(ws / "colcon_home"))  # no user defaults (symlink-install...)
    cmd = [str(colcon), "--log-base", str(ws / "log"), "build", "--base-paths", str(REPO),
           "--build-base", str(ws / "build"), "--install-base", str(ws / "install")]
    t0 = time.monotonic()
    out = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    elapsed = time.monotonic() - t0
    if out.returncode != 0:
        pytest.fail(f"colcon build failed after {elapsed:.1f} s (exit {out.returncode}):\n"
                    f"{' '.join(cmd)}\n--- stdout ---\n{out.stdout}\n--- stderr ---\n{out.stderr}")
    prefix = ws / "install" / PACKAGE               # colcon's default isolated install layout
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    print(f"colcon build of {PACKAGE}: {elapsed:.2f} s")
    return {"prefix": prefix, "site": site, "build_s": elapsed}


@pytest.fixture
def sourced(install, monkeypatch) -> dict:
    """What ``source install/setup.bash`` does for this package: AMENT_PREFIX_PATH and PYTHONPATH."""
    def prepend(var: str, value: Path) -> str:
        old = os.environ.get(var, "")
        return str(value) + (os.pathsep + old if old else "")

    monkeypatch.setenv("AMENT_PREFIX_PATH", prepend("AMENT_PREFIX_PATH", install["prefix"]))
    monkeypatch.setenv("PYTHONPATH", prepend("PYTHONPATH", install["site"]))
    return install


def test_installed_layout(install):
    prefix = install["prefix"]
    marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file(), "resource marker not installed"
    share = prefix / "share" / PACKAGE
    assert filecmp.cmp(share / "package.xml", REPO / "package.xml", shallow=False)
    config = [p.relative_to(REPO) for p in (REPO / "config").rglob("*") if p.is_file()]
    assert config, "config/ is empty?"
    missing = [str(c) for c in config if not (share / c).is_file()]
    assert not missing, f"config files not installed in share/{PACKAGE}: {missing}"
    assert all(filecmp.cmp(share / c, REPO / c, shallow=False) for c in config)
    assert (share / "config" / "dds" / "localhost_fastdds.xml").is_file()
    for exe in node_executables():
        p = prefix / "lib" / PACKAGE / exe
        assert p.is_file() and os.access(p, os.X_OK), f"{exe} not installed as lib/{PACKAGE}/{exe}"
    assert (install["site"] / PACKAGE / "nodes" / "topic_probe.py").is_file()


def test_resolved_the_way_ros2_run_does(sourced):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory

    prefix = sourced["prefix"]
    assert Path(get_package_prefix(PACKAGE)) == prefix
    assert Path(get_package_share_directory(PACKAGE)) == prefix / "share" / PACKAGE
    execs = node_executables()
    assert "topic_probe" in execs
    for exe in execs:
        assert resolve_executable(exe) == prefix / "lib" / PACKAGE / exe


@pytest.fixture
def ros_node():
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("ament_layout_test", context=ctx)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def test_installed_topic_probe_runs_and_counts(sourced, ros_node, tmp_path):
    from nav_msgs.msg import Odometry

    prefix = sourced["prefix"]
    where = subprocess.run([sys.executable, "-c", "import flap_ros; print(flap_ros.__file__)"],
                           capture_output=True, text=True, timeout=60, env=dict(os.environ), cwd=tmp_path)
    assert where.stdout.strip().startswith(str(sourced["site"])), "the installed package is not the one imported"
    with Launcher(tmp_path / "logs") as launch:
        probe = launch.start(NodeSpec("topic_probe", namespace="/test",
                                      params={"topic": "flap/state", "type": "nav_msgs/msg/Odometry",
                                              "period_s": 0.25}))
        assert probe.argv[0] == str(prefix / "lib" / PACKAGE / "topic_probe")
        assert probe.argv[1:] == ["--ros-args", "-r", "__ns:=/test", "-p", "use_sim_time:=true",
                                  "-p", "topic:=flap/state", "-p", "type:=nav_msgs/msg/Odometry",
                                  "-p", "period_s:=0.25"]
        pub = ros_node.create_publisher(Odometry, "/test/flap/state", 10)
        wait_for_matched([pub], timeout_s=30)
        time.sleep(0.2)
        for i in range(30):
            msg = Odometry()
            msg.pose.pose.position.x = float(i)
            pub.publish(msg)
            time.sleep(0.005)
        probe.wait_for_output(r'"count": 30,', timeout_s=15)
        assert probe.stop() == 0 and probe.stopped_by == "SIGINT"
    lines = [json.loads(x) for x in probe.stdout().splitlines()]
    assert lines[0]["node"] == "/test/topic_probe" and lines[0]["topic"] == "/test/flap/state"
    assert lines[-1]["final"] and lines[-1]["count"] == 30
    assert lines[0]["sim_time_s"] == 0.0, "use_sim_time:=true without /clock must read time 0"


def test_installed_nodes_run_under_a_namespace_and_publish(sourced, ros_node, tmp_path):
    """Each flap_ros node executable, resolved via ament_index, started with
    ``--ros-args -p use_sim_time:=true -r __ns:=/test``: physics publishes /clock and its state on
    its own (t = 0 before it waits for a command), the haltere answers the state, the controller the
    readings, the gust injector the clock; the recorder writes every /test/flap topic into its bag."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from flap_ros.core.topics import TOPIC_TYPES
    from flap_ros.ros.raw_recorder import message_class

    prefix = sourced["prefix"]
    watch = {"physics": "state", "haltere": "haltere", "controller": "wing_command",
             "gust_injector": "perturbation_horizon"}
    counts = {k: 0 for k in watch.values()}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    subs = [ros_node.create_subscription(message_class(TOPIC_TYPES[k]), f"/test/flap/{t}",
                                         (lambda m, k=k: counts.__setitem__(k, counts[k] + 1)), qos)
            for k, t in (("state", "state"), ("haltere", "haltere"), ("wing_command", "wing_command"),
                         ("perturbation_horizon", "perturbation/horizon"))]
    assert subs
    bag = tmp_path / "bag"
    common = {"scenario": "hover"}
    specs = {"recorder": dict(common, bag=str(bag)), "haltere": common, "controller": common,
             "gust_injector": common,
             "physics": dict(common, strokes=6, command_timeout_s=1.0, start_settle_s=1.0, start_timeout_s=90.0,
                             start_barrier=["flap/state:1:2", "flap/haltere:1:2", "flap/wing_command:1:2",
                                            "flap/perturbation/horizon:1:2"])}
    with Launcher(tmp_path / "logs") as launch:
        procs = {name: launch.start(NodeSpec(name, namespace="/test", params=p)) for name, p in specs.items()}
        for name, p in procs.items():
            assert p.argv[0] == str(prefix / "lib" / PACKAGE / name)
            assert p.argv[1:5] == ["--ros-args", "-r", "__ns:=/test", "-p"] and p.argv[5] == "use_sim_time:=true"
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ros_node.context)
        ex.add_node(ros_node)
        deadline = time.monotonic() + 150
        while procs["physics"].running and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        for _ in range(40):
            ex.spin_once(timeout_sec=0.05)
        ex.remove_node(ros_node)
        assert procs["physics"].returncode == 0, procs["physics"].stderr()[-2000:]
        end = time.monotonic() + 15
        while procs["recorder"].running and time.monotonic() < end:
            time.sleep(0.05)
    for name, k in watch.items():
        assert counts[k] > 0, f"{name} was not seen to publish /test/flap/... ({k}): {counts}"
    assert counts["state"] == 6 * 10 + 1
    from flap_ros.bags import reader as br

    with br.open_bag(bag) as b:
        assert b.recovery.complete
        assert b.topics["/test/flap/state"].message_count == 61 and b.topics["/clock"].message_count == 7
        assert b.topics["/test/flap/wing_command"].message_count >= 1
