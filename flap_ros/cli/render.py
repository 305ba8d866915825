"""``flap-ros render BAG --out FILE.(mp4|gif)``: a video of a recorded flight (:mod:`flap_ros.bags.render`).

::

    flap-ros render BAG --out FILE.mp4|FILE.gif [--from-stroke A] [--to-stroke B] [--speed X] [--fps F]
                        [--marker-scale S] [--json]

The bee in 3D (the visualizer's geometry) beside the six DoF with a cursor. ``--speed`` is simulated seconds per
video second (default: one recorded state sample per frame); the video has ``round((B - A) T fps / speed)``
frames. mp4 through imageio-ffmpeg (PyPI), gif through Pillow; ``--out FILE.png`` writes the one frame at
``--from-stroke``. Progress on a TTY; ``--json`` prints
``{out, frames, fps, duration_s, speed, t_start_s, t_end_s}``.
"""
from __future__ import annotations


def register(subparsers) -> None:
    p = subparsers.add_parser("render", help="a video (mp4 or gif) of a recorded flight: the bee in 3D and its six DoF",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("bag", metavar="BAG", help="bag directory or .mcap of a flap_ros run")
    p.add_argument("--out", required=True, metavar="FILE",
                   help="output video, .mp4 or .gif; .png: the one frame at --from-stroke")
    p.add_argument("--from-stroke", type=float, default=None, metavar="A", help="start of the span (strokes)")
    p.add_argument("--to-stroke", type=float, default=None, metavar="B", help="end of the span (strokes)")
    p.add_argument("--speed", type=float, default=None, metavar="X",
                   help="simulated seconds per video second (default: one state sample per frame)")
    p.add_argument("--fps", type=float, default=25.0, help="frames per second of the video (default 25)")
    p.add_argument("--marker-scale", type=float, default=1.0, help="body-fixed geometry drawn this many times its size")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_main)


def _main(args) -> int:
    from flap_ros.bags import reader as br
    from flap_ros.bags.render import flight_series, render_flight
    from flap_ros.cli.output import emit, fail
    from flap_ros.cli.progress import Progress
    from flap_ros.core.exit_codes import EXIT_FAILED

    if not args.out.lower().endswith((".mp4", ".gif", ".png")):
        return fail(f"--out must end in .mp4, .gif or .png (one frame at --from-stroke), got {args.out!r}")
    try:
        with br.open_bag(args.bag) as bag:
            fl = flight_series(bag)
    except br.BagReadError as exc:
        return fail(f"nothing readable in {args.bag}: {exc}", EXIT_FAILED)
    except (KeyError, ValueError) as exc:
        return fail(f"{args.bag}: {exc}")
    with Progress("render", "frame", as_json=args.json) as bar:
        try:
            res = render_flight(fl, args.out, args.from_stroke, args.to_stroke, args.speed, args.fps,
                                args.marker_scale, progress=lambda k, n: bar.update(k, n))
        except ValueError as exc:
            return fail(str(exc))
        except OSError as exc:
            return fail(f"cannot write {args.out}: {exc}")
    def human(r):
        if r["out"].lower().endswith(".png"):
            return f"{r['out']}: the frame at stroke {r['t_start_s'] / fl.period_s:.4g}"
        return (f"{r['out']}: {r['frames']} frames at {r['fps']:g} fps ({r['duration_s']:.3g} s), strokes "
                f"{r['t_start_s'] / fl.period_s:.4g}..{r['t_end_s'] / fl.period_s:.4g}, speed {r['speed']:.4g} sim s per s")

    emit(res, args.json, human)
    return 0
