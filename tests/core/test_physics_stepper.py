"""The physics stepper's own paths agree: a stroke without kicks taken from one kernel call equals the same stroke
through the segmented path of strokes with kicks, bit for bit, and the compiled deviation screen never passes a
sample the exact check refuses."""
from __future__ import annotations

import math

import numpy as np

from flap_ros.core.dynamics import SL
from flap_ros.core.dynamics_fast import DIAG_LAYOUT
from flap_ros.core.frames import euler_rpy_to_quat
from flap_ros.core.integrator import stroke_index
from flap_ros.core.lockstep import stroke_start_s
from flap_ros.core.physics_stepper import PhysicsStepper, _first_maybe_out
from flap_ros.core.sensor import quat_conj, quat_log, quat_mul


def test_a_stroke_in_one_kernel_call_equals_the_segmented_path():
    a = PhysicsStepper.from_insect(None, wing_wrenches=True)
    b = PhysicsStepper.from_insect(None, wing_wrenches=True)
    u = np.array([0.01, -0.02, 0.005, 0.003, 0.001])
    for n in range(3):
        ra = a.integrate_stroke(u)                                   # no kick: the one-call path
        t_n = stroke_start_s(n, b.period_s) if n else 0.0
        x_n = b.x.copy()
        table = np.stack([b._clip(b.u_prev), b._clip(u), b._clip(u)])
        rb = b._stroke_with_kicks(n, t_n, table, u, [0, b.steps_per_stroke], {}, [])
        b.x, b.u_prev, b.stroke = rb.x[-1].copy(), u, n + 1
        for f in ("t_s", "x", "tau_N_m", "aero_wrench_B", "power_aero_mean_W", "wing_wrench_B"):
            va, vb = np.asarray(getattr(ra, f)), np.asarray(getattr(rb, f))
            assert va.shape == vb.shape and va.tobytes() == vb.tobytes(), f
        assert ra.power_positive_mean_W == rb.power_positive_mean_W
        assert stroke_index(float(ra.t_s[-1]), a.period_s) == n + 1
        # the powers are the trapezoid means as ndarray.mean computes them, from the kernel's own samples
        _, _, D = b.fd.integrate_raw(x_n, t_n, b.steps_per_stroke, stroke_index(t_n, b.period_s), table)
        pa, pact = D[:, DIAG_LAYOUT["p_aero"]], D[:, DIAG_LAYOUT["p_actuator"]]
        assert (0.5 * (pa[1:] + pa[:-1]).mean(axis=0)).tobytes() == ra.power_aero_mean_W.tobytes()
        pp = np.maximum(pact, 0.0).sum(axis=1)
        assert float(0.5 * (pp[1:] + pp[:-1]).mean()) == ra.power_positive_mean_W


def test_a_stroke_in_one_kernel_call_diverges_as_the_segmented_path_does():
    """Cut by the deviation bound (the check after the stroke) and by the integrator's own bound (inside the kernel,
    here at its first sample): the same place, reason and valid samples either way."""
    from flap_ros.core.physics_stepper import Divergence

    for kw in ({"max_position_deviation_m": 2e-5}, {"max_attitude_deviation_rad": 1e3}):
        got = []
        for path in ("one call", "segments"):
            st = PhysicsStepper.from_insect(None, **kw)
            if "max_attitude_deviation_rad" in kw:        # beyond the integrator's body-rate bound within the stroke
                st.x[SL.w] = [0.0, 0.0, 1.5 * st.params.max_body_rate_rad_s]
            u = np.array([0.3, 0.2, 0.1, 0.0, 0.0])
            try:
                for n in range(40):
                    if path == "one call":
                        st.integrate_stroke(u)
                    else:
                        t_n = stroke_start_s(n, st.period_s) if n else 0.0
                        table = np.stack([st._clip(st.u_prev), st._clip(u), st._clip(u)])
                        r = st._stroke_with_kicks(n, t_n, table, u, [0, st.steps_per_stroke], {}, [])
                        bad = st._check(r.t_s, r.x)
                        if bad is not None:
                            k = bad[0]
                            raise Divergence(float(r.t_s[k]), bad[1], bad[2], bad[3],
                                             r._replace(t_s=r.t_s[:k], x=r.x[:k]) if k else None)
                        st.x, st.u_prev, st.stroke = r.x[-1].copy(), u, n + 1
            except Divergence as exc:
                got.append((exc.t_s, exc.quantity, exc.value, None if exc.partial is None else exc.partial.x.tobytes()))
        assert len(got) == 2 and got[0] == got[1], kw
        assert ("w_WB_B" in got[0][1]) == ("max_attitude_deviation_rad" in kw), got[0]


