"""Regression guard for refactors: hashes of what the project produces, through its public commands only.

Runs ``flap-ros sim`` for the ``hover``, ``kick_wx`` and ``gust_1cos`` scenarios (five processes, lockstep,
bags) and hashes the decoded, stamped series of ``/flap/state`` and ``/flap/wing_command`` read back with the
independent rosbags library (values, never bag bytes: Fast CDR leaves padding unset). It also hashes the JSON
of ``flap-ros cdam fit`` on the public CFD case, ``trim --hover``, ``linearize --six-dof``, ``design siso``
and ``design modal`` fed with that linearization. A refactor that keeps every number keeps every hash.

Usage (from the repository root, the localhost DDS profile set as ``make`` sets it)::

    .venv/bin/python bench/regression_guard.py [--only NAME ...] [--out FILE] [--check FILE]

``bench/regression_guard.json`` holds the hashes of main before the reorganisation into rooms (the
"One house" issue), written by ``--out`` on a 2-core Linux machine; check a refactor against it with
``--check bench/regression_guard.json`` (another machine or library version may round differently:
then write a fresh reference from the commit before the refactor).

Prints one JSON object ``{name: sha256}``; ``--check FILE`` compares with a stored object and exits 1 on any
difference, naming it. Nothing here imports flap_ros, so the guard survives any move of its modules.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import struct
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLI = [str(Path(sys.executable).with_name("flap-ros"))]
CFD = REPO.parent / "shared" / "data" / "cfd_bumblebee_forward_wabbit"
SCENARIOS = ("hover", "kick_wx", "gust_1cos")


def _run(argv: list[str]) -> str:
    proc = subprocess.run(CLI + argv, cwd=REPO, capture_output=True, text=True, env=dict(os.environ))
    if proc.returncode != 0:
        raise SystemExit(f"flap-ros {' '.join(argv)} exited {proc.returncode}:\n{proc.stderr[-2000:]}")
    return proc.stdout


def _hash_floats(values) -> str:
    h = hashlib.sha256()
    for v in values:
        h.update(struct.pack("<d", float(v)))
    return h.hexdigest()


def _without_wall_time(obj):
    """The object less its wall-clock figures (keys ending in ``wall_s``), which no refactor keeps."""
    if isinstance(obj, dict):
        return {k: _without_wall_time(v) for k, v in obj.items() if not k.endswith("wall_s")}
    if isinstance(obj, list):
        return [_without_wall_time(v) for v in obj]
    return obj


def _json_hash(text: str, project=None) -> str:
    obj = _without_wall_time(json.loads(text))
    if project is not None:
        obj = project(obj)
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def _siso_before(obj: dict) -> dict:
    """What ``design siso --json`` printed before the reorganisation: it now also prints the exact-DDE
    check, its input and figures, and the unconstrained optimum's t_cl (which its table used)."""
    obj = {k: v for k, v in obj.items() if k not in ("check", "input", "figures")}
    obj["restoring_unconstrained"] = {k: v for k, v in obj["restoring_unconstrained"].items() if k != "t_cl"}
    return obj


def _renamed_back(obj):
    """The object with the delay keys renamed to what they were before the delays had one name
    (``rate_delay_strokes`` was ``delay_strokes`` in the design reports)."""
    if isinstance(obj, dict):
        return {("delay_strokes" if k == "rate_delay_strokes" else k): _renamed_back(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_renamed_back(v) for v in obj]
    return obj


def bag_hashes(scenario: str, work: Path) -> dict:
    from rosbags.highlevel import AnyReader

    bag = work / scenario
    _run(["sim", "--scenario", scenario, "--bag", str(bag), "--json"])
    state, command, unlimited = [], [], {}
    with AnyReader([bag]) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic == "/flap/state":
                m = reader.deserialize(raw, conn.msgtype)
                p, q = m.pose.pose.position, m.pose.pose.orientation
                v, w = m.twist.twist.linear, m.twist.twist.angular
                state.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                              p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z))
            elif conn.topic == "/flap/wing_command":
                m = reader.deserialize(raw, conn.msgtype)
                command.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, list(m.position),
                                list(m.velocity)))
            elif conn.topic == "/flap/wing_command/unlimited":     # the command before the limits (was velocity)
                m = reader.deserialize(raw, conn.msgtype)
                unlimited[m.header.stamp.sec * 10**9 + m.header.stamp.nanosec] = list(m.position)
    command = [(t, *p, *(v if len(v) else unlimited.get(t, []))) for t, p, v in command]
    state.sort()
    command.sort()
    return {f"bag:{scenario}:state": _hash_floats(x for row in state for x in row),
            f"bag:{scenario}:wing_command": _hash_floats(x for row in command for x in row),
            f"bag:{scenario}:counts": f"{len(state)} {len(command)}"}


def json_hashes(work: Path) -> dict:
    out = {}
    if CFD.is_dir():
        out["cdam fit"] = _json_hash(_run(["cdam", "fit", "--cfd", str(CFD), "--json"]))
    out["trim --hover"] = _json_hash(_run(["trim", "--hover", "--json"]))
    lin = _run(["linearize", "--six-dof", "--json"])
    out["linearize --six-dof"] = _json_hash(lin)
    out["design siso"] = _json_hash(_run(["design", "siso", "--damping", "0.46", "--delay", "0.96", "--json"]),
                                    _siso_before)
    lin_obj = json.loads(lin)
    matrices = work / "linearized.json"
    six, units = lin_obj["six_dof"], lin_obj["units"]
    matrices.write_text(json.dumps({"D": six["D"], "W": six["W"]}))
    modal = ["design", "modal", "--damping-matrix", str(matrices), "--frequency", "139",
             "--chord", str(units["length_m"]), "--uref", str(units["velocity_m_s"]), "--json"]
    out["design modal"] = _json_hash(_run(modal), _renamed_back)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="names: bags, json")
    ap.add_argument("--out", type=Path, help="also write the JSON object here")
    ap.add_argument("--check", type=Path, help="compare with this stored JSON object; exit 1 on a difference")
    args = ap.parse_args()
    parts = set(args.only or ("bags", "json"))
    result: dict = {}
    with tempfile.TemporaryDirectory(prefix="flap_ros_guard_") as tmp:
        work = Path(tmp)
        if "json" in parts:
            result.update(json_hashes(work))
        if "bags" in parts:
            for s in SCENARIOS:
                result.update(bag_hashes(s, work))
    text = json.dumps(result, indent=1, sort_keys=True)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    if args.check:
        stored = json.loads(args.check.read_text())
        diff = [k for k in result if stored.get(k) != result[k]]
        if diff:
            print("changed: " + ", ".join(diff), file=sys.stderr)
            return 1
        print(f"unchanged: {len(result)} hashes", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
