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
import numbers
import os
from concurrent.futures import ProcessPoolExecutor
from itertools import accumulate

from flap_ros.core.memo import LastValue, value_key

__all__ = ["BatchMember", "BatchTree", "fly_tree", "run_batch", "shutdown", "default_workers"]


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
    reduce : callable or None
        A picklable function of the member's result, applied where the member is flown (in the worker): the
        batch returns its value instead of the result (what a caller keeps of a run, computed in parallel and
        not sent back as whole trajectories).
    """

    scenario: object
    seed: int | None = None
    strokes: int | None = None
    gains: object = None
    insect: object = None
    options: dict = dataclasses.field(default_factory=dict)
    reduce: object = None


def fly_member(m: BatchMember):
    """One member through ``run_closed_loop`` (top level: picklable); its ``reduce`` of the result when it has one."""
    from flap_ros.core.closed_loop import run_closed_loop
    from flap_ros.core.laws import gains_from_data

    g = m.gains
    if g is not None and isinstance(g, dict):       # (a tuning candidate's kick runs come one after the other)
        data = g
        g = _GAINS.get(value_key(data), lambda _key: gains_from_data(data, source="batch gains"))
    r = run_closed_loop(m.scenario, strokes=m.strokes, seed=m.seed, insect=_insect(m.insect), gains=g,
                        **dict(m.options))
    return r if m.reduce is None else m.reduce(r)


#: the last gains mapping's gains object (:func:`fly_member`; keyed by the mapping's value, types included, so a
#: mapping the parser would refuse is never taken for an equal one it accepted)
_GAINS = LastValue(lambda a, b: a is not None and a == b)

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


@dataclasses.dataclass(frozen=True)
class BatchTree:
    """A trunk run and branches that share its first strokes: ``fork_stroke`` strokes are flown once
    (the trunk's), then each branch goes on from a copy of the whole loop (physics, injector, sensor,
    controller) with its own scenario's perturbations. Each branch gives exactly its own
    ``run_closed_loop``, because up to the fork the two runs are the same computation: the fork is
    refused (ValueError) unless the branch's sensor, seeds, controller switch and every injector message
    delivered before the fork equal the trunk's.

    Attributes
    ----------
    trunk : BatchMember
        Its ``gains``, ``insect``, ``options`` (and ``seed``) hold for the branches too.
    branches : tuple of (scenario, strokes or None)
    fork_stroke : int
        Strokes flown before the branches part (the trunk's messages delivered until then).
    """

    trunk: BatchMember
    branches: tuple
    fork_stroke: int


def fly_tree(tree: BatchTree) -> list:
    """``[trunk result, branch results...]`` of a :class:`BatchTree` (each a ClosedLoopResult)."""
    import copy

    from flap_ros.core.closed_loop import LoopController, LoopRun, loop_start, scenario_with_seed
    from flap_ros.core.laws import gains_from_data, load_gains
    from flap_ros.core.periodic_hover import resolve_start
    from flap_ros.core.perturbation_player import PerturbationPlayer
    from flap_ros.core.scenario import load_scenario

    m = tree.trunk
    if m.reduce is not None:
        raise ValueError("BatchTree: the trunk's reduce is not applied to a tree's runs; reduce the list fly_tree returns")
    insect = _insect(m.insect)
    opts = dict(m.options)
    run_kw = {k: opts.pop(k) for k in ("samples_per_stroke", "wind_samples_per_stroke", "lookahead_strokes",
                                      "max_position_deviation_m", "max_attitude_deviation_rad", "reference")
              if k in opts}
    start = opts.pop("start", None)
    solver = opts.pop("periodic_solver", "chord")
    if opts:
        raise ValueError(f"BatchTree: unknown run options {sorted(opts)}")

    def loaded(sc):
        return scenario_with_seed(sc if hasattr(sc, "events") else load_scenario(sc), m.seed)

    sc0 = loaded(m.scenario)
    g = m.gains
    g = gains_from_data(g, source="batch gains") if isinstance(g, dict) else g
    if g is None:
        g = load_gains(sc0.gains_path())
    start = resolve_start(sc0, start)
    fork = int(tree.fork_stroke)

    def fly(run, ctrl, n_from, n_to, cmds):
        for n in range(n_from, n_to):
            run.deliver()
            out = ctrl.on_reading(n, run.wire)
            cmds.append((out.command, out.command_unlimited))
            if not run.fly(out.command):
                return False
        return True

    def result(run, ctrl, cmds):
        from flap_ros.core.closed_loop import ClosedLoopResult
        from flap_ros.core.commands import N_COMMAND
        import numpy as np
        c = np.array([a for a, _ in cmds]).reshape(-1, N_COMMAND)
        cu = np.array([b for _, b in cmds]).reshape(-1, N_COMMAND)
        return ClosedLoopResult(np.array(run.t_ns, dtype=np.int64), np.array(run.x), c, cu, run.divergence,
                                run.period_s, tuple(ctrl.pd.notes))

    initial, pose = loop_start(start, insect, g, run_kw.get("samples_per_stroke", 10), sc0.controller.enabled, solver)
    run = LoopRun(sc0, insect, initial=initial, **run_kw)
    ctrl = LoopController(g, insect, sc0.controller.enabled, reference_pose=pose)
    ctrl.declare_sensor(run.sensor.declaration())
    n0 = int(m.strokes if m.strokes is not None else sc0.strokes)
    cmds: list = []
    ok = fly(run, ctrl, 0, min(fork, n0), cmds)
    snap = copy.deepcopy((run, ctrl, cmds)) if ok else None
    if ok:
        fly(run, ctrl, run.n, n0, cmds)
    out = [result(run, ctrl, cmds)]
    for sc_b, strokes_b in tree.branches:
        sc = loaded(sc_b)
        nb = int(strokes_b if strokes_b is not None else sc.strokes)
        same = (sc.sensor == sc0.sensor and sc.seed_for("sensor") == sc0.seed_for("sensor")
                and sc.controller.enabled == sc0.controller.enabled and nb >= fork
                and resolve_start(sc, m.options.get("start")) == start)
        b = None
        if same and snap is not None:
            r, c, cm = copy.deepcopy(snap)
            pl = PerturbationPlayer(sc.timeline(r.period_s), r.period_s, r.player.W)
            before = pl.advance(r.player.horizon_ns)
            if _same_messages(before, r.delivered):
                r.player = pl
                fly(r, c, r.n, nb, cm)
                b = result(r, c, cm)
        if b is None:               # not a branch of this trunk after all: flown on its own
            b = fly_member(BatchMember(sc, m.seed, nb, m.gains, m.insect, dict(m.options)))
        out.append(b)
    return out


def _same_messages(a, b) -> bool:
    import numpy as np
    return len(a) == len(b) and all(
        x.kind == y.kind and x.t_ns == y.t_ns and x.frame == y.frame and np.array_equal(x.a, y.a)
        and np.array_equal(x.b, y.b) for x, y in zip(a, b))


def _fly_chunk(chunk):
    return [fly_tree(m) if isinstance(m, BatchTree) else fly_member(m) for m in chunk]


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
    chunk_size : int or sequence of int, optional
        Members per task (default: about four tasks per worker); a sequence gives each task's size in turn (its sum
        the number of members), e.g. whole groups first and single members last, so that the workers finish together.

    Returns
    -------
    list of ClosedLoopResult
        (A member's ``reduce`` of it when it has one; for a :class:`BatchTree` the entry is the list
        ``[trunk, branches...]``.) A member that diverges has its ``divergence`` set, as in ``run_closed_loop`` (what its
        ``reduce`` makes of that, for a reduced member); an error of a member (a bad scenario, say) is raised.
    """
    members = list(members)
    for m in members:
        if not isinstance(m, (BatchMember, BatchTree)):
            raise TypeError(f"members must be BatchMember or BatchTree, got {type(m).__name__}")
    if not members:
        return []
    n_w = default_workers() if workers is None else int(workers)
    if n_w < 1:
        raise ValueError(f"workers must be >= 1, got {workers!r}")
    if chunk_size is not None and not isinstance(chunk_size, numbers.Integral):
        sizes = [int(c) for c in chunk_size]
        if any(c < 1 for c in sizes) or sum(sizes) != len(members):
            raise ValueError(f"chunk sizes must be >= 1 and sum to the {len(members)} members, got {sizes}")
    else:
        cs = int(chunk_size) if chunk_size else max(1, math.ceil(len(members) / (4 * n_w)))
        if cs < 1:
            raise ValueError(f"chunk_size must be >= 1, got {chunk_size!r}")
        sizes = [cs] * (len(members) // cs) + ([len(members) % cs] if len(members) % cs else [])
    if executor is None and (n_w == 1 or len(members) == 1):
        return _fly_chunk(members)
    ex = executor if executor is not None else _pool(n_w)
    bounds = [0, *accumulate(sizes)]
    chunks = [members[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
    out = []
    for part in ex.map(_fly_chunk, chunks):
        out.extend(part)
    return out