def test_the_compiled_screen_never_passes_a_sample_the_exact_check_refuses():
    rng = np.random.default_rng(3)
    x0 = np.zeros(25)
    x0[SL.q] = euler_rpy_to_quat(0.1, -0.6, 0.3)
    max_p, max_a = 1.0, 2.0
    X = np.tile(x0, (4000, 1))
    X[:, SL.p] = rng.normal(0.0, 0.6, (4000, 3))
    ang = rng.uniform(0.0, 2.0 * math.pi, 4000)
    axis = rng.normal(size=(4000, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    dq = np.concatenate([np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None] * axis], axis=1)
    X[:, SL.q] = [quat_mul(x0[SL.q], d) for d in dq]
    exact = [k for k in range(4000)
             if np.linalg.norm(X[k, SL.p] - x0[SL.p]) > max_p
             or float(np.linalg.norm(quat_log(quat_mul(quat_conj(x0[SL.q]), X[k, SL.q])))) > max_a]
    assert 100 < len(exact) < 3900
    for k in exact[:200]:              # each refused sample alone, and behind a run of accepted ones
        assert _first_maybe_out(X[k:k + 1], x0, max_p, max_a * (1.0 - 1e-6)) == 0
    inside = np.array([k for k in range(4000) if k not in set(exact)])
    assert _first_maybe_out(np.vstack([X[inside[:50]], X[exact[0]]]), x0, max_p, max_a * (1.0 - 1e-6)) in range(51)
    # at the bounds: a sample just beyond either is flagged, the exact check then decides as a brute-force loop does
    st = PhysicsStepper.from_insect(None, max_position_deviation_m=max_p, max_attitude_deviation_rad=max_a)
    st.x0 = x0.copy()
    edge = np.tile(x0, (4, 1))
    edge[0, 0] += max_p * (1.0 + 4e-16)
    edge[1, 1] += max_p * (1.0 - 4e-16)
    for i, a in ((2, max_a * (1.0 + 1e-12)), (3, max_a * (1.0 - 1e-12))):
        edge[i, SL.q] = quat_mul(x0[SL.q], np.array([math.cos(a / 2), math.sin(a / 2), 0.0, 0.0]))
    for k in range(4):
        assert _first_maybe_out(edge[k:k + 1], x0, max_p, max_a * (1.0 - 1e-6)) == 0, k
        brute = np.linalg.norm(edge[k, SL.p] - x0[SL.p]) > max_p or float(
            np.linalg.norm(quat_log(quat_mul(quat_conj(x0[SL.q]), edge[k, SL.q])))) > max_a
        assert (st._check(np.zeros(1), edge[k:k + 1]) is not None) == brute, k
    mixed = np.vstack([X[inside[:30]], X[exact[:20]]])
    first = next(k for k in range(mixed.shape[0]) if k >= 30 or np.linalg.norm(mixed[k, SL.p] - x0[SL.p]) > max_p
                 or float(np.linalg.norm(quat_log(quat_mul(quat_conj(x0[SL.q]), mixed[k, SL.q])))) > max_a)
    assert st._check(np.zeros(mixed.shape[0]), mixed)[0] == first
    well = [k for k in inside if np.linalg.norm(X[k, SL.p] - x0[SL.p]) < 0.99 * max_p
            and float(np.linalg.norm(quat_log(quat_mul(quat_conj(x0[SL.q]), X[k, SL.q])))) < 0.99 * max_a]
    assert len(well) > 100
    assert _first_maybe_out(X[well], x0, max_p, max_a * (1.0 - 1e-6)) == -1     # well inside: no exact check at all
