r"""Fit the CDAM to CFD force time series (thesis section 2.4.1, eq. 2.33-2.34) and validate it.

For each CFD case the blade-element basis forces of eq. 2.21 are evaluated on the case's own
kinematics (mapped by :mod:`flap_ros.fit.cfd_wabbit`), and the six coefficients
[C_T, C_R, C_D, C_rd, A_1, A_2] are the weighted least-squares solution against the CFD's
wing-normal force of both wings over the training wingbeat(s) (eq. 2.34, with trapezoid weights in
time instead of 1000 uniform samples). Cases at the same flight velocity are fitted together; with
cases at several velocities one set is fitted per velocity and a Kriging model interpolates them
(section 2.4.1, Fig. 2.5).

The ``extended`` variant keeps those normal-force coefficients and adds, each by its own linear
least squares: the chordwise force coefficients ``C_tan, C_tan_rot`` against the CFD's chordwise
force, and the
centre-of-pressure parameters ``cp_d0, cp_d1`` (with ``cp_d0 + cp_d1 = 1/2``: mid-chord when broadside)
with the rotational-damping and added-inertia moments
``C_m_rd, C_m_am`` (:mod:`flap_ros.core.cdam`) against the CFD's moment about the span axis through
the pivot, i.e. the feathering axis (``moments_{left,right}wing.t``: moment about the wing's pivot,
global frame, turned into the wing frame here).

Validation (:func:`evaluate`) reports, per wing, r2 of the normal force, of the chordwise force
(extended) and of the feathering-axis moment ``r2_feathering_moment`` (both variants: the thesis
variant applies the force on the axis, so its moment is zero and its r2 is about 0), with the mean
and the peak |moment| of model and CFD (``feathering_moment``).

Everything is evaluated in the case's normalised units (rho = R = f = 1); the coefficients are
dimensionless and carry over to SI unchanged.
"""
from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flap_ros.fit.cfd_wabbit import CfdCase, CfdDataError, load_case
from flap_ros.core import cdam
from flap_ros.core import frames as F

#: centre of pressure at alpha = pi/2, fraction of the chord from either edge (``cp_d0 + cp_d1``)
CP_BROADSIDE = 0.5

DATA_ORIGIN = ("adaptive-cfd/QSM-insects example_CFD_data (commit 6b1ef030), WABBIT solver; "
               "tethered bumblebee BB1, forward flight 2.5 m/s, Engels et al. PRL 2016 kinematics")


