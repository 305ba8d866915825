r"""Metrics of a recorded flight: per-DoF response to a perturbation, per-stroke power and commands.

Pure numpy on top of :mod:`flap_ros.bags.reader` (no rclpy). Used by ``flap-ros analyze``,
``flap-ros compare`` and (per DoF) by ``flap-ros sim``.

Degrees of freedom
------------------
From the state topic (nav_msgs/Odometry, pose in the world frame): ``x, y, z`` [m] are the body
origin in the world frame; ``roll, pitch, yaw`` [rad] are the ZYX (REP-103) Euler angles of the
orientation quaternion (:func:`flap_ros.core.frames.quat_to_euler_rpy`), unwrapped in time. REP-103
pitch is positive nose *down*: the hovering bumblebee's 45 deg nose-up body angle chi is
``pitch = -0.785 rad``. Metrics are of the *deviation* from the value before the perturbation, so
that offset does not matter.

Per DoF (:func:`response_metrics`, all times from the perturbation instant ``t_p``)
-------------------------------------------------------------------------------------
``value_before``
    The value before the perturbation: the mean over the stroke before ``t_p`` (with cycle
    averaging), else the last sample before ``t_p``.
``peak``, ``t_peak``, ``t_peak_strokes``
    Signed deviation of largest magnitude after ``t_p`` and when it occurs [s after ``t_p``].
``t_restore_s``, ``t_restore_strokes``, ``restored``
    Restoring time of thesis section 4.5.3: the time after which ``|deviation|`` stays within
    ``restore_fraction`` (5 %) of its maximum for the rest of the record; the crossing is
    interpolated linearly between samples. ``None`` (and ``restored`` False) when the deviation
    is still above the band at the end of the record: the bag says nothing about when it would
    return, so no number is made up. ``t_end_s`` is the analysed length after ``t_p``. A DoF
    whose peak deviation is at most :data:`DOF_RESOLUTION` (1e-9 m or rad: rounding noise, e.g.
    the lateral DoF of a longitudinal run) counts as not deviated: restored at ``t_p``.
``overshoot``
    Largest deviation of the opposite sign after the peak, as a fraction of ``|peak|`` (0 for a
    monotonic return). ``overshoot_abs`` is the same in the DoF's unit.
``time_constant_s``, ``time_constant_strokes``, ``time_constant_method``
    Closed-loop time constant (thesis section 4.3: the inverse of the slowest pole's real part),
    fitted to the decay after the peak: with two or more half-waves above the 5 % band (oscillatory
    decay), a least-squares line through ``log |d|`` of the half-wave maxima (their envelope decays
    exactly as ``exp(-t / tau)`` for a damped oscillation); otherwise a least-squares line through
    ``log |d|`` of the samples between 50 % and 5 % of the peak. ``None`` when the decay cannot be
    fitted (no decay, fewer than two points).

Cycle averaging (``cycle_average=True``, the default when the stroke period is known): the
reciprocating wings make the body oscillate at the stroke frequency even in steady hover (thesis
section 5.3.2, Fig. 5.7). The metrics are computed on the centred one-stroke moving mean of each
DoF, which removes any component periodic with the stroke period exactly (and only smooths the
slower response): its value at ``t`` is the mean over ``[t - T/2, t + T/2]`` of the piecewise-linear
signal. The first and last half stroke of the record, where the window is incomplete, are dropped.

Topics and fields follow the contract in ``msg_docs/`` (the table in ``msg_docs/README.md``).

Stroke period ``T`` (:func:`stroke_period`): declared in the bag's rosbag2 ``custom_data``
(``flap_ros.stroke_period_s``, written by the flap_ros recorder, or ``stroke_period_s``), else
measured from the stamps of the per-stroke topics ``/flap/wing_command`` or ``/flap/stroke_power``
(stamped ``n T``: median spacing refined by a least-squares line through the stamps over their
stroke indices), else unknown (stroke-unit values are then ``None``; pass ``stroke_period_s``).

Perturbation time ``t_p`` (:func:`perturbation_time`): the first message with non-zero content on a
``/flap/applied/*`` topic (what the physics actually applied: ``velocity_kick``, ``wind``,
``wrench``; their t = 0 zero samples do not count), else the first event of the scenario passed
in or named by the bag (``custom_data`` ``flap_ros.scenario_file`` / ``flap_ros.scenario``, or the
``scenario`` value of the physics' ``run`` diagnostic), else the first state sample.

Per stroke (:func:`stroke_table`): the wing command of each stroke (``/flap/wing_command``,
sensor_msgs/JointState: ``position`` the applied command [rad], ``effort`` 1.0 where a limit changed that
component; stamp = stroke start ``n T``; the law's command before the limits from
``/flap/wing_command/unlimited``, or the ``velocity`` field of bags older than that topic), the time spent saturated (the stroke's duration when any component is limited), and the
stroke-mean aerodynamic power of both wings from ``/flap/stroke_power`` (``vector.x`` left +
``vector.y`` right; ``vector.z``, the positive actuator power, is reported beside it).
Lockstep timeouts, rejected perturbations, late commands and divergence come from the
``flap_ros/<node>/<what>`` entries of ``/flap/diagnostics`` (:func:`diagnostic_events`).

:func:`analyze_bag` puts it all together: a JSON-ready report (``Analysis.report``) and the arrays
for figures and CSV files (``Analysis.series``). Topics it needs and does not find are named in
``report["missing_topics"]``; metrics that need them are left out (``report["omitted"]`` says why),
never filled with made-up values.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from flap_ros.bags import reader as br
from flap_ros.bags.completeness import describe_gaps, recording_check
from flap_ros.bags.signals import RESTORING_FRACTION, last_exceedance
from flap_ros.core.frames import quat_to_euler_rpy
from flap_ros.core.topics import absolute

__all__ = [
    "DOFS", "DOF_UNITS", "DOF_RESOLUTION", "TOPICS", "APPLIED_PREFIX", "RESTORING_FRACTION", "PoseSeries",
    "pose_series", "pose_arrays", "continuous_euler", "subtract_baseline",
    "cycle_average", "response_metrics", "dof_metrics", "stroke_period", "perturbation_time",
    "stroke_table", "stroke_power", "diagnostic_events", "Analysis", "analyze_bag", "custom_data",
]

#: the six degrees of freedom, in report order
DOFS = ("x", "y", "z", "roll", "pitch", "yaw")
#: SI unit of each DoF
DOF_UNITS = {"x": "m", "y": "m", "z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}
#: default topic names of what the analysis reads (:mod:`flap_ros.core.topics`, the contract)
TOPICS = {k: absolute(k) for k in ("state", "wing_joints", "aero_wrench", "stroke_power", "wing_command", "haltere",
                                   "diagnostics", "clock")}
#: perturbations the physics actually applied are published under this prefix
APPLIED_PREFIX = "/flap/applied/"
#: the 5 % band of the restoring-time criterion (thesis section 4.5.3)
#: deviations at or below this (m or rad) are rounding noise (a DoF a symmetric run leaves alone):
#: such a DoF counts as not deviated (restored at once), its noise gets no restoring time
DOF_RESOLUTION = {"x": 1e-9, "y": 1e-9, "z": 1e-9, "roll": 1e-9, "pitch": 1e-9, "yaw": 1e-9}
#: the part of the monotonic decay used for the time-constant fit (fractions of the peak)
_FIT_UPPER = 0.5

_STROKE_PERIOD_KEYS = ("flap_ros.stroke_period_s", "stroke_period_s")
#: the message types analyze_bag reads each topic as (msg_docs/)
_EXPECTED_TYPES = {
    "state": ("nav_msgs/msg/Odometry",),
    "wing_command": ("sensor_msgs/msg/JointState",),
    "stroke_power": ("geometry_msgs/msg/Vector3Stamped", "sensor_msgs/msg/JointState",
                     "diagnostic_msgs/msg/DiagnosticArray"),
    "diagnostics": ("diagnostic_msgs/msg/DiagnosticArray",),
    "wing_joints": ("sensor_msgs/msg/JointState",),
}
_SCENARIO_KEYS = ("flap_ros.scenario_file", "flap_ros.scenario", "scenario")


# ----------------------------------------------------------------------------- arrays
@dataclass(frozen=True)
class PoseSeries:
    """The six DoF of a flight as arrays.

    Attributes
    ----------
    t_s : (N,) sample times [s] (header stamps: simulated time in a flap_ros run), increasing
    values : dict of str to (N,) arrays
        ``x, y, z`` [m] position of the body in the world frame; ``roll, pitch, yaw`` [rad] ZYX
        (REP-103) Euler angles, unwrapped. Any subset of :data:`DOFS`.
    """

    t_s: np.ndarray
    values: Mapping[str, np.ndarray]


def continuous_euler(rpy) -> np.ndarray:
    """ZYX Euler angles ``(N, 3)`` made continuous in time, through the pitch singularity too.

    ``(roll, pitch, yaw)`` and ``(roll + pi, +-pi - pitch, yaw + pi)`` are the same attitude;
    :func:`flap_ros.core.frames.quat_to_euler_rpy` always returns the one with ``|pitch| <= pi/2``,
    so an attitude that pitches past the vertical (a large nose-up kick of the 45 deg nose-up
    bumblebee) would show roll and yaw jumping by pi and pitch folding back. Here a sample where roll
    and yaw both jump by more than pi/2 while ``|pitch| > 60 deg`` switches to the other triple
    (and back at the next such crossing), and the three angles are then unwrapped: pitch runs on
    beyond -+90 deg and roll and yaw stay put, as the motion does.
    """
    a = np.array(rpy, float).reshape(-1, 3)
    if a.shape[0] < 2:
        return a
    wrap = lambda v: (v + math.pi) % (2 * math.pi) - math.pi      # noqa: E731
    jump_r = np.abs(wrap(np.diff(a[:, 0]))) > math.pi / 2
    jump_y = np.abs(wrap(np.diff(a[:, 2]))) > math.pi / 2
    near = np.abs(a[1:, 1]) > math.radians(60.0)          # only at the pitch singularity
    toggles = jump_r & jump_y & near
    flip = np.concatenate([[False], np.cumsum(toggles) % 2 == 1])
    out = a.copy()
    out[flip, 0] += math.pi
    out[flip, 1] = np.copysign(math.pi, a[flip, 1]) - a[flip, 1]
    out[flip, 2] += math.pi
    out[:, 0] = np.unwrap(out[:, 0])
    out[:, 1] = np.unwrap(out[:, 1])
    out[:, 2] = np.unwrap(out[:, 2])
    return out


def pose_arrays(t_s, p_WB_W_m, q_WB_wxyz) -> PoseSeries:
    """:class:`PoseSeries` of sampled poses (time-sorted, duplicate stamps dropped): ``t_s`` (N,) [s],
    ``p_WB_W_m`` (N, 3) body position in the world frame [m], ``q_WB_wxyz`` (N, 4) attitude
    (scalar first, :mod:`flap_ros.core.frames`). The bags' state and the in-process loop's
    (:func:`flap_ros.core.closed_loop.run_closed_loop`) go through this one conversion."""
    t = np.asarray(t_s, float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    idx = order[keep]
    p = np.asarray(p_WB_W_m, float)[idx]
    q = np.asarray(q_WB_wxyz, float)[idx]
    rpy = continuous_euler(quat_to_euler_rpy(q)) if idx.size else np.zeros((0, 3))
    vals = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}
    return PoseSeries(t[keep], vals)


def pose_series(odom: br.OdometrySeries) -> PoseSeries:
    """:class:`PoseSeries` of an Odometry topic (time-sorted, duplicate stamps dropped)."""
    q_xyzw = np.asarray(odom.quat_xyzw, float).reshape(-1, 4)
    return pose_arrays(odom.t_s, odom.position_m, q_xyzw[:, [3, 0, 1, 2]])


def _integral(t: np.ndarray, y: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Exact integral from ``t[0]`` to ``tq`` of the piecewise-linear interpolant of ``(t, y)``."""
    h = np.diff(t)
    F = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * h)])
    k = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    s = tq - t[k]
    slope = (y[k + 1] - y[k]) / h[k]
    return F[k] + y[k] * s + 0.5 * slope * s * s


