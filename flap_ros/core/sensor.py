r"""Haltere-like rate sensor and delayed vision-like position: the sensing core of the loop.

Thesis background (chapter 5): the direct PD loop feeds back body rates and attitudes delayed by one
stroke, ``xi(t - T)`` (eq. 5.13, 5.27); the proportional (attitude) term is "directly obtained by
integrating equation (5.16) over time" (section 5.3.1), i.e. the attitude is the time integral of the
sensed body rate, and "the proportional feedback is normally integrated from derivative feedback"
(section 5.3.3). Positions come from vision (section 5.3.3), delayed. docs/model.md "Sensing and control".

What :class:`HaltereSensor` does at every physics sample ``t_k`` (per stroke or finer)
-----------------------------------------------------------------------------------
1. Stores the true body angular velocity ``w_WB_B(t_k)`` (rad/s, body frame B: x head, y left,
   z dorsal) and, if given, the true position ``p_WB_W`` (m) and velocity ``v_WB_W`` (m/s, world frame
   W: x forward, y left, z up) in history buffers keyed to sim time (:class:`DelayLine`).
2. Sensed rate: ``w_s(t_k) = w(t_k - d_rate) + b(t_k) + n_k`` with the delay ``d_rate`` (default one
   stroke), a bias ``b`` (constant ``b_0`` plus a seeded random walk, ``b(t_k) = b(t_{k-1}) +
   sigma_rw sqrt(t_k - t_{k-1}) N(0, 1)``) and seeded white noise ``n_k ~ N(0, sigma^2)`` per sample and
   axis (``sigma`` is a per-sample standard deviation: halving the sample period does not change it).
3. Attitude for the proportional term: the integral of the *sensed* (delayed, noisy, biased) rate,
   three ways (the first two trapezoidal between successive samples, exact for piecewise-linear
   rates):

   - ``theta_B`` (``attitude_integration = 'per_axis'``): the per-axis integral
     ``theta_B(t) = int w_s dt``. This is what the thesis writes: by eq. 5.16 at hover
     (chi = pi/4) the body-rate components are ``(rho' - psi'/sqrt2, chi', psi'/sqrt2)`` (thesis body
     axes), and the direct loop's generalised positions (eq. 5.29) are exactly their integrals.
   - ``q_WB`` (``'quaternion'``): the attitude quaternion integrated from the initial
     attitude ``q_WB0`` with ``q_k = q_{k-1} (x) exp(w_mid dt / 2)`` (body-frame rate, eq. 2.40; exact
     for a rate constant over the sample), and ``attitude_B = log(q_WB0^-1 (x) q_WB)`` its rotation
     vector. It agrees with ``theta_B`` to second order in the angle (the gains, designed on the
     linearised model, see the same coordinates) and stays a proper rotation for large perturbations:
     per-axis integrals do not commute (the thesis notes the limitation in 5.3.3), and after a
     rotation about two axes they keep an attitude error for good. Measured in the closed loop
     (shipped gains, ``run_closed_loop``, deviation from the unperturbed hover): after ``kick_vy``
     the per-axis estimate leaves x displaced by 100 % of its peak for good, the quaternion one lets it
     return to 0.7 %; after ``kick_vy_large`` and ``kick_wx_large`` yaw returns only with the
     quaternion estimate, and after ``kick_wz_large`` every DoF returns only with it.
   - ``q_WB`` (``'increment'``, the default): the same quaternion integral, but over each sample
     interval the rotation of the true rate is taken exactly, as the relative rotation
     ``q(t_{k-1} - d)^-1 q(t_k - d)`` of the delayed true attitudes (:meth:`HaltereSensor.update`
     gets ``q_WB``), and only the rate *error* (bias + noise, trapezoidal) is integrated from the
     samples: ``q_k = q_{k-1} (x) dq_true (x) exp(e_mid dt / 2)``. The insect integrates a continuous
     signal; the trapezoid over the 10 samples per stroke the physics publishes aliases the flapping
     harmonics of the body rate into a drift of the pitch estimate at the controlled hover (less with
     more samples per stroke; tests/core/test_sensor.py measures it), which moves x slowly; none with
     ``increment`` and no noise or bias. With noise and bias the estimate errs by exactly their
     integral, the error of section 5.3.3.

   ``theta_B`` and ``q_WB`` are always reported (``q_WB`` is the ``increment`` or the ``quaternion``
   integral, whichever is configured; with ``per_axis`` the quaternion one);
   :attr:`SensorReading.attitude_B_rad` is the one the configuration selects, and ``heading_W_rad`` (yaw of the estimate, for the indirect loop's heading
   frame) comes from the same estimate (for ``per_axis``: yaw of ``q_WB0 (x) exp(theta_B)``).
   Because the integrated rate is delayed, the attitude estimate is the attitude at ``t - d_rate``
   relative to the reference ``q_WB0`` at the first sample ``t_0`` (the thesis' ``xi(t - T)``): the
   integral runs over the delayed time axis from ``t_0`` on, so nothing is integrated while
   ``t - d_rate < t_0`` (the held first sample stands in for the rate there, but a rotation before the
   start is not invented: a kick at ``t_0`` is estimated without offset). When the delay is a multiple
   of the sample period the cut falls on a sample. Noise and bias integrate (random walk / drift), as
   in the insect.
4. Vision-like position and velocity: ``p(t_k - d_pos)``, ``v(t_k - d_pos)`` plus seeded white noise.
   Default delay: one stroke, the delay the direct loop's gains assume for ``z`` (eq. 5.27: the mode
   ``xi_1`` contains ``z``, and ``z`` comes from this channel). The indirect loop's 2-stroke latency of
   eq. 5.30-5.31 is the time the *attitude* needs to follow its reference, a property of the loop
   the indirect gains are designed for, not a sensing delay; adding the vision delay to it gives the
   latency to design the indirect gains for (:mod:`flap_ros.core.controller`, "Delays"). A position delay
   longer than the one the z loop was designed for can keep it from settling (``flap-ros linearize`` +
   ``flap-ros design modal`` show it on the linearised hover).

Delay handling (:class:`DelayLine`): the value at ``t - d`` is linearly interpolated between the two
bracketing stored samples; a query within ``SNAP_RTOL * period`` (7 ps for the bumblebee) of a stored sample time
returns that sample exactly, so a delay that is a multiple of the sample period reproduces the
input shifted exactly, free of rounding (``k dt - n dt`` is rarely a stored float). Before the first
sample the first sample is held (the history is taken as constant before the sensor starts).
Linear interpolation is exact for piecewise-linear inputs; for smooth inputs its error is
``<= dt^2 max|w''| / 8``.

Randomness: one :class:`numpy.random.SeedSequence` per sensor seed, spawned into independent streams
for rate noise, bias walk, position noise and velocity noise, so enabling one source does not change
the numbers of another. Two sensors with the same seed, configuration and sample times give
bit-identical readings.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from flap_ros.core import durations
from flap_ros.core.config import field_spec, load_config

__all__ = [
    "SensorConfig", "SensorReading", "DelayLine", "HaltereSensor", "load_sensor_config", "checked_sensor_inputs",
    "quat_mul", "float_values", "quat_exp", "quat_log", "quat_conj", "SNAP_RTOL", "JUMP_S", "ATTITUDE_INTEGRATIONS",
]

#: Relative tolerance (of the stroke period) under which a delayed query time snaps to a stored sample.
SNAP_RTOL = 1e-9

#: Samples at most this far apart are the two sides of a jump (the physics' pre/post-kick pair is one
#: stamp tick, 1 ns, apart; stamps are rounded to the nanosecond, so a delayed query lands up to 1 ns
#: off): :class:`DelayLine` reads such a jump right-continuously.
JUMP_S = 1.5e-9

#: the attitude estimates :class:`HaltereSensor` can feed back (module docstring)
ATTITUDE_INTEGRATIONS = ("increment", "quaternion", "per_axis")


# ------------------------------------------------------------------------------------------------
# quaternion helpers (scalar first, (w, x, y, z), as in flap_ros.core.frames)


def float_values(v):
    """A float64 array's numbers as Python floats (the same double arithmetic, without numpy's scalar calls); any
    other sequence as it is. For the (4,) quaternions of :func:`quat_mul` (a 2-D array would become nested lists)."""
    return v.tolist() if isinstance(v, np.ndarray) and v.dtype == np.float64 else v


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions (w, x, y, z), shape (4,)."""
    aw, ax, ay, az = float_values(a)
    bw, bx, by, bz = float_values(b)
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_conj(q) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion), shape (4,)."""
    q = np.asarray(q, float)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_exp(rotvec) -> np.ndarray:
    """Unit quaternion of a rotation vector ``rotvec`` (rad, axis * angle), shape (4,)."""
    v = np.asarray(rotvec, float)
    a = float(np.linalg.norm(v))
    if a < 1e-12:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]]) / math.sqrt(1.0 + 0.25 * a * a)
    s = math.sin(0.5 * a) / a
    return np.array([math.cos(0.5 * a), s * v[0], s * v[1], s * v[2]])


def quat_log(q) -> np.ndarray:
    """Rotation vector (rad) of a unit quaternion, angle in [0, pi], shape (3,)."""
    q = np.asarray(q, float)
    if q[0] < 0:
        q = -q
    v = q[1:]
    s = float(np.linalg.norm(v))
    if s < 1e-12:
        return 2.0 * v
    return (2.0 * math.atan2(s, q[0]) / s) * v


def _yaw(q) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


# ------------------------------------------------------------------------------------------------
# configuration


def _vec3(name: str, v, nonnegative: bool = False) -> None:
    a = np.asarray(v, float)
    if a.shape != (3,):
        raise ValueError(f"{name} must have 3 components (x, y, z), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {list(v)}")
    if nonnegative and np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {list(v)}")


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """Configuration of :class:`HaltereSensor` (strict YAML: :func:`load_sensor_config`).

    Delays are given in strokes (``*_strokes``, primary: the loop runs per stroke and the thesis states
    its delays in stroke cycles) or in seconds (``*_s``), at most one of each pair; neither gives the
    default. Noise sigmas are per-sample standard deviations, per axis.

    Attributes
    ----------
    rate_delay_strokes, rate_delay_s : float or None
        Delay of the sensed body rate (>= 0). Default: 1 stroke (eq. 5.27).
    rate_noise_sigma_rad_s : tuple (3,)
        White-noise standard deviation of the sensed rate, body axes, rad/s (default 0).
    rate_bias_rad_s : tuple (3,)
        Constant rate bias b_0, body axes, rad/s (default 0).
    rate_bias_walk_rad_s_per_sqrt_s : tuple (3,)
        Random-walk intensity of the bias, rad/s per sqrt(s) (default 0).
    attitude_integration : {'increment', 'quaternion', 'per_axis'}
        Which integral of the sensed rate feeds the proportional term (module docstring).
    position_delay_strokes, position_delay_s : float or None
        Delay of the vision-like position and velocity (>= 0). Default: 1 stroke (module docstring).
    position_noise_sigma_m : tuple (3,)
        White noise of the sensed position, world axes, m.
    velocity_noise_sigma_m_s : tuple (3,)
        White noise of the sensed velocity, world axes, m/s.
    """

    rate_delay_strokes: float | None = field_spec(None, nonnegative=True)
    rate_delay_s: float | None = field_spec(None, nonnegative=True)
    rate_noise_sigma_rad_s: tuple[float, float, float] = field_spec((0.0, 0.0, 0.0), nonnegative=True)
    rate_bias_rad_s: tuple[float, float, float] = field_spec((0.0, 0.0, 0.0))
    rate_bias_walk_rad_s_per_sqrt_s: tuple[float, float, float] = field_spec((0.0, 0.0, 0.0),
                                                                             nonnegative=True)
    attitude_integration: Literal["increment", "quaternion", "per_axis"] = "increment"
    position_delay_strokes: float | None = field_spec(None, nonnegative=True)
    position_delay_s: float | None = field_spec(None, nonnegative=True)
    position_noise_sigma_m: tuple[float, float, float] = field_spec((0.0, 0.0, 0.0), nonnegative=True)
    velocity_noise_sigma_m_s: tuple[float, float, float] = field_spec((0.0, 0.0, 0.0), nonnegative=True)

    #: defaults in strokes when neither key of a pair is given
    DEFAULT_RATE_DELAY_STROKES = 1.0
    DEFAULT_POSITION_DELAY_STROKES = 1.0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the field on a negative, non-finite or doubly given value."""
        durations.check_pair("rate_delay_strokes", self.rate_delay_strokes, "rate_delay_s", self.rate_delay_s)
        durations.check_pair("position_delay_strokes", self.position_delay_strokes, "position_delay_s",
                             self.position_delay_s)
        _vec3("rate_noise_sigma_rad_s", self.rate_noise_sigma_rad_s, nonnegative=True)
        _vec3("rate_bias_rad_s", self.rate_bias_rad_s)
        _vec3("rate_bias_walk_rad_s_per_sqrt_s", self.rate_bias_walk_rad_s_per_sqrt_s, nonnegative=True)
        _vec3("position_noise_sigma_m", self.position_noise_sigma_m, nonnegative=True)
        _vec3("velocity_noise_sigma_m_s", self.velocity_noise_sigma_m_s, nonnegative=True)
        if self.attitude_integration not in ATTITUDE_INTEGRATIONS:
            raise ValueError(f"attitude_integration must be one of {ATTITUDE_INTEGRATIONS}, "
                             f"got {self.attitude_integration!r}")

    def rate_delay(self, period_s: float) -> float:
        """Rate delay in seconds for stroke period ``period_s`` (s)."""
        return durations.seconds(self.rate_delay_strokes, self.rate_delay_s, period_s, self.DEFAULT_RATE_DELAY_STROKES)

    def position_delay(self, period_s: float) -> float:
        """Position/velocity delay in seconds for stroke period ``period_s`` (s)."""
        return durations.seconds(self.position_delay_strokes, self.position_delay_s, period_s,
                                 self.DEFAULT_POSITION_DELAY_STROKES)