@dataclass
class WingSamples:
    """Everything the fit needs for one wing over a set of samples (normalised units)."""

    side: str
    t: np.ndarray          # (n,)
    weights: np.ndarray    # (n,) trapezoid weights (time, periods)
    R_GW: np.ndarray       # (n, 3, 3)
    kin_inputs: tuple      # (v_hinge_air_W, a_hinge_W, omega_W, omegadot_W) each (n, 3)
    omega_rel_W: np.ndarray
    force_W: np.ndarray    # CFD force on the wing in the wing frame (n, 3)
    moment_W: np.ndarray   # CFD moment about the pivot in the wing frame (n, 3)


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Weights w with sum(w f) = trapezoid integral of f over t."""
    w = np.zeros_like(t)
    dt = np.diff(t)
    w[:-1] += dt / 2
    w[1:] += dt / 2
    return w


def wing_samples(case: CfdCase, side: str, mask: np.ndarray) -> WingSamples:
    """Wing-frame kinematics and CFD loads of one wing on the samples selected by ``mask``."""
    w = case.wings[side]
    R_GB = case.R_GB[mask]
    R_BW = w.R_BW[mask]
    R_GW = R_GB @ R_BW
    # tethered: the hinge is at rest, the air moves with the mean flow
    v_air_G = case.air_velocity_G[mask]
    v_hinge_air_W = np.einsum("nji,nj->ni", R_GW, -v_air_G)
    a_hinge_W = np.zeros_like(v_hinge_air_W)
    force_W = np.einsum("nji,nj->ni", R_GW, w.force_G[mask])
    moment_W = np.einsum("nji,nj->ni", R_GW, w.moment_pivot_G[mask])
    t = case.t[mask]
    return WingSamples(side, t, trapezoid_weights(t), R_GW,
                       (v_hinge_air_W, a_hinge_W, w.omega_W[mask], w.omegadot_W[mask]),
                       w.omega_W[mask], force_W, moment_W)


def _basis_sums(geom, s: WingSamples):
    kin = cdam.element_kinematics(geom, *s.kin_inputs)
    basis = cdam.normal_force_basis(geom, kin, 1.0)            # (6, n, N)
    return kin, basis


def fit_normal(geom, samples: list[WingSamples]):
    """Least-squares coefficients of eq. 2.34 over all samples of all wings.

    Returns
    -------
    I : ndarray (6,)
    info : dict with condition numbers and each term's share of the fitted force
    """
    rows, target, weights = [], [], []
    for s in samples:
        _, basis = _basis_sums(geom, s)
        rows.append(basis.sum(axis=2).T)          # (n, 6)
        target.append(s.force_W[:, 2])
        weights.append(s.weights)
    A = np.vstack(rows)
    b = np.concatenate(target)
    w = np.sqrt(np.concatenate(weights))
    Aw, bw = A * w[:, None], b * w
    scale = np.linalg.norm(Aw, axis=0)
    if np.any(scale == 0):
        zero = [cdam.WING_TERMS[i] for i in np.flatnonzero(scale == 0)]
        raise ValueError(f"the CFD case does not excite the term(s) {zero}: cannot fit them")
    I_scaled, *_ = np.linalg.lstsq(Aw / scale, bw, rcond=None)
    I = I_scaled / scale
    terms = np.abs(A * I[None, :])
    mean_abs = (terms * (w ** 2)[:, None]).sum(axis=0)
    info = {
        "condition_number": float(np.linalg.cond(Aw)),
        "condition_number_scaled": float(np.linalg.cond(Aw / scale)),
        "term_share": {k: float(v) for k, v in zip(cdam.WING_TERMS, mean_abs / mean_abs.sum())},
        "samples": int(A.shape[0]),
    }
    return I, info


def fit_extended(geom, samples: list[WingSamples], I: np.ndarray):
    """Chordwise force coefficients, centre of pressure and feathering-axis moments of the extended variant
    (given I): ``C_tan, C_tan_rot`` against the CFD's chordwise force; ``cp_d0, cp_d1, C_m_rd, C_m_am``
    jointly against the CFD's moment about the feathering axis (wing y through the pivot), with the
    centre of pressure held at mid-chord when the wing moves broadside (``cp_d0 + cp_d1 = 1/2``: a flat
    plate at alpha = pi/2 is symmetric fore and aft, and the moment stays continuous where the edge
    meeting the flow switches, which a time-stepping integrator needs)."""
    ax, bx, wx = [], [], []
    am, bm = [], []
    for s in samples:
        kin, basis = _basis_sums(geom, s)
        dF_N = np.tensordot(I, basis, axes=1)
        ax.append(cdam.chordwise_force_basis(geom, kin, 1.0).sum(axis=2).T)     # (n, 2)
        bx.append(s.force_W[:, 0])
        e, g0, g1 = cdam.centre_of_pressure_basis(geom, kin)
        bm_rd, bm_am = cdam.feathering_moment_basis(geom, kin, 1.0)
        # x_cp = e + d0 g0 + (1/2 - d0) g1: mid-chord when broadside (continuous at alpha = pi/2)
        am.append(np.stack([-((g0 - g1) * dF_N).sum(1), bm_rd, bm_am], -1))
        bm.append(s.moment_W[:, 1] + (e * dF_N).sum(1) + 0.5 * (g1 * dF_N).sum(1))
        wx.append(s.weights)
    w = np.sqrt(np.concatenate(wx))
    a = np.vstack(ax) * w[:, None]
    c_tan, *_ = np.linalg.lstsq(a, np.concatenate(bx) * w, rcond=None)
    Am = np.vstack(am) * w[:, None]
    d, *_ = np.linalg.lstsq(Am, np.concatenate(bm) * w, rcond=None)
    return {"C_tan": float(c_tan[0]), "C_tan_rot": float(c_tan[1]), "cp_d0": float(d[0]),
            "cp_d1": float(CP_BROADSIDE - d[0]), "C_m_rd": float(d[1]), "C_m_am": float(d[2])}


def _mean(x, weights):
    return (x * weights.reshape((-1,) + (1,) * (x.ndim - 1))).sum(axis=0) / weights.sum()


def _r2(model, data, weights):
    mean = _mean(data, weights)
    ss_res = float((weights * (model - data) ** 2).sum())
    ss_tot = float((weights * (data - mean) ** 2).sum())
    return 1.0 - ss_res / ss_tot


def _rel(a, b):
    nb = float(np.linalg.norm(b))
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / nb)


def evaluate(geom, coeffs: cdam.WingCoefficients, case: CfdCase, wingbeat: int) -> dict:
    """Validation metrics of one coefficient set on one wingbeat of a case (see module docstring)."""
    mask = case.wingbeat_mask(wingbeat)
    if mask.sum() < 50:
        raise CfdDataError(f"{case.path}: wingbeat {wingbeat} has only {int(mask.sum())} samples (need >= 50)")
    t = case.t[mask]
    wts = trapezoid_weights(t)
    out = {"r2_normal_force": {}, "r2_chordwise_force": {}, "r2_feathering_moment": {}, "feathering_moment": {}}
    F_model = np.zeros((t.size, 3))
    F_cfd = np.zeros((t.size, 3))
    Fn_model = np.zeros((t.size, 3))
    Fn_cfd = np.zeros((t.size, 3))
    P_model = np.zeros(t.size)
    for side in (F.RIGHT, F.LEFT):
        s = wing_samples(case, side, mask)
        loads = cdam.wing_loads(geom, coeffs, *s.kin_inputs, rho=1.0)
        out["r2_normal_force"][side] = _r2(loads.F_W[:, 2], s.force_W[:, 2], wts)
        if coeffs.variant == "extended":
            out["r2_chordwise_force"][side] = _r2(loads.F_W[:, 0], s.force_W[:, 0], wts)
        My_model, My_cfd = loads.M_hinge_W[:, 1], s.moment_W[:, 1]
        out["r2_feathering_moment"][side] = _r2(My_model, My_cfd, wts)
        out["feathering_moment"][side] = {
            "mean_model": float(_mean(My_model, wts)), "mean_cfd": float(_mean(My_cfd, wts)),
            "peak_abs_model": float(np.abs(My_model).max()), "peak_abs_cfd": float(np.abs(My_cfd).max())}
        F_model += np.einsum("nij,nj->ni", s.R_GW, loads.F_W)
        F_cfd += np.einsum("nij,nj->ni", s.R_GW, s.force_W)
        nz = s.R_GW[:, :, 2]
        Fn_model += nz * loads.F_W[:, 2:3]
        Fn_cfd += nz * s.force_W[:, 2:3]
        P_model += cdam.aerodynamic_power(loads, s.omega_rel_W)
    if coeffs.variant != "extended":
        out.pop("r2_chordwise_force")
    P_cfd = case.aero_power[mask]
    mF_model, mF_cfd = _mean(F_model, wts), _mean(F_cfd, wts)
    mFn_model, mFn_cfd = _mean(Fn_model, wts), _mean(Fn_cfd, wts)
    out.update({
        "wingbeat": wingbeat,
        "mean_force_rel_error": _rel(mF_model, mF_cfd),
        "mean_normal_force_rel_error": _rel(mFn_model, mFn_cfd),
        "mean_power_rel_error": abs(float(_mean(P_model, wts)) - float(_mean(P_cfd, wts))) / abs(float(_mean(P_cfd, wts))),
        "mean_force_model_G": mF_model.tolist(),
        "mean_force_cfd_G": mF_cfd.tolist(),
        "mean_normal_force_model_G": mFn_model.tolist(),
        "mean_normal_force_cfd_G": mFn_cfd.tolist(),
        "mean_power_model": float(_mean(P_model, wts)),
        "mean_power_cfd": float(_mean(P_cfd, wts)),
        "r2_power": _r2(P_model, P_cfd, wts),
    })
    return out


def case_geometry(case: CfdCase, n_elements: int):
    """Blade elements of the case's own wing shape (normalised units, R = 1)."""
    from flap_ros.core.wing_geometry import blade_elements, load_fourier_wing

    return blade_elements(load_fourier_wing(case.wing_shape_path), n_elements=n_elements, length_m=1.0)