def cycle_average(t_s, y, period_s: float) -> np.ndarray:
    """Centred one-stroke moving mean of ``y`` (see the module docstring).

    Parameters
    ----------
    t_s : (N,) increasing sample times [s]
    y : (N,) samples (any unit)
    period_s : float
        Window length, the stroke period T [s].

    Returns
    -------
    (N,) ndarray
        ``(1/T) * integral of y over [t - T/2, t + T/2]`` (piecewise-linear ``y``), NaN where the
        window reaches beyond the samples.
    """
    t = np.asarray(t_s, float)
    y = np.asarray(y, float)
    out = np.full(y.shape, np.nan)
    if t.size < 2 or not (period_s > 0):
        return out
    half = 0.5 * float(period_s)
    tol = 1e-9 * float(period_s)
    ok = (t - half >= t[0] - tol) & (t + half <= t[-1] + tol)
    if ok.any():
        lo = np.clip(t[ok] - half, t[0], t[-1])
        hi = np.clip(t[ok] + half, t[0], t[-1])
        out[ok] = (_integral(t, y, hi) - _integral(t, y, lo)) / float(period_s)
    return out


def _fit_time_constant(t: np.ndarray, d: np.ndarray, i_peak: int, threshold: float,
                       peak_abs: float) -> tuple[float | None, str]:
    """Closed-loop time constant from the decay after the peak (module docstring)."""
    tt, dd = t[i_peak:], d[i_peak:]
    if tt.size < 2 or peak_abs <= 0:
        return None, "no decay after the peak"
    # half-waves: runs of constant sign of the deviation
    sign = np.sign(dd)
    starts = np.concatenate([[0], np.flatnonzero(sign[1:] != sign[:-1]) + 1])
    ends = np.concatenate([starts[1:], [dd.size]])
    ext_t, ext_a = [], []
    for a, b in zip(starts, ends):
        seg = np.abs(dd[a:b])
        j = int(np.argmax(seg))
        # a half-wave cut by the end of the record has no known maximum
        if seg[j] > threshold and not (b == dd.size and j == b - a - 1 and b - a > 1):
            ext_t.append(tt[a + j])
            ext_a.append(seg[j])
    if len(ext_t) >= 2:
        slope = np.polyfit(np.asarray(ext_t), np.log(np.asarray(ext_a)), 1)[0]
        method = f"envelope of {len(ext_t)} half-wave maxima above {threshold / peak_abs:.0%} of the peak"
    else:
        a = np.abs(dd)
        # the first stretch after the peak that stays on the peak's side, down to the band
        end = ends[0]
        sel = np.arange(end)
        sel = sel[(a[sel] <= _FIT_UPPER * peak_abs) & (a[sel] >= threshold)]
        if sel.size < 2:
            return None, "fewer than two samples between 50 % and 5 % of the peak"
        slope = np.polyfit(tt[sel], np.log(a[sel]), 1)[0]
        method = f"log-linear fit of {sel.size} samples between 50 % and {threshold / peak_abs:.0%} of the peak"
    if not (slope < 0):
        return None, "deviation does not decay"
    return float(-1.0 / slope), method


