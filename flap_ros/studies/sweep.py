r"""One sweep runner for every parameter grid: hinge stiffness, gains, delays, perturbation sizes,
Monte Carlo over seeded gusts.

A sweep is a *point function* — an importable ``"package.module:function"`` called as
``function(**point) -> dict`` of scalar results, a pure function of its inputs — and a list of points
(dicts of parameters). The runner

- executes the points in parallel local processes (default) or on a Dask distributed cluster
  (``scheduler="tcp://host:port"``, or a :class:`distributed.Client`);
- records every finished point at once in ``<out>/points.jsonl`` (one JSON line per point), so an
  interrupted sweep resumes where it stopped: points whose key is already recorded are not run again;
- records a point that raises as failed, with its reason, and goes on; the summary counts failures;
- writes the gathered table as ``<out>/results.csv`` and ``<out>/results.json`` (rows in grid order);
- shows progress on stderr when that is a terminal (tqdm).

A point's key is the SHA-256 of its canonical JSON (sorted keys) plus the function path, so the same
point of another sweep function is a different point.
"""
from __future__ import annotations

import csv
import hashlib
import importlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence


class SweepError(ValueError):
    """A sweep cannot be set up (bad range, bad function path, unusable output folder)."""


# ---------------------------------------------------------------------------------------------
# ranges and grids


def parse_range(text: str, name: str = "range") -> list[float]:
    """``START:STOP:N`` (N points, linearly spaced, both ends included), ``START:STOP:N:log``
    (logarithmically spaced) or a comma list ``a,b,c``; every value finite."""
    text = str(text).strip()
    if not text:
        raise SweepError(f"{name}: empty range")
    if ":" in text:
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise SweepError(f"{name}: expected START:STOP:N[:log], got {text!r}")
        try:
            start, stop = float(parts[0]), float(parts[1])
            n = int(parts[2])
        except ValueError:
            raise SweepError(f"{name}: expected START:STOP:N with numbers and an integer N, got {text!r}") from None
        if n < 1:
            raise SweepError(f"{name}: N must be >= 1, got {n}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise SweepError(f"{name}: START and STOP must be finite, got {text!r}")
        if n == 1:
            if start != stop:
                raise SweepError(f"{name}: N = 1 needs START == STOP, got {text!r}")
            return [start]
        if len(parts) == 4:
            if parts[3] != "log":
                raise SweepError(f"{name}: the fourth field may only be 'log', got {parts[3]!r}")
            if start <= 0 or stop <= 0:
                raise SweepError(f"{name}: a log range needs START, STOP > 0, got {text!r}")
            return [float(v) for v in _geomspace(start, stop, n)]
        return [start + (stop - start) * i / (n - 1) for i in range(n)]
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SweepError(f"{name}: expected numbers separated by commas, got {text!r}") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise SweepError(f"{name}: values must be finite, got {text!r}")
    return vals


def _geomspace(a: float, b: float, n: int) -> list[float]:
    la, lb = math.log(a), math.log(b)
    return [math.exp(la + (lb - la) * i / (n - 1)) for i in range(n)]


def grid(axes: Mapping[str, Sequence[Any]], fixed: Mapping[str, Any] | None = None) -> list[dict]:
    """Cartesian product of the axes (in the given order, last axis fastest), plus fixed parameters."""
    names = list(axes)
    for n in names:
        if len(axes[n]) == 0:
            raise SweepError(f"axis {n!r} has no values")
    out = []
    for combo in itertools.product(*(axes[n] for n in names)):
        p = dict(fixed or {})
        p.update(zip(names, combo))
        out.append(p)
    return out


def point_key(function: str, point: Mapping[str, Any]) -> str:
    """Stable identity of a point: SHA-256 of the function path and the point's canonical JSON."""
    doc = json.dumps({"function": function, "point": point}, sort_keys=True, separators=(",", ":"),
                     default=_json_default)
    return hashlib.sha256(doc.encode()).hexdigest()[:24]


def _json_default(obj):
    try:
        import numpy as np

        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


#: modules of flap_ros before its reorganisation into rooms -> where they are now (old sweep commands and
#: stored sweeps keep working)
MOVED_MODULES = {
    "flap_ros.analysis.sweep_points": "flap_ros.studies.sweep_points",
    "flap_ros.analysis.hinge_study": "flap_ros.studies.hinge_study",
}


def resolve_function(path: str) -> Callable[..., Mapping[str, Any]]:
    """Import ``"package.module:function"`` (a module of :data:`MOVED_MODULES` by its new name)."""
    if ":" not in path:
        raise SweepError(f"point function must be 'module:function', got {path!r}")
    mod, name = path.split(":", 1)
    mod = MOVED_MODULES.get(mod, mod)
    try:
        fn = getattr(importlib.import_module(mod), name)
    except (ImportError, AttributeError) as exc:
        raise SweepError(f"cannot import point function {path!r}: {exc}") from None
    if not callable(fn):
        raise SweepError(f"{path!r} is not callable")
    return fn


# ---------------------------------------------------------------------------------------------
# one point (runs in a worker process)


def run_point(function: str, point: Mapping[str, Any]) -> dict:
    """Evaluate one point; never raises: a failure is returned with its reason."""
    t0 = time.perf_counter()
    try:
        out = resolve_function(function)(**point)
        if not isinstance(out, Mapping):
            raise TypeError(f"point function returned {type(out).__name__}, expected a mapping of results")
        results = {}
        for k, v in out.items():
            v = _json_default(v) if not isinstance(v, (int, float, str, bool, type(None), list, dict)) else v
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"result {k!r} is not finite ({v!r})")
            results[k] = v
        status, reason = "ok", ""
    except Exception as exc:  # noqa: BLE001 — the sweep records every failure and goes on
        results, status = {}, "failed"
        reason = f"{type(exc).__name__}: {exc}"
        if os.environ.get("FLAP_ROS_SWEEP_TRACEBACK"):
            reason += "\n" + traceback.format_exc()
    return {"key": point_key(function, point), "point": dict(point), "status": status, "reason": reason,
            "results": results, "wall_s": time.perf_counter() - t0, "pid": os.getpid()}


