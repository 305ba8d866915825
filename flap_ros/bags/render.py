"""A rendered flight (``flap-ros render BAG --out FILE.mp4|gif``): the bee in 3D beside the six DoF with a cursor.

The 3D view draws :func:`flap_ros.core.bee_view.scene` (the geometry of the ``visualizer``'s markers: inertia
ellipsoid body, the planform's triangles at the recorded joint angles, stroke plane, CoM trail, aerodynamic
force and perturbation arrows) of the recorded sample nearest to each frame time; the camera follows the CoM.
Right of it: x, y, z [mm] and roll, pitch, yaw [deg] over the rendered span, a cursor at the frame time.

Timing. Frames are at ``t_k = t_A + k * speed / fps``, ``k = 0 .. n - 1`` with ``n = round((t_B - t_A) fps /
speed)`` (``t_A``, ``t_B``: the span's start and end, from ``--from-stroke`` / ``--to-stroke`` times T):
``speed`` is simulated seconds per video second, so the video lasts ``n / fps`` seconds. The default speed shows
one recorded state sample per frame (``speed = fps * dt_sample``).

Output: mp4 (H.264, yuv420p) through imageio-ffmpeg's own ffmpeg binary (PyPI; no system ffmpeg), gif through
Pillow (no ffmpeg at all); png: the one frame at the span's start, beside the whole flight's time courses (a
still for a paper or a README). matplotlib (Agg) draws; the figure is built once and its artists updated per frame.
"""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Callable

import numpy as np

__all__ = ["FlightSeries", "flight_series", "frame_times", "Renderer", "render_flight", "FORMATS"]

FORMATS = ("mp4", "gif", "png")
_DOFS = ("x", "y", "z", "roll", "pitch", "yaw")

#: colours of the 3D view (RGB, exact: the tests find the wings' pixels by them)
COLORS = {"left_wing": (0.85, 0.1, 0.1), "right_wing": (0.1, 0.25, 0.85), "body": (0.95, 0.75, 0.1),
          "stroke_plane": (0.6, 0.6, 0.6), "trail": (0.2, 0.6, 0.2), "aero_force": (0.1, 0.6, 0.1),
          "perturbation": (0.8, 0.0, 0.8)}


@dataclasses.dataclass
class FlightSeries:
    """The recorded samples a render needs (SI): ``t_s`` (N,), ``p_WB_W`` (N, 3), ``q_WB`` (N, 4) w, x, y, z,
    ``wing_angles`` (N, 6) in ``flap/wing_joints`` order, ``aero_force_B`` (N, 3) or None, ``dofs`` {name: (N,)}
    (x, y, z m; roll, pitch, yaw rad), ``perturbations`` (:class:`~flap_ros.core.bee_view.ActivePerturbations`),
    ``period_s``."""

    t_s: np.ndarray
    p_WB_W: np.ndarray
    q_WB: np.ndarray
    wing_angles: np.ndarray
    aero_force_B: np.ndarray | None
    dofs: dict
    perturbations: object
    period_s: float


