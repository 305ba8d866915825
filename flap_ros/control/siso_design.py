"""One delayed-PD loop designed and verified (thesis chapter 4): what ``flap-ros design siso`` reports.

For the loop ``xi'' = -c+ xi' - kp+ [xi(t - dt+) + lam+ xi'(t - dt+)]`` (eq. 4.4, time in stroke periods) it
gathers the closed-loop-time-constant optimum (section 4.3), the restoring-time optima with and without the
three-equal-real-parts constraint (section 4.5.3), the P-only optimum (eq. 4.25-4.26), optionally the
evaluation of given gains, and the verification of both restoring-time optima on the exact delay equation
(method of steps, :func:`flap_ros.control.delayed_pd.simulate_delayed_pd`): the optima are found on the
Pade approximation, and where an overshoot lobe touches the 5 % band the exact restoring time may differ.
"""
from __future__ import annotations

from flap_ros.bags.signals import restoring_time_from_samples
from flap_ros.control import delayed_pd as dpd

__all__ = ["design_siso"]


def design_siso(c: float, dt: float, *, kp: float | None = None, lam: float | None = None,
                initial: dpd.InitialCondition = "rate", history: dpd.History = "constant") -> dict:
    """The report of one SISO design (nondimensional units of section 4.2).

    Parameters
    ----------
    c : float
        Aerodynamic damping ``c+``.
    dt : float
        Feedback delay ``dt+`` in stroke periods, > 0.
    kp, lam : float, optional
        Gains to evaluate as well (both or neither).
    initial, history : str
        Initial condition and history before t = 0 (:mod:`flap_ros.control.delayed_pd`).

    Returns
    -------
    dict
        ``closed_loop`` (kp, lam, t_cl, poles), ``restoring`` (kp, lam, t_rt, t_cl),
        ``restoring_unconstrained`` (kp, lam, t_rt, t_cl), ``p_only`` (kp, t_cl), ``evaluated`` (t_cl, t_rt,
        poles, stable; with ``kp``/``lam``), ``check`` (the exact-DDE restoring time at each restoring
        optimum) and ``input``. Poles are ``[re, im]`` pairs in 1/stroke period.

    Raises
    ------
    ValueError
        Non-finite inputs, a delay that is not positive, only one of ``kp``/``lam``, or an optimum that is
        not stable.
    """
    c = dpd.finite("damping", c)
    dt = dpd.positive_delay("delay", dt)
    if (kp is None) != (lam is None):
        raise ValueError("kp and lam must be given together")
    kw = {"initial": initial, "history": history}
    cl = dpd.closed_loop_optimum(c, dt)
    rc = dpd.restoring_optimum_constrained(c, dt, **kw)
    ru = dpd.restoring_optimum_unconstrained(c, dt, **kw)
    po = dpd.p_only_optimum(c, dt)
    ev = dpd.evaluate(c, dt, kp, lam, **kw) if kp is not None else None
    for label, res in (("restoring-time optimum", rc), ("unconstrained restoring-time optimum", ru),
                       ("P-only optimum", po)):
        if not res.stable:
            raise ValueError(f"{label} is not stable for c+={c}, dt+={dt}")
    result = {
        "closed_loop": {"kp": cl.kp, "lam": cl.lam, "t_cl": cl.t_cl, "poles": dpd.pole_pairs(cl.poles)},
        "restoring": {"kp": rc.kp, "lam": rc.lam, "t_rt": rc.t_rt, "t_cl": rc.t_cl},
        "restoring_unconstrained": {"kp": ru.kp, "lam": ru.lam, "t_rt": ru.t_rt, "t_cl": ru.t_cl},
        "p_only": {"kp": po.kp, "t_cl": po.t_cl},
    }
    if ev is not None:
        result["evaluated"] = {"t_cl": ev.t_cl, "t_rt": ev.t_rt, "poles": dpd.pole_pairs(ev.poles),
                               "stable": bool(ev.stable)}
    check = {}
    for key, res in (("restoring", rc), ("restoring_unconstrained", ru)):
        t, x = dpd.simulate_delayed_pd(c, dt, res.kp, res.lam, 3 * res.t_rt + 5 * dt, **kw, step=dt / 400)
        check[key] = restoring_time_from_samples(t, x[:, 0])
    result["check"] = check
    result["input"] = {"damping": c, "delay": dt, "initial": initial, "history": history,
                       "evaluated_gains": {"kp": kp, "lam": lam}}
    return result
