"""A flight through the five processes: run a scenario with every node as its own process, record a bag,
summarise it (the library behind ``flap-ros sim``, :mod:`flap_ros.cli.sim`).

What it does (:func:`run_simulation`):

1. loads the scenario (a bad file is an error naming the key, exit 2);
2. starts ``recorder``, ``visualizer`` (with ``view=True``, as ``flap-ros sim`` does), ``haltere``, ``controller``, ``gust_injector``
   and ``physics``, each as its own
   process with the executable ``ros2 run flap_ros <exe>`` resolves (ament index, else the venv's
   ``bin``; :mod:`flap_ros.ros.launcher`), the localhost-only DDS profile, ``use_sim_time`` and the
   scenario's parameters; per-process logs go to ``<bag>.logs/``;
3. physics waits for discovery (its ``start_barrier``: every contract endpoint of the graph present
   and its own publishers matched), then runs the scenario in lockstep;
4. when physics exits (end of the scenario, or a divergence) the recorder closes the bag by itself;
   then every process it started is stopped (SIGINT, SIGTERM, SIGKILL) and reaped, also on errors
   and Ctrl-C;
5. reads the bag back (:mod:`flap_ros.bags.reader`, :mod:`flap_ros.bags.metrics`) and
   prints the summary: per degree of freedom the peak deviation and the restoring time in strokes
   (5 % criterion, thesis section 4.5.3), the real-time factor (simulated over wall time, after
   start-up, as the physics measured it), the lockstep timeouts, the rejected perturbations and the
   bag path.

The report (:attr:`SimResult.report`) has the keys ``dofs`` (as ``flap-ros analyze``),
``real_time_factor``, ``timeouts``, ``rejected``, ``bag``, ``scenario``, ``strokes``, ``seed``, ``exit``,
``reason``, ``startup_s``, ``wall_s``, ``processes``; the exit code is one of
:mod:`flap_ros.core.exit_codes` (0 done, 3 the state diverged, 1 a process failed).

With ``fused=True`` (``flap-ros sim --fused``) one ``flight`` process (:mod:`flap_ros.nodes.flight`) plays
physics, haltere, controller and gust injector: the same topics, messages and bag, without the four links on DDS.

No rclpy import here: it only starts processes and reads the bag.
"""
from __future__ import annotations

import json
import math
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from flap_ros.core.exit_codes import EXIT_DIVERGED, EXIT_FAILED, EXIT_INTERRUPTED
from flap_ros.core.topics import FLIGHT_ROLES
from flap_ros.ros.dds_env import FLAP_ROS_DOMAIN_ID, DomainLock

__all__ = ["run_simulation", "SimResult", "barrier_entries", "NODES"]

#: start order (physics last: it owns the start barrier)
NODES = ("recorder", "visualizer", "haltere", "controller", "gust_injector", "physics")
#: ``fused=True`` (``flap-ros sim --fused``): the flight node plays physics, haltere, controller and gust injector
FUSED_NODES = ("recorder", "visualizer", "flight")


def barrier_entries(nodes=None) -> list[str]:
    """``topic:publishers:subscribers`` for physics' start barrier: every endpoint of the contract of ``nodes``
    (default every node of :data:`NODES`; ``flap-ros sim --no-view`` leaves the visualizer out)."""
    from flap_ros.core.topics import NODE_TOPICS, TOPICS

    pubs: dict[str, int] = {}
    subs: dict[str, int] = {}
    for node, ends in NODE_TOPICS.items():
        if node not in (NODES if nodes is None else nodes):
            continue
        for k in ends["pub"]:
            pubs[k] = pubs.get(k, 0) + 1
        for k in ends["sub"]:
            subs[k] = subs.get(k, 0) + 1
    out = []
    for k, topic in TOPICS.items():
        out.append(f"{topic}:{pubs.get(k, 0)}:{subs.get(k, 0)}")
    return out


@dataclass
class SimResult:
    """What :func:`run_simulation` returns (also the JSON report)."""

    report: dict
    exit_code: int
    bag: Path
    processes: dict = field(default_factory=dict)


def _default_bag(scenario_name: str) -> Path:
    return Path("flap_ros_runs") / f"{scenario_name}-{time.strftime('%Y%m%d-%H%M%S')}"


