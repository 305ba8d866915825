r"""The haltere sensor compiled: :class:`flap_ros.core.sensor.HaltereSensor` over many samples per call.

:class:`FastHaltereSensor` computes exactly what :class:`~flap_ros.core.sensor.HaltereSensor` computes
(the model, the equations and the delay-line rules are documented there: delayed, biased, noisy rate;
attitude integrated from it, ``increment`` / ``quaternion`` / ``per_axis``; delayed, noisy vision), with
the same floating-point operations in the same order, so its readings are bit-identical to the
reference class (``tests/core/test_sensor_fast.py`` compares them sample by sample, with noise, bias
walk, jumps and delays that are not multiples of the sample period). What differs is the bookkeeping:

- the three delay lines (rate, attitude, position/velocity) share one history of sample times in
  growing arrays, compacted when full to the samples a future query can still reach (a superset of
  what each :class:`~flap_ros.core.sensor.DelayLine` keeps, so every query selects the same samples);
- the random numbers are drawn before each call, per stream, as many as the samples of the call need
  (a PCG64 stream gives the same numbers drawn in one block as drawn three at a time);
- one call of the compiled kernel (numba) handles any number of samples (a whole stroke in
  :func:`flap_ros.core.closed_loop.run_closed_loop`, one sample per message in the haltere node).

Besides the reading it returns the orientation the haltere message carries (the selected attitude
estimate as a quaternion) and, from the state's body-frame velocity, the world-frame velocity the
vision channel delays (:func:`flap_ros.core.closed_loop.sensor_inputs`, same expression).

Pure numpy + numba; no ROS import.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flap_ros.core.sensor import (ATTITUDE_INTEGRATIONS, JUMP_S, SNAP_RTOL, SensorConfig, SensorReading,
                                  checked_sensor_inputs)

__all__ = ["FastHaltereSensor", "OUT_LAYOUT", "N_OUT", "warm_up"]

#: columns of the kernel's per-sample output rows
OUT_LAYOUT = {"w": slice(0, 3), "theta": slice(3, 6), "q_WB": slice(6, 10), "att": slice(10, 13), "heading": 13,
              "p": slice(14, 17), "v": slice(17, 20), "bias": slice(20, 23), "q_sel": slice(23, 27)}
N_OUT = 27

# state vector of a sensor (float64): indices
_T0, _TPREV, _HASPREV = 0, 1, 2
_BIAS, _THETA, _QWB, _WPREV, _EPREV, _QTP = 3, 6, 9, 13, 16, 19     # 3, 3, 4, 3, 3, 4 entries
_N_STATE = 23


@njit(cache=True, fastmath=False)
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3, out):
    out[0] = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
    out[1] = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
    out[2] = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
    out[3] = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0


@njit(cache=True, fastmath=False)
def _qexp(v0, v1, v2, out):
    a = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if a < 1e-12:
        d = math.sqrt(1.0 + 0.25 * a * a)
        out[0] = 1.0 / d
        out[1] = 0.5 * v0 / d
        out[2] = 0.5 * v1 / d
        out[3] = 0.5 * v2 / d
        return
    s = math.sin(0.5 * a) / a
    out[0] = math.cos(0.5 * a)
    out[1] = s * v0
    out[2] = s * v1
    out[3] = s * v2


@njit(cache=True, fastmath=False)
def _qlog(q0, q1, q2, q3, out):
    if q0 < 0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    s = math.sqrt(q1 * q1 + q2 * q2 + q3 * q3)
    if s < 1e-12:
        out[0] = 2.0 * q1
        out[1] = 2.0 * q2
        out[2] = 2.0 * q3
        return
    f = 2.0 * math.atan2(s, q0) / s
    out[0] = f * q1
    out[1] = f * q2
    out[2] = f * q3


@njit(cache=True, fastmath=False)
def _pymax(a, b):
    """Python's ``max(a, b)`` (the first of equal values)."""
    return b if b > a else a