# ---------------------------------------------------------------------------------------------
# the sweep


@dataclass
class SweepResult:
    """Gathered results (rows in grid order) and counts."""

    rows: list
    out_dir: Path | None
    ran: int = 0
    reused: int = 0
    failed: int = 0
    wall_s: float = 0.0
    workers: int = 1
    backend: str = "local"
    files: dict = field(default_factory=dict)

    def summary(self) -> dict:
        return {"points": len(self.rows), "ran": self.ran, "reused": self.reused, "failed": self.failed,
                "wall_s": self.wall_s, "workers": self.workers, "backend": self.backend, "files": self.files}


class _Progress:
    """Points done of the total on stderr (tqdm), when enabled and stderr is a terminal."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.done, self.failed = total, 0, 0
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="sweep", unit="point", file=sys.stderr, ncols=100, nrows=24)

    def update(self, failed: bool):
        self.done += 1
        self.failed += int(failed)
        if self.bar is None:
            return
        self.bar.set_postfix(failed=self.failed, refresh=False)
        self.bar.update(1)
        if self.done == self.total:
            self.bar.close()


def _load_done(path: Path) -> dict:
    done = {}
    if path.is_file():
        for line in path.read_text().splitlines():
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue          # a line cut by an interruption: that point runs again
            done[rec["key"]] = rec
    return done


def run_sweep(function: str, points: Iterable[Mapping[str, Any]], out_dir: str | Path | None = None, *,
              workers: int | None = None, scheduler: Any = None, progress: bool = True,
              resume: bool = True) -> SweepResult:
    """Run ``function`` over ``points`` (see the module docstring).

    Parameters
    ----------
    function : str
        ``"module:function"``; called as ``function(**point)`` in the workers.
    points : iterable of mappings
    out_dir : path, optional
        Where points.jsonl and the result tables go; without it nothing is written or resumed.
    workers : int, optional
        Local worker processes (default: the CPU count); 1 runs in this process.
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``"tcp://127.0.0.1:8786"``) or a client: run there instead.
    """
    resolve_function(function)               # fail early, in the caller, on a bad path
    points = [dict(p) for p in points]
    out = Path(out_dir) if out_dir is not None else None
    journal = None
    done = {}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        journal = out / "points.jsonl"
        if resume:
            done = _load_done(journal)
        elif journal.exists():
            journal.unlink()
    keys = [point_key(function, p) for p in points]
    todo = [(k, p) for k, p in zip(keys, points) if k not in done]
    todo = list({k: (k, p) for k, p in todo}.values())          # a repeated point runs once
    prog = _Progress(len(todo), progress and len(todo) > 0)
    t0 = time.perf_counter()
    records = dict(done)

    def record(rec):
        records[rec["key"]] = rec
        if journal is not None:
            with journal.open("a") as fh:
                fh.write(json.dumps(rec, sort_keys=True, default=_json_default) + "\n")
        prog.update(rec["status"] != "ok")

    backend = "local"
    n_workers = 1
    if scheduler is not None:
        backend = "dask"
        from distributed import Client, as_completed as dask_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler, set_as_default=False)
        try:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            futs = [client.submit(run_point, function, p, key=f"flap-sweep-{k}", pure=False) for k, p in todo]
            for _fut, rec in dask_completed(futs, loop=client.loop, with_results=True):
                record(rec)
        finally:
            if client is not scheduler:
                client.close()
    else:
        n_workers = workers or os.cpu_count() or 1
        if n_workers <= 1 or len(todo) <= 1:
            n_workers = 1
            for _, p in todo:
                record(run_point(function, p))
        else:
            with ProcessPoolExecutor(max_workers=n_workers) as pool:
                futs = [pool.submit(run_point, function, p) for _, p in todo]
                for fut in as_completed(futs):
                    record(fut.result())
    rows = [records[k] for k in keys]
    res = SweepResult(rows=rows, out_dir=out, ran=len(todo), reused=len(points) - len(todo),
                      failed=sum(r["status"] != "ok" for r in rows), wall_s=time.perf_counter() - t0,
                      workers=n_workers, backend=backend)
    if out is not None:
        res.files = write_tables(rows, out)
    return res


def flatten(row: Mapping[str, Any]) -> dict:
    """One table row: the point's parameters, its results, status, reason, wall time."""
    flat = {}
    for k, v in row["point"].items():
        flat[k] = v
    for k, v in row["results"].items():
        flat[k] = json.dumps(v) if isinstance(v, (list, dict)) else v
    flat.update({"status": row["status"], "reason": row["reason"], "wall_s": row["wall_s"], "key": row["key"]})
    return flat


def write_tables(rows: Sequence[Mapping[str, Any]], out_dir: Path) -> dict:
    """results.csv (tidy, one row per point) and results.json (the records)."""
    flat = [flatten(r) for r in rows]
    cols = []
    for f in flat:
        for k in f:
            if k not in cols:
                cols.append(k)
    csv_path = out_dir / "results.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for f in flat:
            w.writerow(f)
    json_path = out_dir / "results.json"
    json_path.write_text(json.dumps(list(rows), indent=1, sort_keys=True, default=_json_default))
    return {"csv": str(csv_path), "json": str(json_path), "journal": str(out_dir / "points.jsonl")}