def response_metrics(t_s, y, t_perturbation_s: float, stroke_period_s: float | None = None, *,
                     restore_fraction: float = RESTORING_FRACTION, unit: str = "",
                     value_before: float | None = None, resolution: float = 0.0) -> dict:
    """Response of one DoF to a perturbation at ``t_perturbation_s`` (module docstring).

    Parameters
    ----------
    t_s : (N,) increasing sample times [s]
    y : (N,) the DoF [m or rad]; NaN samples (e.g. outside a cycle-average window) are ignored
    t_perturbation_s : float
        Perturbation instant t_p [s], same clock as ``t_s``.
    stroke_period_s : float, optional
        Stroke period T [s] for the ``*_strokes`` values (``None`` leaves them ``None``).
    restore_fraction : float
        Band of the restoring-time criterion (0.05: section 4.5.3).
    unit : str
        Written to the result's ``unit``.
    value_before : float, optional
        The pre-perturbation value; default the last sample before t_p (the first sample when
        there is none).
    resolution : float
        A peak deviation at or below this counts as none: restored at once (``t_restore_s`` 0),
        no time constant (``time_constant_method`` says so).

    Returns
    -------
    dict
        ``unit, deviated`` (False: the peak deviation is at or below ``resolution``; None: too few samples)``,
        value_before, peak, t_peak, t_peak_strokes, t_restore_s, t_restore_strokes,
        restored, overshoot, overshoot_abs, time_constant_s, time_constant_strokes,
        time_constant_method, t_end_s`` (times in s after t_p; values in ``unit``).
    """
    t = np.asarray(t_s, float)
    y = np.asarray(y, float)
    good = np.isfinite(y) & np.isfinite(t)
    t, y = t[good], y[good]
    T = float(stroke_period_s) if stroke_period_s else None

    def strokes(v):
        return None if v is None or T is None else float(v / T)

    out = {"unit": unit, "deviated": None, "value_before": None, "peak": None, "t_peak": None, "t_peak_strokes": None,
           "t_restore_s": None, "t_restore_strokes": None, "restored": False, "overshoot": None,
           "overshoot_abs": None, "time_constant_s": None, "time_constant_strokes": None,
           "time_constant_method": None, "t_end_s": None}
    win = t >= t_perturbation_s - 1e-12
    if t.size == 0 or win.sum() < 2:
        out["time_constant_method"] = "fewer than two samples after the perturbation"
        return out
    if value_before is None:
        pre = np.flatnonzero(t < t_perturbation_s - 1e-12)
        value_before = float(y[pre[-1]]) if pre.size else float(np.interp(t_perturbation_s, t, y))
    tw = t[win] - t_perturbation_s
    d = y[win] - value_before
    a = np.abs(d)
    i_peak = int(np.argmax(a))
    peak_abs = float(a[i_peak])
    out.update(value_before=float(value_before), peak=float(d[i_peak]), t_peak=float(tw[i_peak]),
               t_peak_strokes=strokes(float(tw[i_peak])), t_end_s=float(tw[-1]), deviated=peak_abs > resolution)
    if peak_abs <= resolution:
        out.update(t_restore_s=0.0, t_restore_strokes=strokes(0.0), restored=True, overshoot=0.0,
                   overshoot_abs=0.0, time_constant_method=("no deviation" if peak_abs == 0.0 else
                                                            f"deviation below the resolution {resolution:g} {unit}"))
        return out
    thr = restore_fraction * peak_abs
    t_rt = last_exceedance(tw, a, thr)
    if t_rt is not None:
        out.update(t_restore_s=float(t_rt), t_restore_strokes=strokes(float(t_rt)), restored=True)
    after = d[i_peak:] * -np.sign(d[i_peak])
    over = float(max(0.0, after.max()))
    out.update(overshoot=over / peak_abs, overshoot_abs=over)
    tau, method = _fit_time_constant(tw, d, i_peak, thr, peak_abs)
    out.update(time_constant_s=tau, time_constant_strokes=strokes(tau), time_constant_method=method)
    return out


def _as_pose(source) -> PoseSeries:
    if isinstance(source, PoseSeries):
        return source
    if isinstance(source, br.OdometrySeries):
        return pose_series(source)
    if isinstance(source, Mapping):
        if "t_s" not in source:
            raise ValueError("an array mapping needs 't_s' and some of " + ", ".join(DOFS))
        t = np.asarray(source["t_s"], float)
        vals = {k: np.asarray(source[k], float) for k in DOFS if k in source}
        for k, v in vals.items():
            if v.shape != t.shape:
                raise ValueError(f"{k} has shape {v.shape}, t_s has {t.shape}")
        if not vals:
            raise ValueError("no DoF in the mapping; expected some of " + ", ".join(DOFS))
        if t.size > 1 and np.any(np.diff(t) <= 0):
            raise ValueError("t_s must be strictly increasing")
        return PoseSeries(t, vals)
    raise TypeError(f"dof_metrics takes a bag path, a Bag, an OdometrySeries, a PoseSeries or a mapping "
                    f"of arrays; got {type(source).__name__}")


def subtract_baseline(pose: PoseSeries, baseline: PoseSeries) -> PoseSeries:
    """The flight's deviation from a reference flight: ``pose - baseline`` per DoF.

    The baseline (typically the unperturbed ``hover`` run with the same seed and start) is linearly
    interpolated onto the flight's sample times; the result covers only the time both span. Angles
    are the unwrapped REP-103 angles of both, so their difference is continuous. This isolates the
    response to a perturbation from what the unperturbed flight does anyway (start-up transient,
    slow drift of the position loop, flapping ripple), which matters for a DoF the perturbation
    moves only a little.

    Raises
    ------
    ValueError
        If the two do not overlap in time or the baseline lacks a DoF of the flight.
    """
    tb = np.asarray(baseline.t_s, float)
    t = np.asarray(pose.t_s, float)
    if t.size == 0 or tb.size < 2:
        raise ValueError("the flight and its baseline need samples (baseline at least two)")
    keep = (t >= tb[0]) & (t <= tb[-1])
    if not keep.any():
        raise ValueError(f"the baseline ({tb[0]:.6g}-{tb[-1]:.6g} s) does not overlap the flight "
                         f"({t[0]:.6g}-{t[-1]:.6g} s)")
    missing = [k for k in pose.values if k not in baseline.values]
    if missing:
        raise ValueError(f"the baseline lacks {', '.join(missing)}")
    vals = {k: np.asarray(v, float)[keep] - np.interp(t[keep], tb, np.asarray(baseline.values[k], float))
            for k, v in pose.values.items()}
    return PoseSeries(t[keep], vals)


def _baseline_pose(baseline, state_topic: str) -> PoseSeries:
    if isinstance(baseline, (str, os.PathLike)):
        with br.open_bag(baseline) as bag:
            return _baseline_pose(bag, state_topic)
    if isinstance(baseline, br.Bag):
        baseline.require([state_topic])
        return pose_series(br.odometry(baseline, state_topic))
    return _as_pose(baseline)


