"""Start flap_ros nodes as separate processes, the way ``ros2 run flap_ros <exe>`` would, and stop them.

Executable resolution (:func:`resolve_executable`), in this order:

1. the ament index, exactly like ros2run: ``ament_index_python.get_package_prefix("flap_ros")``
   gives ``<prefix>``; every executable file under ``<prefix>/lib/flap_ros`` (recursively, hidden
   directories skipped) whose basename is ``<exe>`` is a match; exactly one match is required (two
   raise :class:`MultipleExecutablesError`). This finds colcon workspaces and ROS installs whose
   prefix is on ``AMENT_PREFIX_PATH``.
2. a plain pip install (``pip install .`` / ``-e .`` ignore setup.cfg's ``lib/flap_ros`` script
   directory and put console scripts in ``<venv>/bin``): ``<sys.prefix>/bin/<exe>``, then the
   directory of ``sys.executable``. The fallback is used whenever step 1 finds nothing (package not
   indexed, or indexed without that executable).

Every process gets the localhost-only DDS environment (:func:`flap_ros.ros.dds_env.dds_environment`),
``--ros-args -p use_sim_time:=true`` (unless the spec says otherwise) and the spec's node name,
namespace, remaps, parameters and parameter files; its stdout and stderr go to
``<log_dir>/<label>.stdout.log`` / ``.stderr.log``. Unless the base environment sets ``FLAP_ROS_SCHED``,
each process runs under ``SCHED_BATCH`` (``FLAP_ROS_SCHED=batch``, :func:`flap_ros.ros.node_common.apply_scheduling`:
a node woken by a message does not preempt the one publishing it). It runs in its own session (a terminal's Ctrl-C
reaches only the launcher, which then stops the nodes in order) and gets SIGTERM if the launcher
dies (Linux ``PR_SET_PDEATHSIG``). :meth:`NodeProcess.stop` sends SIGINT (rclpy shuts down
cleanly, a recorder closes its bag), then SIGTERM, then SIGKILL, each after a timeout, and always
reaps the process. :class:`Launcher` is a context manager that stops everything it started, also
when the body raises.

:func:`wait_for_endpoints` and :func:`wait_for_matched` are the discovery barriers: wait until
named topics have the expected publishers/subscribers in the graph, or until given publishers and
subscriptions are matched, with a timeout that names what is missing.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from flap_ros.ros.dds_env import dds_environment

PACKAGE = "flap_ros"


class ExecutableNotFoundError(FileNotFoundError):
    """No executable of that name; the message lists where the lookup went."""


class MultipleExecutablesError(RuntimeError):
    """More than one executable of that name under ``<prefix>/lib/<package>`` (ros2run refuses too)."""


class NodeExitedError(RuntimeError):
    """A node process ended when it should still be running."""


# ----------------------------------------------------------------------------- resolution
def ament_executables(package: str = PACKAGE) -> list[Path]:
    """Executable files under ``<prefix>/lib/<package>`` of the ament prefix of ``package``.

    Same walk as ``ros2run.api.get_executable_paths``. Empty when the package is not indexed.
    """
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_prefix
    except ImportError:  # pragma: no cover - ament_index_python ships with rclpy
        return []
    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return []
    base = Path(prefix) / "lib" / package
    found = []
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for filename in sorted(filenames):
            p = Path(dirpath) / filename
            if os.access(p, os.X_OK):
                found.append(p)
    return found


def resolve_executable(executable: str, package: str = PACKAGE) -> Path:
    """Path of ``executable`` as ``ros2 run <package> <executable>`` finds it, else the venv's bin.

    Raises
    ------
    MultipleExecutablesError
        Two or more matches in the ament prefix.
    ExecutableNotFoundError
        No match anywhere (the message lists the places searched).
    """
    if "/" in executable:
        raise ValueError(f"an executable name, not a path: {executable!r}")
    matches = [p for p in ament_executables(package) if p.name == executable]
    if len(matches) > 1:
        raise MultipleExecutablesError(
            f"multiple executables named {executable!r} in package {package}: "
            + ", ".join(str(m) for m in matches))
    if matches:
        return matches[0]
    tried = [f"ament prefix of {package} (AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r})"]
    for d in dict.fromkeys([Path(sys.prefix) / "bin", Path(sys.executable).parent]):
        cand = d / executable
        tried.append(str(cand))
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    raise ExecutableNotFoundError(f"executable {executable!r} of package {package} not found; "
                                  f"looked in: {'; '.join(tried)}")


# ----------------------------------------------------------------------------- command line
def format_param_value(value: Any) -> str:
    """A parameter value for ``-p name:=value`` (rcl parses the value as YAML).

    Booleans become ``true``/``false``; numbers keep their type (``1.0`` stays a double); strings
    that YAML would read as something else (``"1"``, ``"true"``, ``""``) are single-quoted;
    lists become YAML flow sequences.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)
        return text if any(c in text for c in ".eEn") else text + ".0"
    if isinstance(value, str):
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            parsed = None
        if parsed == value and isinstance(parsed, str) and "," not in value and ":" not in value:
            return value
        return "'" + value.replace("'", "''") + "'"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_param_value(v) for v in value) + "]"
    raise TypeError(f"unsupported parameter value {value!r} ({type(value).__name__})")