def summarize_bag(bag_path: Path, scenario=None) -> dict:
    """Per-DoF metrics, timeouts, rejections and the physics' own figures from a recorded bag."""
    from flap_ros.bags import metrics as bm
    from flap_ros.bags import reader as br

    out: dict[str, Any] = {}
    with br.open_bag(bag_path) as bag:
        diags = [dict(d, t_s=d["t_s"]) for d in br.diagnostics(bag, "/flap/diagnostics")] \
            if "/flap/diagnostics" in bag.topics else []
        finished = next((d for d in diags if d["name"].endswith("/physics/run") and d["message"] != "started"), None)
        started = next((d for d in diags if d["name"].endswith("/physics/run") and d["message"] == "started"), None)
        div = next((d for d in diags if d["name"].endswith("/physics/divergence")), None)
        out["timeouts"] = [d for d in diags if d["name"].endswith("/lockstep") and "timeout" in d["message"]]
        out["rejected"] = [d for d in diags if d["name"].endswith("/perturbation") and "rejected" in d["message"]]
        out["diagnostics_count"] = len(diags)
        out["finished"] = finished
        out["started"] = started
        out["divergence"] = div
        try:
            out["dofs"] = bm.dof_metrics(bag, scenario=scenario)
        except Exception as exc:  # noqa: BLE001 - a summary never hides the run's own result
            out["dofs"] = {}
            out["dofs_error"] = f"{type(exc).__name__}: {exc}"
        out["messages"] = {t: i.message_count for t, i in sorted(bag.topics.items())}
        out["recovery"] = None if bag.recovery.complete else bag.recovery.as_dict()
        from flap_ros.bags.completeness import recording_check

        T = bm.stroke_period(bag)["period_s"]
        out["recording"] = recording_check(bag, T, bm.TOPICS,
                                           runs=[d for d in diags if d["name"].endswith("/physics/run")],
                                           custom=bm.custom_data(bag))
        ev = bm.diagnostic_events(bag, period_s=T) if diags else {"accepted": [], "run": []}
        out["unapplied"] = bm.unapplied_perturbations(ev["accepted"], ev["run"], T)
    return out


