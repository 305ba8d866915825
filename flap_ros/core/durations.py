"""A time given in wing strokes or in seconds: the one rule for every config key pair ``<name>_strokes`` /
``<name>_s`` (scenario event times and durations, sensor delays).

Strokes are primary (the loop runs per stroke and the thesis states its times in stroke cycles); a pair
takes at most one of its two keys; a value in strokes is ``n T`` seconds for the stroke period ``T``.
Overriding one key of a pair replaces the other (:func:`override`).

Pure Python; no ROS import.
"""
from __future__ import annotations

import math
from typing import Mapping

__all__ = ["check_pair", "seconds", "override"]


def check_pair(strokes_name: str, strokes, seconds_name: str, secs, *, required: bool = False,
               what: str = "time") -> None:
    """ValueError unless at most one of the pair is given (exactly one with ``required``) and a given value is a
    finite number >= 0; the message names the keys."""
    if strokes is not None and secs is not None:
        raise ValueError(f"give at most one of {strokes_name} and {seconds_name}")
    if required and strokes is None and secs is None:
        raise ValueError(f"missing {what}: give {strokes_name} or {seconds_name}")
    for n, v in ((strokes_name, strokes), (seconds_name, secs)):
        if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                  and v >= 0):
            raise ValueError(f"{n} must be a finite number >= 0, got {v!r}")


def seconds(strokes, secs, period_s: float, default_strokes: float | None = None,
            default_s: float | None = None) -> float | None:
    """The pair in seconds: ``strokes * period_s``, else ``secs``, else the default (in strokes or seconds)."""
    if strokes is not None:
        return float(strokes) * float(period_s)
    if secs is not None:
        return float(secs)
    if default_strokes is not None:
        return float(default_strokes) * float(period_s)
    return default_s


def override(fields: Mapping, changes: Mapping) -> dict:
    """``fields`` with ``changes`` applied, where a changed ``<name>_strokes`` drops ``<name>_s`` and the other
    way round (so that the pair stays one value)."""
    out = dict(fields)
    for key in changes:
        for mine, other in (("_strokes", "_s"), ("_s", "_strokes")):
            if key.endswith(mine):
                out.pop(key[: -len(mine)] + other, None)
    out.update(changes)
    return out
