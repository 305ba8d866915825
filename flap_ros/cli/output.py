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
