r"""What a delayed hierarchical PD can do at all: the canonical cascade, scale-free.

Why this exists
---------------
The thesis' bumblebee restores z, roll, pitch and yaw within 10 strokes of a small kick while x and
y, steered through the desired pitch and roll (eq. 5.32), return much later. How close the
bumblebee's loop gets on its linearised plant, whatever the static gains, is
``flap-ros design bound`` (:mod:`sampled_loop`). This module asks the question without the bumblebee: for the loop timing
alone, what is the best restoring time of the attitude of *any* PD cascade? The plant is reduced to
what every hovering flapper shares, an attitude that integrates the torque twice and a position that
integrates the attitude's force tilt twice:

    theta'' = -c_a theta' + u,            p'' = -c_p p' + g theta,

    u = -k [ (theta_r - theta_d) + tau theta_r' ],     theta_d = -k_p (p_r + tau_p p_r'),

with ``theta_r``, ``p_r`` the readings (the state ``rate_delay_strokes`` and
``position_delay_strokes`` earlier). Time is in strokes, so the gains are in strokes too (``k`` in
1/stroke^2, ``tau`` and ``tau_p`` in strokes, ``k_p`` in 1/stroke^2 per unit ``g``). The attitude's
control effectiveness is absorbed in ``u`` and the coupling ``g`` in ``k_p``: with ``c_a = c_p = 0``
the restoring times depend on the timing only (a test checks the scaling in ``g``), and with the
damping of section 4.2 (``c+ = c T / I``, :mod:`delayed_pd`) they are the chapter-4 axis under the
indirect loop. Kicks, from a settled hover: a unit attitude rate (a 5 rad/s kick or a torque pulse)
and a unit position velocity (a 0.03 m/s kick); both are linear, so their size does not matter.

Timings (:data:`TIMINGS`)
-------------------------
- ``"per_stroke"``, the nodes' loop (``flap_ros.core.closed_loop``): at ``n T`` the controller turns
  the readings into the command of stroke ``n``, held over ``[n T, (n + 1) T)`` (on average 1.5
  strokes after the state it came from, for one-stroke delays).
- ``"continuous"``, the thesis' design loop (eq. 5.27-5.28 and 5.30-5.32): the command follows the
  state delayed by exactly the delay at every instant; computed with the command held over
  ``1 / substeps`` of a stroke, which converges to the delay-differential equation as ``substeps``
  grows (a test compares with :func:`delayed_pd.integrate_linear_dde`).

Delays are whole multiples of ``1 / substeps`` of a stroke, fractions included (``design cascade
--rate-delay-strokes 0.5``), as the haltere node takes them. The per-stroke loop with half-stroke readings
is the continuous loop with one-stroke delays, because the hold adds half a stroke on average (a test
checks that the two optima agree; docs/validation.md has the restoring times against the delay).

Both are exact zero-order-hold recursions of the linear plant over their update period, sampled
``substeps`` times per stroke; restoring times are :func:`delayed_pd.restoring_time_from_samples`
(section 4.5.3: the last time the deviation leaves 5 % of its peak), the definition of chapter 4. The
bag analysis uses the same 5 % band on a one-stroke moving mean (which the flapping needs and this
smooth model does not).

:func:`cascade_bound` searches the four gains (seeded CMA-ES, ``cma``, in log space from the best points of a
coarse grid, multi-start) for the smallest worst attitude restoring time over the kicks with the
position back within ``slow_target_strokes``. ``direct_only=True`` drops the indirect loop (``k_p =
0``, the attitude kick alone): the single-axis optimum of chapter 4 in this timing, for comparison. A
search: its result bounds the best time from above, and the grid, the restarts and the seed make it
reproducible.

:func:`insect_axis` gives one axis of an insect its own damping (the diagonal of the linearised
hover's ``D``, eq. 5.23, and the x/y drag, eq. 5.21-5.22, per stroke): the canonical loop of that
axis without its couplings to the others (``flap-ros design cascade --axis``).

Pure numpy/scipy (and cma); no ROS import.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Mapping, Sequence

import numpy as np

from flap_ros.bags.signals import RESTORING_FRACTION, restoring_time_from_samples
from flap_ros.control.delayed_pd.checks import finite
from flap_ros.control.sampled_loop.plant import zoh

__all__ = ["TIMINGS", "KICKS", "AXES", "CascadeLoop", "CascadeResponse", "cascade_bound", "cascade_score", "insect_axis"]

#: how the command follows the readings (module docstring)
TIMINGS = ("per_stroke", "continuous")
#: initial states ``(theta, theta', p, p')`` of the kicks
KICKS = {"attitude_rate": (0.0, 1.0, 0.0, 0.0), "position_velocity": (0.0, 0.0, 0.0, 1.0)}
#: the insect's axes: (row of the six-DoF D of eq. 5.23 in flap_ros.flight.linearize, the x/y drag
#: derivative of the position the axis steers, or None for an axis no position loop goes through)
AXES = {"z": (0, None), "roll": (1, "day_dvy"), "pitch": (2, "dax_dvx"), "yaw": (3, None)}
#: gains ``(k, tau, k_p, tau_p)`` as a search starts them on its grid
_GRID = (np.geomspace(0.02, 2.0, 8), np.geomspace(0.5, 12.0, 8), np.geomspace(1e-4, 0.2, 8),
         np.geomspace(2.0, 400.0, 8))
#: the largest step of :data:`_GRID` in natural-log units
_GRID_STEP = max(float(np.log(g[1] / g[0])) for g in _GRID)


def _whole(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name} must be a whole number >= {minimum}, got {value!r}")
    return int(value)


def _delay(name: str, value, substeps: int) -> int | float:
    """A delay in strokes, a whole multiple of ``1 / substeps`` (the sample step); whole strokes as int."""
    d = float(value) if not isinstance(value, bool) else math.nan
    n = round(d * substeps) if math.isfinite(d) else -1
    if not (d >= 0 and abs(d * substeps - n) <= 1e-9 * max(1.0, abs(d * substeps))):
        raise ValueError(f"{name} must be >= 0 strokes and a whole multiple of 1/substeps = 1/{substeps}, "
                         f"got {value!r}")
    return n // substeps if n % substeps == 0 else n / substeps


def insect_axis(axis: str, insect=None, n_samples: int = 256) -> dict:
    """The canonical loop's damping for one axis of an insect: the diagonal of the six-DoF ``D`` of
    eq. 5.23 (``flap_ros.flight.linearize`` at the trimmed hover) and, for roll and pitch, the drag
    derivative of the position they steer (``day_dvy``, ``dax_dvx`` of eq. 5.21-5.22), in 1/stroke.

    Returns ``{"axis", "attitude_damping", "position_damping" (None for z and yaw), "direct_only"
    (True for z and yaw: no position loop goes through them), "t_stroke" (c_m/U_ref), "species"}``. The
    off-diagonal couplings (roll-yaw, z-pitch) and the wings' direct force are left out: this is the
    canonical axis with the insect's own damping, not the insect's loop (``design bound`` is that).
    """
    from flap_ros.flight.cycle import CycleAverager
    from flap_ros.flight.linearize import linearize
    from flap_ros.control.modal_design import stroke_time
    from flap_ros.core.params import load_insect

    if axis not in AXES:
        raise ValueError(f"axis must be one of {tuple(AXES)}, got {axis!r}")
    from pathlib import Path

    insect = load_insect(insect) if insect is None or isinstance(insect, (str, Path)) else insect
    L = linearize(CycleAverager.from_insect(insect, n_samples=n_samples))
    m = insect.morphology
    T = stroke_time(insect.hover().frequency_hz, m.mean_chord_m, m.reference_velocity_m_s)
    row, drag = AXES[axis]
    return {"axis": axis, "attitude_damping": -float(L["six_dof"]["D"][row][row]) * T,
            "position_damping": None if drag is None else -float(L["xy"][drag]) * T,
            "direct_only": drag is None, "t_stroke": float(T), "species": insect.species}


@dataclasses.dataclass(frozen=True)
class CascadeResponse:
    """Samples of one kick response.

    t_strokes : (N,) sample times; theta, p : (N,) attitude and position; u : (M,) the commands, one
    per update period; t_restore : {"attitude": t, "position": t} (strokes; None if not restored by
    the end); stable : the closed loop's spectral radius is below 1 (of the attitude loop alone when
    ``k_p = 0``).
    """

    t_strokes: np.ndarray
    theta: np.ndarray
    p: np.ndarray
    u: np.ndarray
    t_restore: Mapping[str, float | None]
    stable: bool


class CascadeLoop:
    """The canonical cascade of the module docstring in one timing.

    Parameters
    ----------
    timing : {'per_stroke', 'continuous'}
    rate_delay_strokes, position_delay_strokes : float
        Delays of the haltere-like attitude reading and of the vision-like position reading (strokes,
        >= 0, whole multiples of ``1 / substeps``). In the per-stroke timing a fractional delay reads
        inside a held stroke, ``s((n - a) T + r T / m) = Phi_r s_{n-a} + Gam_r u_{n-a}``, so the commands
        of the last ``a`` strokes join the state (``n_u`` of them).
    attitude_damping, position_damping : float
        ``c_a``, ``c_p`` (1/stroke; negative is an aerodynamic instability, as the thesis' printed
        ``dF_x/dv_x > 0``).
    coupling : float
        ``g`` of ``p'' = -c_p p' + g theta`` (non-zero; its value only rescales ``k_p``).
    substeps : int
        Samples per stroke (and, for ``'continuous'``, command updates per stroke).
    """

    def __init__(self, timing: str = "per_stroke", rate_delay_strokes: float = 1, position_delay_strokes: float = 1,
                 attitude_damping: float = 0.0, position_damping: float = 0.0, coupling: float = 1.0,
                 substeps: int = 10):
        if timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
        self.timing = timing
        self.substeps = _whole("substeps", substeps, 1)
        m = self.substeps
        self.d_rate = _delay("rate_delay_strokes", rate_delay_strokes, m)
        self.d_pos = _delay("position_delay_strokes", position_delay_strokes, m)
        self.c_att = finite("attitude_damping", attitude_damping)
        self.c_pos = finite("position_damping", position_damping)
        g = float(coupling)
        if not (math.isfinite(g) and g != 0):
            raise ValueError(f"coupling must be finite and non-zero, got {coupling!r}")
        self.coupling = g
        # update period (strokes) and samples per update
        self.samples_per_update = m if timing == "per_stroke" else 1
        q = self.samples_per_update
        # each reading as (a, r): the state a update periods back, advanced r samples into that period
        # (r > 0 only for a fractional delay in the per-stroke timing: inside a held stroke)
        self._reads = []
        for d in (self.d_rate, self.d_pos):
            n_sub = round(d * m)
            a = -(-n_sub // q)
            self._reads.append((a, a * q - n_sub))
        (self.D_att, _), (self.D_pos, _) = self._reads
        #: past commands in the state: needed by a reading inside a held stroke
        self.n_u = max((a for a, r in self._reads if r > 0), default=0)
        A = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -self.c_att, 0.0, 0.0],
                      [0.0, 0.0, 0.0, 1.0], [g, 0.0, 0.0, -self.c_pos]])
        B = np.array([0.0, 1.0, 0.0, 0.0])
        # (Phi_j, Gam_j) at j/m of a stroke
        self._sub = [(Phi, Gam[:, 0]) for Phi, Gam in (zoh(A, B[:, None], j / m) for j in range(q + 1))]

    @staticmethod
    def _check_gains(gains) -> tuple[float, float, float, float]:
        k, tau, kp, taup = (float(v) for v in gains)
        if not all(math.isfinite(v) for v in (k, tau, kp, taup)):
            raise ValueError(f"gains must be finite, got {tuple(gains)!r}")
        return k, tau, kp, taup

    def _rows(self, gains):
        """``u_n = -(K_att z_att + K_pos z_pos + K_u . (u_{n-1}, ..., u_{n-n_u}))``, ``z_att`` and ``z_pos`` the
        states ``D_att`` and ``D_pos`` update periods back: the readings ``(theta, theta', p, p')`` are
        those states or, inside a held stroke, ``Phi_r s + Gam_r u`` of them and the command then held."""
        k, tau, kp, taup = self._check_gains(gains)
        K_att, K_pos = np.array([k, k * tau, 0.0, 0.0]), np.array([0.0, 0.0, k * kp, k * kp * taup])
        K_u = np.zeros(self.n_u)
        rows = []
        for K, (a, r) in ((K_att, self._reads[0]), (K_pos, self._reads[1])):
            if r:
                Phi, Gam = self._sub[r]
                K_u[a - 1] += K @ Gam
                K = K @ Phi
            rows.append(K)
        return rows[0], rows[1], K_u

    def closed_loop_matrix(self, gains) -> np.ndarray:
        """Transition of ``(s_n, s_{n-1}, ..., s_{n-D}, u_{n-1}, ..., u_{n-n_u})`` over one update period
        (the commands only with a fractional per-stroke delay)."""
        K_att, K_pos, K_u = self._rows(gains)
        D = max(self.D_att, self.D_pos)
        N = 4 * (D + 1)
        Ad, Bd = self._sub[-1]
        M = np.zeros((N + self.n_u, N + self.n_u))
        K = np.zeros(N + self.n_u)
        K[4 * self.D_att:4 * self.D_att + 4] -= K_att
        K[4 * self.D_pos:4 * self.D_pos + 4] -= K_pos
        K[N:] -= K_u
        M[:4] = np.outer(Bd, K)
        M[:4, :4] += Ad
        for j in range(D):
            M[4 * (j + 1):4 * (j + 2), 4 * j:4 * (j + 1)] = np.eye(4)
        if self.n_u:
            M[N] = K
            for j in range(self.n_u - 1):
                M[N + j + 1, N + j] = 1.0
        return M

    def spectral_radius(self, gains, attitude_only: bool = False) -> float:
        """Of :meth:`closed_loop_matrix`; ``attitude_only``: of its attitude rows and columns, the
        loop's modes when the position loop is off (``k_p = 0``: the uncontrolled position then adds
        a double eigenvalue 1 that says nothing about the attitude loop)."""
        if attitude_only and gains[2] != 0:
            raise ValueError("attitude_only needs the position loop off (k_p = 0)")
        return self._radius(self.closed_loop_matrix(gains), attitude_only, self.n_u)

    @staticmethod
    def _radius(M, attitude_only: bool, n_u: int = 0) -> float:
        if attitude_only:
            keep = [i for i in range(M.shape[0]) if i % 4 < 2 or i >= M.shape[0] - n_u]
            M = M[np.ix_(keep, keep)]
        return float(np.max(np.abs(np.linalg.eigvals(M))))

    def response(self, gains, kick: str | Sequence[float] = "attitude_rate", strokes: int = 300,
                 fraction: float = RESTORING_FRACTION) -> CascadeResponse:
        """Response to ``kick`` (a name of :data:`KICKS` or an initial state) after a settled hover
        (zero history), over ``strokes`` strokes."""
        if isinstance(kick, str) and kick not in KICKS:
            raise ValueError(f"kick must be one of {tuple(KICKS)} or 4 finite numbers, got {kick!r}")
        s0 = np.asarray(KICKS[kick] if isinstance(kick, str) else kick, float)
        if s0.shape != (4,) or not np.all(np.isfinite(s0)):
            raise ValueError(f"kick must be one of {tuple(KICKS)} or 4 finite numbers, got {kick!r}")
        strokes = _whole("strokes", strokes, 1)
        M = self.closed_loop_matrix(gains)
        stable = self._radius(M, float(gains[2]) == 0.0, self.n_u) < 1.0
        K_att, K_pos, K_u = self._rows(gains)
        q = self.samples_per_update
        n_upd = strokes * self.substeps // q
        z = np.zeros(M.shape[0])
        z[:4] = s0
        Z = np.empty((n_upd + 1, z.size))
        Z[0] = z
        with np.errstate(over="ignore", invalid="ignore"):
            for i in range(n_upd):
                z = M @ z
                Z[i + 1] = z
        S = Z[:, :4]
        U = -(Z[:-1, 4 * self.D_att:4 * self.D_att + 4] @ K_att + Z[:-1, 4 * self.D_pos:4 * self.D_pos + 4] @ K_pos)
        if self.n_u:
            U -= Z[:-1, Z.shape[1] - self.n_u:] @ K_u
        X = np.empty((n_upd * q + 1, 4))
        for j in range(q):
            Phi, Gam = self._sub[j]
            X[j:-1:q] = S[:-1] @ Phi.T + np.outer(U, Gam)
        X[-1] = S[-1]
        t = np.arange(X.shape[0]) / self.substeps
        times = {}
        for name, col in (("attitude", 0), ("position", 2)):
            x = X[:, col]
            if not np.any(x):
                times[name] = 0.0
                continue
            try:
                times[name] = restoring_time_from_samples(t, x, fraction)
            except ValueError:        # diverged or not settled within the band by the end
                times[name] = None
        return CascadeResponse(t, X[:, 0], X[:, 2], U, times, stable)


def cascade_score(loop: CascadeLoop, gains, kicks: Sequence[str], strokes: int,
                  slow_target: float | None) -> tuple[float, dict]:
    """Worst attitude restoring time over ``kicks`` (strokes), plus ``0.01`` x the worst position time
    (a tie-breaker), plus ``1000`` if the position is not back within ``slow_target``; an unstable or
    unsettled loop scores ``1e4 + rho``. ``slow_target=None``: the position is not controlled and
    not scored (``direct_only``)."""
    rho = loop.spectral_radius(gains, attitude_only=slow_target is None)
    if rho >= 1.0:
        return 1e4 + rho, {}
    table = {name: dict(loop.response(gains, name, strokes).t_restore) for name in kicks}
    if slow_target is None:
        table = {name: {"attitude": r["attitude"]} for name, r in table.items()}
    att = [r["attitude"] for r in table.values()]
    pos = [r["position"] for r in table.values() if "position" in r]
    if any(v is None for v in att + pos):
        return 1e4, table
    if slow_target is None:
        return max(att), table
    worst_pos = max(pos)
    return max(att) + 0.01 * worst_pos + (1000.0 if worst_pos > slow_target else 0.0), table


def cascade_bound(loop: CascadeLoop, *, direct_only: bool = False, strokes: int = 300,
                  slow_target_strokes: float = 100.0, evaluations: int = 1500, restarts: int = 12,
                  seed: int = 1, start: Sequence[float] | None = None) -> dict:
    """Best gains found for ``loop`` (module docstring) and their restoring times.

    The landscape is rugged (a restoring time jumps where an overshoot lobe touches the 5 % band), so
    the search is multi-start: ``restarts`` CMA-ES runs of ``evaluations`` each in log-gains (step 0.3
    in natural-log units, seeds ``seed, seed + 1, ...``), from the ``restarts`` best points of a
    coarse log grid (:data:`_GRID`, 4096 points; 64 with ``direct_only``) no two of which are
    neighbours, or, with ``start``
    (``(k, tau, k_p, tau_p)``), each from the best so far after ``start``. The result is never worse
    than the best start.

    Returns ``{"worst_attitude_strokes", "worst_position_strokes", "restoring_strokes" {kick:
    {"attitude", "position"}}, "gains" {"k", "tau", "k_p", "tau_p"}, "spectral_radius", "objective",
    "start_objective", "evaluations", "settings"}``; with ``direct_only`` the position loop is off and
    only the attitude kick counts (``k_p = tau_p = 0``, position times omitted).
    """
    import cma

    strokes = _whole("strokes", strokes, 10)
    evaluations = _whole("evaluations", evaluations, 1)
    restarts = _whole("restarts", restarts, 1)
    slow = float(slow_target_strokes)
    if not (math.isfinite(slow) and slow > 0):
        raise ValueError(f"slow_target_strokes must be finite and > 0, got {slow_target_strokes!r}")
    kicks = ("attitude_rate",) if direct_only else tuple(KICKS)
    dim = 2 if direct_only else 4
    count = 0

    def gains_of(z):
        g = np.exp(np.asarray(z, float))
        return (g[0], g[1], 0.0, 0.0) if direct_only else tuple(g)

    def f(z):
        nonlocal count
        count += 1
        if not np.all(np.isfinite(z)) or np.max(np.abs(z)) > 30:
            return 1e5
        return cascade_score(loop, gains_of(z), kicks, strokes, None if direct_only else slow)[0]

    if start is not None:
        g0 = CascadeLoop._check_gains(start)
        if min(g0[:dim]) <= 0:
            raise ValueError(f"start gains must be > 0 (the search is in log-gains), got {tuple(start)!r}")
        z0 = np.log(np.array(g0[:dim]))
        starts = [(f(z0), z0)] * restarts
    else:
        scored = sorted(((f(z), tuple(z)) for z in (np.log(np.array(p)) for p in itertools.product(*_GRID[:dim]))),
                        key=lambda sz: sz[0])
        starts = []                 # the best grid points, no two neighbours (distinct basins)
        for v, z in scored:
            z = np.array(z)
            if all(np.max(np.abs(z - z1)) > 1.01 * _GRID_STEP for _, z1 in starts):
                starts.append((v, z))
            if len(starts) == restarts:
                break
    start_objective, best_z = starts[0][0], starts[0][1]
    best = start_objective
    for r, (_, z0) in enumerate(starts):
        z_from = best_z if start is not None else z0     # from a given start: each run from the best so far
        es = cma.CMAEvolutionStrategy(z_from, 0.3, {"seed": int(seed) + r, "maxfevals": evaluations, "verbose": -9})
        es.optimize(f)
        if es.result.fbest < best:
            best_z, best = np.array(es.result.xbest), float(es.result.fbest)
    gains = gains_of(best_z)
    _, table = cascade_score(loop, gains, kicks, strokes, None if direct_only else slow)
    att = [r["attitude"] for r in table.values()]
    pos = [r.get("position") for r in table.values()]
    return {"worst_attitude_strokes": None if not att or any(v is None for v in att) else float(max(att)),
            "worst_position_strokes": (None if direct_only or not pos or any(v is None for v in pos)
                                       else float(max(pos))),
            "restoring_strokes": table,
            "gains": dict(zip(("k", "tau", "k_p", "tau_p"), (float(v) for v in gains))),
            "spectral_radius": loop.spectral_radius(gains, attitude_only=direct_only), "objective": float(best),
            "start_objective": float(start_objective), "evaluations": count,
            "settings": {"timing": loop.timing, "rate_delay_strokes": loop.d_rate,
                         "position_delay_strokes": loop.d_pos, "attitude_damping": loop.c_att,
                         "position_damping": loop.c_pos, "substeps": loop.substeps, "direct_only": bool(direct_only),
                         "strokes": strokes, "slow_target_strokes": slow, "evaluations": evaluations,
                         "restarts": restarts, "seed": int(seed)}}