def dof_metrics(source, *, t_perturbation_s: float | None = None, stroke_period_s: float | None = None,
                cycle_average: bool = True, restore_fraction: float = RESTORING_FRACTION,
                state_topic: str = TOPICS["state"], scenario=None, baseline=None) -> dict:
    """Per-DoF response metrics of a flight: ``{x, y, z, roll, pitch, yaw: {...}}``.

    This is the ``dofs`` part of ``flap-ros analyze --json`` (``flap-ros sim`` may report it too).

    Parameters
    ----------
    source : path, Bag, OdometrySeries, PoseSeries or mapping
        A bag directory or ``.mcap`` file (path or an opened :class:`~flap_ros.bags.reader.Bag`:
        the state topic is read, and ``t_perturbation_s`` / ``stroke_period_s`` default to what the
        bag says, see :func:`perturbation_time` and :func:`stroke_period`); or arrays:
        ``{"t_s": (N,), "x": (N,), ..., "yaw": (N,)}`` (any subset of the DoF; m and rad, attitude
        as unwrapped REP-103 roll/pitch/yaw) for which ``t_perturbation_s`` defaults to the first
        sample and ``stroke_period_s`` to unknown.
    t_perturbation_s : float, optional
        Perturbation instant [s] (sim time, the stamps' clock).
    stroke_period_s : float, optional
        Stroke period T [s]: stroke-unit results and the cycle average need it.
    cycle_average : bool
        Analyse the one-stroke moving mean (removes the flapping ripple; needs T). Default True.
    restore_fraction : float
        Restoring-time band (default 0.05, section 4.5.3).
    state_topic : str
        Odometry topic when ``source`` is a bag.
    scenario : str or path, optional
        Scenario for the perturbation time when the bag has no applied-perturbation message.
    baseline : path, Bag, PoseSeries or mapping, optional
        A reference flight (e.g. the unperturbed ``hover`` run): the metrics are of the deviation from
        it (:func:`subtract_baseline`) instead of from the value before the perturbation.

    Returns
    -------
    dict
        One entry per DoF present (all six for a bag), each the dict of :func:`response_metrics`
        (at least ``peak`` [m|rad, signed deviation], ``t_peak`` [s after the perturbation],
        ``t_restore_s`` [s, None if not restored in the record], ``t_restore_strokes``,
        ``overshoot`` [fraction of |peak|]) plus ``t_perturbation_s`` and ``cycle_averaged``.

    Examples
    --------
    >>> from flap_ros.bags.metrics import dof_metrics                # doctest: +SKIP
    >>> roll = dof_metrics("runs/kick_wx")["roll"]                           # doctest: +SKIP
    >>> roll["t_restore_strokes"], roll["peak"], roll["overshoot"]           # doctest: +SKIP
    >>> dof_metrics({"t_s": t, "z": z}, t_perturbation_s=0.072, stroke_period_s=1 / 139)  # doctest: +SKIP
    """
    if isinstance(source, (str, os.PathLike)):
        with br.open_bag(source) as bag:
            return dof_metrics(bag, t_perturbation_s=t_perturbation_s, stroke_period_s=stroke_period_s,
                               cycle_average=cycle_average, restore_fraction=restore_fraction,
                               state_topic=state_topic, scenario=scenario, baseline=baseline)
    if isinstance(source, br.Bag):
        bag = source
        bag.require([state_topic])
        pose = pose_series(br.odometry(bag, state_topic))
        if stroke_period_s is None:
            stroke_period_s = stroke_period(bag)["period_s"]
        if t_perturbation_s is None:
            t_perturbation_s = perturbation_time(bag, scenario=scenario, stroke_period_s=stroke_period_s,
                                                 t_first_s=float(pose.t_s[0]) if pose.t_s.size else 0.0)["t_s"]
    else:
        pose = _as_pose(source)
        if t_perturbation_s is None:
            t_perturbation_s = float(pose.t_s[0]) if pose.t_s.size else 0.0
    if baseline is not None:
        pose = subtract_baseline(pose, _baseline_pose(baseline, state_topic))
    return _dof_metrics_pose(pose, float(t_perturbation_s), stroke_period_s, cycle_average, restore_fraction)


def _dof_metrics_pose(pose: PoseSeries, t_p: float, T: float | None, cycle: bool, fraction: float) -> dict:
    use_avg = bool(cycle and T and T > 0 and pose.t_s.size > 1 and pose.t_s[-1] - pose.t_s[0] > 2 * T)
    out = {}
    for dof in DOFS:
        if dof not in pose.values:
            continue
        y = np.asarray(pose.values[dof], float)
        before = None
        if use_avg:
            ya = cycle_average(pose.t_s, y, T)
            ok = np.isfinite(ya)
            t_ok = pose.t_s[ok]
            t_b = max(t_p - 0.5 * T, float(t_ok[0]))
            before = float(np.interp(t_b, t_ok, ya[ok]))
            y = ya
        m = response_metrics(pose.t_s, y, t_p, T, restore_fraction=fraction, unit=DOF_UNITS[dof],
                             value_before=before, resolution=DOF_RESOLUTION[dof])
        m["t_perturbation_s"] = t_p
        m["cycle_averaged"] = use_avg
        out[dof] = m
    return out


# ----------------------------------------------------------------------------- bag facts
def custom_data(bag: br.Bag) -> dict:
    """rosbag2 ``custom_data`` of the bag (metadata.yaml, else the MCAP ``rosbag2`` metadata record)."""
    meta = bag.metadata or {}
    if isinstance(meta.get("custom_data"), Mapping):
        return {str(k): str(v) for k, v in meta["custom_data"].items()}
    import yaml

    for scan in getattr(bag, "_scans", []):
        for rec in getattr(scan, "metadata", []):
            if rec.name == "rosbag2" and "serialized_metadata" in rec.metadata:
                try:
                    doc = yaml.safe_load(rec.metadata["serialized_metadata"]) or {}
                except yaml.YAMLError:
                    continue
                cd = doc.get("custom_data") if isinstance(doc, Mapping) else None
                if isinstance(cd, Mapping):
                    return {str(k): str(v) for k, v in cd.items()}
    return {}


def stroke_period(bag: br.Bag, command_topic: str = TOPICS["wing_command"],
                  power_topic: str = TOPICS["stroke_power"]) -> dict:
    """Stroke period of a run: ``{"period_s": T or None, "source": str, "notes": [...]}``.

    Declared ``custom_data`` first, else measured from the stamps of the per-stroke topics (wing
    command, else stroke power; both stamped ``n T``), see the module docstring.
    """
    notes = []
    declared = None
    cd = custom_data(bag)
    for key in _STROKE_PERIOD_KEYS:
        if key in cd:
            try:
                v = float(cd[key])
            except ValueError:
                notes.append(f"custom_data {key}={cd[key]!r} is not a number")
                continue
            if v > 0 and math.isfinite(v):
                declared = (v, f"custom_data {key}")
                break
    measured = None
    for topic in (command_topic, power_topic):
        if topic not in bag.topics or bag.topics[topic].message_count < 2:
            continue
        kind = bag.type_of(topic)
        if kind == "sensor_msgs/msg/JointState":
            stamps = br.joint_state(bag, topic).stamp_ns
        elif kind == "geometry_msgs/msg/Vector3Stamped":
            stamps = br.vector3_stamped(bag, topic).stamp_ns
        else:
            continue
        t = np.unique(stamps) * 1e-9
        if t.size >= 2:
            T0 = float(np.median(np.diff(t)))
            if T0 > 0:
                n = np.round((t - t[0]) / T0)
                T = float(np.polyfit(n, t, 1)[0]) if np.unique(n).size >= 2 else T0
                measured = (T, f"{topic} stamps ({t.size} strokes)")
                break
    if declared and measured and abs(declared[0] - measured[0]) > 0.01 * declared[0]:
        notes.append(f"declared stroke period {declared[0]:.6g} s differs from the command stamps' "
                     f"{measured[0]:.6g} s")
    chosen = declared or measured
    if chosen is None:
        return {"period_s": None, "source": None,
                "notes": notes + [f"stroke period unknown (no custom_data stroke_period_s, fewer than two "
                                  f"{command_topic} or {power_topic} messages); stroke-unit values omitted"]}
    return {"period_s": chosen[0], "source": chosen[1], "notes": notes}


