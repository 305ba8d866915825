"""The compiled integrator against the numpy reference, and bit-identical repetition."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core import frames
from flap_ros.core.dynamics import SL, evaluate, initial_state
from flap_ros.core.insect_model import params_from_insect
from flap_ros.core.dynamics_fast import FastDynamics, integrate_fast
from flap_ros.core.hinges import HingeJoint, WingHinges, thesis_passive_case_2_6_2
from flap_ros.core.integrator import integrate
from flap_ros.core.loads import Vacuum

GROUPS = {"p": SL.p, "q": SL.q, "v": SL.v, "w": SL.w, "angles": SL.angles, "rates": SL.rates}


def _rel_state_diff(a, b):
    out = {}
    for name, sl in GROUPS.items():
        scale = max(np.abs(a[:, sl]).max(), 1e-300)
        out[name] = np.abs(a[:, sl] - b[:, sl]).max() / scale
    return out


def _rel(a, b):
    return np.abs(a - b).max() / max(np.abs(a).max(), 1e-300)


class GustX:
    """A spatially uniform 1 - cos gust along world x (m/s), for the compiled path's sampled wind."""

    spatially_uniform = True

    def __call__(self, t, p_W):
        s = min(max(t / 0.01, 0.0), 1.0)
        return np.array([0.4 * 0.5 * (1 - math.cos(2 * math.pi * s)), 0.0, 0.05])


CASES = {
    "free_flight_commands": dict(kw={}, x0={"v_B": (0.1, -0.02, 0.05), "w_WB_B": (1.0, 2.0, -1.0)},
                                 cmds=[[0.1, 0.05, 0.05, 0.02, -0.03], [-0.1, 0.0, -0.05, 0.0, 0.04],
                                       [0.0, -0.1, 0.0, 0.05, 0.0]], u_before=[0.0, 0.1, 0.0, 0.0, 0.0]),
    "passive_feathering": dict(kw={"hinges": WingHinges(eta=HingeJoint.spring(2.61e-6, 5e-10, math.pi / 2),
                                                        theta=HingeJoint.spring(190 * 2.61e-6, 1e-9, 0.0))},
                               x0={}, cmds=None, u_before=None),
    "passive_2_6_2_tethered_wind": dict(kw={"hinges": thesis_passive_case_2_6_2(), "tethered": True,
                                            "wind": [-0.8, 0.2, 0.0]},
                                        x0={"angles": [-1.0, 0.0, 1.5, -1.0, 0.0, 1.5]}, cmds=None, u_before=None),
    "uniform_gust": dict(kw={"wind": GustX()}, x0={}, cmds=None, u_before=None),
    "torque_pulse": dict(kw={"external_wrench_B": lambda t: np.array([0, 0, 0, 2e-7, 0, 0]) * (0.003 <= t < 0.008)},
                         x0={}, cmds=None, u_before=None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_fast_matches_reference(case):
    c = CASES[case]
    par = params_from_insect(n_elements=12, steps_per_stroke=100, **c["kw"])
    x0 = initial_state(par, **c["x0"])
    n = 250
    ref = integrate(par, x0, 0.0, n, c["cmds"], c["u_before"])
    fast = integrate_fast(par, x0, 0.0, n, c["cmds"], c["u_before"])
    np.testing.assert_array_equal(ref.t, fast.t)
    d = _rel_state_diff(ref.x, fast.x)
    assert max(d.values()) < 1e-10, d
    for name in ("nudot", "tau", "tau_active", "aero_wrench_B", "tether_wrench_B", "F_aero_W", "M_aero_W"):
        a, b = getattr(ref, name), getattr(fast, name)
        if np.abs(a).max() > 0:
            assert _rel(a, b) < 1e-10, (name, _rel(a, b))
    for k in ref.power:
        if np.abs(ref.power[k]).max() > 0:
            assert _rel(ref.power[k], fast.power[k]) < 1e-10, k
    assert [s for s in ref.saturation] == [s for s in fast.saturation]
    np.testing.assert_array_equal(ref.commands, fast.commands)


def test_extended_variant_single_evaluations():
    """The extended CDAM's centre of pressure switches edge where the normal velocity reverses, so whole
    trajectories are compared with the (continuous) thesis variant; the extended right-hand side is
    compared here on random states (moving air, no exactly-zero element speeds)."""
    rng = np.random.default_rng(3)
    par = params_from_insect(variant="extended", n_elements=12, wind=[0.3, -0.2, 0.1],
                             hinges=WingHinges(eta=HingeJoint.spring(2.61e-6, 1e-9, math.pi / 2)))
    fd = FastDynamics(par)
    for i in range(5):
        t0 = float(rng.uniform(0, 0.02))
        x = initial_state(par, t0, v_B=rng.normal(size=3) * 0.3, w_WB_B=rng.normal(size=3) * 5,
                          angles=rng.uniform(-1, 1, 6) + [0, 0, 1.5, 0, 0, 1.5], rates=rng.normal(size=6) * 300)
        ev = evaluate(t0, x, None, par)
        tr = fd.integrate(x, t0, 0)
        assert _rel(ev.nudot, tr.nudot[0]) < 1e-12
        assert _rel(ev.M_aero_W, tr.M_aero_W[0]) < 1e-12
        assert _rel(ev.tau, tr.tau[0]) < 1e-12


def test_bit_identical_repetition():
    par = params_from_insect(n_elements=12, hinges=WingHinges(eta=HingeJoint.spring(2.61e-6, 5e-10, math.pi / 2)))
    x0 = initial_state(par, v_B=(0.1, 0.0, 0.0))
    cmds = [[0.1, 0.0, 0.05, 0.0, 0.0], [0.0, 0.1, 0.0, 0.05, 0.0]]
    a = integrate_fast(par, x0, 0.0, 150, cmds)
    b = FastDynamics(par).integrate(x0, 0.0, 150, cmds)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.tau, b.tau)
    r1 = integrate(par, x0, 0.0, 20, cmds)
    r2 = integrate(par, x0, 0.0, 20, cmds)
    assert np.array_equal(r1.x, r2.x) and np.array_equal(r1.tau, r2.tau)


@pytest.mark.parametrize("kind", ["prescribed", "passive_feathering", "extended"])
def test_mass_matrix_memory_gives_the_fresh_bits(kind):
    """The right-hand side keeps the mass matrix of the last hinge angles and rates and uses it again when they
    are the same (dynamics_fast._geometry). An instance that has just evaluated another body state (the same
    hinge angles: same time and commands) or another trajectory gives, to the bit, what a fresh instance gives;
    so do the extended variant (whose added mass moves with the air speed: never kept) and free hinges (whose
    angles are state)."""
    kw = {"prescribed": {}, "passive_feathering": {"hinges": WingHinges(eta=HingeJoint.spring(2.61e-6, 5e-10,
                                                                                              math.pi / 2))},
          "extended": {"variant": "extended", "wind": [0.3, -0.2, 0.1]}}[kind]
    par = params_from_insect(n_elements=12, **kw)
    rng = np.random.default_rng(11)
    used = FastDynamics(par)
    for _ in range(3):
        t = float(rng.uniform(0, 0.02))
        u = np.concatenate([rng.normal(size=5) * 0.05, rng.normal(size=5) * 0.05])
        x1, x2 = (initial_state(par, t, v_B=rng.normal(size=3) * 0.3, w_WB_B=rng.normal(size=3) * 5)
                  for _ in range(2))
        used.f(t, x1, u)
        assert np.array_equal(used.f(t, x2, u), FastDynamics(par).f(t, x2, u))
    x0 = initial_state(par, v_B=(0.1, 0.0, 0.0))
    cmds = [[0.1, 0.0, 0.05, 0.0, 0.0], [0.0, 0.1, 0.0, 0.05, 0.0]]
    used.integrate(initial_state(par, w_WB_B=(0.0, 2.0, 0.0)), 0.003, 40, cmds[::-1])
    a, b = used.integrate(x0, 0.0, 150, cmds), FastDynamics(par).integrate(x0, 0.0, 150, cmds)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.tau, b.tau) and np.array_equal(a.nudot, b.nudot)


