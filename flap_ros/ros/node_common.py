"""What every flap_ros node shares: topic names and QoS of the contract, DDS set-up, the spin loop.

Topic names are relative (``flap/state``) so that ``-r __ns:=/x`` moves a whole graph; ``/clock`` is
global. QoS are those of ``msg_docs/README.md``.

DDS. :func:`prepare_dds` is called by each node's ``main()`` before ``rclpy.init``: when
``FASTDDS_DEFAULT_PROFILES_FILE`` is unset it applies the project's localhost-only profile
(:func:`flap_ros.ros.dds_env.apply_dds_environment`); when it is set (a full ROS user's own DDS set-up, or
the launcher, which always passes :func:`flap_ros.ros.dds_env.dds_environment`) the environment is left
alone.

Executor. Nodes spin with ``rclpy.experimental.EventsExecutor`` (it kept up with higher message rates
than the single-threaded executor on rclpy 7.1 from PyPI); ``FLAP_ROS_EXECUTOR=single`` selects the single-threaded one.

Scheduling. ``FLAP_ROS_SCHED=batch`` (the launcher sets it for the processes it starts, see
:mod:`flap_ros.ros.launcher`) puts the node's process under Linux's ``SCHED_BATCH`` policy before rclpy starts
its threads (they inherit it): the same fair share of the CPU, but a thread woken by a message does not preempt
the thread that is running. In the lockstep pipeline every published sample wakes a reader (and the writer's
own event thread); under the default policy the publishing physics is preempted about twice per sample on a
2-core machine, under ``SCHED_BATCH`` it finishes its burst and the readers run after it or on the other core.
Unset, or any other value, leaves the policy alone (``ros2 run`` as usual).
"""
from __future__ import annotations

import os
import sys

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flap_ros.core.exit_codes import EXIT_USAGE
from flap_ros.core.topics import NODE_TOPICS, TOPIC_TYPES, TOPICS
from flap_ros.ros.qos import CLOCK_QOS

__all__ = ["TOPICS", "TOPIC_TYPES", "QOS", "CLOCK_QOS", "prepare_dds", "apply_scheduling", "make_executor", "reliable", "latched", "best_effort", "keep_all_like",
           "NODE_TOPICS", "spin", "scenario_path", "load_node_inputs", "parse_barrier", "run_lockstep_driver", "barrier_subscribers",
           "declare_parameters",
           "wait_for_graph", "Diagnostics", "wait_all_acked", "wait_matched"]

def reliable(depth: int) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``."""
    return QoSProfile(depth=int(depth), reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)


def latched(depth: int) -> QoSProfile:
    """Reliable, transient local, keep-last ``depth``: a subscriber that matches late (the recorder,
    while discovery of the other nodes' writers is still going on) still gets the last ``depth``."""
    return QoSProfile(depth=int(depth), reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL, history=HistoryPolicy.KEEP_LAST)


def keep_all_like(profile: QoSProfile) -> QoSProfile:
    """``profile`` with KEEP_ALL history: a reader that must not drop a sample while its process is busy
    (the recorder; the reader's queue grows instead)."""
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=max(1, int(profile.depth)), reliability=profile.reliability,
                      durability=profile.durability)


def best_effort(depth: int) -> QoSProfile:
    """Best effort, volatile, keep-last ``depth`` (a subscriber that must not drop a burst of /clock)."""
    return QoSProfile(depth=int(depth), reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)


_DEPTH = {"state": 1000, "wing_joints": 1000, "aero_wrench": 1000, "aero_wrench_left": 1000,
          "aero_wrench_right": 1000, "markers": 100, "stroke_power": 100, "wing_command": 100,
          "wing_command_unlimited": 100,
          "haltere": 1000, "vision": 1000, "inject_velocity_kick": 100, "inject_wind": 100, "inject_wrench": 100,
          "perturbation_velocity_kick": 1000, "perturbation_wind": 1000, "perturbation_wrench": 1000,
          "perturbation_horizon": 100, "applied_velocity_kick": 100, "applied_wind": 1000, "applied_wrench": 100}

