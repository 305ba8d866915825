r"""When a kicked run on a periodic loop has settled, so that flying it on changes no restoring time.

What it is for
--------------
The gain tuning (:mod:`flap_ros.control.flown_tuning`) flies each small kick for 150 strokes so that the
slowest DoF (x and y, 40-60 strokes) is seen back inside its band. Most of those strokes are spent after
every DoF is long back: the restoring time of section 4.5.3 is the last time the deviation leaves 5 % of
its peak, and once a stable loop's deviation is far inside that band and decaying it does not leave it
again. :class:`OrbitSettled` says when a run has got there, so :func:`flap_ros.core.closed_loop.
run_closed_loop` can stop it (``settle=``) and the restoring times of the shorter run are those of the
full one (``tests/core/test_settle.py`` compares them on the shipped gains and on randomly scaled ones).

The test
--------
Only for runs that start on their periodic loop (the orbit of :mod:`flap_ros.core.periodic_hover`, on a
loop that repeats its first stroke: :func:`flap_ros.control.flown_tuning.periodic_loop`): the unperturbed
hover is then the run's own first stroke repeated, so the deviation of sample ``i`` of stroke ``n`` is
``s[n, i] - s[0, i]`` for the position (m) and the ZYX Euler angles (rad, the difference wrapped to
(-pi, pi]) of :func:`flap_ros.core.frames.quat_to_euler_rpy`, the quantities the bags' metrics analyse.
With ``d_k`` the deviation of DoF ``k`` after the perturbation and ``P_k`` the largest magnitude of its
per-stroke mean so far (never above the peak of the one-stroke moving mean the metrics take), the run has
settled after stroke ``n`` when, over the last ``window_strokes`` strokes, every DoF either

- stays within ``fraction * P_k`` (``fraction`` well inside the 5 % band; raw samples) and its newer half
  of the window peaks no higher than the older half (not growing), or
- has never left the metrics' resolution and would not leave it before the run's end at the growth the
  window shows (a DoF the kick does not move; a mode growing from round-off is not "not moved").

The test is a sufficient condition in practice, not a proof: a deviation at ``fraction`` of its peak and
not growing would have to grow ``0.05 / fraction`` times to leave the band again, which a loop whose
deviation has decayed monotonically over the window does not do. A loop that does not settle is flown
to its full length, so slow or unstable candidates are judged as before.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["OrbitSettled", "RunPoses"]

#: samples closer than this are a kick's pre/post pair (stamped 1 ns apart)
_PAIR_NS = 1000


@dataclasses.dataclass(frozen=True)
class OrbitSettled:
    """A run on a periodic loop has settled after its perturbation (module docstring).

    Attributes
    ----------
    perturbation_stroke : int
        The stroke the perturbation comes in; deviations from its start on count.
    run_strokes : int
        The run's full length: a DoF still below the resolution must stay there, at the growth it shows, until
        the end.
    resolution : tuple of 6 floats
        Per DoF (x, y, z, roll, pitch, yaw; m or rad), a peak at or below it is no deviation (the metrics'
        ``DOF_RESOLUTION``, which the caller passes).
    min_strokes : int
        Strokes after ``perturbation_stroke`` before the first test.
    window_strokes : int
        Strokes the deviation must stay settled (even, >= 2).
    every_strokes : int
        Strokes between tests.
    fraction : float
        Of each DoF's peak deviation (the restoring band is 0.05).
    """

    perturbation_stroke: int
    run_strokes: int
    resolution: tuple
    min_strokes: int = 30
    window_strokes: int = 20
    every_strokes: int = 5
    fraction: float = 0.01

    def __post_init__(self):
        for name in ("perturbation_stroke", "run_strokes", "min_strokes", "window_strokes", "every_strokes"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 0:
                raise ValueError(f"OrbitSettled.{name} must be an integer >= 0, got {v!r}")
        if self.window_strokes < 2 or self.window_strokes % 2:
            raise ValueError(f"OrbitSettled.window_strokes must be even and >= 2, got {self.window_strokes!r}")
        if self.every_strokes < 1:
            raise ValueError(f"OrbitSettled.every_strokes must be >= 1, got {self.every_strokes!r}")
        if self.perturbation_stroke < 1:
            raise ValueError("OrbitSettled needs the run's first stroke unperturbed (the orbit): "
                             f"perturbation_stroke >= 1, got {self.perturbation_stroke!r}")
        if not 0.0 < self.fraction < 0.05:
            raise ValueError(f"OrbitSettled.fraction must be inside the 5 % band (0 < fraction < 0.05), "
                             f"got {self.fraction!r}")
        res = np.asarray(self.resolution, float)
        if res.shape != (6,) or not np.all(np.isfinite(res)) or np.any(res < 0.0):
            raise ValueError("OrbitSettled.resolution must be 6 finite numbers >= 0 (x, y, z, roll, pitch, yaw), "
                             f"got {self.resolution!r}")

    def due(self, strokes_flown: int) -> bool:
        """Whether to test after ``strokes_flown`` strokes."""
        after = int(strokes_flown) - int(self.perturbation_stroke)
        return after >= max(self.min_strokes, self.window_strokes) and \
            (after - self.min_strokes) % self.every_strokes == 0

    def settled(self, t_ns, x, strokes_flown: int, samples_per_stroke: int, poses: "RunPoses | None" = None) -> bool:
        """The test on the samples ``(t_ns, x)`` of a run: the initial state, then each stroke's samples, its
        boundary last (the body state's layout, :data:`flap_ros.core.dynamics.SL`); a velocity kick's pre-kick
        sample, 1 ns before the kicked one, is left out (the pose is continuous through a kick). ``poses``: the
        run's :class:`RunPoses`, so that a test converts only the samples added since the last one (the same
        numbers)."""
        S, n = int(samples_per_stroke), int(strokes_flown)
        runp = poses if poses is not None else RunPoses()
        P = runp.update(t_ns, x)
        if P.shape[0] != 1 + n * S:
            raise ValueError(f"OrbitSettled: {P.shape[0]} states for {n} strokes of {S} samples")
        # (strokes after the perturbation, 6): per-stroke peaks, and each stroke's mean, of the deviation
        a, means = runp.stroke_deviations(P, n, S, self.perturbation_stroke)
        # the peak of each stroke's mean: never above the metrics' peak of the one-stroke moving mean
        peak_mean = np.abs(means).max(axis=0)
        w = int(self.window_strokes)
        old, new = a[-w:-w // 2].max(axis=0), a[-w // 2:].max(axis=0)
        last = np.maximum(old, new)
        res = np.asarray(self.resolution, float)
        # below the resolution, and still below it at the end of the run at the growth the window shows
        halves_left = max(0, int(self.run_strokes) - n) / (w // 2)
        with np.errstate(divide="ignore", invalid="ignore"):
            growth = np.where(new <= old, 1.0, np.where(old > 0.0, new / old, np.inf))
            at_end = np.where(last > 0.0, last * growth ** halves_left, 0.0)
        quiet = (a.max(axis=0) <= res) & (at_end <= res)
        small = (last <= self.fraction * peak_mean) & (new <= old)
        return bool(np.all(quiet | small))


class RunPoses:
    """A run's pose samples for :meth:`OrbitSettled.settled`, converted as the run grows: position (m) and ZYX Euler
    angles (rad, :func:`flap_ros.core.frames.quat_to_euler_rpy`) of every sample but a velocity kick's pre-kick
    one. One per run; each :meth:`update` converts the samples added since the last (the newest sample again,
    since a kick at the next stroke's start may still make it a pre-kick one)."""

    def __init__(self):
        self._chunks: list[np.ndarray] = []     # (k, 6) poses of the samples that are final
        self._done = 0                          # samples taken for good (all but the newest of the last update)
        self._dev: tuple | None = None          # (S, first stroke, per-stroke peaks, per-stroke means) so far

    def stroke_deviations(self, P, strokes: int, samples_per_stroke: int, first_stroke: int):
        """``(peaks, means)``, each (strokes - first_stroke, 6): per stroke from ``first_stroke`` on, the largest
        magnitude and the mean of the deviation of its samples from stroke 0's (angles wrapped to (-pi, pi]), for the
        poses ``P`` of :meth:`update` (the initial state, then ``strokes`` strokes of ``samples_per_stroke``). A
        stroke's figures are kept once a newer stroke follows it (its samples final: only the newest stroke's last
        sample may still become a kick's pre-kick one); the newest stroke's are computed at every call."""
        S, n, k0 = int(samples_per_stroke), int(strokes), int(first_stroke)
        if self._dev is None or self._dev[:2] != (S, k0):
            self._dev = (S, k0, np.zeros((0, 6)), np.zeros((0, 6)))
        _, _, peaks, means = self._dev
        have = k0 + peaks.shape[0]               # strokes k0 .. have - 1 kept (have < n: the newest never is)
        pose = P[1:].reshape(n, S, 6)
        d = pose[have:] - pose[0]
        d[..., 3:] = (d[..., 3:] + math.pi) % (2.0 * math.pi) - math.pi
        peaks = np.concatenate([peaks, np.abs(d).max(axis=1)])
        means = np.concatenate([means, d.mean(axis=1)])
        peaks.setflags(write=False)                 # (kept: a caller's edit would change the next test)
        means.setflags(write=False)
        keep = max(0, n - 1 - k0)
        self._dev = (S, k0, peaks[:keep], means[:keep])
        return peaks, means

    def update(self, t_ns, x) -> np.ndarray:
        """All poses (M', 6) of the samples ``(t_ns, x)`` (a run's lists or arrays, grown since the last call)."""
        from flap_ros.core.dynamics import SL
        from flap_ros.core.frames import quat_to_euler_rpy

        if len(t_ns) != len(x):
            raise ValueError(f"OrbitSettled: {len(t_ns)} stamps for {len(x)} states")
        if len(t_ns) < self._done + 1:
            raise ValueError("RunPoses: the run's samples shrank since the last update")
        i0 = self._done
        t = np.asarray(t_ns[i0:], np.int64)
        X = np.asarray(x[i0:], float)
        keep = np.ones(t.shape[0], bool)
        keep[:-1] = np.diff(t) > _PAIR_NS
        X = X[keep]
        pose = np.concatenate([X[:, SL.p], quat_to_euler_rpy(X[:, SL.q])], axis=1)
        if pose.shape[0] > 1:
            self._chunks.append(pose[:-1])
        self._done = len(t_ns) - 1
        return np.concatenate(self._chunks + [pose[-1:]])
