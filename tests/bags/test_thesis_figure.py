"""The thesis-style figure (flap_ros.bags.thesis_figure) of a synthetic flight whose every value is known:
what it plots is the written deviation from the pre-kick value in mm / deg against strokes after the kick, the
5 % band of the analysis' peak, its restoring time, and the written commands in degrees; PNG and SVG come out
with a unit on every axis; ``flap-ros analyze --plot --format svg`` and ``flap-ros compare A B C --plot`` write it."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from tests.bags.test_analyze_synthetic import T_S, write_synthetic_flight

pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return write_synthetic_flight(tmp_path_factory.mktemp("thesis_fig") / "bag", strokes=40, kick_stroke=8)


def _analysis(path):
    from flap_ros.bags import reader as br
    from flap_ros.bags.metrics import analyze_bag

    with br.open_bag(path) as bag:
        return analyze_bag(bag)


def test_figure_data_is_the_written_flight_in_display_units(flight):
    from flap_ros.bags.thesis_figure import figure_data

    res = _analysis(flight.path)
    d = figure_data(res)
    t_p = flight.kick_stroke * T_S
    assert d["strokes"] == pytest.approx((flight.t_state_s - t_p) / T_S, abs=1e-6)
    for k, scale in (("x", 1e3), ("z", 1e3), ("roll", 180 / math.pi), ("pitch", 180 / math.pi)):
        v = flight.values[k]
        m = res.report["dofs"][k]
        assert d["dofs"][k]["y"] == pytest.approx((v - m["value_before"]) * scale, abs=1e-9 * scale)
        assert d["dofs"][k]["band"] == pytest.approx(0.05 * abs(m["peak"]) * scale)
        assert d["dofs"][k]["t_restore_strokes"] == m["t_restore_strokes"]
    cm = d["commands"]
    assert cm["strokes"] == pytest.approx(np.arange(flight.strokes) - flight.kick_stroke, abs=1e-6)
    for j, name in enumerate(("amplitude", "mean_positional", "amplitude_rl", "mean_feathering_rl")):
        assert cm[name] == pytest.approx(np.degrees(flight.command_rad[:, j]), abs=1e-9)


def test_png_and_svg_with_a_unit_on_every_axis(flight, tmp_path):
    from flap_ros.bags.thesis_figure import draw_thesis_figure, figure_data

    d = figure_data(_analysis(flight.path))
    png = draw_thesis_figure(d, tmp_path / "f.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = draw_thesis_figure(d, tmp_path / "f", fmt="svg")
    assert svg.suffix == ".svg"
    text = svg.read_text()
    for label in ("Δx [mm]", "Δy [mm]", "Δz [mm]", "Δroll [deg]", "Δpitch [deg]", "Δyaw [deg]", "amplitude [deg]",
                  "mean_positional [deg]", "amplitude_rl [deg]", "mean_feathering_rl [deg]"):
        assert label in text, label
    with pytest.raises(ValueError, match="format"):
        draw_thesis_figure(d, tmp_path / "f.pdf")


def test_cli_analyze_svg_and_compare_three_runs(flight, tmp_path):
    cli = [sys.executable, "-m", "flap_ros.cli.main"]
    r = subprocess.run(cli + ["analyze", str(flight.path), "--plot", str(tmp_path / "a.png"), "--format", "svg",
                              "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["plot"].endswith("a.svg") and rep["thesis_figure"].endswith("a_thesis.svg")
    assert "Δroll [deg]" in open(rep["thesis_figure"]).read()
    c = subprocess.run(cli + ["compare", str(flight.path), str(flight.path), str(flight.path), "--labels", "P", "D",
                              "I", "--plot", str(tmp_path / "c.png"), "--json"], capture_output=True, text=True,
                       timeout=120)
    assert c.returncode == 0, c.stderr
    out = json.loads(c.stdout)
    assert out["labels"] == ["P", "D"] and out["more"][0]["label"] == "I"
    svg_free = out["thesis_figure"]
    assert svg_free.endswith("c_thesis.png")
    bad = subprocess.run(cli + ["compare", str(flight.path), str(flight.path), "--labels", "P"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "--labels" in bad.stderr