def _nonzero_times(bag: br.Bag, topic: str) -> tuple[np.ndarray, str]:
    """Stamps [s] of the messages of an applied-perturbation topic whose content is non-zero."""
    t = bag.type_of(topic)
    if t == "geometry_msgs/msg/TwistStamped":
        s = br.twist_stamped(bag, topic)
        mag = np.abs(np.hstack([s.linear_m_s, s.angular_rad_s])).max(axis=1)
    elif t == "geometry_msgs/msg/Vector3Stamped":
        s = br.vector3_stamped(bag, topic)
        mag = np.abs(s.vector).max(axis=1)
    elif t == "geometry_msgs/msg/WrenchStamped":
        s = br.wrench_stamped(bag, topic)
        mag = np.abs(np.hstack([s.force_N, s.torque_N_m])).max(axis=1)
    else:
        times = np.array([br._stamp_ns(m.message.header.stamp) * 1e-9 if hasattr(m.message, "header")
                          else m.log_time_ns * 1e-9 for m in bag.messages(topic)])
        return times, "first message"
    return np.asarray(s.t_s)[np.isfinite(mag) & (mag > 0)], "first non-zero message"


def perturbation_events(bag: br.Bag, period_s: float | None = None, gap_strokes: float = 1.0) -> list[dict]:
    """Every perturbation of a run, from what the physics applied (``/flap/applied/*``): each non-zero kick, and
    each run of changes of the applied wind or wrench (a 1-cos gust sampled 20 times a stroke, a step, the end
    of a step) whose changes are less than ``gap_strokes`` strokes apart (1 ms without T). Changes of any kind
    that close together are one event.

    Returns ``[{"index", "t_s", "t_end_s", "stroke", "topics"}]`` in time order (``t_end_s``: the event's
    last change; ``stroke``: ``t_s / T`` or None)."""
    changes: list[tuple[float, str]] = []
    for topic in sorted(t for t in bag.topics if t.startswith(APPLIED_PREFIX) and bag.topics[t].message_count):
        kind = bag.type_of(topic)
        if kind == "geometry_msgs/msg/TwistStamped":
            times, _ = _nonzero_times(bag, topic)
            changes += [(float(t), topic) for t in times]
            continue
        if kind == "geometry_msgs/msg/Vector3Stamped":
            s = br.vector3_stamped(bag, topic)
            v = np.asarray(s.vector, float)
        elif kind == "geometry_msgs/msg/WrenchStamped":
            s = br.wrench_stamped(bag, topic)
            v = np.hstack([s.force_N, s.torque_N_m])
        else:
            continue
        t = np.asarray(s.t_s, float)
        prev = np.vstack([np.zeros((1, v.shape[1])), v[:-1]])
        moved = np.any(v != prev, axis=1) & np.all(np.isfinite(v), axis=1)
        changes += [(float(x), topic) for x in t[moved]]
    changes.sort()
    gap = gap_strokes * period_s if period_s else 1e-3
    events: list[dict] = []
    for t, topic in changes:
        if events and t - events[-1]["t_end_s"] < gap:
            events[-1]["t_end_s"] = t
            events[-1]["topics"].add(topic)
        else:
            events.append({"t_s": t, "t_end_s": t, "topics": {topic}})
    return [{"index": i, "t_s": e["t_s"], "t_end_s": e["t_end_s"], "stroke": e["t_s"] / period_s if period_s else None,
             "topics": sorted(e["topics"])} for i, e in enumerate(events)]


def _until(pose: PoseSeries, t_end_s: float | None) -> PoseSeries:
    """The samples before ``t_end_s`` (all with None)."""
    if t_end_s is None:
        return pose
    keep = pose.t_s < t_end_s - 1e-12
    return PoseSeries(pose.t_s[keep], {k: np.asarray(v)[keep] for k, v in pose.values.items()})


def perturbation_time(bag: br.Bag, *, scenario=None, stroke_period_s: float | None = None,
                      t_first_s: float | None = None) -> dict:
    """When the perturbation came: ``{"t_s", "source", "topic"?, "topics"?}`` (module docstring).

    Parameters
    ----------
    scenario : str or path, optional
        Scenario name/file to use when no applied-perturbation message is in the bag (the bag's
        ``custom_data`` ``scenario`` is tried otherwise).
    stroke_period_s : float, optional
        T, to convert a scenario's ``at_stroke`` (default: :func:`stroke_period`).
    t_first_s : float, optional
        The fallback (first state sample); default the first message's log time.
    """
    applied = sorted(t for t in bag.topics if t.startswith(APPLIED_PREFIX) and bag.topics[t].message_count)
    best = None
    for topic in applied:
        times, how = _nonzero_times(bag, topic)
        if times.size and (best is None or times.min() < best[0]):
            best = (float(times.min()), topic, how)
    if best is not None:
        return {"t_s": best[0], "source": f"{best[1]} ({best[2]})", "topic": best[1], "topics": applied}
    names = [scenario] if scenario else []
    cd = custom_data(bag)
    names += [cd[k] for k in _SCENARIO_KEYS if cd.get(k)]
    diag = TOPICS["diagnostics"]
    if not names and diag in bag.topics and bag.type_of(diag) == "diagnostic_msgs/msg/DiagnosticArray":
        names += [r["values"]["scenario"] for r in br.diagnostics(bag, diag)
                  if _kind_of(r["name"]) == "run" and r["values"].get("scenario")][:1]
    problems = []
    for name in names:
        try:
            from flap_ros.core.scenario import load_scenario

            sc = load_scenario(name)
        except Exception as exc:  # noqa: BLE001 - a scenario we cannot load is reported and skipped
            problems.append(f"scenario {name!r} not loadable ({exc.__class__.__name__}: {exc})")
            continue
        T = stroke_period_s if stroke_period_s is not None else stroke_period(bag)["period_s"]
        starts = []
        for ev in sc.events:
            if hasattr(ev, "start_s"):
                if getattr(ev, "at_stroke", None) is not None and T is None:
                    continue
                starts.append(ev.start_s(T or 1.0))
            else:
                starts.append(0.0)
        if starts:
            return {"t_s": float(min(starts)), "source": f"scenario {sc.name} (first event)", "topics": applied}
        problems.append(f"scenario {sc.name} has no usable event")
    t0 = t_first_s if t_first_s is not None else (bag.start_time_ns or 0) * 1e-9
    src = "first sample (no applied perturbation in the bag" + ("; " + "; ".join(problems) if problems else "") + ")"
    return {"t_s": float(t0), "source": src, "topics": applied}


