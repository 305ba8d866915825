r"""The periodic hover of the trimmed, controlled insect: where a run starts (``start: periodic``).

A run that starts at rest spends its first hundred strokes settling (x moves about 4 mm, pitch
about 1 deg) before the hover is periodic; a perturbation at stroke 10 would meet that start-up,
not the hover. The periodic hover is the stroke-boundary state ``x*`` that the controlled insect
returns to after every stroke, with the controller's command ``u*`` held.

Model. The closed loop at a fixed point: the reading of stroke ``n`` carries the state of stroke
``n - 1`` (one-stroke delay), which on the orbit is ``x*`` itself, and the command is the law's
command of a constant reading, ``u* = law(x*)`` (``steady_command`` of either law,
:mod:`flap_ros.core.laws`), held and blended from itself (``u_{n-1} = u*``). The unknowns are the
12 reduced coordinates of the rigid body, ``z = (p / c_m, theta, v_W / U_ref, w_B c_m / U_ref)``
(position from the nominal start pose, attitude ``theta = log(q_0^-1 q)`` from the nominal hover
attitude, CoM velocity in W, body rate; the wing angles are prescribed by the kinematics and the
command), and the residual is one stroke of the nodes' physics
(:class:`flap_ros.core.physics_stepper.PhysicsStepper`, the integrator the physics node runs)::

    F(z) = reduced(Phi(x(z), u*(z), u_prev = u*(z))) - z = 0

solved by Newton's method with a central-difference Jacobian, kept over a few iterations (the
chord method; the residual falls by orders of magnitude per iteration; least-squares steps; 54 strokes).
``solver='linearised'`` (the tuning's, which solves one orbit per candidate gains) builds the Jacobian
from the chain rule instead, the physics' part kept per insect and the law's by differences of its
command, with Broyden's updates: 17 strokes once per process, then 6-8 per gains. An
uncontrolled insect has no such orbit (the cycle-averaged trim does not balance the free-flight
stroke exactly, and nothing corrects it): its runs start at rest. The controller holds the nominal pose (origin, nominal hover attitude), which
the PD's orbit misses by its steady-state error (positions and attitude offsets are part of ``z``):
the controller of a periodic start therefore takes the nominal pose as its reference, not its first
reading (:class:`flap_ros.core.closed_loop.LoopController` ``reference_pose``).

The solve is repeated wherever a run starts (physics node, :func:`flap_ros.core.closed_loop.run_closed_loop`;
about 30 strokes of physics; kept per process for the same insect, gains and settings): it depends on the insect, its kinematics and CDAM, the gains and the
samples per stroke, and computing it where it is used leaves nothing to go stale.

Pure numpy (+ the compiled integrator); no ROS import.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from flap_ros.core import frames as F
from flap_ros.core.commands import N_COMMAND
from flap_ros.core.dynamics import SL, initial_state
from flap_ros.core.memo import LastValue, value_key
from flap_ros.core.sensor import SensorReading, quat_conj, quat_exp, quat_log, quat_mul

__all__ = ["PeriodicHover", "periodic_hover", "nominal_pose", "START_MODES", "resolve_start"]

#: how a run starts (scenario ``start:``, ``flap-ros sim --start``)
START_MODES = ("periodic", "rest")


def resolve_start(scenario, override: str | None = None) -> str:
    """The start of a run: ``override`` ('' or None = the scenario's ``start``; a scenario that does not say
    starts on the periodic hover when its controller is enabled, at rest when not), checked."""
    start = override or scenario.start or ("periodic" if scenario.controller.enabled else "rest")
    if start not in START_MODES:
        raise ValueError(f"start must be one of {START_MODES}, got {start!r}")
    if start == "periodic" and not scenario.controller.enabled:
        raise ValueError("start periodic: an uncontrolled insect (controller.enabled: false) has no periodic hover "
                         "to start on (nothing holds its position and attitude); start it at rest (start: rest)")
    return start


@dataclasses.dataclass(frozen=True)
class PeriodicHover:
    """Result of :func:`periodic_hover`.

    x0 : (25,) state at the stroke boundary (SI, :mod:`flap_ros.core.dynamics` layout).
    command : (5,) the command held on the orbit (rad).
    reference_p_W_m : (3,), reference_q_WB : (4,) the pose the controller holds (nominal start pose).
    residual : float, largest |F| (nondimensional) at the solution.
    iterations : int, Newton iterations.
    """

    x0: np.ndarray
    command: np.ndarray
    reference_p_W_m: np.ndarray
    reference_q_WB: np.ndarray
    residual: float
    iterations: int


def nominal_pose(insect, params=None) -> tuple[np.ndarray, np.ndarray]:
    """Position (origin) and hover attitude (``hover_kinematics.body_pitch_deg``) of a run at rest."""
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.physics_stepper import initial_hover_state

    x = initial_hover_state(params if params is not None else params_from_insect(insect), insect)
    return x[SL.p].copy(), x[SL.q].copy()


def _reading(x: np.ndarray, q0: np.ndarray, delay_s: float) -> SensorReading:
    """The noise-free reading of a state (as :class:`flap_ros.core.closed_loop.LoopController` builds it)."""
    q = x[SL.q] / np.linalg.norm(x[SL.q])
    att = quat_log(quat_mul(quat_conj(q0), q))
    w, qx, qy, qz = q
    yaw = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return SensorReading(0.0, x[SL.w].copy(), att, q, att, yaw, x[SL.p].copy(),
                         F.quat_to_R(q) @ x[SL.v], np.zeros(3), delay_s, delay_s)


_CACHE: dict = {}
_CACHE_SIZE = 64
_PHYSICS_JACOBIANS: dict = {}          # the linearised solver's physics part, per insect (periodic_hover)


#: the last solve's key (:func:`flap_ros.core.memo.value_key` hashes the whole insect and gains; a run of kicks asks for one pair)
_KEYS = LastValue(lambda a, b: a[0] is b[0] and a[1] is b[1] and a[2:] == b[2:])


def _remember(cache: dict, key, value) -> None:
    """Keep ``value`` under ``key`` in one of this module's caches, the oldest entry dropped beyond
    :data:`_CACHE_SIZE` (a ``None`` key, an input that cannot be keyed, is not kept)."""
    if key is None:
        return
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value

#: how :func:`periodic_hover` solves (its ``solver``)
SOLVERS = ("chord", "linearised")


def periodic_hover(insect, gains, *, samples_per_stroke: int = 10, enabled: bool = True, tol: float = 1e-13,
                   max_iterations: int = 16, step: float = 1e-6, solver: str = "chord") -> PeriodicHover:
    """Solve the periodic hover (module docstring).

    Parameters
    ----------
    insect : InsectParams
    gains : ControllerGains or PredictiveGains
    samples_per_stroke : int
        As the physics node's (the integration does not depend on it; the stepper checks it).
    enabled : bool
        False: the uncontrolled insect, which has no periodic hover (ValueError).
    tol : float
        Newton stops when the largest |F| (nondimensional) is below it.
    solver : {'chord', 'linearised'}
        ``'chord'``: the Jacobian of ``F`` by central differences (24 strokes), kept over a few iterations
        (the starts of the runs and the nodes). ``'linearised'``: the Jacobian from the chain rule,
        ``dF/dz = G_z + G_u du*/dz - 1``, with the physics' part ``G_z, G_u`` (one stroke from the nominal pose
        at rest, by forward differences: 17 strokes, kept per process for the insect, the samples per stroke and
        the command there) and the law's ``du*/dz`` by differences of ``steady_command`` (no physics), then
        Broyden's updates: a few strokes per gains (the tuning's candidates). Both stop at ``tol``; the two
        orbits agree to it, not bit for bit. If the linearised one does not get there, the chord method solves.

    Raises
    ------
    ValueError
        If Newton does not converge (the message gives the residual).
    """
    from flap_ros.core.insect_model import params_from_insect
    from flap_ros.core.laws import make_controller
    from flap_ros.core.physics_stepper import PhysicsStepper

    if not enabled:
        raise ValueError("an uncontrolled insect has no periodic hover (nothing holds its position and attitude): "
                         "start it at rest")
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    key = _KEYS.get((insect, gains, int(samples_per_stroke), bool(enabled), float(tol), int(max_iterations),
                     float(step), *(() if solver == "chord" else (solver,))), lambda inputs: value_key(*inputs))
    hit = _CACHE.get(key) if key is not None else None
    if hit is not None:
        return hit
    params = params_from_insect(insect)
    p0, q0 = nominal_pose(insect, params)
    ctrl = make_controller(gains, insect, p0)
    m = insect.morphology
    L, U = float(m.mean_chord_m), float(m.reference_velocity_m_s)
    Tu = L / U
    T = insect.period_s
    stepper = PhysicsStepper(params, initial_state(params, body_pitch_rad=0.0), samples_per_stroke=samples_per_stroke,
                             max_position_deviation_m=1e3, max_attitude_deviation_rad=10.0, wing_wrenches=False)

    def state(z, u):
        q = quat_mul(q0, quat_exp(z[3:6]))
        v_B = F.quat_to_R(q).T @ (z[6:9] * U)
        return initial_state(params, u=np.concatenate([u, u]), p_WB_W=p0 + z[0:3] * L, q_WB=q, v_B=v_B,
                             w_WB_B=z[9:12] / Tu)

    def reduced(x):
        q = x[SL.q] / np.linalg.norm(x[SL.q])
        return np.concatenate([(x[SL.p] - p0) / L, quat_log(quat_mul(quat_conj(q0), q)),
                               F.quat_to_R(q) @ x[SL.v] / U, x[SL.w] * Tu])

    def command(z):
        return np.asarray(ctrl.steady_command(_reading(state(z, np.zeros(N_COMMAND)), q0, T)), float)

    def one_stroke(z):
        u = command(z)
        x = state(z, u)
        stepper.x = x.copy()
        stepper.x0 = x.copy()
        stepper.stroke = 0
        stepper.u_prev = u.copy()
        res = stepper.integrate_stroke(u)
        return reduced(res.x[-1]), x, u

    def residual(z):
        return one_stroke(z)[0] - z

    z = np.zeros(12)
    r = residual(z)
    it = 0
    J = None
    if solver == "linearised":
        u0 = command(z)
        gkey = value_key(insect, int(samples_per_stroke), u0, float(step))
        G = _PHYSICS_JACOBIANS.get(gkey) if gkey is not None else None
        if G is None:
            def phi(z_, u_):
                x_ = state(z_, u_)
                stepper.x, stepper.x0, stepper.stroke, stepper.u_prev = x_.copy(), x_.copy(), 0, u_.copy()
                return reduced(stepper.integrate_stroke(u_).x[-1])

            f0 = r + z                     # phi(z, u0): the residual's stroke
            G = np.zeros((12, 12 + N_COMMAND))
            for j in range(12 + N_COMMAND):
                e = np.zeros(12 + N_COMMAND)
                e[j] = step
                G[:, j] = (phi(z + e[:12], u0 + e[12:]) - f0) / step
            _remember(_PHYSICS_JACOBIANS, gkey, G)
        C = np.zeros((N_COMMAND, 12))
        for j in range(12):
            e = np.zeros(12)
            e[j] = step
            C[:, j] = (command(z + e) - u0) / step
        B = G[:, :12] + G[:, 12:] @ C - np.eye(12)
        zl, rl, itl = z.copy(), r.copy(), 0
        while float(np.max(np.abs(rl))) > 0.1 * tol and itl < max_iterations:    # (a margin: cheap strokes)
            dz = np.linalg.lstsq(B, -rl, rcond=1e-10)[0]
            zl = zl + dz
            r_new = residual(zl)
            B = B + np.outer(r_new - rl - B @ dz, dz) / float(dz @ dz)       # Broyden's (good) update
            rl = r_new
            itl += 1
        if float(np.max(np.abs(rl))) <= tol:
            z, r, it = zl, rl, itl                  # converged: the chord loop below does nothing
    while float(np.max(np.abs(r))) > tol and it < max_iterations:
        if J is None or it % 4 == 3:       # the chord method: the Jacobian kept while it converges
            J = np.zeros((12, 12))
            for j in range(12):
                e = np.zeros(12)
                e[j] = step
                J[:, j] = (residual(z + e) - residual(z - e)) / (2 * step)
        z = z + np.linalg.lstsq(J, -r, rcond=1e-10)[0]
        r = residual(z)
        it += 1
    res = float(np.max(np.abs(r)))
    if not (math.isfinite(res) and res <= max(tol, 1e-9)):
        raise ValueError(f"periodic hover: Newton did not converge ({it} iterations, residual {res:.3g}); start the "
                         f"run at rest (start: rest) or check the gains")
    _, x, u = one_stroke(z)
    out = PeriodicHover(x0=x, command=u, reference_p_W_m=p0, reference_q_WB=q0, residual=res, iterations=it)
    _remember(_CACHE, key, out)
    return out