#: contract topic -> QoS profile (msg_docs/README.md). Diagnostics are transient local: an event of
#: the start-up (a perturbation rejected before t = 0) reaches the recorder even if it matched the
#: writer after the event (measured: the physics' rejection of an injected kick was missing from a
#: bag now and then).
QOS = {"clock": CLOCK_QOS, **{k: reliable(d) for k, d in _DEPTH.items()}, "diagnostics": latched(1000)}

def prepare_dds() -> bool:
    """Apply the localhost-only DDS profile unless ``FASTDDS_DEFAULT_PROFILES_FILE`` is set (module
    docstring). Call before ``rclpy.init``. Returns True when it applied the profile."""
    _debug_signal()
    if os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return False
    from flap_ros.ros.dds_env import apply_dds_environment

    apply_dds_environment()
    return True


def apply_scheduling() -> str | None:
    """``FLAP_ROS_SCHED=batch``: this process (and the threads it starts from now on) under ``SCHED_BATCH``
    (module docstring). Returns the policy applied, None when nothing was changed (unset, another value, or a
    platform without it)."""
    if os.environ.get("FLAP_ROS_SCHED", "") != "batch" or not hasattr(os, "SCHED_BATCH"):
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except OSError:  # pragma: no cover - a sandbox refusing it: run under the default policy
        return None
    return "batch"


def _debug_signal() -> None:
    """``kill -USR1 <pid>`` dumps every thread's Python stack to stderr (a node that seems stuck)."""
    import faulthandler
    import signal

    try:
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    except (AttributeError, ValueError, RuntimeError):  # pragma: no cover - not on this platform / thread
        pass


def make_executor(kind: str | None = None):
    """EventsExecutor (default) or SingleThreadedExecutor (``kind="single"``, or ``FLAP_ROS_EXECUTOR=single``
    for every node)."""
    if (kind or os.environ.get("FLAP_ROS_EXECUTOR", "events")) == "single":
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor()
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        sys.stderr.write("flap_ros: rclpy.experimental.EventsExecutor unavailable, using SingleThreadedExecutor\n")
        return SingleThreadedExecutor()
    return EventsExecutor()


def spin(executor, stop=lambda: False, poll_s: float = 0.25) -> None:
    """Spin until shutdown (or ``stop()``), ``poll_s`` of wall time at a time.

    ``EventsExecutor.spin()`` of rclpy 7.1 from PyPI did not deliver subscription callbacks here
    (and busy-waited, ignoring SIGTERM), while ``spin_once`` and ``spin_until_future_complete`` do. Each turn is
    ``spin_until_future_complete`` on a future nothing completes, with ``poll_s`` as its timeout: the
    EventsExecutor then runs every callback of that time from its own loop, instead of returning to Python after
    each one as ``spin_once`` does (half the executor's CPU per message in a burst of raw messages:
    ``docs/speed.md``, the pipeline). ``poll_s`` bounds how long a shutdown or ``stop()`` waits to be noticed.
    """
    import rclpy
    from rclpy.task import Future

    while rclpy.ok() and not stop():
        executor.spin_until_future_complete(Future(), timeout_sec=poll_s)    # a fresh one: no callbacks pile up


def scenario_path(name_or_path: str):
    """A scenario file: a path as given, else a shipped name (:func:`flap_ros.core.scenario.scenario_dirs`)."""
    from pathlib import Path

    from flap_ros.core.scenario import scenario_dirs

    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or len(p.parts) > 1:
        return p
    for d in scenario_dirs():
        if (d / f"{name_or_path}.yaml").is_file():
            return d / f"{name_or_path}.yaml"
    return p          # load_scenario then names it as unknown, listing the shipped ones


def load_node_inputs(scenario: str, insect: str = "", seed: int = -1):
    """``(scenario, insect)`` for a node: the scenario (seed replaced when ``seed >= 0``) and the insect (the
    ``insect`` parameter, else the scenario's ``insect:``, else the shipped one)."""
    from flap_ros.core.closed_loop import scenario_with_seed
    from flap_ros.core.params import load_insect
    from flap_ros.core.scenario import load_scenario

    sc = scenario_with_seed(load_scenario(scenario_path(scenario)), seed if seed >= 0 else None)
    ins = load_insect(insect or sc.insect_path() or None)
    return sc, ins


