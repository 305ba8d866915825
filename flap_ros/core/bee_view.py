r"""What the insect looks like: the pure geometry behind the ``visualizer`` node's markers and ``flap-ros render``.

No ROS import: :mod:`flap_ros.ros.markers` turns a :class:`BeeScene` into ``visualization_msgs/MarkerArray``,
:mod:`flap_ros.bags.render` draws the same scene with matplotlib. One source for both, so what RViz/Foxglove
shows and what the video shows are the same triangles.

Model (frames of :mod:`flap_ros.core.frames`; everything SI):

- Wings. The insect's own planform (its ``planform`` section, :func:`flap_ros.core.insect_model.wing_geometry`)
  cut into spanwise strips; in the wing frame (x chordwise toward the leading edge, y spanwise from the hinge,
  z normal) the outline points are ``(x_le(r_i), r_i, 0)`` and ``(x_te(r_i), r_i, 0)`` at the strip midpoints
  ``r_i`` plus a root and a tip point; consecutive stations make two triangles each (a triangle list that
  covers the outline to the strip resolution). A wing point ``v_W`` goes to the world as

      p_W = p_WB_W + R_WB (h_B + R_BS R_SW(side, phi, theta, eta) v_W)          (eq. 2.4-2.11)

  with the hinge ``h_B`` of the morphology (the right one mirrored, :func:`flap_ros.core.frames.hinge_B`) and
  the stroke plane ``R_BS`` fixed in the body.
- Body. The uniform ellipsoid with the body's mass and principal inertia (Table 2.1):
  ``I_xx = m (b^2 + c^2) / 5`` and cyclic, so ``a^2 = 5 (I_yy + I_zz - I_xx) / (2 m)`` and cyclic; centred on
  the CoM, axes along the body frame. (No body shape is in the config; this one is fixed by the numbers that
  are.)
- Stroke plane. A disc of radius ``R`` (the wing length) centred between the two hinges, normal ``s_z``.
- Arrows (start, vector): the aerodynamic force at the CoM, scaled so that the insect's weight is one wing
  length; each perturbation while it acts (a velocity kick from its stamp over ``kick_display_s``, a wind or an
  external wrench while non-zero) as an arrow of one wing length along its direction (a kick's angular part
  along its rotation axis), drawn from the CoM (the wind arrow ends there: air coming at the bee).
- ``marker_scale`` s: the body-fixed geometry (body, wings, stroke plane, arrow lengths) is drawn s times its
  size about the CoM; positions (the CoM, its trail) stay in metres, so at s = 50 a 1.5 cm bee is a 0.75 m
  figure flying its true path beside a 1 m grid. At s = 1 everything is the true geometry.
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from flap_ros.core import frames

__all__ = ["BeeShape", "BeeScene", "SceneFeed", "Arrow", "ActivePerturbations", "inertia_ellipsoid_semi_axes", "wing_points_W",
           "wing_triangles_world", "scene", "DEFAULT_WING_STATIONS"]

#: spanwise strips of the displayed planform
DEFAULT_WING_STATIONS = 12


def inertia_ellipsoid_semi_axes(mass_kg: float, inertia_B_kg_m2) -> np.ndarray:
    """Semi-axes (a, b, c) along body x, y, z (m) of the uniform ellipsoid with this mass and principal inertia.

    Raises ValueError when the inertia violates the triangle inequality (no ellipsoid has it)."""
    Ixx, Iyy, Izz = (float(v) for v in inertia_B_kg_m2)
    sq = 5.0 / (2.0 * float(mass_kg)) * np.array([Iyy + Izz - Ixx, Ixx + Izz - Iyy, Ixx + Iyy - Izz])
    if not np.all(sq > 0):
        raise ValueError(f"body inertia {inertia_B_kg_m2} is not that of an ellipsoid (triangle inequality)")
    return np.sqrt(sq)


def _quat_R(q) -> np.ndarray:
    """R_WB of a unit quaternion (w, x, y, z): :func:`flap_ros.core.frames.quat_to_R` for one quaternion,
    without its array machinery (the visualizer's per-sample path)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _strip_outline(r_m, x_le_m, x_te_m, root_m, tip_m) -> tuple[np.ndarray, np.ndarray]:
    """Wing-frame points (V, 3) and triangles (K, 3) of a strip outline (module docstring)."""
    r, le, te = (np.asarray(a, float) for a in (r_m, x_le_m, x_te_m))
    n = r.size
    pts = [(0.5 * (le[0] + te[0]), root_m, 0.0)]
    for i in range(n):
        pts += [(le[i], r[i], 0.0), (te[i], r[i], 0.0)]
    pts.append((0.5 * (le[-1] + te[-1]), tip_m, 0.0))
    tri = [(0, 1, 2)]
    for i in range(n - 1):
        a, b, c, d = 1 + 2 * i, 2 + 2 * i, 3 + 2 * i, 4 + 2 * i      # le_i, te_i, le_i+1, te_i+1
        tri += [(a, b, c), (b, d, c)]
    tip = 2 * n + 1
    tri.append((2 * n - 1, 2 * n, tip))
    return np.array(pts, float), np.array(tri, int)


@dataclasses.dataclass(frozen=True)
class BeeShape:
    """The insect's display geometry (module docstring), body frame / wing frame, SI.

    Attributes
    ----------
    wing_points_W : (V, 3) planform points in the wing frame, m (both wings: each in its own frame).
    wing_triangles : (K, 3) vertex indices of the triangle list.
    hinge_B_m : dict side -> (3,) hinge position relative to the CoM, body frame, m.
    R_BS : (3, 3) stroke plane -> body.
    body_semi_axes_m : (3,) inertia-ellipsoid semi-axes along body x, y, z, m.
    wing_length_m : float, R.
    weight_N : float, total weight (body and wings).
    period_s : float, stroke period T.
    """

    wing_points_W: np.ndarray
    wing_triangles: np.ndarray
    hinge_B_m: dict
    R_BS: np.ndarray
    body_semi_axes_m: np.ndarray
    wing_length_m: float
    weight_N: float
    period_s: float

    @classmethod
    def from_insect(cls, insect=None, n_stations: int = DEFAULT_WING_STATIONS) -> "BeeShape":
        """The shape of an insect config (default the shipped bumblebee) with ``n_stations`` spanwise strips."""
        from flap_ros.core.dynamics import MassProperties
        from flap_ros.core.insect_model import wing_geometry
        from flap_ros.core.params import load_insect

        if insect is None or not hasattr(insect, "morphology"):
            insect = load_insect(insect)
        if int(n_stations) < 2:
            raise ValueError(f"n_stations must be >= 2, got {n_stations}")
        wg = wing_geometry(insect, int(n_stations))
        pts, tri = _strip_outline(wg.r_m, wg.x_le_m, wg.x_te_m, wg.root_m, wg.tip_m)
        m = insect.morphology
        mp = MassProperties.from_insect(insect)
        return cls(pts, tri, {s: frames.hinge_B(s, m.hinge_B_m) for s in frames.SIDES}, mp.R_BS,
                   inertia_ellipsoid_semi_axes(m.body_mass_kg, m.body_inertia_B_kg_m2), float(m.wing_length_m),
                   float(m.weight_N), float(m.period_s))


def wing_points_W(shape: BeeShape, side: str, angles, p_WB_W, q_WB, marker_scale: float = 1.0,
                  R_WB=None) -> np.ndarray:
    """The planform points of wing ``side`` in the world (V, 3), m, at wing angles (phi, theta, eta) rad,
    body position ``p_WB_W`` (m) and attitude ``q_WB`` (w, x, y, z) (or its matrix ``R_WB``, if given);
    body-fixed geometry times ``marker_scale``."""
    phi, theta, eta = (float(a) for a in angles)
    R_BW = shape.R_BS @ frames.R_SW(side, phi, theta, eta)
    R_WB = _quat_R(q_WB) if R_WB is None else R_WB
    local_B = shape.hinge_B_m[side][None, :] + shape.wing_points_W @ R_BW.T
    return np.asarray(p_WB_W, float)[None, :] + float(marker_scale) * (local_B @ R_WB.T)


def wing_triangles_world(shape: BeeShape, side: str, angles, p_WB_W, q_WB, marker_scale: float = 1.0,
                         R_WB=None) -> np.ndarray:
    """(K, 3, 3) triangle corners in the world, m (:func:`wing_points_W` indexed by the triangle list)."""
    return wing_points_W(shape, side, angles, p_WB_W, q_WB, marker_scale, R_WB)[shape.wing_triangles]


class Arrow(NamedTuple):
    """An arrow from ``start_W`` (m) along ``vector_W`` (m, drawn length), world frame; ``kind`` names it."""

    kind: str
    start_W: np.ndarray
    vector_W: np.ndarray


@dataclasses.dataclass
class ActivePerturbations:
    """What acts on the insect at a time, from the ``flap/applied/*`` records (module docstring).

    ``kicks``: list of (t_s, delta_v_B (3,), delta_w_B (3,)) as applied (body frame); ``wind``: list of
    (t_s, v_W (3,)) changes of the held wind; ``wrench``: list of (t_s, (6,) force N, torque N m, body) changes.
    A kick is shown for ``kick_display_s`` after its stamp (default one stroke)."""

    kicks: list = dataclasses.field(default_factory=list)
    wind: list = dataclasses.field(default_factory=list)
    wrench: list = dataclasses.field(default_factory=list)
    kick_display_s: float | None = None

    def add_kick(self, t_s, dv_B, dw_B) -> None:
        self.kicks.append((float(t_s), np.asarray(dv_B, float).reshape(3), np.asarray(dw_B, float).reshape(3)))

    def add_wind(self, t_s, v_W) -> None:
        self.wind.append((float(t_s), np.asarray(v_W, float).reshape(3)))
        self.wind.sort(key=lambda e: e[0])

    def add_wrench(self, t_s, w) -> None:
        self.wrench.append((float(t_s), np.asarray(w, float).reshape(6)))
        self.wrench.sort(key=lambda e: e[0])

    @staticmethod
    def _held(changes, t_s):
        cur = None
        for t, v in changes:
            if t <= t_s + 1e-12:
                cur = v
            else:
                break
        return cur

    def at(self, t_s: float, period_s: float) -> dict:
        """``{"kick_linear": dv_B, "kick_angular": dw_B, "wind": v_W, "wrench_force": f_B, "wrench_torque": m_B}``
        of what acts at ``t_s`` (only the non-zero ones)."""
        show = self.kick_display_s if self.kick_display_s is not None else period_s
        out = {}
        for t, dv, dw in self.kicks:
            if t - 1e-12 <= t_s <= t + show:
                if np.any(dv):
                    out["kick_linear"] = dv
                if np.any(dw):
                    out["kick_angular"] = dw
        w = self._held(self.wind, t_s)
        if w is not None and np.any(w):
            out["wind"] = w
        wr = self._held(self.wrench, t_s)
        if wr is not None and np.any(wr[:3]):
            out["wrench_force"] = wr[:3]
        if wr is not None and np.any(wr[3:]):
            out["wrench_torque"] = wr[3:]
        return out


@dataclasses.dataclass
class BeeScene:
    """Everything drawn at one sample, world frame, m (module docstring).

    Attributes
    ----------
    t_s : sample time.
    p_WB_W, q_WB : CoM position (3,) and attitude (w, x, y, z).
    body_semi_axes_m : (3,) drawn semi-axes (times marker_scale).
    wings : dict side -> (K, 3, 3) triangle corners.
    stroke_plane : (M, 3, 3) triangle corners of the stroke-plane disc.
    trail_W : (L, 3) past CoM positions, oldest first (the current one last).
    arrows : list of Arrow.
    """

    t_s: float
    p_WB_W: np.ndarray
    q_WB: np.ndarray
    body_semi_axes_m: np.ndarray
    wings: dict
    stroke_plane: np.ndarray
    trail_W: np.ndarray
    arrows: list


_DISC_N = 16
_DISC_CS = np.stack([np.cos(np.linspace(0.0, 2.0 * math.pi, _DISC_N + 1)),
                     np.sin(np.linspace(0.0, 2.0 * math.pi, _DISC_N + 1))], axis=1)


def _disc(center, ex, ey, radius) -> np.ndarray:
    """(16, 3, 3) triangles of the disc of ``radius`` about ``center`` in the plane of ``ex``, ``ey``."""
    rim = center[None, :] + radius * (_DISC_CS @ np.stack([ex, ey]))
    out = np.empty((_DISC_N, 3, 3))
    out[:, 0], out[:, 1], out[:, 2] = center, rim[:-1], rim[1:]
    return out


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def scene(shape: BeeShape, t_s: float, p_WB_W, q_WB, wing_angles, aero_force_B=None, trail_W=None,
          perturbations: ActivePerturbations | None = None, marker_scale: float = 1.0) -> BeeScene:
    """The scene at one sample (module docstring).

    Parameters
    ----------
    wing_angles : (6,) left (phi, theta, eta), right (phi, theta, eta), rad (``flap/wing_joints`` order).
    aero_force_B : (3,) total aerodynamic force, body frame, N (None: no force arrow).
    trail_W : (L, 3) past CoM positions, m (None: just the current one).
    """
    s = float(marker_scale)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"marker_scale must be finite and > 0, got {marker_scale!r}")
    p = np.asarray(p_WB_W, float).reshape(3)
    q = np.asarray(q_WB, float).reshape(4)
    a = np.asarray(wing_angles, float).reshape(6)
    R_WB = _quat_R(q)
    wings = {side: wing_triangles_world(shape, side, a[3 * k:3 * k + 3], p, q, s, R_WB)
             for k, side in enumerate(frames.SIDES)}
    R_WS = R_WB @ shape.R_BS
    c = p + s * (R_WB @ (0.5 * (shape.hinge_B_m["left"] + shape.hinge_B_m["right"])))
    disc = _disc(c, R_WS[:, 0], R_WS[:, 1], s * shape.wing_length_m)
    L = s * shape.wing_length_m
    arrows = []
    if aero_force_B is not None:
        arrows.append(Arrow("aero_force", p.copy(), (L / shape.weight_N) * (R_WB @ np.asarray(aero_force_B, float))))
    for kind, v in (perturbations.at(t_s, shape.period_s) if perturbations is not None else {}).items():
        d = _unit(v) if kind == "wind" else _unit(R_WB @ v)
        arrows.append(Arrow(kind, p - L * d if kind == "wind" else p.copy(), L * d))
    trail = p[None, :] if trail_W is None or len(trail_W) == 0 else np.asarray(trail_W, float).reshape(-1, 3)
    return BeeScene(float(t_s), p, q, s * shape.body_semi_axes_m, wings, disc, trail, arrows)


