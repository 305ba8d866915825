"""The five nodes as separate processes over real (loopback) DDS, through ``flap-ros sim``'s runner.

Short scenarios (25-80 strokes) keep this file to about a minute. What is checked:

- determinism: two runs of the same scenario and seed (sensor noise on, every perturbation kind)
  give identical decoded state messages, and both equal the in-process loop
  (:func:`flap_ros.core.closed_loop.run_closed_loop`) bit for bit; the applied perturbations are
  those of the scenario, at their times;
- bad input: NaN / infinite / out-of-range / wrong-frame requests on ``/flap/inject/*`` and on
  ``/flap/perturbation/*`` are rejected with logged reasons recorded in the bag, the run goes on,
  and a good injected kick is applied;
- faults: killing the controller mid-run (physics keeps the last command, reports timeouts, the bag
  is complete); SIGKILL of the recorder (the bag reads up to the last flushed chunk, equal to the
  reference); a diverging state (physics stops, ``flap-ros sim`` exits 3 with the reason, the bag
  is closed).
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("rclpy")

from flap_ros.bags import reader as br  # noqa: E402
from flap_ros.core.closed_loop import run_closed_loop  # noqa: E402
from flap_ros.core.lockstep import stroke_stamp_ns  # noqa: E402
from flap_ros.ros.sim import run_simulation  # noqa: E402

T = 1.0 / 139.0
REPO = Path(__file__).resolve().parents[2]
#: a DDS domain of this test process: runs of other sessions on the same machine cannot cross-talk
DOMAIN = 100 + os.getpid() % 100


def write_scenario(path: Path, name: str, strokes: int, events: list, **extra) -> Path:
    data = {"name": name, "description": "test", "source": "tests/ros/test_nodes.py", "strokes": strokes,
            "seed": 3, "events": events, **extra}
    path.write_text(yaml.safe_dump(data))
    return path


ALL_KINDS = [
    {"kind": "velocity_kick", "at_stroke": 5, "delta_v_m_s": [0.03, 0.0, 0.01]},
    {"kind": "angular_velocity_kick", "at_stroke": 8, "delta_w_B_rad_s": [0.0, 5.0, 0.0]},
    {"kind": "gust_1cos", "at_stroke": 10, "duration_strokes": 3, "amplitude_m_s": 0.5, "direction_W": [-1, 0, 0]},
    {"kind": "wrench_pulse", "at_stroke": 15, "duration_s": 0.005, "torque_B_N_m": [2.2e-6, 0, 0]},
]


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError:
        return ""


def ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def state_arrays(bag_path) -> dict:
    with br.open_bag(bag_path) as bag:
        s = br.odometry(bag, "/flap/state")
        return {"stamp_ns": np.asarray(s.stamp_ns), "p": np.asarray(s.position_m), "q": np.asarray(s.quat_xyzw),
                "v": np.asarray(s.linear_m_s), "w": np.asarray(s.angular_rad_s), "complete": bag.recovery.complete}


def diagnostics(bag_path) -> list[dict]:
    with br.open_bag(bag_path) as bag:
        return br.diagnostics(bag, "/flap/diagnostics")


def test_two_runs_identical_and_equal_to_the_in_process_loop(tmp_path):
    sc = write_scenario(tmp_path / "all_kinds.yaml", "all_kinds", 25, ALL_KINDS,
                        sensor={"rate_noise_sigma_rad_s": [0.2, 0.2, 0.2], "position_noise_sigma_m": [1e-5] * 3})
    runs = [run_simulation(str(sc), bag=tmp_path / f"run{i}", domain_id=DOMAIN) for i in (1, 2)]
    for r in runs:
        assert r.exit_code == 0, r.report["reason"]
        assert r.report["timeouts"] == 0 and r.report["rejected"] == 0
        assert r.report["strokes_done"] == 25
    a, b = (state_arrays(r.bag) for r in runs)
    assert a["complete"] and b["complete"]
    # 10 per stroke, t = 0, and a post-kick sample 1 ns after each of the two kicks (msg_docs/state.md)
    assert len(a["stamp_ns"]) == 25 * 10 + 1 + 2
    assert sorted(a["stamp_ns"][1:][np.diff(a["stamp_ns"]) == 1] - 1) == [stroke_stamp_ns(5, T), stroke_stamp_ns(8, T)]
    for k in ("stamp_ns", "p", "q", "v", "w"):
        assert np.array_equal(a[k], b[k]), f"{k} differs between two runs of the same scenario and seed"
    ref = run_closed_loop(str(sc))
    assert np.array_equal(a["stamp_ns"], ref.t_ns)
    assert np.array_equal(a["p"], ref.x[:, 0:3]) and np.array_equal(a["q"][:, [3, 0, 1, 2]], ref.x[:, 3:7])
    assert np.array_equal(a["v"], ref.x[:, 7:10]) and np.array_equal(a["w"], ref.x[:, 10:13])
    # what physics applied: the two kicks at their stroke boundaries, the pulse's two edges
    with br.open_bag(runs[0].bag) as bag:
        kicks = [m for m in bag.messages("/flap/applied/velocity_kick")]
        stamps = [ns(m.message.header.stamp) for m in kicks]
        assert stamps == [stroke_stamp_ns(5, T), stroke_stamp_ns(8, T)]
        # (w + 5) - w in floating point: 5 to the last bit or two, depending on the state kicked
        assert kicks[1].message.twist.angular.y == pytest.approx(5.0, rel=1e-14, abs=0)
        assert kicks[1].message.header.frame_id == "body"
        wr = [(ns(m.message.header.stamp), m.message.wrench.torque.x)
              for m in bag.messages("/flap/applied/wrench")]
        assert [w for _, w in wr] == [0.0, 2.2e-6, 0.0] and wr[1][0] == stroke_stamp_ns(15, T)
        winds = [m.message.vector.x for m in bag.messages("/flap/applied/wind")]
        assert min(winds) == pytest.approx(-0.5, rel=0.02) and winds[-1] == 0.0
        cmd = [m.message for m in bag.messages("/flap/wing_command")]
        assert [ns(c.header.stamp) for c in cmd[:25]] == [stroke_stamp_ns(n, T) for n in range(25)]
        np.testing.assert_array_equal(np.array([c.position for c in cmd[:25]]), ref.commands)


def test_bad_perturbations_are_rejected_and_the_run_goes_on(tmp_path):
    import rclpy
    from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped

    from flap_ros.ros import conversions as cv
    from flap_ros.ros.node_common import QOS

    sc = write_scenario(tmp_path / "inject.yaml", "inject", 30, [])
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    node = rclpy.create_node("inject_test", context=ctx)
    pubs = {"kick": node.create_publisher(TwistStamped, "/flap/inject/velocity_kick", QOS["inject_velocity_kick"]),
            "wind": node.create_publisher(Vector3Stamped, "/flap/inject/wind", QOS["inject_wind"]),
            "wrench": node.create_publisher(WrenchStamped, "/flap/inject/wrench", QOS["inject_wrench"]),
            "direct": node.create_publisher(TwistStamped, "/flap/perturbation/velocity_kick",
                                            QOS["perturbation_velocity_kick"])}
    sent = []

    def inject(launch, procs, elapsed):
        # before t = 0 (physics settles 3 s after discovery): injector and recorder subscribed
        if sent or not all(p.get_subscription_count() >= 2 for p in pubs.values()):
            return
        t12 = stroke_stamp_ns(12, T)
        pubs["kick"].publish(cv.fill_twist(TwistStamped(), t12, "world", [float("nan"), 0, 0], [0, 0, 0]))
        pubs["wind"].publish(cv.fill_vector3(Vector3Stamped(), t12, "world", [50.0, 0, 0]))
        pubs["wrench"].publish(cv.fill_wrench(WrenchStamped(), t12, [0, 0, 0, 1e-7, 0, 0], frame="world"))
        pubs["direct"].publish(cv.fill_twist(TwistStamped(), t12, "body", [0, 0, 0], [float("inf"), 0, 0]))
        pubs["kick"].publish(cv.fill_twist(TwistStamped(), t12, "body", [0, 0, 0], [0.0, 0.0, 5.0]))
        sent.append(time.monotonic())

    try:
        r = run_simulation(str(sc), bag=tmp_path / "bag", node_params={"physics": {"start_settle_s": 3.0}},
                           on_poll=inject, domain_id=DOMAIN)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert sent, "the injection hook never ran"
    assert r.exit_code == 0 and r.report["strokes_done"] == 30 and r.report["timeouts"] == 0, r.report["reason"]
    assert r.report["rejected"] == 4
    rej = [d for d in diagnostics(r.bag) if "rejected" in d["message"]]
    reasons = " | ".join(d["values"]["reason"] for d in rej)
    assert "non-finite" in reasons and "out of range" in reasons and "frame_id" in reasons
    assert {d["name"] for d in rej} == {"flap_ros/gust_injector/perturbation", "flap_ros/physics/perturbation"}
    with br.open_bag(r.bag) as bag:
        (k,) = [m.message for m in bag.messages("/flap/applied/velocity_kick")]
    assert ns(k.header.stamp) == stroke_stamp_ns(12, T) and k.twist.angular.z == 5.0


def _file_bytes(path) -> int:
    """Size of ``path`` in bytes, 0 while it does not exist."""
    try:
        return path.stat().st_size
    except OSError:
        return 0


def _after_start(procs, delay_s: float) -> bool:
    """True ``delay_s`` after physics logged the start of the run (wall time)."""
    text = procs["physics"].stderr()
    if "run: started" not in text:
        return False
    key = "_t_started"
    if not hasattr(_after_start, key):
        setattr(_after_start, key, {})
    seen = getattr(_after_start, key)
    t0 = seen.setdefault(procs["physics"].pid, time.monotonic())
    return time.monotonic() - t0 >= delay_s


def test_killing_the_controller_keeps_the_last_command_and_reports_timeouts(tmp_path):
    from flap_ros.ros import conversions as cv

    sc = write_scenario(tmp_path / "hover.yaml", "hover_kill", 80, [])
    killed = {}

    def kill(launch, procs, elapsed):
        # once the recorder has written a few strokes (its chunks are flushed every 32 KiB, about 3 strokes): the
        # controller has commanded by then (a kill at a fixed time after the start could land before its first
        # command, which waits for its readers to match: seen under load, every stroke timed out)
        if not killed and _file_bytes(tmp_path / "bag" / "bag_0.mcap") >= 96 * 1024:
            procs["controller"].send_signal(signal.SIGKILL)
            killed["t"] = time.monotonic()

    # open loop from the kill on: the divergence bounds wide, so that the run lasts whatever stroke the kill
    # lands at on a loaded machine
    r = run_simulation(str(sc), bag=tmp_path / "bag", command_timeout_s=0.25, on_poll=kill, domain_id=DOMAIN,
                       keep_going=True,            # the physics' own fallback, for nodes started by hand
                       node_params={"physics": {"max_attitude_deviation_rad": 1e3, "max_position_deviation_m": 1e3}})
    assert killed and r.exit_code == 0, r.report["reason"]
    assert r.report["processes"]["controller"]["exit"] == -signal.SIGKILL
    assert r.report["notes"] == [r.report["exited_during_run"]["controller"]
                                 + "; the run flew on without it (--keep-going)"]
    n_to = r.report["timeouts"]
    assert 1 <= n_to < 80 and r.report["strokes_done"] == 80
    s = state_arrays(r.bag)
    assert s["complete"] and len(s["stamp_ns"]) == 801 and np.all(np.diff(s["stamp_ns"]) > 0)
    with br.open_bag(r.bag) as bag:
        cmds = [m.message for m in bag.messages("/flap/wing_command")]
    first_timeout = [d for d in diagnostics(r.bag) if "timeout" in d["message"]][0]
    n_first = int(first_timeout["values"]["stroke"])                  # the first stroke without a command
    # the command in flight at the SIGKILL may reach the recorder and not the physics (the dead writer
    # cannot resend it; seen once in CI: 51 recorded, first timeout at stroke 50), never the reverse
    assert n_first in (len(cmds), len(cmds) - 1), (n_first, len(cmds))
    stamps = [cv.time_ns(m.header.stamp) for m in cmds]
    assert stamps[:n_first] == [stroke_stamp_ns(k, T) for k in range(n_first)]
    kept = [float(v) for v in first_timeout["values"]["kept_command"].split(",")]
    assert kept == list(cmds[n_first - 1].position)                    # the last command it got, kept


def test_a_node_that_dies_stops_the_run_at_once_and_is_named(tmp_path):
    """A controller SIGKILLed mid-run: `flap-ros sim` says so at once, stops the run (not after a timeout a
    stroke for minutes), exits 1 naming the process, its signal and the stroke, and the bag is closed."""
    sc = write_scenario(tmp_path / "hover.yaml", "hover_kill", 2000, [])
    killed, said = {}, []

    def kill(launch, procs, elapsed):
        if not killed and _after_start(procs, 0.1):        # the pipeline may fly the 80 strokes in 0.3 s
            procs["controller"].send_signal(signal.SIGKILL)
            killed["t"] = time.monotonic()

    r = run_simulation(str(sc), bag=tmp_path / "bag", on_poll=kill, domain_id=DOMAIN, say=said.append)
    assert killed and r.exit_code == 1
    assert said == ["controller killed by SIGKILL; stopping the run"], said
    reason = r.report["reason"]
    assert reason.startswith("controller killed by SIGKILL at stroke ") and r.report["strokes_done"] < 2000
    assert int(reason.split("at stroke ")[1].split()[0].rstrip(":")) == r.report["strokes_done"]
    assert state_arrays(r.bag)["complete"], "the bag is closed"
    assert r.report["timeouts"] <= 1


def test_sigkill_of_the_recorder_leaves_a_readable_bag(tmp_path):
    sc = write_scenario(tmp_path / "kick.yaml", "kick_kill", 2000,
                        [{"kind": "angular_velocity_kick", "at_stroke": 5, "delta_w_B_rad_s": [5.0, 0, 0]}])
    killed = {}

    def kill(launch, procs, elapsed):
        # well into the run: the recorder's metadata shows 20 strokes recorded (the first command may wait for
        # discovery; the run stops at the kill, so its length costs nothing)
        m = re.search(r"duration:\s*\n\s*nanoseconds:\s*(\d+)", _read(tmp_path / "bag" / "metadata.yaml"))
        if not killed and m and int(m.group(1)) >= stroke_stamp_ns(20, T):
            procs["recorder"].send_signal(signal.SIGKILL)
            killed["t"] = time.monotonic()

    r = run_simulation(str(sc), bag=tmp_path / "bag", on_poll=kill, domain_id=DOMAIN)
    assert killed and r.report["processes"]["recorder"]["exit"] == -signal.SIGKILL
    assert r.exit_code == 1 and r.report["reason"].startswith("recorder killed by SIGKILL"), r.report["reason"]
    assert any(f"flap-ros repair {r.bag}" in n for n in r.report["notes"]), r.report.get("notes")
    assert (r.bag / "metadata.yaml").is_file()
    s = state_arrays(r.bag)
    assert not s["complete"], "the recorder was killed: the bag has no footer"
    n = len(s["stamp_ns"])
    assert n > 50 and np.all(np.diff(s["stamp_ns"]) > 0)
    ref = run_closed_loop(str(sc), strokes=n // 10 + 1)
    assert np.array_equal(s["stamp_ns"], ref.t_ns[:n])
    assert np.array_equal(s["p"], ref.x[:n, 0:3]) and np.array_equal(s["w"], ref.x[:n, 10:13])


def test_divergence_stops_physics_and_sim_exits_3_with_the_reason(tmp_path):
    sc = write_scenario(tmp_path / "tumble.yaml", "tumble", 40,
                        [{"kind": "angular_velocity_kick", "at_stroke": 3, "delta_w_B_rad_s": [400.0, 0, 0]}])
    bag = tmp_path / "bag"
    out = subprocess.run([sys.executable, "-m", "flap_ros.cli.main", "sim", "--scenario", str(sc), "--bag", str(bag),
                          "--json", "--domain-id", str(DOMAIN)], capture_output=True, text=True, timeout=180,
                         cwd=tmp_path)
    assert out.returncode == 3, out.stderr[-2000:]
    rep = json.loads(out.stdout)
    assert rep["exit"] == 3 and "diverged" in rep["reason"] and "attitude" in rep["reason"]
    assert "flap-ros sim: physics stopped: diverged" in out.stderr
    s = state_arrays(bag)
    assert s["complete"], "the recorder closes the bag after the divergence"
    (d,) = [d for d in diagnostics(bag) if d["name"] == "flap_ros/physics/divergence"]
    assert d["level"] == 2 and d["values"]["quantity"] == "attitude deviation angle"
    assert s["stamp_ns"][-1] < stroke_stamp_ns(40, T)


def test_diagnostics_reach_a_recorder_that_matches_late():
    """/flap/diagnostics is transient local: events published before a subscriber matched the writer
    (the recorder during start-up, while discovery still goes on) still reach it; with the volatile
    profile of the other topics they would be lost (a physics rejection was missing from a bag)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor

    from flap_ros.ros.node_common import QOS, reliable

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN)
    try:
        pub_node = rclpy.create_node("diag_latch_pub", context=ctx)
        got = {"latched": [], "volatile": []}
        pubs = {k: pub_node.create_publisher(DiagnosticArray, f"/flap_test/diag_{k}", q)
                for k, q in (("latched", QOS["diagnostics"]), ("volatile", reliable(1000)))}
        for k, p in pubs.items():
            for i in range(3):
                p.publish(DiagnosticArray(status=[DiagnosticStatus(name=f"event {i}")]))
        sub_node = rclpy.create_node("diag_latch_sub", context=ctx)     # matches after the events
        for k, q in (("latched", QOS["diagnostics"]), ("volatile", reliable(1000))):
            sub_node.create_subscription(DiagnosticArray, f"/flap_test/diag_{k}",
                                         lambda m, k=k: got[k].append(m.status[0].name), q)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(pub_node)
        ex.add_node(sub_node)
        t0 = time.monotonic()
        while len(got["latched"]) < 3 and time.monotonic() - t0 < 10.0:
            ex.spin_once(timeout_sec=0.05)
        t1 = time.monotonic()
        while time.monotonic() - t1 < 0.5:                               # give the volatile one a chance
            ex.spin_once(timeout_sec=0.05)
        assert got["latched"] == ["event 0", "event 1", "event 2"]
        assert got["volatile"] == []
        ex.shutdown()
        pub_node.destroy_node()
        sub_node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_the_controller_checks_the_delay_the_sensor_declares(tmp_path):
    """The haltere declares the delays it applies on /flap/diagnostics (recorded); the controller compares them
    with its gains' design delay (not the scenario file) and warns of a mismatch; analyze reports both."""
    from flap_ros.bags.metrics import analyze_bag

    sc = write_scenario(tmp_path / "slow_sensor.yaml", "slow_sensor", 6, [],
                        sensor={"rate_delay_strokes": 2.0, "position_delay_strokes": 1.0})
    r = run_simulation(str(sc), bag=tmp_path / "bag", domain_id=DOMAIN)
    assert r.exit_code == 0, r.report["reason"]
    diags = diagnostics(tmp_path / "bag")
    declared = [d for d in diags if d["name"] == "flap_ros/haltere/sensor"]
    assert len(declared) == 1 and float(declared[0]["values"]["rate_delay_strokes"]) == 2.0
    assert float(declared[0]["values"]["rate_delay_s"]) == 2.0 * T
    warned = [d for d in diags if d["name"] == "flap_ros/controller/config"]
    assert any("sensor rate delay 2 strokes differs from the 1 strokes" in d["message"] for d in warned), warned
    assert not any("position delay" in d["message"] for d in warned)
    rep = analyze_bag(tmp_path / "bag").report
    assert rep["sensor_delays"]["rate_delay_strokes"] == 2.0 and rep["sensor_delays"]["position_delay_strokes"] == 1.0
    assert [e["message"] for e in rep["config_warnings"]] == [d["message"] for d in warned]
    # the in-process loop notes the same, from the same declaration
    assert list(run_closed_loop(sc, strokes=2).notes) == [d["message"] for d in warned]


