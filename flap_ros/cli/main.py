"""The ``flap-ros`` command: one entry point, one subcommand per tool.

Every subcommand prints a human-readable table by default, or with ``--json`` exactly one JSON object
on stdout and nothing else there (diagnostics go to stderr). Subcommands live in their own modules;
each module exposes ``register(subparsers)`` which adds its parser and sets ``func`` to a callable
``func(args) -> int`` (the exit code).
"""
from __future__ import annotations

import argparse
import sys

from flap_ros.cli import analyze, cdam, design, inject, linearize, play, render, repair, sim, sweep, trim
from flap_ros.core.exit_codes import EXIT_INTERRUPTED

#: the subcommand groups, in the order ``--help`` lists them; each has register(subparsers)
COMMAND_MODULES = (cdam, trim, linearize, sweep, design, analyze, play, render, repair, sim, inject)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="flap-ros", description="flap_ros: a virtual bumblebee on ROS 2 and the offline tools of its "
                                     "science (CDAM fit, trim, linearization, delayed-PD design).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
