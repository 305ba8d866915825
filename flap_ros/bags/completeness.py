"""Is the record complete? Every lockstep topic of a flap_ros bag against the stroke grid and the publishers' counts.

A flap_ros run publishes its lockstep topics on the stroke grid (``msg_docs/README.md``): for a run of ``N``
strokes with ``S`` samples per stroke,

- ``/flap/state``, ``/flap/wing_joints``, ``/flap/aero_wrench`` (and its ``/left``, ``/right``): the sample at t = 0, then ``S`` samples per
  stroke ``n``, stamped in ``(n T, (n + 1) T]`` (the last one the boundary stamp);
- ``/flap/stroke_power``: one per stroke, stamped ``n T``, ``n = 0 .. N - 1``;
- ``/flap/haltere``, ``/flap/vision``, ``/flap/wing_command``, ``/flap/wing_command/unlimited``: one per
  stroke boundary, stamped ``n T``, ``n = 0 .. N`` (the reading at the last boundary and the command it
  produces are published too).

A topic the bag does not have at all (a bag of an older flap_ros, or of another tool) is not checked.

``N`` and ``S`` come from the physics' ``run`` diagnostics (``started``: ``samples_per_stroke``; the final one:
``strokes`` and, since the recorder counts, ``published``, the physics' own count of every message it sent).
The recorder writes its received counts into the bag's ``custom_data`` (``flap_ros.received_counts``) with the
publishers' (``flap_ros.published_counts``: the physics' and, when a visualizer ran, its count of ``/flap/markers``). :func:`recording_check` compares the three and names every gap
with its topic and stroke range. ``/clock`` is best effort with depth 1: its gaps are expected and not reported
(``msg_docs/clock.md``).

Pure (numpy, the bag reader); no ROS import.
"""
from __future__ import annotations

import json
import struct
from typing import Any, Mapping

import numpy as np

from flap_ros.bags import reader as br
from flap_ros.core.topics import TOPICS as CONTRACT, absolute

__all__ = ["recording_check", "describe_gaps", "json_counts", "stroke_ranges", "GRID_TOPICS", "PHYSICS_TOPICS", "VIEW_TOPICS"]

#: contract topic -> its grid: ``samples`` (t = 0 + S per stroke), ``strokes`` (n T, n < N), ``boundaries`` (n T, n <= N)
GRID_TOPICS = {"state": "samples", "wing_joints": "samples", "aero_wrench": "samples", "aero_wrench_left": "samples",
               "aero_wrench_right": "samples", "stroke_power": "strokes",
               "haltere": "boundaries", "vision": "boundaries", "wing_command": "boundaries",
               "wing_command_unlimited": "boundaries"}

#: the topics the physics counts (its final ``run`` diagnostic, value ``published``)
PHYSICS_TOPICS = ("state", "wing_joints", "aero_wrench", "aero_wrench_left", "aero_wrench_right", "stroke_power", "applied_velocity_kick", "applied_wind",
                  "applied_wrench")


#: the topics the visualizer counts (its final ``run`` diagnostic, written by the recorder with the physics' counts)
VIEW_TOPICS = ("markers",)


def stroke_ranges(strokes) -> list[list[int]]:
    """``[3, 4, 5, 9]`` -> ``[[3, 5], [9, 9]]`` (sorted, inclusive ranges)."""
    out: list[list[int]] = []
    for s in sorted({int(v) for v in strokes}):
        if out and s == out[-1][1] + 1:
            out[-1][1] = s
        else:
            out.append([s, s])
    return out


def _stamps_ns(bag: br.Bag, topic: str) -> np.ndarray:
    """Header stamps of a topic whose message starts with ``std_msgs/Header`` (raw CDR: the 4-byte
    encapsulation, then ``int32 sec``, ``uint32 nanosec``)."""
    out = []
    for m in bag.messages(topic, decode=False):
        data = bytes(m.message)
        endian = "<" if data[1] == 1 else ">"
        sec, nsec = struct.unpack_from(endian + "iI", data, 4)
        out.append(sec * 1_000_000_000 + nsec)
    return np.asarray(out, dtype=np.int64)


def _grid_gaps(kind: str, stamps: np.ndarray, n_strokes: int, samples: int | None, T: float,
               last_boundary: bool = True) -> tuple[int, list[int]]:
    """(expected count, strokes with fewer messages than the grid has) of one topic; ``last_boundary``: the
    boundary ``N T`` after the last stroke belongs to the run (not when the run was cut short)."""
    boundary = np.array([round(n * T * 1e9) for n in range(n_strokes + 1)], dtype=np.int64)
    have = set(stamps.tolist())
    if kind == "strokes":
        return n_strokes, [n for n in range(n_strokes) if int(boundary[n]) not in have]
    if kind == "boundaries" and not last_boundary:
        return n_strokes, [n for n in range(n_strokes) if int(boundary[n]) not in have]
    if kind == "boundaries":
        return n_strokes + 1, [n for n in range(n_strokes + 1) if int(boundary[n]) not in have]
    # samples: t = 0 counts as stroke 0's
    S = int(samples)
    pos = stamps[stamps > 0]
    idx = np.searchsorted(boundary, pos, side="left") - 1          # stamp in (n T, (n+1) T] -> n
    counts = np.bincount(idx[(idx >= 0) & (idx < n_strokes)], minlength=n_strokes)
    short = [n for n in range(n_strokes) if counts[n] < S]
    if 0 not in have and 0 not in short:
        short.insert(0, 0)
    return 1 + n_strokes * S, sorted(short)