def run_node(label: str, make_node, args=None, body=None, on_interrupt=None, finish=None,
             executor: str | None = None) -> int:
    """The ``main()`` of every flap_ros node: DDS set-up, ``rclpy.init``, spin, clean shutdown.

    Parameters
    ----------
    label : str
        Node name used in error messages (``"<label>: <Error>: <message>"`` on stderr, exit code 2,
        e.g. for a bad config).
    make_node : callable
        Builds the node (after ``rclpy.init``).
    body : callable(node, executor) -> int or None, optional
        What to do instead of :func:`spin` (its return value is the exit code).
    on_interrupt : callable(node) -> int, optional
        Exit code after Ctrl-C / external shutdown (default 0).
    finish : callable(node), optional
        Run before the node is destroyed (e.g. close a bag).
    executor : str, optional
        ``"single"``: this node spins a SingleThreadedExecutor whatever ``FLAP_ROS_EXECUTOR`` says
        (:func:`make_executor`).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    prepare_dds()
    apply_scheduling()
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        ex = make_executor(executor)
        ex.add_node(node)
        code = body(node, ex) if body is not None else spin(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = on_interrupt(node) if (on_interrupt is not None and node is not None) else 0
    except Exception as exc:  # noqa: BLE001 - a bad config must say what and exit non-zero
        sys.stderr.write(f"{label}: {type(exc).__name__}: {exc}\n")
        code = EXIT_USAGE
    finally:
        if node is not None:
            if finish is not None:
                finish(node)
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return int(code or 0)


def declare_parameters(node, defaults):
    """Declare ``node``'s parameters ``{name: default}`` (a node module's ``PARAMETERS``); returns the getter
    ``get(name) -> value``."""
    for name, default in defaults.items():
        node.declare_parameter(name, default)
    return lambda name: node.get_parameter(name).value


def run_lockstep_driver(label: str, make_node, args=None) -> int:
    """The ``main()`` of a node that drives the lockstep (physics, flight): :func:`run_node` with its start barrier
    (``node.wait_start(executor)``) and then its run (``node.run(executor)``, the exit code); after Ctrl-C its
    ``exit_code``."""
    def body(node, ex):
        node.wait_start(ex)
        return node.run(ex)

    return run_node(label, make_node, args, body=body, on_interrupt=lambda node: node.exit_code)


def barrier_subscribers(node, entries) -> dict[str, int]:
    """``{full topic name: subscribers}`` of ``start_barrier`` entries (``topic:publishers:subscribers``; empty ones
    skipped): what a node's first publication waits to be matched by (:func:`wait_matched`), so that no reader the run
    starts (the recorder's above all) misses the first samples because discovery was slower than the lockstep."""
    return {node.resolve_topic_name(t): nsub for t, _npub, nsub in parse_barrier([e for e in (entries or []) if e])}


def parse_barrier(entries) -> list[tuple[str, int, int]]:
    """``["topic:pubs:subs", ...]`` -> ``[(topic, pubs, subs)]`` (ValueError naming a bad entry)."""
    out = []
    for e in entries:
        parts = str(e).rsplit(":", 2)
        try:
            out.append((parts[0], int(parts[1]), int(parts[2])))
        except (IndexError, ValueError):
            raise ValueError(f"start_barrier entry {e!r} is not 'topic:publishers:subscribers'") from None
    return out


def wait_for_graph(node, executor, barrier, own_publishers, timeout_s: float, settle_s: float) -> bool:
    """Spin until the graph shows every ``(topic, publishers, subscribers)`` of ``barrier`` and the node's own
    publishers (``{full topic name: publisher}``) are matched by that many subscriptions, then ``settle_s``
    more (wall time). After ``timeout_s`` it starts anyway, with a warning; returns whether the barrier held."""
    import time

    if not barrier:
        return True
    t0 = time.monotonic()
    held = True
    while True:
        short = []
        for topic, npub, nsub in barrier:
            full = node.resolve_topic_name(topic)
            if node.count_publishers(full) < npub:
                short.append(f"{full}: publishers {node.count_publishers(full)} < {npub}")
            if node.count_subscribers(full) < nsub:
                short.append(f"{full}: subscribers {node.count_subscribers(full)} < {nsub}")
            if full in own_publishers and own_publishers[full].get_subscription_count() < nsub:
                short.append(f"{full}: matched subscriptions {own_publishers[full].get_subscription_count()} < {nsub}")
        if not short:
            break
        if time.monotonic() - t0 > timeout_s:
            node.get_logger().warning("start barrier timed out, starting anyway: " + "; ".join(short))
            held = False
            break
        executor.spin_once(timeout_sec=0.05)
    t1 = time.monotonic() + settle_s
    while time.monotonic() < t1:
        executor.spin_once(timeout_sec=max(0.0, t1 - time.monotonic()))
    return held


class Diagnostics:
    """A node's ``/flap/diagnostics``: each call publishes one status (``level`` ok, warn or error, with its
    ``values``) stamped in sim time and logs the same line at the matching level.

    ``defaults`` is called at each publication for values every status of this node carries (e.g. the
    stroke); the caller's values win. ``depth`` replaces the topic's history depth for a node that may publish
    more statuses at once than the reader acknowledges (the gust injector's verdicts on a burst). ``publisher``: a
    ``flap/diagnostics`` writer of the node to publish on instead of a writer of its own (the flight node's four
    roles share one)."""

    def __init__(self, node, name: str, defaults=None, depth: int | None = None, publisher=None):
        from diagnostic_msgs.msg import DiagnosticArray

        from flap_ros.ros.conversions import diagnostic_array

        self._array = diagnostic_array
        self.node = node
        self.name = name
        self.defaults = defaults
        if publisher is not None:
            self.pub = publisher
        else:
            qos = QOS["diagnostics"] if depth is None else latched(int(depth))
            self.pub = node.create_publisher(DiagnosticArray, TOPICS["diagnostics"], qos)

    def __call__(self, t_ns: int, what: str, level: str, message: str, **values) -> None:
        if self.defaults is not None:
            values = {**self.defaults(t_ns), **values}
        self.pub.publish(self._array(t_ns, self.name, what, level, message, values))
        log, text = self.node.get_logger(), f"{what}: {message}"
        # one call site per severity: rclpy refuses a call site whose severity changes between calls
        if level == "ok":
            log.info(text)
        elif level == "warn":
            log.warning(text)
        else:
            log.error(text)


def wait_matched(node, publishers, timeout_s: float = 5.0, expected=None) -> list[str]:
    """Wait (wall time, at most ``timeout_s``) until each publisher is matched by as many subscriptions as the
    graph shows on its topic, and at least its given minimum; returns the topics still short (warned in the log).

    ``publishers``: ``{publisher: minimum matched subscriptions}`` (a list: minimum 0). ``expected``: ``{full topic
    name: subscribers}`` the run starts (:func:`barrier_subscribers`), a higher minimum where it says more (the
    graph a node sees may not show a late reader yet). For a lockstep node's first publication: a volatile sample
    sent before the reader is matched is lost (the physics' start barrier sees its own graph, not whether the
    haltere's writer and the controller's reader have matched each other)."""
    import time

    need = publishers if isinstance(publishers, dict) else {p: 0 for p in publishers}
    need = {p: max(int(n), (expected or {}).get(p.topic_name, 0)) for p, n in need.items()}
    end = time.monotonic() + timeout_s
    while True:
        short = [p.topic_name for p, n in need.items()
                 if p.get_subscription_count() < max(n, node.count_subscribers(p.topic_name))]
        if not short or time.monotonic() >= end:
            break
        time.sleep(0.005)
    if short:
        node.get_logger().warning(f"publishing before every subscription matched after {timeout_s:g} s: "
                                  + ", ".join(f"{t} ({node.count_subscribers(t)} on the graph)" for t in short))
    return short


def wait_all_acked(publishers, timeout_s: float = 5.0) -> None:
    """Wait (wall time, at most ``timeout_s`` in all) until every reliable publisher's messages are
    acknowledged by its subscribers, so that the last messages are not lost when the process exits."""
    import time

    from rclpy.duration import Duration

    end = time.monotonic() + timeout_s
    for p in publishers:
        rem = end - time.monotonic()
        if rem <= 0:
            break
        try:
            p.wait_for_all_acked(Duration(nanoseconds=int(rem * 1e9)))
        except Exception:  # noqa: BLE001 - shutting down
            break