def run_simulation(scenario: str = "gust_1cos", *, strokes: int | None = None, bag: str | os.PathLike | None = None,
                   seed: int | None = None, samples_per_stroke: int = 10, command_timeout_s: float = 2.0,
                   node_params: Mapping[str, Mapping[str, Any]] | None = None, log_dir: str | os.PathLike | None = None,
                   namespace: str | None = None, env: Mapping[str, str] | None = None,
                   on_poll: Callable[[Any, dict, float], None] | None = None, timeout_s: float | None = None,
                   summarize: bool = True, start_timeout_s: float = 60.0,
                   node_env: Mapping[str, Mapping[str, str]] | None = None,
                   domain_id: int | None = None, keep_going: bool = False,
                   say: Callable[[str], None] | None = None, gains_file: str | os.PathLike | None = None,
                   insect: str | os.PathLike | None = None, start: str | None = None, view: bool = False,
                   on_stroke: Callable[[int, int, float], None] | None = None, fused: bool = False) -> SimResult:
    """Run one scenario through the node processes (module docstring).

    Parameters
    ----------
    scenario : str
        Shipped scenario name or path to a scenario YAML.
    strokes, seed : int, optional
        Override the scenario's run length / seed.
    keep_going : bool
        When a node other than physics exits during the run, fly on (physics keeps the last command and
        reports the lockstep timeouts, as for nodes started by hand); default: stop the run at once (physics
        is interrupted, the bag closed) and report which process exited and how.
    gains_file : path, optional
        Controller gains of either law (``law:``), instead of the scenario's ``controller.gains_file`` (default
        the shipped thesis-PD gains); loaded (strictly) before any process starts.
    insect : path, optional
        Insect YAML instead of the scenario's ``insect:`` (default the shipped bumblebee); loaded first too.
    start : {'periodic', 'rest'}, optional
        Instead of the scenario's ``start:`` (:mod:`flap_ros.core.periodic_hover`).
    fused : bool
        One ``flight`` process (:mod:`flap_ros.nodes.flight`) plays physics, haltere, controller and gust injector
        instead of their four processes (``flap-ros sim --fused``): the same topics and messages, faster
        (``docs/speed.md``); the four links between them are not on DDS, so ``command_timeout_s`` and
        ``keep_going`` have nothing to act on. ``node_params`` and ``node_env`` then name ``flight`` (one of the four
        is an error).
    view : bool
        Start the ``visualizer`` (markers on ``flap/markers``, recorded). ``flap-ros sim`` does unless
        ``--no-view``; this library default is off (the tests of the other nodes run without it).
    on_stroke : callable(strokes_done, strokes, sim_s), optional
        Called while the run goes on with the strokes done so far (read from the recorder's bag as it is
        flushed; progress display of ``flap-ros sim``).
    say : callable(str), optional
        Called at once with a one-line message when a node exits during the run (``flap-ros sim`` prints it).
    bag : path, optional
        Bag directory to create (must not exist); default ``flap_ros_runs/<scenario>-<date-time>``.
    samples_per_stroke : int
        State samples per stroke (physics).
    command_timeout_s : float
        Lockstep timeout of the physics (wall time per stroke).
    node_params : mapping, optional
        Extra ``{node: {param: value}}``.
    log_dir : path, optional
        Per-process logs (default ``<bag>.logs``).
    namespace : str, optional
        Run the graph in this namespace (``-r __ns:=...``).
    env : mapping, optional
        Base environment of the processes (the DDS profile is applied on top).
    on_poll : callable, optional
        ``on_poll(launcher, processes, elapsed_s)`` while waiting for physics (tests: kill a node).
    timeout_s : float, optional
        Wall-clock limit of the whole run (default: generous from the stroke count and timeout).
    summarize : bool
        Read the bag and compute the metrics.
    start_timeout_s : float
        Physics' start-barrier timeout (wall s).
    node_env : mapping, optional
        Extra environment per node ``{node: {VAR: value}}``.
    domain_id : int, optional
        ROS_DOMAIN_ID of every process. Default: the environment's (else the project's 47) when no other
        flap_ros run on this machine holds it, else a free one (:class:`~flap_ros.ros.dds_env.DomainLock`;
        ``say`` tells which): two runs started with the defaults never share a domain.

    Returns
    -------
    SimResult

    Raises
    ------
    flap_ros.core.config.ConfigError
        Bad scenario; FileExistsError: the bag exists.
    """
    from flap_ros.core.closed_loop import scenario_with_seed
    from flap_ros.core.params import load_insect
    from flap_ros.core.scenario import load_scenario

    from flap_ros.core.laws import load_gains
    from flap_ros.core.periodic_hover import resolve_start

    sc = scenario_with_seed(load_scenario(scenario), seed)
    start = resolve_start(sc, start)
    insect_path = Path(insect).resolve() if insect is not None else sc.insect_path()
    ins = load_insect(insect_path)                     # ConfigError naming the file and key, before any process
    gains_path = Path(gains_file).resolve() if gains_file is not None else sc.gains_path()
    if gains_path is not None:
        gains = load_gains(gains_path)
        from flap_ros.core.laws import make_controller

        make_controller(gains, ins)                    # a predictive hover that does not match the insect: refused
    period_s = ins.period_s
    sc = sc.with_strokes(strokes or None, period_s)   # a cut that drops an event is an error
    n_strokes = sc.strokes
    bag_path = Path(bag) if bag is not None else _default_bag(sc.name)
    if bag_path.exists() and any(bag_path.iterdir()):
        raise FileExistsError(f"bag directory {bag_path} exists and is not empty")
    bag_path.parent.mkdir(parents=True, exist_ok=True)
    logs = Path(log_dir) if log_dir is not None else bag_path.with_name(bag_path.name + ".logs")
    common = {"scenario": str(Path(sc.file).resolve()), "seed": int(sc.seed)}
    if insect_path is not None:
        common["insect"] = str(Path(insect_path).resolve())
    run_inputs = {"start": start, **({"gains_file": str(Path(gains_path).resolve())} if gains_path is not None else {})}
    nodes = tuple(n for n in (FUSED_NODES if fused else NODES) if view or n != "visualizer")
    params: dict[str, dict[str, Any]] = {
        "recorder": dict(common, bag=str(bag_path.resolve())),
        "visualizer": {},
        "haltere": dict(common),
        "controller": {"scenario": common["scenario"], **({"insect": common["insect"]} if "insect" in common else {}),
                       **run_inputs},
        "gust_injector": dict(common),
        "physics": dict(common, **run_inputs, strokes=n_strokes, samples_per_stroke=int(samples_per_stroke),
                        command_timeout_s=float(command_timeout_s), start_barrier=barrier_entries(nodes),
                        start_timeout_s=float(start_timeout_s)),
    }
    for node in (r for r in FLIGHT_ROLES if r != "physics"):     # their first publication waits for the readers too
        params[node]["start_barrier"] = params["physics"]["start_barrier"]
    if fused:       # the four roles' parameters on one node (flap_ros.nodes.flight.PARAMETERS); no lockstep to time out
        params["flight"] = {k: v for k, v in params["physics"].items() if k != "command_timeout_s"}
    for node, extra in (node_params or {}).items():
        if fused and node in FLIGHT_ROLES:
            raise ValueError(f"node_params names {node!r}: in a fused run the flight node plays it (its parameters "
                             f"go to 'flight', flap_ros.nodes.flight.PARAMETERS)")
        params.setdefault(node, {}).update(extra)
    if timeout_s is None:
        timeout_s = start_timeout_s + 60.0 + n_strokes * (float(command_timeout_s) + 0.5)
    report: dict[str, Any] = {"scenario": sc.name, "scenario_file": sc.file, "strokes": n_strokes, "seed": sc.seed,
                              "fused": bool(fused),
                              "bag": str(bag_path), "logs": str(logs), "start": start,
                              "gains_file": None if gains_path is None else str(gains_path),
                              "insect": None if insect_path is None else str(insect_path)}
    t_launch = time.monotonic()
    lock = DomainLock()
    if domain_id is None:       # a domain no other flap_ros run holds: the environment's, else a free one
        wanted = int(dict(os.environ if env is None else env).get("ROS_DOMAIN_ID") or FLAP_ROS_DOMAIN_ID)
        domain_id = lock.acquire(wanted)
        if lock.moved and say is not None:
            say(f"ROS_DOMAIN_ID {wanted} is taken by another flap_ros run: this run uses {domain_id} "
                f"(--domain-id {domain_id} for tools that talk to it)")
    report["domain_id"] = int(domain_id)
    try:
        if on_stroke is not None:
            user_poll = on_poll

            def on_poll(launch, procs, elapsed, _progress=_BagProgress(bag_path, period_s, n_strokes, on_stroke)):
                _progress()
                if user_poll is not None:
                    user_poll(launch, procs, elapsed)
        return _run(sc, n_strokes, bag_path, logs, params, report, timeout_s, command_timeout_s, period_s,
                    env, domain_id, namespace, node_env, on_poll, keep_going, say, summarize, t_launch, nodes)
    finally:
        lock.release()