@dataclass
class NodeSpec:
    """How to start one node process.

    Parameters
    ----------
    executable : str
        Executable name, resolved by :func:`resolve_executable` (ignored when ``command`` is set).
    name, namespace : str, optional
        Node name / namespace remaps (``-r __node:=name``, ``-r __ns:=/ns``).
    remaps : mapping
        Topic/service remaps ``{from: to}`` (``-r from:=to``).
    params : mapping
        Parameters ``{name: value}`` (``-p name:=value``, see :func:`format_param_value`).
    params_files : sequence of paths
        ``--params-file`` YAML files (their top key must match the node, e.g. ``/**:``).
    use_sim_time : bool or None
        ``-p use_sim_time:=true`` by default; None leaves it out.
    arguments : sequence of str
        Program arguments before ``--ros-args``.
    ros_arguments : sequence of str
        Extra arguments after ``--ros-args``.
    log_level : str, optional
        ``--log-level`` (debug, info, warn, error, fatal).
    env : mapping
        Extra environment variables (after the DDS profile, so they can override it only
        deliberately).
    command : sequence of str, optional
        An explicit argv prefix instead of a resolved executable (tests, ``python -m ...``).
    label : str, optional
        Name of the log files; defaults to ``name`` or ``executable``.
    package : str
        ament package of ``executable``.
    """

    executable: str = ""
    name: str | None = None
    namespace: str | None = None
    remaps: Mapping[str, str] = field(default_factory=dict)
    params: Mapping[str, Any] = field(default_factory=dict)
    params_files: Sequence[str | os.PathLike] = ()
    use_sim_time: bool | None = True
    arguments: Sequence[str] = ()
    ros_arguments: Sequence[str] = ()
    log_level: str | None = None
    env: Mapping[str, str] = field(default_factory=dict)
    command: Sequence[str] | None = None
    label: str | None = None
    package: str = PACKAGE

    def ros_args(self) -> list[str]:
        """The ``--ros-args ...`` part of the command line."""
        out = ["--ros-args"]
        if self.name:
            out += ["-r", f"__node:={self.name}"]
        if self.namespace:
            ns = self.namespace if self.namespace.startswith("/") else "/" + self.namespace
            out += ["-r", f"__ns:={ns}"]
        if self.use_sim_time is not None:
            out += ["-p", f"use_sim_time:={format_param_value(bool(self.use_sim_time))}"]
        for k, v in self.params.items():
            out += ["-p", f"{k}:={format_param_value(v)}"]
        for f in self.params_files:
            out += ["--params-file", str(f)]
        for src, dst in self.remaps.items():
            out += ["-r", f"{src}:={dst}"]
        if self.log_level:
            out += ["--log-level", self.log_level]
        out += list(self.ros_arguments)
        return out

    def argv(self) -> list[str]:
        """Full command line (resolves the executable unless ``command`` is given)."""
        head = list(self.command) if self.command else [str(resolve_executable(self.executable, self.package))]
        return head + list(self.arguments) + self.ros_args()