@njit(cache=True, fastmath=False)
def _at(ht, hx, n, tq, snap, jump, right, out):
    """:meth:`flap_ros.core.sensor.DelayLine.at` over the first ``n`` rows of (ht, hx); 1 = beyond the newest."""
    d = hx.shape[1]
    i = np.searchsorted(ht[:n], tq, side="right")
    if jump > 0:
        for a in (i - 1, i):
            if 0 <= a < n - 1 and ht[a + 1] - ht[a] <= jump + snap and ht[a] - jump <= tq < ht[a + 1]:
                k = a + 1 if right else a
                for c in range(d):
                    out[c] = hx[k, c]
                return 0
    if tq <= ht[0] + snap:
        for c in range(d):
            out[c] = hx[0, c]
        return 0
    if tq >= ht[n - 1] - snap:
        if tq > ht[n - 1] + snap:
            return 1
        for c in range(d):
            out[c] = hx[n - 1, c]
        return 0
    t0, t1 = ht[i - 1], ht[i]
    if tq - t0 <= snap:
        for c in range(d):
            out[c] = hx[i - 1, c]
        return 0
    if t1 - tq <= snap:
        for c in range(d):
            out[c] = hx[i, c]
        return 0
    a = (tq - t0) / (t1 - t0)
    for c in range(d):
        out[c] = (1.0 - a) * hx[i - 1, c] + a * hx[i, c]
    return 0


