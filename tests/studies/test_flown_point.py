"""The flown sweep point: the restoring times design tune measures, at one sensor setting, as a sweep."""
from __future__ import annotations

import yaml

from flap_ros.control.flown_tuning import flown_restoring
from flap_ros.core.controller import default_gains_path
from flap_ros.studies.sweep import run_sweep
from flap_ros.studies.sweep_points import flown_point


def test_flown_point_is_flown_restoring_and_runs_in_a_sweep(tmp_path):
    kw = dict(kicks="kick_wz", hover_strokes=30, after_strokes=60)
    p = flown_point(rate_delay_strokes=1.0, **kw)
    ref = flown_restoring(yaml.safe_load(open(default_gains_path())), ("kick_wz",), hover_strokes=30,
                          after_strokes=60, sensor={"rate_delay_strokes": 1.0})["kick_wz"]
    assert set(ref) and all(p[f"kick_wz.{d}"] == t for d, t in ref.items())
    assert p["kick_wz.yaw"] > 0                                   # the yaw kick moved yaw and it came back
    fast = [p[f"kick_wz.{d}"] for d in ref if d not in ("x", "y")]
    assert p["worst_fast"] == (None if None in fast else max(fast))
    res = run_sweep("flap_ros.studies.sweep_points:flown_point", [dict(kw, rate_delay_strokes=1.0)],
                    out_dir=tmp_path, workers=1, progress=False)
    assert res.failed == 0 and len(res.rows) == 1
    row = res.rows[0]
    got = row["results"] if "results" in row else row
    assert got["kick_wz.yaw"] == p["kick_wz.yaw"]