class _BagProgress:
    """Strokes done, read from the recorder's ``metadata.yaml`` (rewritten as it records; its ``duration`` is the
    sim time recorded) at most every half second; calls ``on_stroke(done, total, sim_s)`` when it moved."""

    def __init__(self, bag_path: Path, period_s: float, total: int, on_stroke):
        import re

        self.path, self.T, self.total, self.cb = Path(bag_path) / "metadata.yaml", float(period_s), int(total), on_stroke
        self.re = re.compile(rb"duration:\s*\n\s*nanoseconds:\s*(\d+)")
        self.next = 0.0
        self.done = -1

    def __call__(self) -> None:
        now = time.monotonic()
        if now < self.next:
            return
        self.next = now + 0.5
        try:
            with open(self.path, "rb") as f:
                m = self.re.search(f.read(400))
        except OSError:
            return
        if m is None:
            return
        sim_s = int(m.group(1)) * 1e-9
        done = min(self.total, int(sim_s / self.T + 1e-6))
        if done != self.done:
            self.done = done
            self.cb(done, self.total, sim_s)


def _run(sc, n_strokes, bag_path, logs, params, report, timeout_s, command_timeout_s, period_s, env, domain_id,
         namespace, node_env, on_poll, keep_going, say, summarize, t_launch, nodes=NODES) -> SimResult:
    """The run of :func:`run_simulation` on its domain: start the processes, watch them, close, summarise."""
    from flap_ros.ros.launcher import Launcher, NodeSpec

    codes: dict[str, Any] = {}
    exit_code = 0
    reason = ""
    with Launcher(logs, env=env, domain_id=domain_id) as launch:
        procs = {}
        for name in nodes:      # the flight node keeps wall time: it flies the lockstep without waiting for anyone
            procs[name] = launch.start(NodeSpec(name, namespace=namespace, params=params[name],
                                                env=dict((node_env or {}).get(name, {})),
                                                use_sim_time=None if name == "flight" else True))
        driver = "flight" if "flight" in procs else "physics"
        phys = procs[driver]
        deadline = time.monotonic() + timeout_s
        cpu: dict[str, float] = {}
        exited: dict[str, tuple[str, str]] = {}      # node -> (how it ended, its last stderr line)
        interrupted = False
        try:
            _watch(procs, driver, deadline, launch, t_launch, on_poll, cpu, exited, logs, keep_going, say)
        except KeyboardInterrupt:                    # Ctrl-C: stop, close the bag, say what it keeps
            interrupted = True
            if phys.running:
                phys.send_signal(signal.SIGINT)
        stopped_early = interrupted or bool(exited and not keep_going)
        end = time.monotonic() + 10.0
        while stopped_early and phys.running and time.monotonic() < end:    # physics ends on its SIGINT
            time.sleep(0.05)
        if phys.running and not stopped_early:
            reason = f"{driver} still running after {timeout_s:.0f} s (wall-clock limit of the run)"
            exit_code = EXIT_FAILED
        # the recorder closes the bag by itself once it has seen physics' final diagnostic
        rec = procs["recorder"]
        end = time.monotonic() + (0.0 if stopped_early else 15.0)   # stopped early: close the bag now
        while rec.running and time.monotonic() < end:
            time.sleep(0.05)
        codes = launch.stop_all()
        report["processes"] = {p.label: {"pid": p.pid, "exit": p.returncode, "stopped_by": p.stopped_by,
                                         "cpu_s": cpu.get(p.label)} for p in launch.processes}
        phys_rc = phys.returncode
    report["wall_s"] = time.monotonic() - t_launch
    if exited and not keep_going:
        exit_code = EXIT_FAILED
    if phys_rc == EXIT_DIVERGED:
        exit_code = EXIT_DIVERGED
    elif phys_rc not in (0, None) and not exit_code:
        exit_code = EXIT_FAILED
        reason = f"{driver} exited with {phys_rc}: " + _tail(logs / f"{driver}.stderr.log")
    rec_summary = _last_json_line(logs / "recorder.stdout.log")
    if rec_summary is None and not reason:
        reason = "the recorder did not report (see " + str(logs / "recorder.stderr.log") + ")"
        exit_code = exit_code or EXIT_FAILED
    if summarize and (bag_path / "metadata.yaml").exists():
        s = summarize_bag(bag_path, scenario=sc.file)
        fin = s["finished"] or {}
        vals = fin.get("values", {})
        report["dofs"] = s["dofs"]
        if "dofs_error" in s:
            report["dofs_error"] = s["dofs_error"]
        report["real_time_factor"] = _float(vals.get("real_time_factor"))
        report["sim_wall_s"] = _float(vals.get("wall_s"))
        report["strokes_done"] = int(vals["strokes"]) if "strokes" in vals else None
        report["timeouts"] = len(s["timeouts"])
        report["timeout_events"] = [{"t_s": d["t_s"], "message": d["message"]} for d in s["timeouts"][:20]]
        report["rejected"] = len(s["rejected"])
        report["rejected_events"] = [{"t_s": d["t_s"], "message": d["message"]} for d in s["rejected"][:20]]
        report["messages"] = s["messages"]
        report["bag_recovery"] = s["recovery"]
        report["recording"] = s["recording"]
        report["unapplied_perturbations"] = s["unapplied"]
        if s["started"] is not None and report.get("sim_wall_s") is not None:
            report["startup_s"] = None   # filled below from the process start times
        if s["divergence"] is not None:
            d = s["divergence"]
            reason = reason or d["message"]
            exit_code = EXIT_DIVERGED
    else:
        report.setdefault("dofs", {})
        report.setdefault("real_time_factor", None)
        report.setdefault("timeouts", None)
        report.setdefault("rejected", None)
    if report.get("sim_wall_s") is not None:
        report["startup_s"] = max(0.0, report["wall_s"] - report["sim_wall_s"])
    if (exited or interrupted) and report.get("strokes_done") is None:    # physics stopped before its finish
        report["strokes_done"] = _strokes_in_bag(bag_path, period_s)
    if interrupted:
        exit_code = EXIT_INTERRUPTED
        reason = (f"interrupted (Ctrl-C) at stroke {report.get('strokes_done')}: the bag {bag_path} is closed and "
                  f"keeps what was recorded")
    elif exited:
        msgs = [_exit_message(head, line, report.get("strokes_done")) for head, line in exited.values()]
        report["exited_during_run"] = dict(zip(exited, msgs))
        if keep_going:
            report["notes"] = [f"{m}; the run flew on without it (--keep-going)" for m in msgs]
        if not keep_going or "recorder" in exited:
            reason = "; ".join(msgs)
            exit_code = exit_code or EXIT_FAILED
    if report.get("recording"):
        from flap_ros.bags.completeness import describe_gaps

        # a topic whose publisher exited during the run was not published: no recording gap (said above)
        from flap_ros.core.topics import NODE_TOPICS, absolute

        for g in report["recording"]["gaps"]:
            by = [n for n in exited if any(absolute(k) == g["topic"] for k in NODE_TOPICS.get(n, {}).get("pub", []))]
            if by:
                g["explained"] = f"{by[0]} exited during the run"
        report.setdefault("notes", []).extend(describe_gaps(report["recording"]))
    for u in report.get("unapplied_perturbations") or []:
        report.setdefault("notes", []).append(u["message"])
    if report.get("bag_recovery"):
        report.setdefault("notes", []).append(
            f"the recorder did not close its bag: `flap-ros repair {bag_path}` writes what it holds as a closed bag "
            f"(flap-ros analyze reads it as it is)")
    report["recorder"] = rec_summary
    report["exit"] = exit_code
    report["reason"] = reason
    return SimResult(report, exit_code, bag_path, codes)