def flight_series(bag, period_s: float | None = None) -> FlightSeries:
    """A bag's :class:`FlightSeries`: the state samples that have wing joints at the same stamp."""
    from flap_ros.bags import reader as br
    from flap_ros.bags.metrics import TOPICS, pose_arrays, stroke_period
    from flap_ros.core.bee_view import ActivePerturbations

    T = float(period_s) if period_s else stroke_period(bag)["period_s"]
    if not T:
        raise ValueError("the stroke period is not in the bag: give --stroke-period")
    odom = br.odometry(bag, TOPICS["state"])
    js = br.joint_state(bag, TOPICS["wing_joints"])
    names = ("left_phi", "left_theta", "left_eta", "right_phi", "right_theta", "right_eta")
    col = [js.names.index(n) for n in names]
    j_of = {int(s): js.position[i, col] for i, s in enumerate(np.asarray(js.stamp_ns))}
    keep = [i for i, s in enumerate(np.asarray(odom.stamp_ns)) if int(s) in j_of]
    if not keep:
        raise ValueError("no state sample has wing joints at its stamp (flap/state, flap/wing_joints)")
    keep = np.array(keep)
    st = np.asarray(odom.stamp_ns)[keep]
    q_xyzw = np.asarray(odom.quat_xyzw)[keep]
    aero = None
    if TOPICS["aero_wrench"] in bag.topics:
        w = br.wrench_stamped(bag, TOPICS["aero_wrench"])
        f_of = {int(s): f for s, f in zip(np.asarray(w.stamp_ns), np.asarray(w.force_N))}
        aero = np.array([f_of.get(int(s), np.full(3, np.nan)) for s in st])
    pert = ActivePerturbations()
    for key, add in (("applied_velocity_kick", "kick"), ("applied_wind", "wind"), ("applied_wrench", "wrench")):
        topic = "/flap/" + key.replace("applied_", "applied/")
        if topic not in bag.topics:
            continue
        if add == "kick":
            s = br.twist_stamped(bag, topic)
            for t, lin, ang in zip(s.t_s, s.linear_m_s, s.angular_rad_s):
                if np.any(lin) or np.any(ang):
                    pert.add_kick(t, lin, ang)
        elif add == "wind":
            s = br.vector3_stamped(bag, topic)
            for t, v in zip(s.t_s, s.vector):
                pert.add_wind(t, v)
        else:
            s = br.wrench_stamped(bag, topic)
            for t, f, m in zip(s.t_s, s.force_N, s.torque_N_m):
                pert.add_wrench(t, np.concatenate([f, m]))
    order = np.argsort(st, kind="stable")
    st, keep, q_xyzw = st[order], keep[order], q_xyzw[order]
    if aero is not None:
        aero = aero[order]
    p = np.asarray(odom.position_m)[keep]
    pose = pose_arrays(st * 1e-9, p, q_xyzw[:, [3, 0, 1, 2]])
    t_pose = np.asarray(pose.t_s)
    dofs = {k: np.interp(st * 1e-9, t_pose, np.asarray(pose.values[k])) for k in _DOFS}
    return FlightSeries(st * 1e-9, p, q_xyzw[:, [3, 0, 1, 2]], np.array([j_of[int(s)] for s in st]), aero, dofs,
                        pert, T)


