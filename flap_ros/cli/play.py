"""``flap-ros play BAG``: republish a recorded run with its timing and a /clock, like ``ros2 bag play --clock``.

The player is :mod:`flap_ros.ros.play` (timing, QoS, clock, acknowledgements); this module checks the
arguments, opens the bag (a damaged one is played up to its last intact record, the recovery report on
stderr), applies the localhost-only DDS profile before rclpy is imported, and prints the summary.
"""
from __future__ import annotations

import argparse
import math
import sys

from flap_ros.core.exit_codes import EXIT_FAILED
from flap_ros.ros.play import play_bag, select_topics


def register(subparsers) -> None:
    """Add ``play`` to the ``flap-ros`` parser."""
    p = subparsers.add_parser(
        "play", help="republish a bag with its recorded timing and a /clock (like ros2 bag play --clock)",
        description="Republish the recorded messages of BAG (bag directory or .mcap) at their recorded "
                    "timing, scaled by --rate, with the bag time on /clock, using the recorded QoS. "
                    "DDS stays on loopback (the project's localhost profile).")
    p.add_argument("bag", metavar="BAG", help="rosbag2 bag directory or .mcap file")
    p.add_argument("--rate", type=float, default=1.0, metavar="X", help="playback speed factor (default 1.0)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics (default: all)")
    p.add_argument("--loop", action="store_true", help="play again from the start until interrupted")
    p.add_argument("--clock-hz", type=float, default=100.0, metavar="HZ",
                   help="publish the bag time on /clock at this wall-clock rate (default 100; 0: no clock, "
                        "a recorded /clock is then replayed as recorded)")
    p.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    p.add_argument("--wait-for-subscribers", type=float, default=None, metavar="S",
                   help="before playing, wait up to S seconds until some played topic has a subscriber and "
                        "every subscription in the graph on the played topics is matched")
    p.add_argument("--queue-depth", type=int, default=100, metavar="N",
                   help="publisher history depth (DDS does not record it; default 100)")
    p.add_argument("--ack-timeout", type=float, default=5.0, metavar="S",
                   help="at the end, wait up to S seconds for reliable subscribers to acknowledge (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON summary object at the end")
    p.add_argument("--ros-args", nargs=argparse.REMAINDER, dest="ros_args", default=None,
                   help="everything after this goes to rclpy, as for a node (e.g. --ros-args -r "
                        "/flap/state:=/replay/state to remap a topic, -r __node:=NAME)")
    p.set_defaults(func=cmd_play)


def cmd_play(args) -> int:
    """Handler of ``flap-ros play``."""
    from flap_ros.ros.dds_env import apply_dds_environment

    apply_dds_environment()          # before anything imports or initialises rclpy
    from flap_ros.bags import reader as br
    from flap_ros.cli.output import emit, fail

    for name in ("rate", "clock_hz", "delay", "ack_timeout"):
        v = getattr(args, name)
        if not math.isfinite(v) or v < 0:
            return fail(f"--{name.replace('_', '-')} must be a finite non-negative number, got {v}")
    if args.rate <= 0:
        return fail(f"--rate must be positive, got {args.rate}")
    if args.queue_depth < 1:
        return fail(f"--queue-depth must be >= 1, got {args.queue_depth}")
    try:
        bag = br.open_bag(args.bag)
    except br.BagReadError as exc:
        return fail(f"nothing readable in {args.bag}: {exc}", EXIT_FAILED)
    with bag:
        if bag.recovery.warning:
            sys.stderr.write(f"flap-ros: warning: {args.bag}: {bag.recovery.warning}\n")
        if bag.message_count == 0:
            return fail(f"nothing readable in {args.bag}: no message", EXIT_FAILED)
        topics, missing, notes = select_topics(bag, args.topics, args.clock_hz)
        if missing:
            sys.stderr.write(f"flap-ros: warning: topic(s) not in {args.bag}: {', '.join(missing)}; "
                             f"available: {', '.join(sorted(bag.topics))}\n")
        from flap_ros.ros.raw_recorder import message_class

        for t in list(topics):
            try:
                message_class(bag.topics[t].type)
            except LookupError as exc:
                sys.stderr.write(f"flap-ros: warning: not playing {t}: {exc}\n")
                topics.remove(t)
        if not topics and not (args.clock_hz > 0):
            return fail("no topic to play" + (f" (missing: {', '.join(missing)})" if missing else ""))
        for n in notes:
            sys.stderr.write(f"flap-ros: note: {n}\n")
        try:
            result = play_bag(bag, topics, rate=args.rate, clock_hz=args.clock_hz, queue_depth=args.queue_depth,
                              loop=args.loop, delay_s=args.delay, wait_for_subscribers_s=args.wait_for_subscribers,
                              ack_timeout_s=args.ack_timeout, ros_args=args.ros_args)
        except (ValueError, LookupError) as exc:     # a recorded QoS or type this rclpy cannot use
            return fail(f"cannot play {bag.path}: {exc}")
    result.update(missing_topics=missing, notes=notes)
    emit(result, args.json, _human)
    return 0



def _human(r: dict) -> str:
    n = len(r["topics"])
    lines = [f"played {r['messages']} messages on {n} topic{'s' if n != 1 else ''} from {r['bag']} "
             f"({r['loops']} pass{'es' if r['loops'] != 1 else ''}, bag span {r['bag_span_s']:.3f} s, "
             f"wall {r['wall_s']:.3f} s at rate {r['rate']:g}; latest message {r['max_lag_s'] * 1e3:.1f} ms "
             f"behind schedule)"]
    for t, n in r["topics"].items():
        lines.append(f"  {t}: {n}")
    lines.append(f"  /clock (bag time): {r['clock_messages']} messages")
    if r["interrupted"]:
        lines.append("interrupted")
    if r.get("all_acknowledged") is False:
        lines.append("warning: not every reliable message was acknowledged before exit")
    return "\n".join(lines)
