"""Progress on a terminal (tqdm, on stderr) for the long subcommands: ``sim``, ``render``, ``design tune``,
``sweep``. Quiet when stderr is not a TTY or the command prints ``--json`` (its stdout stays one JSON object)."""
from __future__ import annotations

import sys


class Progress:
    """``update(done, total, **postfix)`` moves the bar to ``done`` of ``total``; ``close()`` ends it. Does nothing
    when disabled (module docstring)."""

    def __init__(self, desc: str, unit: str, enabled: bool | None = None, as_json: bool = False):
        self.enabled = (sys.stderr.isatty() if enabled is None else bool(enabled)) and not as_json
        self.desc, self.unit = desc, unit
        self.bar = None

    def update(self, done: int, total: int | None = None, **postfix) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            import os
            import shutil

            from tqdm import tqdm

            try:
                cols, rows = os.get_terminal_size(sys.stderr.fileno())
            except OSError:
                cols = rows = 0
            # a terminal that reports no size (a fresh pseudo-terminal) would hide the bar (tqdm: 0 rows)
            fallback = shutil.get_terminal_size((80, 24))
            self.bar = tqdm(total=total, desc=self.desc, unit=self.unit, file=sys.stderr, leave=True,
                            ncols=cols or fallback.columns, nrows=rows or fallback.lines)
        if total is not None and self.bar.total != total:
            self.bar.total = total
        self.bar.n = int(done)
        if postfix:
            self.bar.set_postfix(postfix, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