def velocity_key(case: CfdCase, decimals: int = 3) -> tuple:
    """Flight velocity relative to the air in the body frame (units of R f), rounded, as a group key."""
    v_B = case.R_GB[0].T @ case.flight_velocity_G
    return tuple(np.round(v_B, decimals).tolist())


def fit_cases(case_dirs, train_wingbeats=(2,), test_wingbeats=(3,), report_wingbeats=(1,),
              n_elements: int = 40) -> dict:
    """Fit both variants to one or more CFD cases and validate them.

    Returns a JSON-ready dict: ``models`` {thesis, extended} each with ``coefficients``, ``fit``
    (condition numbers, term shares), ``train``/``test``/``startup`` metric blocks (of the first
    velocity group, averaged over its cases when there are several), plus ``groups`` (one per flight
    velocity) and ``kriging`` (a serialised model when there are >= 2 velocities, else null).
    """
    cases = [load_case(d) for d in case_dirs]
    if not cases:
        raise ValueError("no CFD case given")
    for case in cases:
        for k in tuple(train_wingbeats) + tuple(test_wingbeats):
            if case.wingbeat_mask(k).sum() < 50:
                raise CfdDataError(f"{case.path}: wingbeat {k} has only {int(case.wingbeat_mask(k).sum())} "
                                   f"samples (need >= 50); the case spans t = {case.t[0]:.3f}..{case.t[-1]:.3f}")
    groups: dict = {}
    for case in cases:
        groups.setdefault(velocity_key(case), []).append(case)
    group_results = []
    for key, members in groups.items():
        geoms = [case_geometry(c, n_elements) for c in members]
        samples = []
        pairs = []
        for c, g in zip(members, geoms):
            mask = np.zeros_like(c.t, dtype=bool)
            for k in train_wingbeats:
                mask |= c.wingbeat_mask(k)
            ss = [wing_samples(c, side, mask) for side in (F.RIGHT, F.LEFT)]
            pairs.append((g, ss))
        # one geometry per group is the common case; stack samples per geometry otherwise
        if len({id(g) for g, _ in pairs}) > 1 and not all(np.allclose(pairs[0][0].chord_m, g.chord_m) for g, _ in pairs):
            raise ValueError("cases at one flight velocity must share the wing shape")
        geom = pairs[0][0]
        samples = [s for _, ss in pairs for s in ss]
        I, info = fit_normal(geom, samples)
        ext = fit_extended(geom, samples, I)
        models = {
            "thesis": cdam.WingCoefficients.from_vector(I, "thesis"),
            "extended": cdam.WingCoefficients.from_vector(I, "extended", **ext),
        }
        res = {"flight_velocity_B_hat": list(key), "cases": [str(c.path) for c in members], "models": {}}
        for name, co in models.items():
            blocks = {}
            for label, beats in (("train", train_wingbeats), ("test", test_wingbeats), ("startup", report_wingbeats)):
                evals = [evaluate(geom, co, c, k) for c in members for k in beats if c.wingbeat_mask(k).sum() >= 50]
                if evals:
                    blocks[label] = _average_blocks(evals)
            res["models"][name] = {"coefficients": co.as_dict(), "fit": info, **blocks}
        group_results.append(res)
    kriging = None
    if len(group_results) >= 2:
        from flap_ros.fit.kriging import KrigingModel

        X = np.array([g["flight_velocity_B_hat"] for g in group_results])
        Y = np.array([[g["models"]["thesis"]["coefficients"][k] for k in cdam.WING_TERMS] for g in group_results])
        kriging = {"inputs": "flight_velocity_B_hat", "outputs": list(cdam.WING_TERMS),
                   "model": KrigingModel.fit(X, Y).to_dict()}
    first = group_results[0]
    return {
        "models": first["models"],
        "groups": group_results,
        "kriging": kriging,
        "n_elements": n_elements,
        "train_wingbeats": list(train_wingbeats),
        "test_wingbeats": list(test_wingbeats),
    }