class SceneFeed:
    """The visualizer node's core: pairs the samples of ``flap/state``, ``flap/wing_joints`` and
    ``flap/aero_wrench`` by stamp and hands out their scenes one stroke late.

    The physics publishes what was applied during a stroke (``flap/applied/*``) after that stroke's samples,
    so a sample at t is drawn once a state a stroke later (t + T) has arrived (by then the kicks, winds and
    wrenches applied up to t are in) and its wing joints and force have too: one array per incoming state, a
    stroke behind, never a stroke's worth at once. Samples are drawn in stamp order (one missing its joints or
    force waits, up to :attr:`WAIT_STROKES`); after the run :meth:`drain` draws every complete sample held. Every ``publish_every``-th
    complete sample is drawn. The CoM trail is the position at the end of each of the last ``trail_length``
    strokes drawn, then the current one: always ``trail_length + 1`` points (the oldest repeated until the run
    has that many strokes: a fixed layout, see :class:`flap_ros.ros.markers.MarkerEncoder`).
    """

    #: a sample still missing its wing joints or force this many strokes behind the newest state is given up on
    WAIT_STROKES = 20

    def __init__(self, shape: BeeShape, marker_scale: float = 1.0, trail_length: int = 100, publish_every: int = 1,
                 kick_display_s: float | None = None):
        if int(publish_every) < 1:
            raise ValueError(f"publish_every must be >= 1, got {publish_every}")
        if int(trail_length) < 1:
            raise ValueError(f"trail_length must be >= 1, got {trail_length}")
        s = float(marker_scale)
        if not (math.isfinite(s) and s > 0):
            raise ValueError(f"marker_scale must be finite and > 0, got {marker_scale!r}")
        self.shape, self.scale = shape, s
        self.trail_length, self.every = int(trail_length), int(publish_every)
        self.perturbations = ActivePerturbations(kick_display_s=kick_display_s)
        self._state: dict[int, tuple] = {}
        self._joints: dict[int, np.ndarray] = {}
        self._aero: dict[int, np.ndarray] = {}
        self._trail: list[np.ndarray] = []
        self._trail_stroke = -1
        self._count = 0
        self._latest = -(2 ** 62)
        self._T_ns = int(round(shape.period_s * 1e9))

    def _stroke(self, t_ns: int) -> int:
        # a sample at the stroke boundary (n+1) T ends stroke n; the post-kick sample 1 ns later is in n+1
        return max(0, math.ceil(t_ns * 1e-9 / self.shape.period_s - 1e-6) - 1)

    def _cut(self) -> int:
        """Samples at or before this stamp are drawable: a stroke older than the newest state (+- stamp rounding)."""
        return self._latest - self._T_ns + 2

    def on_state(self, t_ns: int, p_WB_W, q_WB) -> list[BeeScene]:
        """A state sample; returns the scenes now ready (samples a stroke older, complete)."""
        t_ns = int(t_ns)
        self._state[t_ns] = (np.asarray(p_WB_W, float), np.asarray(q_WB, float))
        self._latest = max(self._latest, t_ns)
        return self._ready(self._cut())

    def on_joints(self, t_ns: int, angles) -> list[BeeScene]:
        """A wing-joints sample; returns the scenes now ready (a sample that completes a waiting one)."""
        self._joints[int(t_ns)] = np.asarray(angles, float).reshape(6)
        return self._ready(self._cut()) if int(t_ns) <= self._cut() else []

    def on_aero(self, t_ns: int, force_B) -> list[BeeScene]:
        """An aerodynamic-force sample (body frame, N); returns the scenes now ready."""
        self._aero[int(t_ns)] = np.asarray(force_B, float).reshape(3)
        return self._ready(self._cut()) if int(t_ns) <= self._cut() else []

    def on_kick(self, t_ns: int, dv_B, dw_B) -> None:
        self.perturbations.add_kick(t_ns * 1e-9, dv_B, dw_B)

    def on_wind(self, t_ns: int, v_W) -> None:
        self.perturbations.add_wind(t_ns * 1e-9, v_W)

    def on_wrench(self, t_ns: int, wrench) -> None:
        self.perturbations.add_wrench(t_ns * 1e-9, wrench)

    def _ready(self, upto_ns: int | None) -> list[BeeScene]:
        """Draw, in stamp order, the held samples stamped at or before ``upto_ns`` (None: all, and those missing
        their force too); one missing its joints or force waits unless WAIT_STROKES older than the newest state."""
        out = []
        give_up = self._latest - self.WAIT_STROKES * self._T_ns
        for t in sorted(self._state):
            n = self._stroke(t)
            if upto_ns is not None and t > upto_ns:
                break
            if t not in self._joints or t not in self._aero:
                if upto_ns is not None and t >= give_up:
                    break
                if t not in self._joints:           # it can no longer be drawn
                    del self._state[t]
                    continue
            p, q = self._state.pop(t)
            ang = self._joints.pop(t)
            f = self._aero.pop(t, None)
            self._count += 1
            if (self._count - 1) % self.every:
                continue
            if not self._trail or n > self._trail_stroke:    # one trail point per stroke
                self._trail.append(p)
                self._trail_stroke = n
            else:
                self._trail[-1] = p
            del self._trail[:-self.trail_length - 1]
            trail = np.array(self._trail)
            if len(trail) < self.trail_length + 1:       # a fixed length: the oldest point repeated
                trail = np.concatenate([np.repeat(trail[:1], self.trail_length + 1 - len(trail), 0), trail])
            out.append(scene(self.shape, t * 1e-9, p, q, ang, f, trail, self.perturbations, self.scale))
        # forget joints and forces whose state is gone (drawn, or given up on)
        if upto_ns is not None:
            first = min(self._state) if self._state else None
            for d in (self._joints, self._aero):
                for t in [t for t in d if (first is None or t < first) and t < upto_ns - self._T_ns]:
                    del d[t]
        return out

    def drain(self) -> list[BeeScene]:
        """The scenes of every complete sample now held, of any stroke (after the run's end: the samples still
        queued are drawn as they complete)."""
        return self._ready(self._latest)

    def flush(self) -> list[BeeScene]:
        """The scenes of every sample held that has its wing joints (the force arrow left out where the force
        is missing); the rest is dropped."""
        return self._ready(None)
