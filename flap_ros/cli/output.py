"""What every ``flap-ros`` subcommand prints: one JSON object (``--json``) or a human table on stdout, errors
on stderr with the exit code."""
from __future__ import annotations

import json
import math
import sys
from typing import Any, Callable

from flap_ros.core.exit_codes import EXIT_USAGE


def _json_default(obj: Any):
    import numpy as np

    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _finite(obj: Any):
    """Replace NaN/inf by None so that the output is strict JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def emit(result: dict, as_json: bool, human: Callable[[dict], str] | None = None) -> None:
    """Print ``result`` as one JSON object (``as_json``) or through the ``human`` formatter."""
    if as_json:
        text = json.dumps(_finite(json.loads(json.dumps(result, default=_json_default))))
        sys.stdout.write(text + "\n")
    else:
        sys.stdout.write((human(result) if human else json.dumps(result, indent=2, default=_json_default)) + "\n")
    sys.stdout.flush()


def fail(message: str, code: int = EXIT_USAGE) -> int:
    """Report an error on stderr and return the exit code."""
    sys.stderr.write(f"flap-ros: error: {message}\n")
    return code


def table(header: list[list[str]], rows: list[list[str]], left: int = 1) -> list[str]:
    """Rows of text cells as aligned columns: each column as wide as its widest cell, two spaces between
    columns (cells never run together), the first ``left`` columns left-aligned, the others right-aligned."""
    cols = max(len(r) for r in header + rows)
    width = [max(len(r[j]) for r in header + rows if j < len(r)) for j in range(cols)]
    out = []
    for r in header + rows:
        cells = [(c.ljust(width[j]) if j < left else c.rjust(width[j])) for j, c in enumerate(r)]
        out.append("  ".join(cells).rstrip())
    return out


def recording_line(check) -> str:
    """One line on whether the bag holds everything published (:func:`flap_ros.bags.completeness.recording_check`)."""
    if not check or check.get("complete") is None:
        return "recording: not checked (the bag does not say what was published)"
    if check["complete"]:
        n = sum(r["recorded"] for r in check["topics"].values())
        return f"recording: complete ({n} lockstep messages, every one published is in the bag)"
    return f"recording: INCOMPLETE, {len(check['gaps'])} topic(s) lost messages (notes below)"
