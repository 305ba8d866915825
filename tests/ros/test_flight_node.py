"""The flight node (``flap-ros sim --fused``): physics, haltere, controller and gust injector in one process.

What is checked, over real (loopback) DDS and real bags:

- the bag of a fused run equals the five-process run's: every topic but ``/flap/diagnostics`` message by message,
  byte for byte (the serialised messages as the recorder wrote them), and the diagnostics' names, levels and texts;
  both equal the in-process loop (:func:`flap_ros.core.closed_loop.run_closed_loop`), with sensor noise and every
  perturbation kind on;
- a request from another terminal (``flap-ros inject``) gets the injector's verdict and is applied;
- a diverging state stops the run with exit 3 and the reason, the bag closed;
- a bad parameter is refused at start-up with a message naming it.
"""
from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from mcap.reader import make_reader  # noqa: E402

from flap_ros.bags import reader as br  # noqa: E402
from flap_ros.core.closed_loop import DEFAULT_LOOKAHEAD_STROKES, run_closed_loop  # noqa: E402
from flap_ros.core.lockstep import stroke_stamp_ns  # noqa: E402
from flap_ros.ros import conversions as cv  # noqa: E402
from flap_ros.ros.sim import run_simulation  # noqa: E402

from tests.ros.test_nodes import ALL_KINDS, T, state_arrays, write_scenario  # noqa: E402

#: a DDS domain of this test process (test_nodes uses 100 + pid % 100)
DOMAIN = 100 + (os.getpid() + 71) % 100


def messages(bag: Path) -> dict:
    """``{topic: [message, ...]}`` in the order each topic was recorded, each deserialised from the bytes the recorder
    wrote (the pre-serialised messages carry rclpy's CDR padding bytes, which differ from process to process)."""
    import importlib

    from rclpy.serialization import deserialize_message

    def get_message(name):          # "nav_msgs/msg/Odometry" -> the class
        pkg, _, cls = name.split("/")
        return getattr(importlib.import_module(f"{pkg}.msg"), cls)

    out = collections.defaultdict(list)
    for f in sorted(Path(bag).glob("*.mcap")):
        with open(f, "rb") as fh:
            for schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
                out[channel.topic].append(deserialize_message(bytes(message.data), get_message(schema.name)))
    return dict(out)


#: the run status' values that measure the wall clock (the lockstep's waits exist in the five processes only)
WALL_VALUES = {"wall_s", "real_time_factor", "wall_wait_s", "wall_integrate_s", "wall_publish_s"}


def statuses(bag: Path) -> list:
    """Every status of the bag: name, level, text, stamp and values (but the wall clock's), sorted."""
    with br.open_bag(bag) as b:
        return sorted((d["name"], d["hardware_id"], d["level"], d["message"], d["t_s"],
                       tuple(sorted((k, v) for k, v in d["values"].items() if k not in WALL_VALUES)))
                      for d in br.diagnostics(b, "/flap/diagnostics"))


def test_the_fused_run_records_the_same_bag_as_the_five_processes(tmp_path):
    sc = write_scenario(tmp_path / "all_kinds.yaml", "all_kinds", 25, ALL_KINDS,
                        sensor={"rate_noise_sigma_rad_s": [0.2, 0.2, 0.2], "position_noise_sigma_m": [1e-5] * 3})
    five = run_simulation(str(sc), bag=tmp_path / "five", domain_id=DOMAIN)
    fused = run_simulation(str(sc), bag=tmp_path / "fused", domain_id=DOMAIN, fused=True)
    for r in (five, fused):
        assert r.exit_code == 0, r.report["reason"]
        assert r.report["timeouts"] == 0 and r.report["rejected"] == 0 and r.report["strokes_done"] == 25
        assert not r.report["recording"]["gaps"], r.report["notes"]
    assert set(fused.report["processes"]) == {"recorder", "flight"} and fused.report["fused"]
    a, b = messages(five.bag), messages(fused.bag)
    assert set(a) == set(b)
    # the horizon: the flight node answers every /clock tick, 0 .. 25 T; the five processes' injector reads /clock
    # best effort at depth 1 and skips a tick it was too busy to take (the next horizon covers it; the perturbation
    # messages are the same, checked below), and the recorder may close before its answer to the last tick
    horizon = "/flap/perturbation/horizon"
    fused_h = [cv.time_ns(m.clock) for m in b.pop(horizon)]
    five_h = [cv.time_ns(m.clock) for m in a.pop(horizon)]
    assert fused_h == [stroke_stamp_ns(n + 1 + DEFAULT_LOOKAHEAD_STROKES, T) for n in range(26)]
    assert five_h and five_h == [h for h in fused_h if h in set(five_h)]
    for topic in sorted(set(a) - {"/flap/diagnostics"}):
        assert len(a[topic]) == len(b[topic]), f"{topic}: {len(a[topic])} messages, fused {len(b[topic])}"
        assert a[topic] == b[topic], f"{topic}: the fused run's messages differ"
    assert len(a["/flap/state"]) == 25 * 10 + 1 + 2 and a["/flap/perturbation/wind"]
    assert statuses(five.bag) == statuses(fused.bag)
    s, ref = state_arrays(fused.bag), run_closed_loop(str(sc))
    assert np.array_equal(s["stamp_ns"], ref.t_ns) and np.array_equal(s["w"], ref.x[:, 10:13])