def stroke_power(bag: br.Bag, topic: str = TOPICS["stroke_power"]) -> dict:
    """Per-stroke mean powers: ``{"t_s": (M,), "power_w": (M,), "parts": {name: (M,)}}``.

    ``power_w`` is the stroke-mean aerodynamic power of both wings [W]. The flap_ros layout
    (msg_docs/stroke_power.md, geometry_msgs/Vector3Stamped stamped with the stroke start ``n T``):
    ``vector.x`` left wing, ``vector.y`` right wing (aerodynamic power, W), ``vector.z`` both wings'
    stroke-mean positive actuator power (W); so ``power_w = x + y`` and the parts are ``left_w``,
    ``right_w``, ``actuator_positive_w``. Also accepted, for bags of other tools:
    sensor_msgs/JointState (``effort`` per named part; total = a ``total`` entry or the sum) and
    diagnostic_msgs/DiagnosticArray (a ``power_w`` / ``mean_power_w`` value).
    """
    t = bag.type_of(topic)
    parts: dict[str, np.ndarray] = {}
    if t == "geometry_msgs/msg/Vector3Stamped":
        s = br.vector3_stamped(bag, topic)
        ts, p = s.t_s, s.vector[:, 0] + s.vector[:, 1]
        parts = {"left_w": s.vector[:, 0], "right_w": s.vector[:, 1], "actuator_positive_w": s.vector[:, 2]}
    elif t == "sensor_msgs/msg/JointState":
        s = br.joint_state(bag, topic)
        ts = s.t_s
        if "total" in s.names:
            p = s.effort[:, s.column("total")]
        else:
            p = np.nansum(s.effort, axis=1)
        parts = {f"{n}_w": s.effort[:, i] for i, n in enumerate(s.names) if n != "total"}
    elif t == "diagnostic_msgs/msg/DiagnosticArray":
        rows = [r for r in br.diagnostics(bag, topic)
                if any(k in r["values"] for k in ("power_w", "mean_power_w"))]
        ts = np.array([r["t_s"] for r in rows])
        p = np.array([float(r["values"].get("power_w", r["values"].get("mean_power_w"))) for r in rows])
    else:
        raise TypeError(f"{topic} carries {t}; no per-stroke power layout known for it "
                        "(msg_docs/stroke_power.md: geometry_msgs/Vector3Stamped)")
    return {"t_s": np.asarray(ts, float), "power_w": np.asarray(p, float), "parts": parts}


def stroke_table(bag: br.Bag, period_s: float | None, command_topic: str | None = TOPICS["wing_command"],
                 power_topic: str | None = TOPICS["stroke_power"]) -> dict:
    """Per-stroke records and totals (module docstring). A topic given as None is not read.

    Returns
    -------
    dict
        ``per_stroke``: list of ``{index, t_start_s, duration_s, command_rad{name}, command_unlimited_rad{name},
        saturated[names], saturated_time_s, power_w}`` (keys present as the topics allow);
        ``command_names``; ``saturation`` totals or None; ``power`` totals or None; ``missing``.
    """
    present = {k: (k is not None and k in bag.topics and bag.topics[k].message_count > 0)
               for k in (command_topic, power_topic)}
    rows: dict[int, dict] = {}

    def index_of(t_s: float, k: int) -> int:
        return int(round(t_s / period_s)) if period_s else k

    names: tuple = ()
    sat_summary = None
    if present[command_topic]:
        js = br.joint_state(bag, command_topic)
        names = js.names
        t = np.asarray(js.t_s, float)
        dur = np.diff(t)
        last = period_s if period_s else (float(np.median(dur)) if dur.size else 0.0)
        dur = np.concatenate([dur, [last]])
        flags = np.nan_to_num(js.effort, nan=0.0) > 0.5
        unlimited = _unlimited_commands(bag, command_topic, js)
        for k in range(t.size):
            n = index_of(float(t[k]), k)
            sat = [names[j] for j in range(len(names)) if flags[k, j]]
            rows[n] = {"index": n, "t_start_s": float(t[k]), "duration_s": float(dur[k]),
                       "command_rad": {nm: _f(js.position[k, j]) for j, nm in enumerate(names)},
                       "command_unlimited_rad": {nm: _f(unlimited[k, j]) for j, nm in enumerate(names)},
                       "saturated": sat, "saturated_time_s": float(dur[k]) if sat else 0.0}
        total = float(dur.sum())
        any_sat = flags.any(axis=1)
        sat_time = float(dur[any_sat].sum())
        sat_summary = {
            "fraction": sat_time / total if total > 0 else 0.0,
            "saturated_strokes": int(any_sat.sum()),
            "saturated_time_s": sat_time,
            "commanded_time_s": total,
            "per_command_fraction": {nm: (float(dur[flags[:, j]].sum()) / total if total > 0 else 0.0)
                                     for j, nm in enumerate(names)},
            "longest_saturated_run_strokes": _longest_run(any_sat),
        }
    power_summary = None
    if present[power_topic]:
        pw = stroke_power(bag, power_topic)
        for k, (ts, p) in enumerate(zip(pw["t_s"], pw["power_w"])):
            n = index_of(float(ts), k)
            r = rows.setdefault(n, {"index": n, "t_start_s": float(ts)})
            r["power_w"] = _f(p)
            for name, arr in pw["parts"].items():
                r[f"power_{name}"] = _f(arr[k])
        p = pw["power_w"][np.isfinite(pw["power_w"])]
        power_summary = {"mean_w": float(p.mean()) if p.size else None,
                         "max_w": float(p.max()) if p.size else None,
                         "min_w": float(p.min()) if p.size else None, "strokes": int(p.size)}
        for name, arr in pw["parts"].items():
            a = np.asarray(arr, float)
            a = a[np.isfinite(a)]
            power_summary[f"mean_{name}"] = float(a.mean()) if a.size else None
    per = [rows[k] for k in sorted(rows)]
    return {"per_stroke": per, "command_names": list(names), "saturation": sat_summary,
            "power": power_summary, "missing": [k for k, v in present.items() if not v and k is not None]}


def _unlimited_commands(bag: br.Bag, command_topic: str, js) -> np.ndarray:
    """The control law's commands before the limits, one row per command of ``js``: from
    ``<command_topic>/unlimited`` (matched by stamp), else the command's ``velocity`` field, where bags of
    flap_ros before that topic carried them (NaN where neither has one)."""
    topic = command_topic.rstrip("/") + "/unlimited"
    out = np.full(np.shape(js.position), np.nan)
    if topic in bag.topics and bag.topics[topic].message_count:
        un = br.joint_state(bag, topic)
        col = {nm: j for j, nm in enumerate(un.names)}
        row = {round(float(t) * 1e9): k for k, t in enumerate(un.t_s)}
        for k, t in enumerate(js.t_s):
            i = row.get(round(float(t) * 1e9))
            if i is not None:
                out[k] = [un.position[i, col[nm]] if nm in col else np.nan for nm in js.names]
        return out
    if js.velocity is not None and np.shape(js.velocity) == np.shape(out):
        return np.asarray(js.velocity, float)
    return out


def _longest_run(flags: np.ndarray) -> int:
    best = cur = 0
    for f in flags.tolist():
        cur = cur + 1 if f else 0
        best = max(best, cur)
    return best


