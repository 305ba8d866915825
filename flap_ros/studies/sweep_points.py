"""Point functions for :mod:`flap_ros.studies.sweep` (pure functions of their parameters).

Each returns a flat dict of scalar results; a point that cannot be evaluated raises, and the sweep
records it as failed with the reason.
"""
from __future__ import annotations


def delayed_pd_point(damping: float, delay: float, initial: str = "rate") -> dict:
    """Chapter-4 optimum of one (c+, dt+) point: the map of thesis Fig. 4.8b as a sweep.

    Returns the closed-loop optimum (kp+, lam+, t_CL+) and the restoring time at it, in strokes.
    """
    from flap_ros.control import delayed_pd as dpd

    opt = dpd.closed_loop_optimum(damping, delay)
    if not opt.stable:
        raise ValueError(f"no stabilising PD gains for c+={damping}, dt+={delay}")
    ev = dpd.evaluate(damping, delay, opt.kp, opt.lam, initial=initial)
    return {"kp": opt.kp, "lam": opt.lam, "t_cl": opt.t_cl, "t_rt": ev.t_rt}


def restoring_optimum_point(damping: float, delay: float) -> dict:
    """Restoring-time optimum (section 4.5.3, three equal real parts) of one (c+, dt+) point, with
    the exact delay-equation restoring time at those gains (thesis Fig. 4.8a as a sweep)."""
    from flap_ros.control import delayed_pd as dpd

    opt = dpd.restoring_optimum_constrained(damping, delay)
    if not opt.stable:
        raise ValueError(f"no stable restoring optimum for c+={damping}, dt+={delay}")
    t, X = dpd.simulate_delayed_pd(damping, delay, opt.kp, opt.lam, 60.0 * max(delay, 0.1))[:2]
    x = X[:, 0] if getattr(X, "ndim", 1) == 2 else X
    return {"kp": opt.kp, "lam": opt.lam, "t_rt_pade": opt.t_rt, "t_cl": opt.t_cl,
            "t_rt_exact": float(dpd.restoring_time_from_samples(t, x))}


def cascade_point(rate_delay_strokes: float | None = None, position_delay_strokes: float | None = None,
                  timing: str = "per_stroke", attitude_damping: float = 0.0, position_damping: float = 0.0,
                  slow_target: float = 100.0, evaluations: int = 1500, restarts: int = 12, seed: int = 1,
                  delay: float | None = None, vision_delay: float | None = None) -> dict:
    """Best restoring times of the delayed PD cascade (:mod:`flap_ros.control.cascade_bound`) at one
    haltere delay (strokes; the vision delay the same unless given): ``flap-ros design cascade`` as a
    sweep over the delay, the cascade's analogue of thesis Fig. 4.8c. ``delay`` and ``vision_delay`` are
    the deprecated names of ``rate_delay_strokes`` and ``position_delay_strokes``.

    Returns the worst attitude and position restoring times (strokes) and the gains found.
    """
    from flap_ros.control.cascade_bound import CascadeLoop, cascade_bound

    rate = rate_delay_strokes if rate_delay_strokes is not None else delay
    if rate is None:
        raise ValueError("cascade_point needs rate_delay_strokes")
    pos = position_delay_strokes if position_delay_strokes is not None else vision_delay
    loop = CascadeLoop(timing, rate, rate if pos is None else pos, attitude_damping, position_damping)
    r = cascade_bound(loop, slow_target_strokes=slow_target, evaluations=evaluations, restarts=restarts, seed=seed)
    if r["worst_attitude_strokes"] is None:
        raise ValueError(f"no PD cascade found that restores the attitude at a rate delay of {rate} strokes")
    return {"attitude_strokes": r["worst_attitude_strokes"], "position_strokes": r["worst_position_strokes"],
            **r["gains"], "spectral_radius": r["spectral_radius"]}


def flown_point(rate_delay_strokes: float | None = None, position_delay_strokes: float | None = None,
                kicks: str = "kick_vx,kick_vy,kick_vz,kick_wx,kick_wy,kick_wz", hover_strokes: int = 60,
                after_strokes: int = 150, gains: str | None = None) -> dict:
    """Flown restoring times (strokes) of the nodes' loop at one sensor setting: each kick of ``kicks``
    (comma-separated small-kick scenarios) against the unperturbed hover, as ``design tune`` measures
    them (:func:`flap_ros.control.flown_tuning.flown_restoring`: one batch per point, the kick runs
    branching off the shared hover; on a Dask cluster each task is such a batch). ``gains``: a gains
    YAML (default the shipped one).

    Returns ``{kick}.{dof}`` restoring times (0: the kick does not move that DoF; None: not restored in
    the run) and ``worst_fast`` / ``worst_slow`` (z and attitude / x and y, over every kick; None when one
    of them was not restored).
    """
    from flap_ros.control.flown_tuning import flown_restoring
    from flap_ros.core.config import load_yaml
    from flap_ros.core.controller import default_gains_path

    sensor = {k: v for k, v in (("rate_delay_strokes", rate_delay_strokes),
                                ("position_delay_strokes", position_delay_strokes)) if v is not None}
    g = load_yaml(gains if gains else default_gains_path())
    names = tuple(k.strip() for k in str(kicks).split(",") if k.strip())
    table = flown_restoring(g, names, hover_strokes=int(hover_strokes), after_strokes=int(after_strokes),
                            sensor=sensor or None)
    if table is None:
        raise ValueError(f"a run diverged at rate_delay_strokes={rate_delay_strokes}, "
                         f"position_delay_strokes={position_delay_strokes}")
    out = {f"{k}.{d}": (None if t is None else float(t)) for k, row in table.items() for d, t in row.items()}
    fast = [v for key, v in out.items() if not key.endswith((".x", ".y"))]
    slow = [v for key, v in out.items() if key.endswith((".x", ".y"))]
    worst = lambda v: None if not v or any(x is None for x in v) else max(v)      # noqa: E731
    out["worst_fast"], out["worst_slow"] = worst(fast), worst(slow)
    return out