def test_stroke_by_stroke_equals_one_call():
    """Integrating one stroke per call (as the lockstep physics node does) gives the same trajectory."""
    par = params_from_insect(n_elements=12, aerodynamics=False)
    fd = FastDynamics(par)
    x0 = initial_state(par, w_WB_B=(0.0, 1.0, 0.0))
    cmds = np.array([[0.1, 0.0, 0.0, 0.0, 0.0], [0.0, 0.1, 0.0, 0.0, 0.0], [0.0, 0.0, 0.1, 0.0, 0.0]])
    N = par.steps_per_stroke
    whole = fd.integrate(x0, 0.0, 3 * N, cmds)
    x = x0
    prev = None
    for m in range(3):
        part = fd.integrate(x, m * par.period_s, N, cmds[m], u_before=prev)
        x = part.final_state
        prev = cmds[m]
    assert _rel(whole.x[-1:], x[None, :]) < 1e-12


def test_unsupported_models_are_refused():
    par = params_from_insect(n_elements=12, wind=lambda t, p: np.array([0.1, 0.0, 0.0]))
    with pytest.raises(TypeError, match="spatially uniform"):
        FastDynamics(par)

    class MyAero(Vacuum):
        pass

    par2 = params_from_insect(aerodynamics=False).replace(aero=MyAero())
    assert isinstance(FastDynamics(par2), FastDynamics)      # a Vacuum subclass is still vacuum

    class Other:
        def wing_loads(self, side, t, v, a, w, wd):
            n = np.asarray(v).shape[0]
            return np.zeros((n, 3)), np.zeros((n, 3))

        def body_loads(self, t, v):
            n = np.asarray(v).shape[0]
            return np.zeros((n, 3)), np.zeros((n, 3))

    with pytest.raises(TypeError, match="Vacuum and CdamAero"):
        FastDynamics(par2.replace(aero=Other()))
    assert frames.SIDES == ("left", "right")