# ----------------------------------------------------------------------------- processes
def _prctl():
    """libc's prctl, looked up in the parent (the child of a fork must not import or dlopen)."""
    global _PRCTL
    if _PRCTL is None:
        try:
            import ctypes

            _PRCTL = ctypes.CDLL(None, use_errno=True).prctl
        except (OSError, AttributeError):
            _PRCTL = False
    return _PRCTL


_PRCTL = None


def _pdeathsig_preexec():  # pragma: no cover - runs in the child between fork and exec
    """PR_SET_PDEATHSIG: SIGTERM when the launching thread dies (start nodes from the main thread)."""
    if _PRCTL:
        _PRCTL(1, signal.SIGTERM)


def stop_process(popen: subprocess.Popen, sigint_timeout_s: float = 5.0,
                 sigterm_timeout_s: float = 3.0, kill_timeout_s: float = 5.0) -> tuple[int | None, str]:
    """Stop one process: SIGINT, then SIGTERM, then SIGKILL, each after its timeout; reap it.

    Returns
    -------
    (returncode, how)
        ``how`` is ``"exited"`` (already gone), ``"SIGINT"``, ``"SIGTERM"`` or ``"SIGKILL"``: the
        signal that ended it.
    """
    if popen.poll() is not None:
        return popen.returncode, "exited"
    for sig, timeout in ((signal.SIGINT, sigint_timeout_s), (signal.SIGTERM, sigterm_timeout_s),
                         (signal.SIGKILL, kill_timeout_s)):
        try:
            popen.send_signal(sig)
        except ProcessLookupError:
            pass
        try:
            popen.wait(timeout=timeout)
            return popen.returncode, sig.name
        except subprocess.TimeoutExpired:
            continue
    return popen.poll(), "SIGKILL"


