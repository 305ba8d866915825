"""A one-entry memory for values that consecutive calls ask for again (the loop's per-run and per-stroke set-up).

:class:`LastValue` keeps the value made for the last key and makes it again only when the key changes: the
clipped command of a stroke (the next stroke's previous one), an insect's dynamics parameters (every run of a
batch flies the same insect), the gains of a candidate (every kick run of a tuning candidate), the periodic hover's
cache key of an (insect, gains) pair. Nothing is evicted but by the next key; nothing is kept across processes.

Pure Python; no ROS import.
"""
from __future__ import annotations

import operator
from typing import Callable

__all__ = ["LastValue"]

_NOTHING = object()


class LastValue:
    """The value ``make(key)`` of the last key asked for (module docstring).

    Parameters
    ----------
    same : callable
        Whether two keys are the same (default identity, for immutable objects; ``operator.eq`` for values).
    """

    def __init__(self, same: Callable[[object, object], bool] = operator.is_):
        self._same = same
        self._key: object = _NOTHING
        self._value: object = None

    def get(self, key, make: Callable[[object], object]):
        """``make(key)``, or the value kept when ``key`` is the same as the last one (``make`` not called)."""
        if self._key is not _NOTHING and self._same(self._key, key):
            return self._value
        value = make(key)
        self._key, self._value = key, value
        return value