def load_sensor_config(path: str | Path, section: str | None = None) -> SensorConfig:
    """Strictly load a :class:`SensorConfig` from YAML (optionally a top-level ``section``).

    Raises
    ------
    ConfigError
        Naming the file and the dotted key (unknown key, NaN, negative delay, both delay units, ...).
    """
    return load_config(SensorConfig, path, section)


# ------------------------------------------------------------------------------------------------
# delay line


class DelayLine:
    """History of vector samples keyed to sim time, read back at ``t - delay``.

    Parameters
    ----------
    delay_s : float
        Delay, s (>= 0, finite).
    dim : int
        Number of components of a sample.
    snap_s : float
        Absolute time tolerance under which a query snaps to a stored sample (s).
    jump_s : float
        Two consecutive samples at most this far apart are the two sides of an instantaneous jump
        (the physics' pre- and post-kick samples, one stamp tick apart; ``msg_docs/state.md``). A
        query at the jump (from ``jump_s`` before its first sample to its second) reads the value
        after it with ``side="right"`` (the signal is right-continuous: the state *at* the kick time
        is the kicked one, as the perturbed initial condition of the thesis' delayed feedback
        ``xi(t - T)``) and the value before it with ``side="left"`` (for integrals up to the jump).
        Without this a query would interpolate across the jump by the nanosecond rounding of the
        stamps (a reading one stroke after a kick carried 40 % of a rate kick). 0 disables it.

    Notes
    -----
    Sample times must increase strictly. Samples older than needed for the next query (the newest
    sample at or before ``t_latest - delay``) are dropped, so memory stays bounded by the number of
    samples within one delay.
    """

    def __init__(self, delay_s: float, dim: int, snap_s: float = 0.0, jump_s: float = 0.0):
        if not (isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and delay_s >= 0):
            raise ValueError(f"delay must be a finite number >= 0 s, got {delay_s!r}")
        if not (isinstance(jump_s, (int, float)) and math.isfinite(jump_s) and jump_s >= 0):
            raise ValueError(f"jump_s must be a finite number >= 0 s, got {jump_s!r}")
        self.delay_s = float(delay_s)
        self.dim = int(dim)
        self.snap_s = float(snap_s)
        self.jump_s = float(jump_s)
        self._t: deque[float] = deque()
        self._x: deque[np.ndarray] = deque()

    def __len__(self) -> int:
        return len(self._t)

    def push(self, t_s: float, x) -> None:
        """Store sample ``x`` (shape (dim,)) taken at sim time ``t_s`` (s)."""
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f"sample time must be finite, got {t_s!r}")
        if self._t and not t > self._t[-1]:
            raise ValueError(f"sample times must increase: {t!r} after {self._t[-1]!r}")
        x = np.array(x, dtype=float).reshape(-1)
        if x.shape != (self.dim,):
            raise ValueError(f"sample must have {self.dim} components, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"sample at t={t} is not finite: {x.tolist()}")
        self._t.append(t)
        self._x.append(x)
        # drop what no future query (t' >= t) can need: keep the newest sample <= t - delay (and the
        # first side of a jump that a query can still reach)
        horizon = t - self.delay_s - self.snap_s - 2.0 * self.jump_s
        while len(self._t) >= 2 and self._t[1] <= horizon:
            self._t.popleft()
            self._x.popleft()

    def at(self, t_query_s: float, side: str = "right") -> np.ndarray:
        """Linearly interpolated value at ``t_query_s`` (s); the first sample is held before it. At a
        jump (class docstring) the value after it (``side="right"``) or before it (``"left"``)."""
        if not self._t:
            raise ValueError("no sample stored yet")
        if side not in ("right", "left"):
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        tq = float(t_query_s)
        ts = self._t
        i = bisect.bisect_right(ts, tq)              # ts[i-1] <= tq < ts[i]
        if self.jump_s > 0:
            for a in (i - 1, i):                     # a jump containing tq, or starting just after it
                if 0 <= a < len(ts) - 1 and ts[a + 1] - ts[a] <= self.jump_s + self.snap_s \
                        and ts[a] - self.jump_s <= tq < ts[a + 1]:
                    return self._x[a + 1 if side == "right" else a].copy()
        if tq <= ts[0] + self.snap_s:
            return self._x[0].copy()
        if tq >= ts[-1] - self.snap_s:
            if tq > ts[-1] + self.snap_s:
                raise ValueError(f"query time {tq} is after the newest sample {ts[-1]} (no extrapolation)")
            return self._x[-1].copy()
        t0, t1 = ts[i - 1], ts[i]
        if tq - t0 <= self.snap_s:
            return self._x[i - 1].copy()
        if t1 - tq <= self.snap_s:
            return self._x[i].copy()
        a = (tq - t0) / (t1 - t0)
        return (1.0 - a) * self._x[i - 1] + a * self._x[i]

    def delayed(self, t_now_s: float, side: str = "right") -> np.ndarray:
        """Value at ``t_now_s - delay_s`` (``side`` as :meth:`at`)."""
        return self.at(float(t_now_s) - self.delay_s, side)


# ------------------------------------------------------------------------------------------------
# sensor


class SensorReading(NamedTuple):
    """One sensor output, taken at sim time ``t_s``.

    Attributes
    ----------
    t_s : float
        Sim time of the reading, s.
    w_WB_B_rad_s : ndarray (3,)
        Sensed body angular velocity (delayed, biased, noisy), body frame, rad/s.
    theta_B_rad : ndarray (3,)
        Per-axis integral of the sensed rate since the start, body axes, rad.
    q_WB : ndarray (4,)
        Quaternion integral of the sensed rate from ``q_WB0`` (w, x, y, z).
    attitude_B_rad : ndarray (3,)
        Attitude deviation from ``q_WB0`` used by the controller: ``theta_B_rad`` (per_axis) or
        ``log(q_WB0^-1 q_WB)`` (quaternion), body axes, rad.
    heading_W_rad : float
        Yaw (ZYX, about world z) of the selected attitude estimate, rad.
    p_WB_W_m : ndarray (3,) or None
        Delayed, noisy vision-like position of the body centre of mass, world frame, m.
    v_WB_W_m_s : ndarray (3,) or None
        Delayed, noisy velocity of the body centre of mass, world frame, m/s.
    bias_rad_s : ndarray (3,)
        The rate bias applied at this sample (for diagnostics and recording), rad/s.
    rate_delay_s, position_delay_s : float
        The delays in effect, s.
    """

    t_s: float
    w_WB_B_rad_s: np.ndarray
    theta_B_rad: np.ndarray
    q_WB: np.ndarray
    attitude_B_rad: np.ndarray
    heading_W_rad: float
    p_WB_W_m: np.ndarray | None
    v_WB_W_m_s: np.ndarray | None
    bias_rad_s: np.ndarray
    rate_delay_s: float
    position_delay_s: float


def checked_sensor_inputs(config: "SensorConfig", period_s, seed, q_WB0=None):
    """The constructor inputs of a haltere sensor (this module's and the compiled one), checked:
    ``(config, period_s, seed, q_WB0)`` with the initial attitude normalised; ValueError naming the input."""
    if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0):
        raise ValueError(f"period_s must be a finite number > 0, got {period_s!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    config.validate()
    q0 = np.array([1.0, 0.0, 0.0, 0.0]) if q_WB0 is None else np.array(q_WB0, float).reshape(-1)
    if q0.shape != (4,) or not np.all(np.isfinite(q0)) or not abs(np.linalg.norm(q0) - 1.0) < 1e-6:
        raise ValueError(f"q_WB0 must be a finite unit quaternion (w, x, y, z), got {q0.tolist()}")
    return config, float(period_s), int(seed), q0 / np.linalg.norm(q0)


class HaltereSensor:
    """Delayed, noisy body-rate sensor with integrated attitude and delayed vision (module docstring).

    Parameters
    ----------
    config : SensorConfig
    period_s : float
        Wingbeat period T (s): converts delays given in strokes.
    seed : int
        Seed of all random streams (noise, bias walk).
    q_WB0 : array_like (4,), optional
        Attitude the integration starts from (w, x, y, z); default identity. Normally the initial
        (hover) attitude: the insect "knows" its reference attitude, deviations are integrated.

    State
    -----
    Rate and position delay lines, the previous sensed rate and sample time, ``theta_B``, ``q_WB``,
    the current bias, the random generators.
    """

    def __init__(self, config: SensorConfig, period_s: float, seed: int = 0, q_WB0=None):
        self.config, self.period_s, self.seed, self.q_WB0 = checked_sensor_inputs(config, period_s, seed, q_WB0)
        snap = SNAP_RTOL * self.period_s
        self.rate_delay_s = config.rate_delay(self.period_s)
        self.position_delay_s = config.position_delay(self.period_s)
        self._rate = DelayLine(self.rate_delay_s, 3, snap, JUMP_S)
        self._pv = DelayLine(self.position_delay_s, 6, snap, JUMP_S)
        self._q = DelayLine(self.rate_delay_s, 4, snap)
        ss = np.random.SeedSequence(self.seed)
        r_noise, r_bias, r_pos, r_vel = ss.spawn(4)
        self._rng_noise = np.random.Generator(np.random.PCG64(r_noise))
        self._rng_bias = np.random.Generator(np.random.PCG64(r_bias))
        self._rng_pos = np.random.Generator(np.random.PCG64(r_pos))
        self._rng_vel = np.random.Generator(np.random.PCG64(r_vel))
        self._sigma = np.asarray(config.rate_noise_sigma_rad_s, float)
        self._walk = np.asarray(config.rate_bias_walk_rad_s_per_sqrt_s, float)
        self._sigma_p = np.asarray(config.position_noise_sigma_m, float)
        self._sigma_v = np.asarray(config.velocity_noise_sigma_m_s, float)
        self.bias = np.asarray(config.rate_bias_rad_s, float).copy()
        self.theta_B = np.zeros(3)
        self.q_WB = self.q_WB0.copy()
        self._t0 = 0.0
        self._t_prev: float | None = None
        self._w_prev: np.ndarray | None = None
        self._e_prev: np.ndarray | None = None
        self._q_then_prev: np.ndarray | None = None
        self.n_samples = 0

    def update(self, t_s: float, w_WB_B, p_WB_W=None, v_WB_W=None, q_WB=None) -> SensorReading:
        """Take the true sample at sim time ``t_s`` and return the reading at ``t_s``.

        Parameters
        ----------
        t_s : float
            Sim time, s; strictly increasing between calls.
        w_WB_B : array_like (3,)
            True body angular velocity, body frame, rad/s.
        p_WB_W, v_WB_W : array_like (3,), optional
            True position (m) and velocity (m/s) of the body centre of mass, world frame. Either both
            or neither, at every call (the vision channel is then absent from the readings).
        q_WB : array_like (4,), optional
            True attitude (w, x, y, z); required (at every call) for ``attitude_integration:
            increment``, unused otherwise.

        Raises
        ------
        ValueError
            Non-increasing or non-finite time, non-finite or mis-shaped sample.
        """
        t = float(t_s)
        increment = self.config.attitude_integration == "increment"
        if increment:
            if q_WB is None:
                raise ValueError("attitude_integration 'increment' needs the true attitude q_WB at every sample")
            q_true = np.asarray(q_WB, float).reshape(-1)
            if q_true.shape != (4,) or not np.all(np.isfinite(q_true)) or not np.linalg.norm(q_true) > 0:
                raise ValueError(f"q_WB must be a finite nonzero quaternion (w, x, y, z), got {q_true.tolist()}")
            self._q.push(t, q_true / np.linalg.norm(q_true))
        self._rate.push(t, w_WB_B)
        have_pv = p_WB_W is not None or v_WB_W is not None
        if have_pv:
            if p_WB_W is None or v_WB_W is None:
                raise ValueError("give both p_WB_W and v_WB_W, or neither")
            self._pv.push(t, np.concatenate([np.asarray(p_WB_W, float).reshape(-1),
                                             np.asarray(v_WB_W, float).reshape(-1)]))
        elif len(self._pv):
            raise ValueError("the vision channel (p_WB_W, v_WB_W) was given before: give it at every sample")
        # bias random walk, then the sensed rate
        if self._t_prev is not None and np.any(self._walk > 0):
            self.bias = self.bias + self._walk * math.sqrt(t - self._t_prev) * self._rng_bias.standard_normal(3)
        noise = self.bias.copy()
        if np.any(self._sigma > 0):
            noise = noise + self._sigma * self._rng_noise.standard_normal(3)
        w_s = self._rate.delayed(t) + noise                 # after a jump at t - d (a kick): its new value
        q_then = None
        if increment:
            q_then = self._q.delayed(t)
            q_then = q_then / np.linalg.norm(q_then)
        # integrate the sensed rate (trapezoid / exponential map with the mean rate)
        if self._t_prev is not None:
            # integrate over the delayed time axis from the first sample on: [t_prev - d, t - d] cut at t0;
            # the piece ends with the value before a jump at t - d, the next one starts after it
            dt = max(0.0, (t - self.rate_delay_s) - max(self._t_prev - self.rate_delay_s, self._t0))
            w_mid = 0.5 * (self._rate.delayed(t, "left") + noise + self._w_prev)
            self.theta_B = self.theta_B + w_mid * dt
            if increment:
                # the true rotation over the interval (before t0 the held first sample: none), then the
                # integrated rate error (bias + noise)
                dq = quat_mul(quat_conj(self._q_then_prev), q_then)
                q = quat_mul(quat_mul(self.q_WB, dq), quat_exp(0.5 * (noise + self._e_prev) * dt))
            else:
                q = quat_mul(self.q_WB, quat_exp(w_mid * dt))
            self.q_WB = q / np.linalg.norm(q)
        if self._t_prev is None:
            self._t0 = t
        self._t_prev, self._w_prev, self._e_prev, self._q_then_prev = t, w_s, noise, q_then
        self.n_samples += 1
        if self.config.attitude_integration == "per_axis":
            att = self.theta_B.copy()
            q_sel = quat_mul(self.q_WB0, quat_exp(att))
        else:
            att = quat_log(quat_mul(quat_conj(self.q_WB0), self.q_WB))
            q_sel = self.q_WB
        p = v = None
        if have_pv:
            pv = self._pv.delayed(t)
            p, v = pv[:3], pv[3:]
            if np.any(self._sigma_p > 0):
                p = p + self._sigma_p * self._rng_pos.standard_normal(3)
            if np.any(self._sigma_v > 0):
                v = v + self._sigma_v * self._rng_vel.standard_normal(3)
        return SensorReading(t_s=t, w_WB_B_rad_s=w_s, theta_B_rad=self.theta_B.copy(), q_WB=self.q_WB.copy(),
                             attitude_B_rad=att, heading_W_rad=_yaw(q_sel), p_WB_W_m=p, v_WB_W_m_s=v,
                             bias_rad_s=self.bias.copy(), rate_delay_s=self.rate_delay_s,
                             position_delay_s=self.position_delay_s)
