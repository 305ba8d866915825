"""``flap-ros analyze`` on damaged bags: cut at several offsets (mid-chunk, at a chunk boundary, with
the summary missing, inside the summary), a corrupted chunk, and files with nothing readable.

Ground truth: the complete file's own indexes (``ground_truth`` of the bag-reader recovery tests)
say which messages end before a cut; the analysis of a cut bag must equal the analysis of exactly
that prefix of the complete bag's state samples, say how many messages it recovered and from which
bytes, and exit 0; only a bag with nothing readable exits non-zero.
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from flap_ros.bags import metrics as bm
from flap_ros.bags import reader as br
from flap_ros.cli.main import main
from tests.bags.test_analyze_synthetic import T_S, write_synthetic_flight
from tests.bags.test_bag_reader_recovery import ground_truth

pytest.importorskip("rclpy")


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    f = write_synthetic_flight(tmp_path_factory.mktemp("whole") / "run", strokes=50, chunk_size_bytes=16 * 1024)
    mcap = f.path / "run_0.mcap"
    t = ground_truth(mcap)
    with br.open_bag(f.path) as bag:
        state = bm.pose_series(br.odometry(bag, "/flap/state"))
    return f, mcap, t, state


def _offsets(t) -> dict:
    n = len(t.chunks)
    mid = t.chunks[n // 2]
    late = t.chunks[(4 * n) // 5]
    return {
        "mid_chunk_early": (t.chunks[n // 4][0] + t.chunks[n // 4][1]) // 2,
        "mid_chunk_middle": (mid[0] + mid[1]) // 2,
        "chunk_boundary": t.chunks[(2 * n) // 3][1],
        "mid_chunk_late": late[0] + (late[1] - late[0]) // 3,
        "summary_missing": t.summary_start - 13,        # right before DataEnd: chunks whole, no summary
        "inside_summary": (t.summary_start + len(t.data)) // 2,
    }


def _cut_copy(f, mcap, cut: int, dest, as_file: bool):
    if as_file:
        p = dest / "cut.mcap"
        p.write_bytes(mcap.read_bytes()[:cut])
        return p
    d = dest / "cutbag"
    shutil.copytree(f.path, d)
    (d / mcap.name).write_bytes(mcap.read_bytes()[:cut])   # metadata.yaml stays: it lists more than is there
    return d


@pytest.mark.parametrize("as_file", [False, True], ids=["directory", "mcap_file"])
@pytest.mark.parametrize("where", ["mid_chunk_early", "mid_chunk_middle", "chunk_boundary", "mid_chunk_late",
                                   "summary_missing", "inside_summary"])
def test_cut_bag_is_analysed_up_to_the_last_intact_record(whole, where, as_file, tmp_path, capsys):
    f, mcap, t, state = whole
    cut = _offsets(t)[where]
    path = _cut_copy(f, mcap, cut, tmp_path, as_file)
    rc = main(["analyze", str(path), "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    r = json.loads(out)
    expected = sum(1 for e in t.record_end if e <= cut)
    n_state = sum(1 for e, (topic, _s) in zip(t.record_end, t.order) if e <= cut and topic == "/flap/state")
    # how much, and from where
    rec = r["recovery"]
    assert rec["complete"] is False and rec["messages"] == expected == r["messages"]
    assert rec["files"][0]["file_size"] == cut and 0 < rec["files"][0]["intact_until"] <= cut
    assert f"recovered {expected} messages from bytes 0-{rec['files'][0]['intact_until']} of {cut}" in err
    if where in ("summary_missing", "inside_summary"):
        assert expected == len(t.order)                    # a missing summary loses no message
        assert "without summary" in err or "inside the summary" in err
    else:
        assert expected < len(t.order)
    # the metrics are those of exactly the recovered prefix of the state samples
    prefix = {"t_s": state.t_s[:n_state], **{d: v[:n_state] for d, v in state.values.items()}}
    want = bm.dof_metrics(prefix, t_perturbation_s=r["perturbation"]["t_s"], stroke_period_s=r["stroke_period_s"])
    assert r["dofs"].keys() == want.keys()
    for dof in want:
        for key, value in want[dof].items():
            got = r["dofs"][dof][key]
            if isinstance(value, float):
                assert got == pytest.approx(value, rel=1e-12, abs=1e-15), (dof, key)
            else:
                assert got == value, (dof, key)
    assert r["perturbation"]["t_s"] == pytest.approx(10 * T_S, abs=1e-9)    # the kick is in every prefix here
    assert r["stroke_period_s"] == pytest.approx(T_S, rel=1e-6)
    assert r["strokes"]["count"] <= 50 and len(r["power"]["per_stroke"]) == r["strokes"]["count"]


def test_a_short_prefix_reports_what_it_cannot_say(whole, tmp_path, capsys):
    """Cut a few strokes after the kick: the restoring times are unknown, not invented."""
    f, mcap, t, _state = whole
    cut = t.chunks[len(t.chunks) // 4][1]        # about 12 strokes of 50
    path = _cut_copy(f, mcap, cut, tmp_path, as_file=True)
    assert main(["analyze", str(path), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    slow = [d for d, m in r["dofs"].items() if not m["restored"]]
    assert {"x", "y", "yaw"} <= set(slow)
    assert all(r["dofs"][d]["t_restore_s"] is None for d in slow)


def test_corrupted_chunk_is_skipped_and_named(whole, tmp_path, capsys):
    f, mcap, t, _state = whole
    k = len(t.chunks) // 2
    start, end = t.chunks[k]
    data = bytearray(t.data)
    data[end - 5] ^= 0xFF
    p = tmp_path / "crc.mcap"
    p.write_bytes(bytes(data))
    assert main(["analyze", str(p), "--json"]) == 0
    out, err = capsys.readouterr()
    r = json.loads(out)
    lost = sum(1 for kk in t.chunk_of if kk == k)
    assert r["messages"] == len(t.order) - lost
    assert r["recovery"]["files"][0]["skipped_chunks"][0][0] == start
    assert f"damaged chunk(s) skipped at byte(s) {start}" in err
    assert r["dofs"]["roll"]["restored"] is True


@pytest.mark.parametrize("what", ["inside_magic", "header_only", "not_mcap", "empty_dir"])
def test_nothing_readable_exits_non_zero(whole, what, tmp_path, capsys):
    _f, mcap, _t, _state = whole
    data = mcap.read_bytes()
    p = tmp_path / "bad.mcap"
    if what == "inside_magic":
        p.write_bytes(data[:5])
    elif what == "header_only":
        # header record plus the rosbag2 metadata record: no schema, channel or message
        import struct

        _op, length = struct.unpack_from("<BQ", data, 8)
        p.write_bytes(data[: 8 + 9 + length])
    elif what == "not_mcap":
        p.write_bytes(b"this is not a bag\n" * 10)
    else:
        p = tmp_path / "emptybag"
        p.mkdir()
    rc = main(["analyze", str(p), "--json"])
    out, err = capsys.readouterr()
    assert rc != 0
    assert out == ""
    assert "nothing readable" in err


def test_play_refuses_an_unreadable_bag(tmp_path, capsys):
    p = tmp_path / "bad.mcap"
    p.write_bytes(b"\x89MCAP")
    assert main(["play", str(p)]) == 1
    assert "nothing readable" in capsys.readouterr().err


def test_compare_with_a_damaged_bag_says_so(whole, tmp_path, capsys):
    f, mcap, t, _state = whole
    path = _cut_copy(f, mcap, _offsets(t)["mid_chunk_late"], tmp_path, as_file=True)
    assert main(["compare", str(f.path), str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    c = json.loads(out)
    assert "recovery" not in c["a"] and c["b"]["recovery"]["complete"] is False
    assert "recovered" in err and str(path) in err
    np.testing.assert_allclose(c["dofs"]["roll"]["t_restore_s"]["diff"], 0.0, atol=1e-12)
