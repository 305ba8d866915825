"""``flap-ros repair BAG [--out DIR]``: write what a damaged or unclosed bag still holds as a complete bag.

A recorder killed mid-run leaves an MCAP file without its summary and footer: ``flap-ros analyze`` reads it
(it recovers up to the last intact record), other tools (the rosbags library, some players) refuse it. This
command copies every recoverable message byte for byte, with its times, schema text and QoS, into a new
closed bag directory (:func:`flap_ros.ros.bag_writer.repair_bag`) and reports what was recovered and lost.
"""
from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser("repair", help="rewrite a damaged or unclosed bag as a complete one",
                              description=__doc__.split("\n\n")[0].split(": ", 1)[1])
    p.add_argument("bag", metavar="BAG", help="bag directory or .mcap file (left untouched)")
    p.add_argument("--out", metavar="DIR", help="new bag directory (default: BAG.repaired beside it)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_repair)


def _human(r: dict) -> str:
    lines = [f"wrote {r['out']}: {r['messages']} messages recovered from {r['bag']}"]
    if r.get("warning"):
        lines.append(f"  {r['warning']}")
    return "\n".join(lines)


def cmd_repair(args: argparse.Namespace) -> int:
    from flap_ros.bags import reader as br
    from flap_ros.cli.output import emit, fail
    from flap_ros.core.exit_codes import EXIT_FAILED
    from flap_ros.ros.bag_writer import repair_bag

    src = Path(args.bag.rstrip("/"))
    out = Path(args.out) if args.out else src.with_name(src.name.removesuffix(".mcap") + ".repaired")
    if out.exists() and any(out.iterdir()):
        return fail(f"--out {out} exists and is not empty")
    try:
        rec = repair_bag(src, out)
    except br.BagReadError as exc:
        return fail(f"nothing readable in {src}: {exc}", EXIT_FAILED)
    except (OSError, ValueError) as exc:
        return fail(f"cannot repair {src}: {exc}", EXIT_FAILED)
    r = {"bag": str(src), "out": str(out), "messages": int(rec.messages), "complete_before": bool(rec.complete),
         "warning": rec.warning, "recovery": rec.as_dict()}
    emit(r, args.json, _human)
    return 0