def frame_times(t_a: float, t_b: float, fps: float, speed: float) -> np.ndarray:
    """Frame times of the span (module docstring): ``round((t_b - t_a) fps / speed)`` frames from ``t_a``."""
    for name, v in (("fps", fps), ("speed", speed)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if not t_b > t_a:
        raise ValueError(f"the span is empty: from {t_a:g} s to {t_b:g} s")
    n = int(round((t_b - t_a) * fps / speed))
    if n < 1:
        raise ValueError(f"the span ({t_b - t_a:g} s) at speed {speed:g} is shorter than one frame at {fps:g} fps")
    return t_a + np.arange(n) * (speed / fps)


class Renderer:
    """Draws frames of a :class:`FlightSeries` (module docstring) into RGB arrays (H, W, 3) uint8.

    ``span_s`` (t_A, t_B) sets the time courses' x range; ``marker_scale`` as the visualizer's; ``view_m`` the
    half-width of the 3D view around the CoM (default 1.6 wing lengths times the scale)."""

    def __init__(self, fl: FlightSeries, span_s: tuple[float, float], shape=None, marker_scale: float = 1.0,
                 size_px: tuple[int, int] = (1120, 560), dpi: int = 80, view_m: float | None = None,
                 trail_s: float | None = None):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

        from flap_ros.core.bee_view import BeeShape

        self.fl, self.shape = fl, shape if shape is not None else BeeShape.from_insect()
        self.scale = float(marker_scale)
        self.half = float(view_m) if view_m else 1.6 * self.shape.wing_length_m * self.scale
        self.trail_s = float(trail_s) if trail_s else 20 * fl.period_s
        w, h = size_px
        self.fig = plt.figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        gs = self.fig.add_gridspec(6, 2, width_ratios=[1.1, 1.0], left=0.02, right=0.97, top=0.95, bottom=0.08,
                                   hspace=0.15, wspace=0.2)
        self.ax3 = self.fig.add_subplot(gs[:, 0], projection="3d")
        ax = self.ax3
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.view_init(elev=18, azim=-60)
        self.polys = {}
        for key in ("stroke_plane", "left_wing", "right_wing"):
            pc = Poly3DCollection([], facecolor=COLORS[key], edgecolor="none", antialiased=False,
                                  alpha=0.25 if key == "stroke_plane" else 1.0)
            ax.add_collection3d(pc)
            self.polys[key] = pc
        u, v = np.meshgrid(np.linspace(0, 2 * math.pi, 24), np.linspace(0, math.pi, 12))
        self._sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], -1)
        self.body = Poly3DCollection([], facecolor=COLORS["body"], edgecolor="none", antialiased=False)
        ax.add_collection3d(self.body)
        self.trail, = ax.plot([], [], [], color=COLORS["trail"], lw=1.5)
        self.arrows = Line3DCollection([np.zeros((2, 3))], colors=[COLORS["aero_force"]], linewidths=2.5)
        ax.add_collection3d(self.arrows)
        self.title = self.fig.text(0.02, 0.97, "", fontsize=11, va="top")
        # the time courses
        t = fl.t_s
        sel = (t >= span_s[0]) & (t <= span_s[1])
        self.cursors = []
        for i, k in enumerate(_DOFS):
            a = self.fig.add_subplot(gs[i, 1])
            sc, unit = (1e3, "mm") if k in ("x", "y", "z") else (180 / math.pi, "deg")
            a.plot(t[sel] / fl.period_s, fl.dofs[k][sel] * sc, color="0.2", lw=1.0)
            a.set_ylabel(f"{k} [{unit}]", fontsize=9)
            a.tick_params(labelsize=8)
            a.set_xlim(span_s[0] / fl.period_s, span_s[1] / fl.period_s)
            if i < 5:
                a.tick_params(labelbottom=False)
            else:
                a.set_xlabel("time t/T [strokes]", fontsize=9)
            self.cursors.append(a.axvline(span_s[0] / fl.period_s, color="tab:red", lw=1.2))

    def _ellipsoid(self, p, q, semi):
        from flap_ros.core.frames import quat_to_R

        pts = (self._sphere * semi) @ quat_to_R(q).T + p
        quads = np.stack([pts[:-1, :-1], pts[:-1, 1:], pts[1:, 1:], pts[1:, :-1]], axis=2)
        return quads.reshape(-1, 4, 3)

    def frame(self, t_s: float) -> np.ndarray:
        """The RGB image (H, W, 3) at sim time ``t_s`` (the nearest recorded sample)."""
        from flap_ros.core.bee_view import scene

        fl = self.fl
        i = int(np.clip(np.searchsorted(fl.t_s, t_s), 1, len(fl.t_s) - 1))
        i = i - 1 if abs(fl.t_s[i - 1] - t_s) <= abs(fl.t_s[i] - t_s) else i
        tr = (fl.t_s >= fl.t_s[i] - self.trail_s) & (fl.t_s <= fl.t_s[i])
        f = None if fl.aero_force_B is None or not np.all(np.isfinite(fl.aero_force_B[i])) else fl.aero_force_B[i]
        sc = scene(self.shape, float(fl.t_s[i]), fl.p_WB_W[i], fl.q_WB[i], fl.wing_angles[i], f, fl.p_WB_W[tr],
                   fl.perturbations, self.scale)
        mm = 1e3
        self.polys["left_wing"].set_verts(sc.wings["left"] * mm)
        self.polys["right_wing"].set_verts(sc.wings["right"] * mm)
        self.polys["stroke_plane"].set_verts(sc.stroke_plane * mm)
        self.body.set_verts(self._ellipsoid(sc.p_WB_W, sc.q_WB, sc.body_semi_axes_m) * mm)
        self.trail.set_data_3d(*(sc.trail_W * mm).T)
        segs = [np.stack([a.start_W, a.start_W + a.vector_W]) * mm for a in sc.arrows]
        self.arrows.set_segments(segs)
        self.arrows.set_color([COLORS["aero_force"] if a.kind == "aero_force" else COLORS["perturbation"]
                               for a in sc.arrows] or [COLORS["aero_force"]])
        c = sc.p_WB_W * mm
        h = self.half * mm
        self.ax3.set_xlim(c[0] - h, c[0] + h)
        self.ax3.set_ylim(c[1] - h, c[1] + h)
        self.ax3.set_zlim(c[2] - h, c[2] + h)
        for cur in self.cursors:
            cur.set_xdata([t_s / fl.period_s] * 2)
        acting = ", ".join(a.kind for a in sc.arrows if a.kind != "aero_force")
        self.title.set_text(f"t = {t_s * 1e3:8.2f} ms  (stroke {t_s / fl.period_s:6.2f})"
                            + (f"   acting: {acting}" if acting else ""))
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        import matplotlib.pyplot as plt

        plt.close(self.fig)


