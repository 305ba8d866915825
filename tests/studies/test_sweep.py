"""The sweep runner: grids, parallel and Dask execution, resumption, failures."""
from __future__ import annotations

import csv
import json
import math

import pytest

from flap_ros.studies import sweep
from flap_ros.control import delayed_pd as dpd

FN = "flap_ros.studies.sweep_points:delayed_pd_point"


def test_parse_range_and_grid():
    assert sweep.parse_range("1:3:3") == [1.0, 2.0, 3.0]
    assert sweep.parse_range("0.5,2") == [0.5, 2.0]
    assert sweep.parse_range("1:100:3:log") == pytest.approx([1.0, 10.0, 100.0])
    for bad, msg in (("1:2", "START:STOP:N"), ("1:2:0", "N must be >= 1"), ("1:nan:3", "finite"),
                     ("0:1:3:log", "START, STOP > 0"), ("a,b", "numbers"), ("1:2:1", "START == STOP")):
        with pytest.raises(sweep.SweepError, match=msg):
            sweep.parse_range(bad, "k")
    g = sweep.grid({"a": [1, 2], "b": [10, 20, 30]}, {"c": 0})
    assert len(g) == 6 and g[1] == {"c": 0, "a": 1, "b": 20}
    assert sweep.point_key(FN, {"a": 1, "b": 2}) == sweep.point_key(FN, {"b": 2, "a": 1})
    with pytest.raises(sweep.SweepError, match="cannot import"):
        sweep.resolve_function("flap_ros.nope:f")


def test_local_parallel_sweep_matches_direct_evaluation_and_records_failures(tmp_path):
    pts = sweep.grid({"damping": [0.0, 0.46], "delay": [0.5, 1.0]}) + [{"damping": 0.1, "delay": -1.0}]
    res = sweep.run_sweep(FN, pts, tmp_path, workers=2, progress=False)
    assert res.failed == 1 and res.ran == 5 and res.workers == 2
    bad = res.rows[-1]
    assert bad["status"] == "failed" and "delay" in bad["reason"].lower()
    for row in res.rows[:-1]:
        p = row["point"]
        opt = dpd.closed_loop_optimum(p["damping"], p["delay"])
        assert row["status"] == "ok"
        assert math.isclose(row["results"]["t_cl"], opt.t_cl, rel_tol=1e-12)
    with (tmp_path / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 5 and table[-1]["status"] == "failed"
    assert len(json.loads((tmp_path / "results.json").read_text())) == 5
    assert len({r["pid"] for r in res.rows}) >= 1


def test_resume_does_not_rerun_points(tmp_path):
    pts = sweep.grid({"damping": [0.1, 0.2, 0.3], "delay": [1.0]})
    first = sweep.run_sweep(FN, pts[:2], tmp_path, workers=1, progress=False)
    assert first.ran == 2
    # an interrupted write leaves a partial last line: that point runs again, the others do not
    with (tmp_path / "points.jsonl").open("a") as fh:
        fh.write('{"key": "trunc')
    second = sweep.run_sweep(FN, pts, tmp_path, workers=1, progress=False)
    assert second.reused == 2 and second.ran == 1
    assert [r["point"]["damping"] for r in second.rows] == [0.1, 0.2, 0.3]
    third = sweep.run_sweep(FN, pts, tmp_path, workers=1, progress=False, resume=False)
    assert third.ran == 3 and third.reused == 0


def test_dask_local_cluster_on_loopback(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        pts = sweep.grid({"damping": [0.0, 0.3], "delay": [0.8, 1.2]}) + [{"damping": 0.0, "delay": -0.5}]
        res = sweep.run_sweep(FN, pts, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert res.backend == "dask" and res.workers == 2 and res.failed == 1 and res.ran == 5
    local = sweep.run_sweep(FN, pts[:4], None, workers=1, progress=False)
    for a, b in zip(res.rows[:4], local.rows):
        assert a["results"] == b["results"]
