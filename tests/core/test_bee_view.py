"""The display geometry (flap_ros.core.bee_view) and each wing's load (physics_stepper.wing_wrenches_B),
checked against independent facts: the inertia of the drawn ellipsoid, the planform area, mirror symmetry,
the scale about the CoM, and the body model's own load as what the wings leave of the total."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flap_ros.core import bee_view as bv
from flap_ros.core.dynamics import SL
from flap_ros.core.params import load_insect


@pytest.fixture(scope="module")
def shape():
    return bv.BeeShape.from_insect(load_insect(), 30)


def test_body_ellipsoid_has_the_body_inertia_of_table_2_1(shape):
    m = load_insect().morphology
    a, b, c = shape.body_semi_axes_m
    I = m.body_mass_kg / 5 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    assert I == pytest.approx(m.body_inertia_B_kg_m2, rel=1e-12)
    with pytest.raises(ValueError, match="triangle inequality"):
        bv.inertia_ellipsoid_semi_axes(1.0, [1.0, 1.0, 3.0])


def test_wing_triangles_cover_the_planform_area(shape):
    from flap_ros.core.insect_model import wing_geometry

    wg = wing_geometry(load_insect(), 400)          # the converged planform area
    tri = bv.wing_triangles_world(shape, "left", [0.3, 0.1, 1.2], [0.1, -0.2, 0.3], [1, 0, 0, 0])
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert area == pytest.approx(wg.area_m2, rel=0.02)          # 30 strips of a smooth outline


def test_symmetric_angles_give_mirror_wings_and_the_scale_acts_about_the_com(shape):
    ang = [0.4, 0.05, 1.3]
    p = np.array([0.2, 0.0, -0.1])
    left = bv.wing_points_W(shape, "left", ang, p, [1, 0, 0, 0])
    right = bv.wing_points_W(shape, "right", ang, p, [1, 0, 0, 0])
    assert (right - p) * [1, -1, 1] == pytest.approx(left - p, abs=1e-15)
    big = bv.wing_points_W(shape, "left", ang, p, [1, 0, 0, 0], marker_scale=50.0)
    assert big - p == pytest.approx(50.0 * (left - p), rel=1e-12)
    with pytest.raises(ValueError, match="marker_scale"):
        bv.scene(shape, 0.0, p, [1, 0, 0, 0], np.zeros(6), marker_scale=0.0)


def test_force_arrow_is_one_wing_length_per_weight_and_kicks_show_for_one_stroke(shape):
    pert = bv.ActivePerturbations()
    pert.add_kick(0.01, [0.03, 0, 0], [0, 0, 0])
    pert.add_wind(0.0, [0, 0, 0])
    pert.add_wind(0.012, [-0.5, 0, 0])
    q = [math.cos(0.3), 0, 0, math.sin(0.3)]                   # yawed
    sc = bv.scene(shape, 0.011, [0, 0, 0], q, np.zeros(6), aero_force_B=[0, 0, shape.weight_N], perturbations=pert)
    arrows = {a.kind: a for a in sc.arrows}
    assert set(arrows) == {"aero_force", "kick_linear"}
    assert np.linalg.norm(arrows["aero_force"].vector_W) == pytest.approx(shape.wing_length_m, rel=1e-12)
    assert arrows["kick_linear"].vector_W / shape.wing_length_m == pytest.approx([math.cos(0.6), math.sin(0.6), 0])
    later = {a.kind for a in bv.scene(shape, 0.01 + 1.01 * shape.period_s, [0, 0, 0], q, np.zeros(6),
                                      perturbations=pert).arrows}
    assert later == {"wind"}


def test_scene_feed_draws_a_stroke_once_the_next_one_starts(shape):
    feed = bv.SceneFeed(shape, publish_every=1)
    T_ns = shape.period_s * 1e9
    out = []
    for n in range(3):
        for k in range(1, 6):
            t = int(round((n + k / 5) * T_ns))
            out += feed.on_state(t, [0, 0, 0], [1, 0, 0, 0])
            feed.on_joints(t, np.zeros(6))
            feed.on_aero(t, [0, 0, 1e-3])
        if n == 0:
            feed.on_kick(int(round(0.5 * T_ns)), [0.03, 0, 0], [0, 0, 0])   # arrives after the stroke's samples
    assert len(out) == 10                                     # strokes 0 and 1; stroke 2 still held
    kinds = [{a.kind for a in s.arrows} for s in out]
    assert kinds[0] == {"aero_force"} and "kick_linear" in kinds[2]     # the late kick is drawn in stroke 0
    rest = feed.flush()
    assert len(rest) == 5 and not feed.flush()


def test_wing_wrenches_and_the_body_load_sum_to_the_total():
    from flap_ros.core.physics_stepper import PhysicsStepper
    from flap_ros.core.frames import quat_to_R

    sp = PhysicsStepper.from_insect()
    sp.add_kick(0.3 * sp.period_s, [0.5, 0.2, -0.3], [0, 0, 0], "world")     # a moving, asymmetric body
    res = sp.integrate_stroke(np.zeros(5))
    w = res.wing_wrench_B
    assert w.shape == (res.t_s.size, 2, 6)
    aero = sp.params.aero
    for k in range(res.t_s.size):
        x = res.x[k]
        v_air_B = x[SL.v] - quat_to_R(x[SL.q]).T @ np.zeros(3)
        Fb, Mb = (np.asarray(a).reshape(3) for a in aero.body_loads(res.t_s[k], v_air_B[None, :]))
        assert res.aero_wrench_B[k] == pytest.approx(w[k, 0] + w[k, 1] + np.concatenate([Fb, Mb]),
                                                     rel=1e-9, abs=1e-15)
    # the body moves sideways: the wings' loads are no longer mirror images
    assert abs(w[:, 0, 1].mean() + w[:, 1, 1].mean()) > 1e-7


def test_the_trail_keeps_one_point_per_stroke_and_a_fixed_length(shape):
    feed = bv.SceneFeed(shape, trail_length=3)
    T_ns = shape.period_s * 1e9
    scenes = []
    for n in range(6):
        for k in range(1, 3):
            t = int(round((n + k / 2) * T_ns))
            scenes += feed.on_state(t, [n + k / 2, 0, 0], [1, 0, 0, 0])
            feed.on_joints(t, np.zeros(6))
    scenes += feed.flush()
    first, last = scenes[0], scenes[-1]
    assert first.trail_W.shape == last.trail_W.shape == (4, 3)
    assert first.trail_W[:, 0] == pytest.approx([0.5] * 4)                 # the first point, repeated
    assert last.trail_W[:, 0] == pytest.approx([3.0, 4.0, 5.0, 6.0])      # ends of strokes 2-4, then now


def test_a_feed_behind_on_joints_and_forces_still_draws_every_sample_in_order(shape):
    """A busy visualizer's executor may hand it many strokes of states before their joints and forces."""
    feed = bv.SceneFeed(shape)
    T_ns = shape.period_s * 1e9
    stamps = [int(round((n + k / 10) * T_ns)) for n in range(8) for k in range(1, 11)]
    out = []
    for t in stamps:
        out += feed.on_state(t, [t * 1e-9, 0, 0], [1, 0, 0, 0])
    for t in stamps:
        out += feed.on_joints(t, np.zeros(6))
        out += feed.on_aero(t, [0, 0, 1e-3])
    out += feed.drain()
    got = [round(s.t_s * 1e9) for s in out]
    assert got == stamps                                    # every sample, once, in stamp order
    assert all(any(a.kind == "aero_force" for a in s.arrows) for s in out)


