"""Progress (flap_ros.cli.progress, tqdm on stderr): shown on a terminal, quiet when stderr is not one or the
command prints --json. Checked through a real pseudo-terminal with ``flap-ros render`` of a synthetic flight."""
from __future__ import annotations

import os
import pty
import subprocess
import sys

import pytest

from flap_ros.cli.progress import Progress


def test_progress_is_quiet_without_a_terminal_or_with_json(capsys):
    p = Progress("x", "it")                       # pytest captures stderr: not a TTY
    assert not p.enabled
    assert not Progress("x", "it", enabled=True, as_json=True).enabled
    p.update(3, 10)
    p.close()
    assert capsys.readouterr().err == ""


def _run_on_a_pty(cmd, timeout=180):
    master, slave = pty.openpty()
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, close_fds=True)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    out, _ = proc.communicate(timeout=timeout)
    os.close(master)
    return proc.returncode, out.decode(), b"".join(chunks).decode(errors="replace")


def test_render_shows_frames_done_on_a_terminal_and_not_with_json(tmp_path):
    pytest.importorskip("rclpy")
    from tests.bags.test_analyze_synthetic import write_synthetic_flight

    f = write_synthetic_flight(tmp_path / "bag", strokes=12, kick_stroke=4)
    cli = [sys.executable, "-m", "flap_ros.cli.main", "render", str(f.path), "--from-stroke", "1",
           "--to-stroke", "1.5"]
    rc, out, err = _run_on_a_pty(cli + ["--out", str(tmp_path / "a.gif")])
    assert rc == 0, err
    assert "render" in err and "10/10" in err            # 0.5 stroke of 20 samples per stroke, one per frame
    rc, out, err = _run_on_a_pty(cli + ["--out", str(tmp_path / "b.gif"), "--json"])
    assert rc == 0, err
    assert "10/10" not in err and out.startswith("{")
