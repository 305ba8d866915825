r"""Many insects at once: N independent closed loops spread over the cores.

:func:`run_batch` flies a list of :class:`BatchMember` (each its own scenario, seed, gains, insect,
length) and returns one :class:`flap_ros.core.closed_loop.ClosedLoopResult` per member, in order. Each
member is flown by :func:`flap_ros.core.closed_loop.run_closed_loop` itself (the nodes' cores: the
compiled dynamics and sensor, the controller's per-stroke step), so every trajectory is exactly the one
its own ``run_closed_loop`` gives (``tests/core/test_batch.py``); the members are independent, so the
batch is parallel over processes: a pool of worker processes that is kept between calls (each worker
loads the compiled kernels once, so the first batch pays a few seconds of start-up; :func:`shutdown` ends
it, and it ends with the interpreter), fed
chunks of members so that a chunk amortizes the cost of sending it.

Why processes and not threads over one compiled loop: the controller laws are per-stroke Python steps
behind the controller interface (the thesis PD and any other law plug in there), so the part of a
stroke that is not compiled holds the GIL; processes run those steps in parallel too.

On a Dask cluster each task runs a batch (:func:`run_batch` with ``workers=1`` inside the task).

Pure numpy (+ the numba kernels of the loop); no ROS import.
"""
from __future__ import annotations

import atexit
import dataclasses
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

__all__ = ["BatchMember", "run_batch", "shutdown", "default_workers"]


@dataclasses.dataclass(frozen=True)
class BatchMember:
    """One insect of a batch: the arguments of :func:`flap_ros.core.closed_loop.run_closed_loop`.

    Attributes
    ----------
    scenario : Scenario, name or path
    seed : int or None
        Replaces the scenario seed.
    strokes : int or None
        Run length (default the scenario's).
    gains : ControllerGains, gains mapping or None
        None: the scenario's gains file (else the shipped one).
    insect : path or None
        Insect YAML (None: the shipped one). An ``InsectParams`` object works with ``workers=1`` only
        when it cannot be pickled.
    options : dict
        Other keyword arguments of ``run_closed_loop`` (``samples_per_stroke``, divergence bounds, ...).
    """

    scenario: object
    seed: int | None = None
    strokes: int | None = None
    gains: object = None
    insect: object = None
    options: dict = dataclasses.field(default_factory=dict)


def fly_member(m: BatchMember):
    """One member through ``run_closed_loop`` (top level: picklable)."""
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.controller import gains_from_mapping

    g = m.gains
    if g is not None and isinstance(g, dict):
        g = gains_from_mapping(g, source="batch gains")
    return run_closed_loop(m.scenario, strokes=m.strokes, seed=m.seed, insect=_insect(m.insect), gains=g,
                           **dict(m.options))


_INSECTS: dict = {}


def _insect(insect):
    """A loaded insect for a path or None, loaded once per process (InsectParams is immutable); the file's
    modification time is part of the key, so an edited file is loaded again."""
    if insect is not None and hasattr(insect, "morphology"):
        return insect
    from flap_ros.core.params import default_insect_path, load_insect

    path = os.path.abspath(os.fspath(insect if insect is not None else default_insect_path()))
    try:
        key = (path, os.stat(path).st_mtime_ns)
    except OSError:
        return load_insect(insect)          # let the loader say what is wrong
    if key not in _INSECTS:
        _INSECTS[key] = load_insect(path)
    return _INSECTS[key]


def _fly_chunk(chunk):
    return [fly_member(m) for m in chunk]


_POOL: ProcessPoolExecutor | None = None
_POOL_WORKERS = 0


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:           # not Linux
        return max(1, os.cpu_count() or 1)


def _pool(workers: int) -> ProcessPoolExecutor:
    global _POOL, _POOL_WORKERS
    if _POOL is None or _POOL_WORKERS != workers:
        shutdown()
        # spawned, not forked: a fork of a process that has run the compiled kernels can crash
        _POOL, _POOL_WORKERS = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")), workers
    return _POOL


def shutdown() -> None:
    """End the worker pool (if any); the next batch starts a new one."""
    global _POOL, _POOL_WORKERS
    if _POOL is not None:
        _POOL.shutdown()
    _POOL, _POOL_WORKERS = None, 0


atexit.register(shutdown)


def run_batch(members, workers: int | None = None, executor=None, chunk_size: int | None = None) -> list:
    """Fly every member (module docstring); results in the members' order.

    Parameters
    ----------
    members : sequence of BatchMember
    workers : int, optional
        Processes (default: the cores this process may use; 1: in this process, one after the other).
    executor : concurrent.futures.Executor, optional
        Use this one instead of the module's pool (its ``map`` gets chunks of members).
    chunk_size : int, optional
        Members per task (default: about four tasks per worker).

    Returns
    -------
    list of ClosedLoopResult
        A member that diverges has its ``divergence`` set, as in ``run_closed_loop``; an error of a
        member (a bad scenario, say) is raised.
    """
    members = list(members)
    for m in members:
        if not isinstance(m, BatchMember):
            raise TypeError(f"members must be BatchMember, got {type(m).__name__}")
    if not members:
        return []
    n_w = default_workers() if workers is None else int(workers)
    if n_w < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    if executor is None and (n_w == 1 or len(members) == 1):
        return [fly_member(m) for m in members]
    ex = executor if executor is not None else _pool(n_w)
    cs = int(chunk_size) if chunk_size else max(1, math.ceil(len(members) / (4 * n_w)))
    chunks = [members[i:i + cs] for i in range(0, len(members), cs)]
    out = []
    for part in ex.map(_fly_chunk, chunks):
        out.extend(part)
    return out