def _wing_wrenches_numpy(morph, x, F_aero_W, M_aero_W):
    """The numpy formulation ``wing_wrenches_B`` had before it was compiled (the independent reference)."""
    from flap_ros.core import frames

    out = np.empty((x.shape[0], 2, 6))
    for k, side in enumerate(frames.SIDES):
        a = x[:, SL.angles][:, 3 * k:3 * k + 3]
        R = morph.R_BS @ frames.R_SW(side, a[:, 0], a[:, 1], a[:, 2])
        F = np.einsum("nij,nj->ni", R, F_aero_W[:, k])
        h = frames.hinge_B(side, morph.hinge_left_B_m)
        out[:, k, :3] = F
        out[:, k, 3:] = frames.cross3(h, F) + np.einsum("nij,nj->ni", R, M_aero_W[:, k])
    return out


def _numpy_rounds_as_the_kernel() -> bool:
    """Whether numpy here rounds as the compiled kernel does (checked exactly, with fractions, on random numbers): its
    3 x 3 ``matmul`` as ``fma(a2, b2, fma(a1, b1, a0 b0))`` (OpenBLAS's kernel on a CPU with FMA), ``einsum("nij,nj->ni")``
    as ``(p0 + p2) + p1``, ``sin`` and ``cos`` as the C library's (``math``)."""
    from fractions import Fraction

    rng = np.random.default_rng(7)
    A, B, v = rng.normal(size=(3, 3)), rng.normal(size=(40, 3, 3)), rng.normal(size=(40, 3))
    C, E = A @ B, np.einsum("nij,nj->ni", B, v)

    def fma(a, b, c):
        return float(Fraction(a) * Fraction(b) + Fraction(c))
    a = rng.uniform(-4, 4, 200)
    return (all(C[n, r, c] == fma(A[r, 2], B[n, 2, c], fma(A[r, 1], B[n, 1, c], A[r, 0] * B[n, 0, c]))
                for n in range(40) for r in range(3) for c in range(3))
            and all(E[n, r] == (B[n, r, 0] * v[n, 0] + B[n, r, 2] * v[n, 2]) + B[n, r, 1] * v[n, 1]
                    for n in range(40) for r in range(3))
            and np.array_equal(np.sin(a), [math.sin(t) for t in a]) and np.array_equal(np.cos(a), [math.cos(t) for t in a]))