def test_a_request_from_another_terminal_reaches_the_fused_run(tmp_path):
    cli = [sys.executable, "-m", "flap_ros.cli.main"]
    sc = write_scenario(tmp_path / "long.yaml", "long", 200000, [])
    bag = tmp_path / "bag"
    p = subprocess.Popen(cli + ["sim", "--fused", "--no-view", "--scenario", str(sc), "--bag", str(bag),
                                "--domain-id", str(DOMAIN)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(bag.glob("*.mcap")):
            time.sleep(0.2)
        time.sleep(1.0)
        ok = subprocess.run(cli + ["inject", "wind", "-0.5", "0", "0", "--domain-id", str(DOMAIN), "--json",
                                   "--timeout", "150"], capture_output=True, text=True, timeout=200)
        bad = subprocess.run(cli + ["inject", "wind", "50", "0", "0", "--domain-id", str(DOMAIN), "--timeout", "60"],
                             capture_output=True, text=True, timeout=150)
        time.sleep(1.0)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert ok.returncode == 0, ok.stderr
    verdict = json.loads(ok.stdout)
    assert verdict["accepted"] and verdict["topic"] == "/flap/inject/wind" and verdict["stamp_s"] >= 0
    assert bad.returncode == 1 and "REJECTED" in bad.stdout and "out of range" in bad.stdout
    with br.open_bag(bag) as b:
        applied = br.vector3_stamped(b, "/flap/applied/wind")
        sent = br.vector3_stamped(b, "/flap/perturbation/wind")
    assert any(v[0] == -0.5 for v in applied.vector) and any(v[0] == -0.5 for v in sent.vector)
    assert "interrupted (Ctrl-C)" in err


def test_divergence_stops_the_fused_run_with_exit_3(tmp_path):
    sc = write_scenario(tmp_path / "tumble.yaml", "tumble", 40,
                        [{"kind": "angular_velocity_kick", "at_stroke": 3, "delta_w_B_rad_s": [400.0, 0, 0]}])
    r = run_simulation(str(sc), bag=tmp_path / "bag", domain_id=DOMAIN, fused=True)
    assert r.exit_code == 3 and "diverged" in r.report["reason"] and "attitude" in r.report["reason"]
    s = state_arrays(r.bag)
    assert s["complete"]
    ref = run_closed_loop(str(sc))
    assert ref.divergence is not None and np.array_equal(s["stamp_ns"], ref.t_ns)


def test_parameters_for_a_role_the_flight_node_plays_are_an_error(tmp_path):
    with pytest.raises(ValueError, match="in a fused run the flight node plays it"):
        run_simulation("hover", bag=tmp_path / "bag", fused=True, node_params={"haltere": {"publish_every_sample": True}})
    assert not (tmp_path / "bag").exists()


def test_a_bad_parameter_is_refused_with_its_name(tmp_path):
    from flap_ros.ros.dds_env import dds_environment

    env = dict(dds_environment(domain_id=DOMAIN))
    out = subprocess.run([sys.executable, "-m", "flap_ros.nodes.flight", "--ros-args", "-p", "lookahead_strokes:=0"],
                         capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert out.returncode == 2 and "lookahead_strokes must be >= 1, got 0" in out.stderr