@njit(cache=True, fastmath=False)
def _sensor_kernel(mode, d_rate, d_pos, snap, jump, q0, sigma, walk, sigma_p, sigma_v, any_sigma, any_walk,
                   any_p, any_v, have_pv, rotate_v, st, ht, hw, hq, hpv, nh, ts, W, Q, P, VB, n_walk, n_noise, n_pos, n_vel,
                   out):
    """Samples ``k`` of (ts, W, Q, P, VB) through the sensor state ``st`` and the histories (ht, hw, hq,
    hpv; ``nh`` rows used) -> ``out[k]`` (:data:`OUT_LAYOUT`). Returns the new history length, or -1 when
    a query fell after the newest sample (cannot happen for increasing times and delays >= 0)."""
    increment = mode == 0
    wd = np.empty(3)
    qd = np.empty(4)
    pv = np.empty(6)
    qa = np.empty(4)
    qb = np.empty(4)
    qe = np.empty(4)
    att = np.empty(3)
    noise = np.empty(3)
    ws = np.empty(3)
    qthen = np.empty(4)
    iw = 0
    m = ts.shape[0]
    for k in range(m):
        t = ts[k]
        # push (the sample's attitude normalized; the world velocity of the vision channel)
        ht[nh] = t
        for c in range(3):
            hw[nh, c] = W[k, c]
        w_, x_, y_, z_ = Q[k, 0], Q[k, 1], Q[k, 2], Q[k, 3]
        a_, b_, c_ = VB[k, 0], VB[k, 1], VB[k, 2]
        if increment:
            nq = math.sqrt(w_ * w_ + x_ * x_ + y_ * y_ + z_ * z_)
            for c in range(4):
                hq[nh, c] = Q[k, c] / nq
        if have_pv:
            for c in range(3):
                hpv[nh, c] = P[k, c]
            if not rotate_v:
                hpv[nh, 3] = a_
                hpv[nh, 4] = b_
                hpv[nh, 5] = c_
        if have_pv and rotate_v:
            hpv[nh, 3] = (1 - 2 * (y_ * y_ + z_ * z_)) * a_ + 2 * (x_ * y_ - w_ * z_) * b_ + 2 * (x_ * z_ + w_ * y_) * c_
            hpv[nh, 4] = 2 * (x_ * y_ + w_ * z_) * a_ + (1 - 2 * (x_ * x_ + z_ * z_)) * b_ + 2 * (y_ * z_ - w_ * x_) * c_
            hpv[nh, 5] = 2 * (x_ * z_ - w_ * y_) * a_ + 2 * (y_ * z_ + w_ * x_) * b_ + (1 - 2 * (x_ * x_ + y_ * y_)) * c_
        nh += 1
        has_prev = st[_HASPREV] != 0.0
        # bias random walk, then the sensed rate
        if has_prev and any_walk:
            sq = math.sqrt(t - st[_TPREV])
            for c in range(3):
                st[_BIAS + c] = st[_BIAS + c] + walk[c] * sq * n_walk[iw, c]
            iw += 1
        for c in range(3):
            noise[c] = st[_BIAS + c]
        if any_sigma:
            for c in range(3):
                noise[c] = noise[c] + sigma[c] * n_noise[k, c]
        if _at(ht, hw, nh, t - d_rate, snap, jump, True, wd):
            return -1
        for c in range(3):
            ws[c] = wd[c] + noise[c]
        if increment:
            if _at(ht, hq, nh, t - d_rate, snap, 0.0, True, qd):
                return -1
            nq = math.sqrt(qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2] + qd[3] * qd[3])
            for c in range(4):
                qthen[c] = qd[c] / nq
        if has_prev:
            dt = _pymax(0.0, (t - d_rate) - _pymax(st[_TPREV] - d_rate, st[_T0]))
            if _at(ht, hw, nh, t - d_rate, snap, jump, False, wd):
                return -1
            wm0 = 0.5 * (wd[0] + noise[0] + st[_WPREV])
            wm1 = 0.5 * (wd[1] + noise[1] + st[_WPREV + 1])
            wm2 = 0.5 * (wd[2] + noise[2] + st[_WPREV + 2])
            st[_THETA] = st[_THETA] + wm0 * dt
            st[_THETA + 1] = st[_THETA + 1] + wm1 * dt
            st[_THETA + 2] = st[_THETA + 2] + wm2 * dt
            Q_ = _QWB
            if increment:
                _qmul(st[_QTP], -st[_QTP + 1], -st[_QTP + 2], -st[_QTP + 3],
                      qthen[0], qthen[1], qthen[2], qthen[3], qa)                 # dq
                _qmul(st[Q_], st[Q_ + 1], st[Q_ + 2], st[Q_ + 3], qa[0], qa[1], qa[2], qa[3], qb)
                _qexp(0.5 * (noise[0] + st[_EPREV]) * dt, 0.5 * (noise[1] + st[_EPREV + 1]) * dt,
                      0.5 * (noise[2] + st[_EPREV + 2]) * dt, qe)
                _qmul(qb[0], qb[1], qb[2], qb[3], qe[0], qe[1], qe[2], qe[3], qa)
            else:
                _qexp(wm0 * dt, wm1 * dt, wm2 * dt, qe)
                _qmul(st[Q_], st[Q_ + 1], st[Q_ + 2], st[Q_ + 3], qe[0], qe[1], qe[2], qe[3], qa)
            nq = math.sqrt(qa[0] * qa[0] + qa[1] * qa[1] + qa[2] * qa[2] + qa[3] * qa[3])
            for c in range(4):
                st[Q_ + c] = qa[c] / nq
        else:
            st[_T0] = t
        st[_TPREV] = t
        st[_HASPREV] = 1.0
        for c in range(3):
            st[_WPREV + c] = ws[c]
            st[_EPREV + c] = noise[c]
        if increment:
            for c in range(4):
                st[_QTP + c] = qthen[c]
        # the selected attitude
        row = out[k]
        if mode == 2:
            for c in range(3):
                att[c] = st[_THETA + c]
            _qexp(att[0], att[1], att[2], qe)
            _qmul(q0[0], q0[1], q0[2], q0[3], qe[0], qe[1], qe[2], qe[3], qb)
        else:
            _qmul(q0[0], -q0[1], -q0[2], -q0[3], st[_QWB], st[_QWB + 1], st[_QWB + 2], st[_QWB + 3], qa)
            _qlog(qa[0], qa[1], qa[2], qa[3], att)
            for c in range(4):
                qb[c] = st[_QWB + c]
        w, x, y, z = qb[0], qb[1], qb[2], qb[3]
        row[13] = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        for c in range(3):
            row[c] = ws[c]
            row[3 + c] = st[_THETA + c]
            row[10 + c] = att[c]
            row[20 + c] = st[_BIAS + c]
        for c in range(4):
            row[6 + c] = st[_QWB + c]
            row[23 + c] = qb[c]
        if have_pv:
            if _at(ht, hpv, nh, t - d_pos, snap, jump, True, pv):
                return -1
            for c in range(3):
                row[14 + c] = pv[c]
                row[17 + c] = pv[3 + c]
            if any_p:
                for c in range(3):
                    row[14 + c] = pv[c] + sigma_p[c] * n_pos[k, c]
            if any_v:
                for c in range(3):
                    row[17 + c] = pv[3 + c] + sigma_v[c] * n_vel[k, c]
        else:
            for c in range(6):
                row[14 + c] = np.nan
    return nh