def _f(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


_TIMEOUT_WORDS = ("timeout", "timed out", "time out")
_REJECT_WORDS = ("reject",)


def _kind_of(name: str) -> str | None:
    """``<what>`` of a flap_ros diagnostic name ``flap_ros/<node>/<what>`` (None for other names)."""
    parts = name.split("/")
    return parts[-1] if len(parts) == 3 and parts[0] == "flap_ros" else None


def diagnostic_events(bag: br.Bag, topic: str = TOPICS["diagnostics"], period_s: float | None = None) -> dict:
    """Lockstep timeouts, rejected perturbations and other events of a DiagnosticArray topic.

    flap_ros names (msg_docs/diagnostics.md: ``flap_ros/<node>/<what>``): a timeout is a ``lockstep``
    entry with a ``missing`` value (a command or injector horizon that did not arrive in time); a
    ``lockstep`` entry with ``late_stroke`` is a late command; a rejection is a ``perturbation``
    entry with a ``reason`` (a ``perturbation`` entry with ``applied_at_s`` only says a perturbation
    was applied later than stamped); ``divergence`` entries stop a run. Entries with other names
    (bags of other tools) are classified by their text: a timeout when name, message or ``event``
    value mention one, a rejection when they mention a rejection.

    Each record: ``t_s, stroke, name, level, message, values`` (``stroke`` from the ``stroke`` value,
    else ``floor(t_s / T)``, else None).

    Returns
    -------
    dict
        ``{"timeouts", "rejected", "late_commands", "late_perturbations", "divergence": [records],
        "accepted": [the injector's acceptances of injected requests], "run": [records of the run start/finish], "sensor": [the haltere's declarations of its delays],
        "config_warnings": [design mismatches the controller noted], "other_warnings": int}``
    """
    out = {k: [] for k in ("timeouts", "rejected", "late_commands", "late_perturbations", "divergence", "run",
                           "sensor", "config_warnings", "accepted")}
    other = 0
    for r in br.diagnostics(bag, topic):
        v = r["values"]
        stroke = None
        try:
            stroke = int(v["stroke"])
        except (KeyError, ValueError):
            if period_s:
                stroke = int(math.floor(r["t_s"] / period_s + 1e-6))
        rec = {"t_s": r["t_s"], "stroke": stroke, "name": r["name"], "level": r["level"],
               "message": r["message"], "values": v}
        kind = _kind_of(r["name"])
        if kind is not None:
            if kind == "lockstep" and "missing" in v:
                out["timeouts"].append(rec)
            elif kind == "lockstep" and "late_stroke" in v:
                out["late_commands"].append(rec)
            elif kind == "perturbation" and "reason" in v:
                out["rejected"].append(rec)
            elif kind == "perturbation" and "applied_at_s" in v:
                out["late_perturbations"].append(rec)
            elif kind == "perturbation" and "applies_from_s" in v:
                out["accepted"].append(rec)
            elif kind == "divergence":
                out["divergence"].append(rec)
            elif kind == "run":
                out["run"].append(rec)
            elif kind == "sensor":
                out["sensor"].append(rec)
            elif kind == "config" and r["level"] >= 1:
                out["config_warnings"].append(rec)
            elif r["level"] >= 1:
                other += 1
            continue
        text = " ".join([r["name"], r["message"], str(v.get("event", ""))]).lower()
        if any(w in text for w in _TIMEOUT_WORDS):
            out["timeouts"].append(rec)
        elif any(w in text for w in _REJECT_WORDS):
            out["rejected"].append(rec)
        elif r["level"] >= 1:
            other += 1
    out["other_warnings"] = other
    return out


def unapplied_perturbations(accepted, runs, period_s: float | None) -> list[dict]:
    """Injected requests the injector accepted that the run never reached (stamped at or after its end, e.g. a
    kick at 5e5 s in a 400-stroke run): ``[{topic, applies_from_s, run_end_s, message}]``. The end is the final
    ``run`` diagnostic's ``strokes`` times T; nothing is said without one."""
    final = next((r for r in reversed(list(runs)) if r["message"] != "started" and "strokes" in r["values"]), None)
    if final is None or not period_s:
        return []
    end_s = int(final["values"]["strokes"]) * period_s
    out = []
    for r in accepted:
        t = _f(r["values"].get("applies_from_s"))
        if t is not None and t >= end_s - 1e-12:
            topic = r["values"].get("topic", "?")
            out.append({"topic": topic, "applies_from_s": t, "run_end_s": end_s,
                        "message": f"accepted perturbation on {topic} at {t:.6g} s was never applied: the run ended at "
                                   f"{end_s:.6g} s"})
    return out


# ----------------------------------------------------------------------------- the whole analysis
@dataclass
class Analysis:
    """Result of :func:`analyze_bag`: the JSON-ready ``report`` and the ``series`` arrays for figures/CSV.

    ``series`` keys (present as the topics allow): ``t_s`` + ``values`` (the DoF, :class:`PoseSeries`),
    ``wing_joints`` (JointStateSeries), ``per_stroke`` (list of dicts), ``command_names``,
    ``t_perturbation_s``, ``stroke_period_s``.
    """

    report: dict
    series: dict = field(default_factory=dict)


def analyze_bag(source, *, t_perturbation_s: float | None = None, stroke_period_s: float | None = None,
                scenario=None, cycle_average: bool = True, restore_fraction: float = RESTORING_FRACTION,
                topics: Mapping[str, str] | None = None, baseline=None, event: int | None = None) -> Analysis:
    """Everything ``flap-ros analyze`` reports about one bag.

    Parameters
    ----------
    source : path or Bag
        Bag directory or ``.mcap`` file (a damaged one is read up to its last intact record).
    t_perturbation_s, stroke_period_s, scenario, cycle_average, restore_fraction
        As in :func:`dof_metrics` (overrides of what the bag says).
    topics : mapping, optional
        Overrides of :data:`TOPICS` (``{"state": "/ns/flap/state", ...}``).
    baseline : path or Bag, optional
        Reference flight (e.g. the unperturbed hover run): ``dofs`` are then of the deviation from it
        (:func:`subtract_baseline`) and ``report["baseline"]`` names it.
    event : int, optional
        With several perturbation events in the bag (:func:`perturbation_events`), each is measured in its
        own window (from it to the next one): ``report["events"]`` lists them all with their ``dofs``, and
        ``dofs`` is that of event 0, or of ``event`` (then ``events`` holds only it). ValueError for an
        event the bag does not have.

    Returns
    -------
    Analysis
        ``report`` keys: ``bag``, ``messages``, ``topics`` {name: {type, count}}, ``missing_topics``,
        ``omitted`` {key: reason}, ``notes``, ``stroke_period_s``, ``stroke_period_source``,
        ``perturbation`` {t_s, source}, ``dofs`` (see :func:`dof_metrics`), ``power`` {mean_w,
        max_w, min_w, per_stroke [W]}, ``saturation_fraction``, ``saturation`` {...}, ``timeouts``
        and ``rejected`` (lists of records), ``strokes`` {count, period_s, per_stroke [...]}, and
        ``recovery`` (only for a damaged bag: :meth:`~flap_ros.bags.reader.Recovery.as_dict`).
        Keys whose topics are missing are absent.

    Raises
    ------
    flap_ros.bags.reader.BagReadError
        When nothing in the bag is readable.
    """
    if isinstance(source, (str, os.PathLike)):
        with br.open_bag(source) as bag:
            return analyze_bag(bag, t_perturbation_s=t_perturbation_s, stroke_period_s=stroke_period_s,
                               scenario=scenario, cycle_average=cycle_average,
                               restore_fraction=restore_fraction, topics=topics, baseline=baseline, event=event)
    bag: br.Bag = source
    if bag.message_count == 0:
        raise br.BagReadError(f"{bag.path}: no readable message"
                              + (f" ({bag.recovery.warning})" if bag.recovery.warning else ""))
    tp = dict(TOPICS, **(topics or {}))
    needed = [tp[k] for k in ("state", "wing_command", "stroke_power", "diagnostics", "wing_joints")]
    missing = bag.missing(needed)
    notes: list[str] = []
    omitted: dict[str, str] = {}
    wrong = {}
    for key, types in _EXPECTED_TYPES.items():
        t = tp[key]
        if t not in missing and bag.type_of(t) not in types:
            wrong[t] = f"{t} carries {bag.type_of(t)}, expected {' or '.join(types)}; ignored"
    notes += list(wrong.values())
    unusable = set(missing) | set(wrong)

    def why(topic: str) -> str:
        return f"needs {topic}, " + ("of another type in the bag" if topic in wrong else "not in the bag")

    report: dict[str, Any] = {
        "bag": str(bag.path), "messages": bag.message_count,
        "topics": {n: {"type": i.type, "count": i.message_count} for n, i in sorted(bag.topics.items())},
        "missing_topics": missing,
    }
    series: dict[str, Any] = {}
    # stroke period
    sp = stroke_period(bag, tp["wing_command"], tp["stroke_power"])
    notes += sp["notes"] if stroke_period_s is None else []
    T = float(stroke_period_s) if stroke_period_s is not None else sp["period_s"]
    report["stroke_period_s"] = T
    report["stroke_period_source"] = "given" if stroke_period_s is not None else sp["source"]
    series["stroke_period_s"] = T
    # state and perturbation
    pose = None
    if tp["state"] not in unusable:
        odom = br.odometry(bag, tp["state"])
        notes += list(odom.notes)
        pose = pose_series(odom)
        series["t_s"], series["values"] = pose.t_s, dict(pose.values)
        if pose.t_s.size:
            k = int(np.argmax(np.abs(pose.values["pitch"])))
            if abs(pose.values["pitch"][k]) > math.radians(80.0):
                notes.append(f"pitch reaches {math.degrees(pose.values['pitch'][k]):+.1f} deg at t = "
                             f"{pose.t_s[k]:.4f} s: near the ZYX Euler singularity (pitch +-90 deg) roll and yaw "
                             "are ill-conditioned, and they jump by 180 deg where the attitude passes it")
    t_first = float(pose.t_s[0]) if pose is not None and pose.t_s.size else None
    events = perturbation_events(bag, T) if t_perturbation_s is None else []
    if event is not None and not 0 <= int(event) < len(events):
        raise ValueError(f"--event {event}: the bag has {len(events)} perturbation event(s)"
                         + (f" (0..{len(events) - 1})" if events else ""))
    window_end = None
    if t_perturbation_s is not None:
        pert = {"t_s": float(t_perturbation_s), "source": "given"}
    elif event is not None or len(events) > 1:
        # several perturbations: each is measured in its own window, up to the next one
        k = int(event or 0)
        pert = {"t_s": events[k]["t_s"], "source": f"event {k} of {len(events)} ({', '.join(events[k]['topics'])})"}
        window_end = events[k + 1]["t_s"] if k + 1 < len(events) else None
    else:
        pert = perturbation_time(bag, scenario=scenario, stroke_period_s=T, t_first_s=t_first)
    report["perturbation"] = {k: pert[k] for k in ("t_s", "source") if k in pert}
    if T:
        report["perturbation"]["stroke"] = pert["t_s"] / T
    series["t_perturbation_s"] = pert["t_s"]
    if pose is not None:
        measured = pose
        if baseline is not None:
            measured = subtract_baseline(pose, _baseline_pose(baseline, tp["state"]))
            report["baseline"] = {"bag": str(getattr(baseline, "path", baseline)),
                                  "overlap_s": [float(measured.t_s[0]), float(measured.t_s[-1])]}
            # the figure draws what the table measures: the deviation from the baseline flight
            series["t_s"], series["values"] = measured.t_s, dict(measured.values)
            series["baseline"] = report["baseline"]["bag"]
        report["dofs"] = _dof_metrics_pose(_until(measured, window_end), pert["t_s"], T, cycle_average,
                                           restore_fraction)
        if len(events) > 1:
            report["events"] = []
            for k, e in enumerate(events):
                if event is not None and k != int(event):
                    continue
                end = events[k + 1]["t_s"] if k + 1 < len(events) else None
                report["events"].append(dict(e, t_window_end_s=end, dofs=_dof_metrics_pose(
                    _until(measured, end), e["t_s"], T, cycle_average, restore_fraction)))
    if events:
        series["event_times_s"] = [e["t_s"] for e in events]
    else:
        omitted["dofs"] = why(tp["state"]) + " (nav_msgs/Odometry)"
    # per stroke
    st = stroke_table(bag, T, None if tp["wing_command"] in unusable else tp["wing_command"],
                      None if tp["stroke_power"] in unusable else tp["stroke_power"])
    series["per_stroke"], series["command_names"] = st["per_stroke"], st["command_names"]
    if st["power"] is not None:
        report["power"] = dict(st["power"], per_stroke=[r.get("power_w") for r in st["per_stroke"]
                                                        if "power_w" in r])
        before = [r["power_w"] for r in st["per_stroke"]
                  if r.get("power_w") is not None and r["t_start_s"] < pert["t_s"]]
        report["power"]["mean_w_before_perturbation"] = float(np.mean(before)) if before else None
    else:
        omitted["power"] = why(tp["stroke_power"])
    # each wing's loads (flap_ros.bags.wing_loads): absent from bags recorded before the per-wing topics
    from flap_ros.bags.wing_loads import WING_TOPICS, wing_loads
    if all(t in bag.topics for t in WING_TOPICS.values()) and tp["state"] not in unusable:
        report["wing_loads"] = wing_loads(bag, T)
    else:
        omitted["wing_loads"] = f"needs {' and '.join(WING_TOPICS.values())}, not in the bag"
    if st["saturation"] is not None:
        report["saturation_fraction"] = st["saturation"]["fraction"]
        report["saturation"] = st["saturation"]
    else:
        omitted["saturation_fraction"] = why(tp["wing_command"])
    if st["per_stroke"]:
        report["strokes"] = {"count": len(st["per_stroke"]), "period_s": T,
                             "command_names": st["command_names"], "per_stroke": st["per_stroke"]}
    else:
        omitted["strokes"] = f"{why(tp['wing_command'])}, or {tp['stroke_power']}: neither is usable"
    # diagnostics
    if tp["diagnostics"] not in unusable:
        ev = diagnostic_events(bag, tp["diagnostics"], T)
        report["timeouts"], report["rejected"] = ev["timeouts"], ev["rejected"]
        for key in ("late_commands", "late_perturbations", "divergence", "config_warnings"):
            report[key] = ev[key]
        if ev["sensor"]:
            v = ev["sensor"][0]["values"]
            report["sensor_delays"] = {k: float(v[k]) for k in ("rate_delay_s", "position_delay_s", "rate_delay_strokes",
                                                                  "position_delay_strokes") if k in v}
        report["other_warnings"] = ev["other_warnings"]
    else:
        omitted["timeouts"] = omitted["rejected"] = why(tp["diagnostics"])
        ev = {"run": []}
    report["unapplied"] = unapplied_perturbations(ev.get("accepted", []), ev["run"], T)
    notes += [u["message"] for u in report["unapplied"]]
    # is the record complete?
    report["recording"] = recording_check(bag, T, tp, runs=ev["run"], custom=custom_data(bag))
    notes += describe_gaps(report["recording"])
    # wing kinematics for the figure
    if tp["wing_joints"] not in unusable:
        series["wing_joints"] = br.joint_state(bag, tp["wing_joints"])
    report["omitted"] = omitted
    report["notes"] = notes
    if wrong:
        report["wrong_type_topics"] = sorted(wrong)
    if not bag.recovery.complete:
        report["recovery"] = bag.recovery.as_dict()
    return Analysis(report, series)