def test_ctrl_c_closes_the_bag_and_says_what_it_keeps(tmp_path):
    """Ctrl-C in the terminal (SIGINT to the whole process group): exit 130, the bag closed and readable,
    and the summary says so with the strokes it keeps (it printed nothing)."""
    sc = write_scenario(tmp_path / "long.yaml", "long", 20000, [])
    bag = tmp_path / "bag"
    p = subprocess.Popen([sys.executable, "-m", "flap_ros.cli.main", "sim", "--scenario", str(sc), "--bag", str(bag),
                          "--domain-id", str(DOMAIN)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        # well into the run: the recorder's metadata shows recorded sim time (start-up of six processes and
        # the start barrier take a while on a busy machine), then a few seconds more
        while time.monotonic() < deadline and not re.search(
                r"duration:\s*\n\s*nanoseconds:\s*[1-9]", _read(bag / "metadata.yaml")):
            time.sleep(0.2)
        time.sleep(3.0)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, err[-2000:]
    assert "interrupted (Ctrl-C) at stroke" in out and str(bag) in out
    n = int(out.split("interrupted (Ctrl-C) at stroke ")[1].split(":")[0])
    s = state_arrays(bag)
    assert s["complete"] and 0 < n < 20000 and abs(len(s["stamp_ns"]) - (10 * n + 1)) <= 20


def test_flap_ros_inject_reports_the_injectors_verdict(tmp_path):
    """`flap-ros inject` from another terminal: accepted (exit 0) and recorded as applied, rejected with the
    reason (exit 1), and no run listening is an error (exit 1), not silence."""
    cli = [sys.executable, "-m", "flap_ros.cli.main"]
    no_run = subprocess.run(cli + ["inject", "wind", "-0.5", "0", "0", "--domain-id", str(DOMAIN), "--timeout", "2"],
                            capture_output=True, text=True, timeout=60)
    assert no_run.returncode == 1 and "no run is listening on /flap/inject/wind" in no_run.stderr
    sc = write_scenario(tmp_path / "long.yaml", "long", 20000, [])
    bag = tmp_path / "bag"
    p = subprocess.Popen(cli + ["sim", "--scenario", str(sc), "--bag", str(bag), "--domain-id", str(DOMAIN)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(bag.glob("*.mcap")):
            time.sleep(0.2)
        time.sleep(1.0)
        ok = subprocess.run(cli + ["inject", "wind", "-0.5", "0", "0", "--domain-id", str(DOMAIN), "--json",
                                   "--timeout", "150"],        # it waits for the run's clock (a first run compiles)
                            capture_output=True, text=True, timeout=200)
        bad = subprocess.run(cli + ["inject", "wind", "50", "0", "0", "--domain-id", str(DOMAIN), "--timeout", "60"],
                             capture_output=True, text=True, timeout=150)
        time.sleep(1.0)
        os.killpg(p.pid, signal.SIGINT)
        p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert ok.returncode == 0, ok.stderr
    verdict = json.loads(ok.stdout)
    assert verdict["accepted"] and verdict["topic"] == "/flap/inject/wind" and verdict["stamp_s"] >= 0   # the run's clock
    assert bad.returncode == 1 and "REJECTED" in bad.stdout and "out of range" in bad.stdout
    with br.open_bag(bag) as b:
        applied = br.vector3_stamped(b, "/flap/applied/wind")
    assert any(v[0] == -0.5 for v in applied.vector)


def test_two_runs_at_once_never_mix(tmp_path):
    """Two `flap-ros sim` runs started together with the same defaults (two terminals, no --domain-id): the
    second takes a free domain and says so; each bag holds its own run alone. Forced onto one domain, the
    physics nodes see each other and stop with the reason instead of mixing their lockstep messages."""
    import threading

    sc = write_scenario(tmp_path / "h.yaml", "h", 60, [])
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN))
    results, said = {}, []

    def fly(name, **kw):
        results[name] = run_simulation(str(sc), bag=tmp_path / name, env=env, say=said.append, **kw)

    threads = [threading.Thread(target=fly, args=(n,)) for n in ("a", "b")]
    for t in threads:
        t.start()
        time.sleep(0.5)
    for t in threads:
        t.join(timeout=300)
    a, b = results["a"], results["b"]
    assert a.exit_code == 0 and b.exit_code == 0, (a.report["reason"], b.report["reason"])
    domains = sorted((a.report["domain_id"], b.report["domain_id"]), key=lambda d: d != DOMAIN)
    assert domains[0] == DOMAIN and domains[1] != DOMAIN          # whichever came second moved
    assert said == [f"ROS_DOMAIN_ID {DOMAIN} is taken by another flap_ros run: this run uses "
                    f"{domains[1]} (--domain-id {domains[1]} for tools that talk to it)"]
    for r in (a, b):
        with br.open_bag(r.bag) as bag:
            stamps = list(br.joint_state(bag, "/flap/wing_command").stamp_ns)
        assert stamps[:60] == [stroke_stamp_ns(k, T) for k in range(60)] and len(stamps) <= 61   # its own, once
    # one domain for both, forced: they stop, saying why
    same = {}
    threads = [threading.Thread(target=lambda n=n: same.__setitem__(n, run_simulation(
        str(sc), bag=tmp_path / f"same_{n}", domain_id=DOMAIN))) for n in ("a", "b")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert any(r.exit_code != 0 and "another physics publishes /clock" in r.report["reason"] for r in same.values()), \
        [r.report["reason"] for r in same.values()]