def render_flight(fl: FlightSeries, out, from_stroke: float | None = None, to_stroke: float | None = None,
                  speed: float | None = None, fps: float = 25.0, marker_scale: float = 1.0,
                  progress: Callable[[int, int], None] | None = None, **renderer_kw) -> dict:
    """Render the span ``[from_stroke, to_stroke] T`` (default the whole flight) into ``out`` (.mp4 or .gif).

    Returns ``{"out", "frames", "fps", "duration_s", "speed", "t_start_s", "t_end_s"}``; ``progress(k, n)`` is
    called after each frame."""
    out = Path(out)
    ext = out.suffix.lstrip(".").lower()
    if ext not in FORMATS:
        raise ValueError(f"--out must end in .mp4, .gif or .png, got {out.name!r}")
    T = fl.period_s
    t_a = fl.t_s[0] if from_stroke is None else float(from_stroke) * T
    t_b = fl.t_s[-1] if to_stroke is None else float(to_stroke) * T
    if ext == "png" and to_stroke is None:
        t_b = max(t_a + 1e-9, t_b)
    if t_a < fl.t_s[0] - 1e-9 or t_b > fl.t_s[-1] + 1e-9:
        raise ValueError(f"strokes {t_a / T:g}..{t_b / T:g} are outside the recording "
                         f"({fl.t_s[0] / T:g}..{fl.t_s[-1] / T:g})")
    if speed is None:
        dt = float(np.median(np.diff(fl.t_s))) if len(fl.t_s) > 1 else T
        speed = fps * dt
    times = frame_times(t_a, t_b, fps, speed) if ext != "png" else np.array([t_a])
    span = (fl.t_s[0], fl.t_s[-1]) if ext == "png" else (t_a, t_b)     # a still: the whole flight, the cursor
    r = Renderer(fl, span, marker_scale=marker_scale, **renderer_kw)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        if ext == "mp4":
            import imageio_ffmpeg

            first = r.frame(times[0])
            hgt, wid = first.shape[:2]
            wr = imageio_ffmpeg.write_frames(str(out), (wid, hgt), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                             macro_block_size=8, ffmpeg_log_level="error")
            wr.send(None)
            for k, t in enumerate(times):
                img = first if k == 0 else r.frame(t)
                wr.send(np.ascontiguousarray(img))
                if progress:
                    progress(k + 1, len(times))
            wr.close()
        elif ext == "png":
            from PIL import Image

            Image.fromarray(r.frame(times[0])).save(out)
        else:
            from PIL import Image

            imgs = []
            for k, t in enumerate(times):
                imgs.append(Image.fromarray(r.frame(t)).quantize(colors=128, method=Image.Quantize.MEDIANCUT))
                if progress:
                    progress(k + 1, len(times))
            ms = 1000.0 / fps
            imgs[0].save(out, save_all=True, append_images=imgs[1:], duration=int(round(ms)), loop=0,
                         optimize=False, disposal=1)
    finally:
        r.close()
    return {"out": str(out), "frames": int(len(times)), "fps": float(fps), "duration_s": len(times) / fps,
            "speed": float(speed), "t_start_s": float(t_a), "t_end_s": float(t_b)}