def json_counts(text: str | None) -> dict:
    """``{topic: count}`` from a JSON counts string (a ``published`` diagnostic value, a bag's
    ``flap_ros.*_counts``); ``{}`` for none or anything that is not such a mapping."""
    if not text:
        return {}
    try:
        d = json.loads(text)
        return {str(k): int(v) for k, v in d.items()} if isinstance(d, Mapping) else {}
    except (TypeError, ValueError):
        return {}


def recording_check(bag: br.Bag, period_s: float | None, topics: Mapping[str, str], *, runs=(),
                    custom: Mapping[str, str] | None = None) -> dict:
    """Compare what the bag holds with what was published (module docstring).

    Parameters
    ----------
    bag : Bag
    period_s : float or None
        Stroke period T (None: only the publishers' counts are compared).
    topics : mapping
        Contract key -> full topic name, where it is not the root namespace's (:func:`flap_ros.core.topics.absolute`).
    runs : sequence of dict
        The physics' ``run`` diagnostics (records with ``message`` and ``values``), in time order.
    custom : mapping, optional
        The bag's ``custom_data``.

    Returns
    -------
    dict
        ``complete`` (bool, or None when the bag does not say enough to tell), ``strokes``,
        ``samples_per_stroke``, ``topics`` {name: {expected, recorded, published?, received?,
        missing_strokes [[a, b], ...]}}, ``gaps`` [{topic, missing, strokes: [[a, b], ...]}] (only topics with
        fewer messages than expected), ``notes``.
    """
    tp = {k: absolute(k) for k in CONTRACT}
    tp.update(topics)
    T = period_s
    runs = [r for r in runs if str(r.get("name", "")).endswith("/physics/run") or "name" not in r]
    started = next((r["values"] for r in runs if r["message"] == "started"), {})
    final = next((r["values"] for r in reversed(runs) if r["message"] != "started"), {})
    cd = dict(custom or {})
    published = {**json_counts(cd.get("flap_ros.published_counts")), **json_counts(final.get("published"))}
    received = json_counts(cd.get("flap_ros.received_counts"))
    notes: list[str] = []
    n_strokes = int(final["strokes"]) if "strokes" in final else None
    samples = int(started["samples_per_stroke"]) if "samples_per_stroke" in started else None
    if n_strokes is None and T:
        # no final diagnostic (physics or recorder killed): check up to the last stroke the bag has
        sp = tp["stroke_power"]
        if sp in bag.topics and bag.topics[sp].message_count:
            n_strokes = int(round(int(_stamps_ns(bag, sp).max()) / (T * 1e9))) + 1
            notes.append(f"no final run diagnostic: checked strokes 0..{n_strokes - 1}, the last the bag has")
    out: dict[str, Any] = {"strokes": n_strokes, "samples_per_stroke": samples, "topics": {}, "gaps": [],
                           "notes": notes}
    checked = 0
    for key in list(GRID_TOPICS) + [k for k in PHYSICS_TOPICS + VIEW_TOPICS if k not in GRID_TOPICS]:
        name = tp[key]
        if name not in bag.topics and name not in published:
            continue          # not recorded at all (a bag of an older flap_ros or another tool): analyze names it
        rec = bag.topics[name].message_count if name in bag.topics else 0
        row: dict[str, Any] = {"recorded": rec}
        if name in published:
            row["published"] = published[name]
        if name in received:
            row["received"] = received[name]
        missing_strokes: list[int] = []
        expected = row.get("published")
        kind = GRID_TOPICS.get(key)
        if kind and T and n_strokes is not None and (kind != "samples" or samples):
            stamps = _stamps_ns(bag, name) if name in bag.topics else np.zeros(0, np.int64)
            on_grid = kind == "samples" or not stamps.size or np.all(
                np.abs(stamps / (T * 1e9) - np.round(stamps / (T * 1e9))) < 1e-6)
            if on_grid:
                e, missing_strokes = _grid_gaps(kind, stamps, n_strokes, samples, T, last_boundary=bool(final))
                expected = max(expected or 0, e) if key in PHYSICS_TOPICS else e
            else:
                notes.append(f"{name}: stamps off the stroke grid (a non-default rate): counted, not located")
        if expected is None:
            continue
        checked += 1
        row["expected"] = int(expected)
        row["missing_strokes"] = stroke_ranges(missing_strokes)
        out["topics"][name] = row
        lost = int(expected) - rec
        if lost > 0 or missing_strokes:
            out["gaps"].append({"topic": name, "missing": max(lost, 0), "strokes": row["missing_strokes"]})
    out["complete"] = (not out["gaps"]) if checked else None
    return out


def describe_gaps(check: Mapping) -> list[str]:
    """One line per gap: ``/flap/state: 12 of 3001 messages missing (strokes 40-41)``; gaps marked ``explained``
    (their publisher exited during the run, so they were never sent) are left out."""
    lines = []
    for g in check.get("gaps", []):
        if g.get("explained"):
            continue
        row = check["topics"][g["topic"]]
        where = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in g["strokes"]) or "strokes unknown"
        lines.append(f"{g['topic']}: {g['missing']} of {row['expected']} messages missing from the bag (strokes {where})")
    return lines

