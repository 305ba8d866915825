"""A one-entry memory for values that consecutive calls ask for again (the loop's per-run and per-stroke set-up).

:class:`LastValue` keeps the value made for the last key and makes it again only when the key changes: the
clipped command of a stroke (the next stroke's previous one), the gains of a candidate (every kick run of a tuning
candidate), the periodic hover's cache key of an (insect, gains) pair. Nothing is evicted but by the next key;
nothing is kept across processes. :func:`value_key` keys unhashable inputs (insects, gains) by their value.

Pure Python; no ROS import.
"""
from __future__ import annotations

import operator
from typing import Callable

__all__ = ["LastValue", "value_key"]


class LastValue:
    """The value ``make(key)`` of the last key asked for (module docstring).

    Parameters
    ----------
    same : callable
        Whether two keys are the same (default identity, for immutable objects; ``operator.eq`` for values).
    """

    def __init__(self, same: Callable[[object, object], bool] = operator.is_):
        self._same = same
        self._entry: tuple | None = None        # (key, value), replaced in one assignment (threads may share it)

    def get(self, key, make: Callable[[object], object]):
        """``make(key)``, or the value kept when ``key`` is the same as the last one (``make`` not called)."""
        entry = self._entry
        if entry is not None and self._same(entry[0], key):
            return entry[1]
        value = make(key)
        self._entry = (key, value)
        return value


def canonical(obj):
    """A picklable value-only copy of ``obj`` (dataclasses, mappings incl. mapping proxies, arrays, sequences)."""
    import dataclasses as dc
    from collections.abc import Mapping

    import numpy as np

    if dc.is_dataclass(obj) and not isinstance(obj, type):
        return (type(obj).__qualname__,) + tuple((f.name, canonical(getattr(obj, f.name))) for f in dc.fields(obj))
    if isinstance(obj, Mapping):
        return tuple(sorted((str(k), canonical(v)) for k, v in obj.items()))
    if isinstance(obj, np.ndarray):
        return (obj.shape, str(obj.dtype), obj.tobytes())
    if isinstance(obj, (list, tuple)):
        return tuple(canonical(v) for v in obj)
    if obj is None or isinstance(obj, (bool, int, float, str, bytes)):
        return obj
    return repr(obj)


def value_key(*inputs) -> str | None:
    """A key of ``inputs`` by value, types included (``-0.0`` is not ``0.0``, ``True`` not ``1``; insects and gains are
    unhashable dataclasses holding arrays and mapping proxies): the SHA-256 of their canonical pickle; None when that
    fails (then nothing is cached)."""
    import hashlib
    import pickle

    try:
        return hashlib.sha256(pickle.dumps(canonical(inputs), protocol=4)).hexdigest()
    except Exception:  # noqa: BLE001 - anything that does not reduce to values is simply not cached
        return None