_NO_ROWS3 = np.zeros((0, 3))
_NO_ROWS4 = np.zeros((0, 4))


@njit(cache=True, fastmath=False)
def _finite(A):
    for k in range(A.shape[0]):
        for j in range(A.shape[1]):
            if not math.isfinite(A[k, j]):
                return False
    return True


@njit(cache=True, fastmath=False)
def _samples_good(t, W, Q, P, V, last, q_nonzero):
    """Every number of the samples finite, the times increasing and after ``last``, and (``q_nonzero``) every
    quaternion row nonzero: the common case of :meth:`FastHaltereSensor._check`."""
    prev = last
    for k in range(t.size):
        if not (math.isfinite(t[k]) and t[k] > prev):
            return False
        prev = t[k]
    if not (_finite(W) and _finite(P) and _finite(V)):
        return False
    for k in range(Q.shape[0]):
        s = 0.0
        for j in range(4):
            if not math.isfinite(Q[k, j]):
                return False
            s += Q[k, j] * Q[k, j]
        if q_nonzero and not s > 0.0:
            return False
    return True


class FastHaltereSensor:
    """:class:`flap_ros.core.sensor.HaltereSensor`, compiled (module docstring); same parameters.

    :meth:`update` takes one sample and returns a :class:`~flap_ros.core.sensor.SensorReading`;
    :meth:`update_states` takes many samples of the physics state at once and returns the raw output rows.
    """

    def __init__(self, config: SensorConfig, period_s: float, seed: int = 0, q_WB0=None):
        self.config, self.period_s, self.seed, self.q_WB0 = checked_sensor_inputs(config, period_s, seed, q_WB0)
        self.snap_s = SNAP_RTOL * self.period_s
        self.rate_delay_s = config.rate_delay(self.period_s)
        self.position_delay_s = config.position_delay(self.period_s)
        self.mode = ATTITUDE_INTEGRATIONS.index(config.attitude_integration)
        ss = np.random.SeedSequence(self.seed)
        r_noise, r_bias, r_pos, r_vel = ss.spawn(4)
        self._rng_noise = np.random.Generator(np.random.PCG64(r_noise))
        self._rng_bias = np.random.Generator(np.random.PCG64(r_bias))
        self._rng_pos = np.random.Generator(np.random.PCG64(r_pos))
        self._rng_vel = np.random.Generator(np.random.PCG64(r_vel))
        self._sigma = np.asarray(config.rate_noise_sigma_rad_s, float).copy()
        self._walk = np.asarray(config.rate_bias_walk_rad_s_per_sqrt_s, float).copy()
        self._sigma_p = np.asarray(config.position_noise_sigma_m, float).copy()
        self._sigma_v = np.asarray(config.velocity_noise_sigma_m_s, float).copy()
        self._flags = tuple(bool(np.any(a > 0)) for a in (self._sigma, self._walk, self._sigma_p, self._sigma_v))
        self._st = np.zeros(_N_STATE)
        self._st[_BIAS:_BIAS + 3] = np.asarray(config.rate_bias_rad_s, float)
        self._st[_QWB:_QWB + 4] = self.q_WB0
        cap = 64
        self._ht = np.empty(cap)
        self._hw = np.empty((cap, 3))
        self._hq = np.empty((cap, 4))
        self._hpv = np.empty((cap, 6))
        self._nh = 0
        self._have_pv: bool | None = None
        self._z = np.zeros((1, 3))
        self.n_samples = 0

    # -------------------------------------------------------------- state as HaltereSensor names it
    @property
    def bias(self) -> np.ndarray:
        return self._st[_BIAS:_BIAS + 3].copy()

    @property
    def theta_B(self) -> np.ndarray:
        return self._st[_THETA:_THETA + 3].copy()

    @property
    def q_WB(self) -> np.ndarray:
        return self._st[_QWB:_QWB + 4].copy()

    # -------------------------------------------------------------- history
    def _reserve(self, m: int) -> None:
        """Room for ``m`` more samples: compact to what a future query can reach, grow if still short."""
        cap = self._ht.size
        if self._nh + m <= cap:
            return
        n = self._nh
        if n:
            horizon = self._ht[n - 1] - max(self.rate_delay_s, self.position_delay_s) - self.snap_s - 2.0 * JUMP_S
            # every line keeps the newest sample <= its horizon (DelayLine.push); keep from the oldest of those
            j = max(0, int(np.searchsorted(self._ht[:n], horizon, side="right")) - 1)
            if j:
                for a in (self._ht, self._hw, self._hq, self._hpv):
                    a[: n - j] = a[j:n]
                self._nh = n = n - j
        if n + m > cap:
            new = max(2 * cap, n + m)
            self._ht = np.concatenate([self._ht[:n], np.empty(new - n)])
            self._hw = np.concatenate([self._hw[:n], np.empty((new - n, 3))])
            self._hq = np.concatenate([self._hq[:n], np.empty((new - n, 4))])
            self._hpv = np.concatenate([self._hpv[:n], np.empty((new - n, 6))])

    def _check(self, t, W, Q, P, V) -> None:
        last = float(self._ht[self._nh - 1]) if self._nh else None
        have_pv = P is not None or V is not None
        # the common case in one compiled call: every number finite, times increasing, quaternions nonzero;
        # else the checks below name what is wrong
        if ((not have_pv or (P is not None and V is not None))
                and (self._have_pv is None or have_pv == self._have_pv)
                and (self.mode != 0 or Q is not None)
                and _samples_good(t, W, Q if Q is not None else _NO_ROWS4, P if have_pv else _NO_ROWS3,
                                  V if have_pv else _NO_ROWS3, -math.inf if last is None else last, self.mode == 0)):
            return
        ok = t.size == 0 or (bool(np.all(np.isfinite(t))) and bool(np.all(t[1:] > t[:-1]))
                             and (last is None or t[0] > last))
        for k in range(0 if ok else t.size):     # only to name the offending sample
            tk = float(t[k])
            if not math.isfinite(tk):
                raise ValueError(f"sample time must be finite, got {tk!r}")
            if last is not None and not tk > last:
                raise ValueError(f"sample times must increase: {tk!r} after {last!r}")
            last = tk
        if not np.all(np.isfinite(W)):
            k = int(np.flatnonzero(~np.all(np.isfinite(W), axis=1))[0])
            raise ValueError(f"sample at t={float(t[k])} is not finite: {W[k].tolist()}")
        if self.mode == 0:
            if Q is None:
                raise ValueError("attitude_integration 'increment' needs the true attitude q_WB at every sample")
            nq = np.sqrt((Q * Q).sum(axis=1))
            bad = ~(np.all(np.isfinite(Q), axis=1) & (nq > 0))
            if np.any(bad):
                k = int(np.flatnonzero(bad)[0])
                raise ValueError(f"q_WB must be a finite nonzero quaternion (w, x, y, z), got {Q[k].tolist()}")
        if have_pv and (P is None or V is None):
            raise ValueError("give both p_WB_W and v_WB_W, or neither")
        if self._have_pv is not None and have_pv != self._have_pv:
            raise ValueError("the vision channel (p_WB_W, v_WB_W) was given before: give it at every sample"
                             if self._have_pv else "the vision channel was absent before: give it never or always")
        if have_pv and not (np.all(np.isfinite(P)) and np.all(np.isfinite(V))):
            raise ValueError(f"vision sample is not finite: {np.hstack([P, V]).tolist()}")

    def _run(self, t, W, Q, P, V, rotate_v: bool) -> np.ndarray:
        """Kernel call; ``V`` is the body-frame velocity (``rotate_v``: turned to world by ``Q``) or the
        world-frame one, or None (no vision channel)."""
        m = t.size
        self._check(t, W, Q, P, V)
        have_pv = P is not None
        any_sigma, any_walk, any_p, any_v = self._flags
        z = self._z
        n_walk = z
        if any_walk and m:
            n_walk = self._rng_bias.standard_normal((m - (0 if self.n_samples else 1), 3))
        n_noise = self._rng_noise.standard_normal((m, 3)) if any_sigma else z
        n_pos = self._rng_pos.standard_normal((m, 3)) if (any_p and have_pv) else z
        n_vel = self._rng_vel.standard_normal((m, 3)) if (any_v and have_pv) else z
        self._reserve(m)
        out = np.empty((m, N_OUT))
        Qa = Q if Q is not None else np.tile(self.q_WB0, (m, 1))
        Pa = P if have_pv else np.zeros((m, 3))
        Va = V if have_pv else np.zeros((m, 3))
        nh = _sensor_kernel(self.mode, self.rate_delay_s, self.position_delay_s, self.snap_s, JUMP_S, self.q_WB0,
                            self._sigma, self._walk, self._sigma_p, self._sigma_v, any_sigma, any_walk,
                            any_p and have_pv, any_v and have_pv, have_pv, bool(rotate_v), self._st, self._ht,
                            self._hw, self._hq, self._hpv, self._nh, t, W, Qa, Pa, Va, n_walk, n_noise, n_pos,
                            n_vel, out)
        if nh < 0:
            raise ValueError("a delayed query fell after the newest sample (no extrapolation)")
        self._nh = nh
        self._have_pv = have_pv
        self.n_samples += m
        return out

    def update_states(self, t_s, X) -> np.ndarray:
        """Samples of the physics state: ``t_s`` (M,) s, ``X`` (M, 25) (:mod:`flap_ros.core.dynamics` layout;
        the vision channel from its position and its body-frame velocity turned to world by its attitude,
        the attitude increment from its quaternion) -> rows (M, :data:`N_OUT`), :data:`OUT_LAYOUT`."""
        from flap_ros.core.dynamics import SL
        X = np.asarray(X, dtype=float).reshape(-1, 25)
        t = np.ascontiguousarray(t_s, dtype=float).reshape(-1)
        return self._run(t, np.ascontiguousarray(X[:, SL.w]), np.ascontiguousarray(X[:, SL.q]),
                         np.ascontiguousarray(X[:, SL.p]), np.ascontiguousarray(X[:, SL.v]), True)

    def update_world(self, t_s, w_WB_B, p_WB_W=None, v_WB_W=None, q_WB=None) -> np.ndarray:
        """As :meth:`flap_ros.core.sensor.HaltereSensor.update` for M samples (arrays (M, .)), with the
        world-frame velocity given directly; returns the rows (M, :data:`N_OUT`)."""
        t = np.ascontiguousarray(t_s, dtype=float).reshape(-1)
        m = t.size
        W = np.ascontiguousarray(w_WB_B, dtype=float).reshape(m, 3)
        Q = None if q_WB is None else np.ascontiguousarray(q_WB, dtype=float).reshape(m, 4)
        P = None if p_WB_W is None else np.ascontiguousarray(p_WB_W, dtype=float).reshape(m, 3)
        V = None if v_WB_W is None else np.ascontiguousarray(v_WB_W, dtype=float).reshape(m, 3)
        return self._run(t, W, Q, P, V, False)

    def update(self, t_s: float, w_WB_B, p_WB_W=None, v_WB_W=None, q_WB=None) -> SensorReading:
        """One sample, as :meth:`flap_ros.core.sensor.HaltereSensor.update` (world-frame velocity)."""
        row = self.update_world([t_s], w_WB_B, p_WB_W, v_WB_W, q_WB)[0]
        return self.reading(float(t_s), row)

    def reading(self, t_s: float, row) -> SensorReading:
        """The :class:`~flap_ros.core.sensor.SensorReading` of an output row."""
        L = OUT_LAYOUT
        p = row[L["p"]].copy() if self._have_pv else None
        v = row[L["v"]].copy() if self._have_pv else None
        return SensorReading(float(t_s), row[L["w"]].copy(), row[L["theta"]].copy(), row[L["q_WB"]].copy(),
                             row[L["att"]].copy(), float(row[L["heading"]]), p, v, row[L["bias"]].copy(),
                             self.rate_delay_s, self.position_delay_s)


def warm_up(config: SensorConfig | None = None) -> None:
    """Compile the kernel, or load it from numba's cache, on two throw-away samples of a sensor with
    ``config`` (its noise flags select nothing compiled apart; the argument types are what matter), so
    that the first reading of a run does not wait for it (the haltere node calls this before t = 0)."""
    s = FastHaltereSensor(config if config is not None else SensorConfig(), 1.0, 0)
    X = np.zeros((2, 25))
    X[:, 3] = 1.0
    s.update_states(np.array([0.0, 0.5]), X)
    s.update_world(np.array([1.0]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)),
                   np.array([[1.0, 0.0, 0.0, 0.0]]))