def _average_blocks(blocks: list[dict]) -> dict:
    if len(blocks) == 1:
        return blocks[0]
    out = {}
    for k, v in blocks[0].items():
        if isinstance(v, dict):
            out[k] = _average_blocks([b[k] for b in blocks])
        elif isinstance(v, (int, float)):
            out[k] = float(np.mean([b[k] for b in blocks]))
        else:
            out[k] = v
    return out


def coefficient_file(result: dict, case_dirs, command: str) -> dict:
    """The YAML document written by ``flap-ros cdam fit --out`` (coefficients + provenance)."""
    return {
        "provenance": {
            "written_by": command,
            "written_at": _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat(),
            "cfd_cases": [str(Path(d)) for d in case_dirs],
            "data_origin": DATA_ORIGIN,
            "method": "least squares eq. 2.33-2.34 on the wing-normal CFD force of both wings "
                      "(trapezoid weights), extended terms by separate linear least squares",
            "train_wingbeats": result["train_wingbeats"],
            "test_wingbeats": result["test_wingbeats"],
            "n_elements": result["n_elements"],
            "velocity_dependence": "Kriging over flight velocity" if result["kriging"] else
                                   "none (a single flight velocity was fitted)",
            "flight_velocity_B_hat": result["groups"][0]["flight_velocity_B_hat"],
            "units_note": "coefficients are dimensionless; flight_velocity_B_hat is in units of R f",
        },
        "models": {name: {"coefficients": m["coefficients"],
                          "test": {k: m["test"][k] for k in ("r2_normal_force", "r2_feathering_moment", "mean_force_rel_error",
                                                             "mean_normal_force_rel_error",
                                                             "mean_power_rel_error")} if "test" in m else None}
                   for name, m in result["models"].items()},
        "kriging": result["kriging"],
    }