def _watch(procs, driver, deadline, launch, t_launch, on_poll, cpu, exited, logs, keep_going, say) -> None:
    """Poll the processes until ``driver`` (physics, or the flight node) ends (or the deadline): CPU times into
    ``cpu``; another node that exits non-zero or by a signal into ``exited``, said at once, and (unless
    ``keep_going``) the run stopped: the driver interrupted, the recorder then stopped, which closes the bag."""
    phys = procs[driver]
    while phys.running and time.monotonic() < deadline:
        if on_poll is not None:
            on_poll(launch, procs, time.monotonic() - t_launch)
        for name, p in procs.items():
            c = _cpu_s(p.pid)
            if c is not None:
                cpu[name] = c
            if name != driver and name not in exited and not p.running and p.returncode != 0:
                # (an exit 0 is a node's normal end: the recorder's after physics' finish)
                exited[name] = _exit_description(p, logs / f"{name}.stderr.log")
                if say is not None:
                    say(_exit_message(*exited[name]) + ("; flying on (--keep-going)" if keep_going
                                                        else "; stopping the run"))
                if not keep_going:
                    phys.send_signal(signal.SIGINT)
        time.sleep(0.05)


def _exit_description(proc, stderr_log: Path) -> tuple[str, str]:
    """``("controller exited 1", <its last stderr line>)`` or ``("recorder killed by SIGKILL", "")``."""
    rc = proc.returncode
    how = f"killed by {signal.Signals(-rc).name}" if rc is not None and rc < 0 else f"exited {rc}"
    lines = [ln for ln in _tail(stderr_log, 4000).splitlines() if ln.strip()]
    return f"{proc.label} {how}", (lines[-1].strip() if lines else "")


def _strokes_in_bag(bag_path: Path, period_s: float) -> int | None:
    """Strokes integrated according to the bag: the stroke of its last state sample (None: unreadable)."""
    from flap_ros.bags import reader as br

    try:
        with br.open_bag(bag_path) as bag:
            s = br.odometry(bag, "/flap/state")
    except Exception:  # noqa: BLE001 - a report, not a failure
        return None
    return int(round(s.t_s[-1] / period_s)) if len(s) else 0


def _exit_message(head: str, line: str, stroke: int | None = None) -> str:
    return head + (f" at stroke {stroke}" if stroke is not None else "") + (f": {line}" if line else "")


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a running process (Linux /proc), None if unavailable."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def _float(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _tail(path: Path, n: int = 600) -> str:
    try:
        return path.read_text(errors="replace")[-n:].strip()
    except OSError:
        return ""


def _last_json_line(path: Path):
    try:
        lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.startswith("{")]
    except OSError:
        return None
    for ln in reversed(lines):
        try:
            return json.loads(ln)
        except ValueError:
            continue
    return None