class NodeProcess:
    """One started node: its spec, command line, process and log files."""

    def __init__(self, spec: NodeSpec, argv: list[str], popen: subprocess.Popen,
                 stdout_path: Path, stderr_path: Path):
        self.spec = spec
        self.argv = argv
        self.popen = popen
        self.stdout_path = stdout_path
        self.stderr_path = stderr_path
        self.started_monotonic = time.monotonic()
        self.stopped_by: str | None = None
        self.label = stdout_path.name[: -len(".stdout.log")]

    @property
    def pid(self) -> int:
        """Process id."""
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        """Exit code (negative: killed by that signal), None while running."""
        return self.popen.poll()

    @property
    def running(self) -> bool:
        """True while the process has not exited."""
        return self.popen.poll() is None

    def stdout(self) -> str:
        """Everything the process wrote to stdout so far."""
        return self.stdout_path.read_text(errors="replace") if self.stdout_path.exists() else ""

    def stderr(self) -> str:
        """Everything the process wrote to stderr so far."""
        return self.stderr_path.read_text(errors="replace") if self.stderr_path.exists() else ""

    def _tail(self, n: int = 2000) -> str:
        return f"--- {self.label} stderr (tail) ---\n{self.stderr()[-n:]}"

    def wait_for_output(self, pattern: str | re.Pattern, timeout_s: float = 10.0, stream: str = "stdout",
                        after: int = 0, poll_s: float = 0.02) -> re.Match:
        """Wait until ``pattern`` matches the process output (from character ``after`` on).

        Raises
        ------
        TimeoutError
            Not seen in time (the message has the stderr tail).
        NodeExitedError
            The process ended without printing it.
        """
        rx = re.compile(pattern) if isinstance(pattern, str) else pattern
        read = self.stdout if stream == "stdout" else self.stderr
        deadline = time.monotonic() + timeout_s
        while True:
            m = rx.search(read(), after)
            if m:
                return m
            if not self.running:
                m = rx.search(read(), after)
                if m:
                    return m
                raise NodeExitedError(f"{self.label} (pid {self.pid}) exited with {self.returncode} "
                                      f"before printing {rx.pattern!r}\n{self._tail()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{self.label} (pid {self.pid}) did not print {rx.pattern!r} "
                                   f"within {timeout_s} s\n{self._tail()}")
            time.sleep(poll_s)

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to this process (only if it is still running)."""
        if self.running:
            self.popen.send_signal(sig)

    def stop(self, sigint_timeout_s: float = 5.0, sigterm_timeout_s: float = 3.0) -> int | None:
        """SIGINT -> SIGTERM -> SIGKILL with timeouts; returns the exit code (always reaped)."""
        rc, how = stop_process(self.popen, sigint_timeout_s, sigterm_timeout_s)
        if self.stopped_by is None:
            self.stopped_by = how
        return rc

    def __repr__(self) -> str:
        state = "running" if self.running else f"exited {self.returncode}"
        return f"<NodeProcess {self.label} pid={self.pid} {state}>"


class Launcher:
    """Starts node processes and guarantees they are stopped and reaped.

    Parameters
    ----------
    log_dir : path
        Directory for the per-process ``.stdout.log`` / ``.stderr.log`` files (created).
    env : mapping, optional
        Base environment (default ``os.environ``); the localhost DDS profile is applied on top.
    domain_id : int, optional
        ROS_DOMAIN_ID for every process (default: the base environment's, else the project's).
    sigint_timeout_s, sigterm_timeout_s : float
        Escalation timeouts of :meth:`stop_all`.

    Examples
    --------
    >>> with Launcher("logs") as launch:                                    # doctest: +SKIP
    ...     probe = launch.start(NodeSpec("topic_probe", namespace="/test",
    ...                                   params={"topic": "/flap/state"}))
    ...     probe.wait_for_output(r'"count"')
    """

    def __init__(self, log_dir: str | os.PathLike, env: Mapping[str, str] | None = None,
                 domain_id: int | None = None, sigint_timeout_s: float = 5.0,
                 sigterm_timeout_s: float = 3.0):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.base_env = dds_environment(env, domain_id=domain_id)
        self.base_env["PYTHONUNBUFFERED"] = "1"
        # the nodes' processes under SCHED_BATCH (flap_ros.ros.node_common.apply_scheduling), unless the base
        # environment says otherwise (FLAP_ROS_SCHED= leaves the default policy)
        self.base_env.setdefault("FLAP_ROS_SCHED", "batch")
        self.sigint_timeout_s = sigint_timeout_s
        self.sigterm_timeout_s = sigterm_timeout_s
        self.processes: list[NodeProcess] = []

    def _label(self, spec: NodeSpec) -> str:
        base = re.sub(r"[^A-Za-z0-9_.-]+", "_", spec.label or spec.name or spec.executable or "node")
        used = {p.label for p in self.processes}
        label, k = base, 2
        while label in used:
            label, k = f"{base}_{k}", k + 1
        return label

    def start(self, spec: NodeSpec) -> NodeProcess:
        """Start one process (see :class:`NodeSpec`). Raises if the executable cannot be resolved."""
        argv = spec.argv()
        label = self._label(spec)
        out_path = self.log_dir / f"{label}.stdout.log"
        err_path = self.log_dir / f"{label}.stderr.log"
        env = dict(self.base_env)
        env.update({str(k): str(v) for k, v in spec.env.items()})
        preexec = _pdeathsig_preexec if sys.platform.startswith("linux") and _prctl() else None
        with open(out_path, "wb") as out, open(err_path, "wb") as err:
            popen = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=out, stderr=err, env=env,
                                     start_new_session=True, preexec_fn=preexec)
        proc = NodeProcess(spec, argv, popen, out_path, err_path)
        self.processes.append(proc)
        return proc

    def check(self) -> None:
        """Raise :class:`NodeExitedError` if any started process has exited."""
        dead = [p for p in self.processes if not p.running and p.stopped_by is None]
        if dead:
            raise NodeExitedError("; ".join(f"{p.label} (pid {p.pid}) exited with {p.returncode}"
                                            for p in dead) + "\n" + "\n".join(p._tail() for p in dead))

    def stop_all(self) -> dict[str, int | None]:
        """Stop every started process, last started first; returns ``{label: returncode}``."""
        codes = {}
        for p in reversed(self.processes):
            codes[p.label] = p.stop(self.sigint_timeout_s, self.sigterm_timeout_s)
        return codes

    def __enter__(self) -> "Launcher":
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


# ----------------------------------------------------------------------------- discovery
def _wanted(spec: Mapping[str, int] | Iterable[str] | None) -> dict[str, int]:
    if spec is None:
        return {}
    if isinstance(spec, Mapping):
        return {str(k): int(v) for k, v in spec.items()}
    return {str(k): 1 for k in spec}


def wait_for_endpoints(node, publishers: Mapping[str, int] | Iterable[str] | None = None,
                       subscribers: Mapping[str, int] | Iterable[str] | None = None,
                       timeout_s: float = 10.0, poll_s: float = 0.05, spin: bool = False) -> dict:
    """Wait until the graph has at least the given publishers and subscribers per topic.

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose view of the graph is queried (``count_publishers``/``count_subscribers``;
        the counts include the node's own endpoints; relative names resolve in its namespace).
    publishers, subscribers : mapping ``{topic: minimum count}`` or iterable of topics (minimum 1)
    timeout_s : float
        Wall-clock timeout.
    spin : bool
        ``rclpy.spin_once(node)`` between polls (only if no other executor is spinning ``node``).

    Returns
    -------
    dict
        ``{"publishers": {topic: count}, "subscribers": {topic: count}, "elapsed_s": float}``.

    Raises
    ------
    TimeoutError
        Naming every topic still short of its count.
    """
    pubs, subs = _wanted(publishers), _wanted(subscribers)
    t0 = time.monotonic()
    while True:
        pc = {t: node.count_publishers(t) for t in pubs}
        sc = {t: node.count_subscribers(t) for t in subs}
        short = [f"{t}: {pc[t]} of {n} publisher(s)" for t, n in pubs.items() if pc[t] < n]
        short += [f"{t}: {sc[t]} of {n} subscriber(s)" for t, n in subs.items() if sc[t] < n]
        elapsed = time.monotonic() - t0
        if not short:
            return {"publishers": pc, "subscribers": sc, "elapsed_s": elapsed}
        if elapsed > timeout_s:
            raise TimeoutError(f"discovery timed out after {timeout_s} s: " + "; ".join(short))
        if spin:
            import rclpy

            rclpy.spin_once(node, timeout_sec=poll_s)
        else:
            time.sleep(poll_s)


def wait_for_matched(entities: Iterable, min_count: int = 1, timeout_s: float = 10.0,
                     poll_s: float = 0.02) -> float:
    """Wait until each publisher has ``min_count`` matched subscriptions and each subscription
    ``min_count`` matched publishers (DDS matching, not only graph presence).

    Returns the elapsed time [s]; raises TimeoutError naming the unmatched topics.
    """
    entities = list(entities)
    t0 = time.monotonic()

    def count(e) -> int:
        if hasattr(e, "get_subscription_count"):
            return e.get_subscription_count()
        return e.get_publisher_count()

    while True:
        short = [f"{e.topic_name}: {count(e)} of {min_count} matched" for e in entities if count(e) < min_count]
        elapsed = time.monotonic() - t0
        if not short:
            return elapsed
        if elapsed > timeout_s:
            raise TimeoutError(f"matching timed out after {timeout_s} s: " + "; ".join(short))
        time.sleep(poll_s)