@pytest.mark.parametrize("n", [1, 3, 10, 4000])
def test_the_compiled_wing_wrenches_give_the_numpy_formulation_s_numbers(n):
    from flap_ros.core.physics_stepper import PhysicsStepper, wing_wrenches_B

    morph = PhysicsStepper.from_insect().params.morphology
    rng = np.random.default_rng(n)
    x = np.zeros((n, 25))
    x[:, SL.angles] = rng.uniform(-3.2, 3.2, (n, 6))
    F, M = rng.normal(0, 1e-3, (n, 2, 3)), rng.normal(0, 1e-5, (n, 2, 3))
    if n > 1:       # exact zeros of both signs (a wing at rest) and angles where the rotation has exact 0 and 1
        half = n // 2
        x[:half, SL.angles] = rng.choice([0.0, -0.0, math.pi / 2, -math.pi, 0.5], size=(half, 6))
        F[:half] = rng.choice([0.0, -0.0, 1e-3, -2e-3], size=(half, 2, 3))
        M[:half] = rng.choice([0.0, -0.0, 1e-5], size=(half, 2, 3))
    ref = _wing_wrenches_numpy(morph, x, F, M)
    got = wing_wrenches_B(morph, x, F, M)
    assert got.shape == (n, 2, 6)
    if _numpy_rounds_as_the_kernel():            # the machines this was written on: the same bits
        assert np.array_equal(got.view(np.uint64), ref.view(np.uint64))
    else:                                        # another BLAS kernel: the same numbers to round-off
        assert got == pytest.approx(ref, rel=1e-12, abs=1e-18)
    # non-contiguous inputs (the stepper's per-wing loads are a slice of the kernel's rows)
    L = np.concatenate([F.reshape(n, 6), M.reshape(n, 6), np.zeros((n, 3))], axis=1)
    again = wing_wrenches_B(morph, x, L[:, :6].reshape(-1, 2, 3), L[:, 6:12].reshape(-1, 2, 3))
    assert np.array_equal(again, got)