def test_compiled_f_equals_reference_f():
    from flap_ros.core.dynamics import f
    rng = np.random.default_rng(5)
    par = params_from_insect(n_elements=12, wind=[0.3, 0.1, -0.1],
                             hinges=WingHinges(eta=HingeJoint.spring(2.61e-6, 1e-9, math.pi / 2)))
    fd = FastDynamics(par)
    for _ in range(4):
        t = float(rng.uniform(0, 0.03))
        x = initial_state(par, t, v_B=rng.normal(size=3) * 0.3, w_WB_B=rng.normal(size=3) * 5,
                          angles=[0, 0, 1.3, 0, 0, 1.7], rates=[0, 0, 200, 0, 0, -100])
        u = np.concatenate([rng.normal(size=5) * 0.05, rng.normal(size=5) * 0.05])   # blending pair
        a, b = f(t, x, u, par), fd.f(t, x, u)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()


def test_kernels_cached_tells_a_first_run_from_a_cached_one(tmp_path):
    """flap-ros sim says it is compiling when the integrator is not in numba's cache yet: an empty cache
    directory (NUMBA_CACHE_DIR) is a first run; after one integration the kernels are there."""
    import os
    import subprocess
    import sys

    code = ("from flap_ros.core import dynamics_fast as d; print(d.kernels_cached()); "
            "from flap_ros.core.insect_model import params_from_insect; from flap_ros.core.dynamics import initial_state; "
            "p = params_from_insect(steps_per_stroke=20); d.FastDynamics(p).integrate(initial_state(p), 0.0, 2); "
            "print(d.kernels_cached())")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["False", "True"]


def test_hot_loop_runs_without_reference_counting():
    """The RK4 loop and every compiled helper it calls allocate nothing and are compiled without numba's
    reference counting (an allocation added to them fails to compile instead of slowing every stage with
    atomic incref/decref pairs, as the loop's own work arrays once did)."""
    from flap_ros.core import cdam_fast, dynamics_fast as df

    if not cdam_fast._HAS_NRT_FLAG:
        pytest.skip("this numba has no _nrt option")
    hot = [df._integrate_kernel, df._rhs, df._rhs_once, df._check, df._u_pair, df._joint_G, df._commanded,
           df._hinge, df._solve_inplace, df._geometry, df._assemble_wing, df._added_mass_W, df._added_mass_B,
           df._same_bits, df._inertia_blocks, cdam_fast.wing_trig, cdam_fast._R_SW_trig, cdam_fast._omega_rel_trig,
           cdam_fast.element_factors, cdam_fast.wing_sample_loads, cdam_fast.body_sample_loads]
    assert [f.py_func.__name__ for f in hot if f.targetoptions.get("_nrt") is not False] == []


def test_integrate_raw_is_integrate_without_the_trajectory():
    """The stepper's entry gives the kernel's arrays: the same samples as integrate's Trajectory, and on a
    divergence the samples up to the last valid one, as the Trajectory of the error."""
    from flap_ros.core.dynamics_fast import DIAG_LAYOUT
    from flap_ros.core.integrator import IntegrationError, prepare_commands

    par = params_from_insect(n_elements=12)
    fd = FastDynamics(par)
    x0 = initial_state(par, w_WB_B=(0.0, 2.0, 0.0))
    cmds = [[0.05, 0.02, 0.01, 0.0, 0.0], [0.0, 0.0, 0.0, 0.02, 0.01]]
    tr = fd.integrate(x0, 0.0, 150, cmds)
    m0, table, _ = prepare_commands(par, 0.0, 150, cmds)
    T, X, D = fd.integrate_raw(np.array(x0, float), 0.0, 150, m0, table)
    assert np.array_equal(T, tr.t) and np.array_equal(X, tr.x)
    assert np.array_equal(D[:, DIAG_LAYOUT["tau"]], tr.tau)
    assert np.array_equal(D[:, DIAG_LAYOUT["p_aero"]], tr.power["aero"])
    falling = params_from_insect(aerodynamics=False, max_speed_m_s=0.05)   # g reaches it in 5 ms, within the stroke
    with pytest.raises(IntegrationError) as e:
        FastDynamics(falling).integrate_raw(initial_state(falling), 0.0, 150, m0, table)
    Tp, Xp, _ = e.value.raw
    assert 0 < Tp.size < 100 and np.array_equal(Tp, e.value.trajectory.t) and np.array_equal(Xp, e.value.trajectory.x)
