"""The restoring time of a sampled deviation (thesis section 4.5.3): one criterion for every tool.

The restoring time is the last instant at which the deviation's magnitude exceeds a fraction
(:data:`RESTORING_FRACTION`, 5 %, after Elzinga et al. 2012) of its peak, linearly interpolated between the
bracketing samples. The bag analysis (:mod:`flap_ros.bags.metrics`), the delayed-PD theory
(:mod:`flap_ros.control.delayed_pd`), the sampled loop and the cascade bound all measure it here.
"""
from __future__ import annotations

import numpy as np

from flap_ros.core.config import finite_number

__all__ = ["RESTORING_FRACTION", "check_fraction", "crossing_time", "last_exceedance", "restoring_time_from_samples"]

#: restoring-time threshold of section 4.5.3 (fraction of the maximal deviation; Elzinga et al. 2012)
RESTORING_FRACTION = 0.05


def check_fraction(fraction) -> float:
    """``fraction`` as a float in (0, 1), else ValueError."""
    f = finite_number("fraction", fraction)
    if not 0 < f < 1:
        raise ValueError(f"fraction must be in (0, 1), got {f!r}")
    return f


def crossing_time(t0: float, t1: float, a0: float, a1: float, level: float) -> float:
    """Time in [t0, t1] where a line from a0 to a1 crosses ``level`` (a0 > level >= a1)."""
    if a0 == a1:
        return t1
    return t0 + (a0 - level) / (a0 - a1) * (t1 - t0)


def last_exceedance(t, magnitude, threshold: float) -> float | None:
    """Restoring time of a sampled magnitude: the interpolated time where ``magnitude`` last falls below
    ``threshold``; None when it is still above at the last sample."""
    a = np.asarray(magnitude, float)
    above = np.flatnonzero(a > threshold)
    if above.size == 0:
        return float(t[0])
    j = int(above[-1])
    if j >= a.size - 1:
        return None
    return float(crossing_time(t[j], t[j + 1], a[j], a[j + 1], threshold))


def restoring_time_from_samples(t, x, fraction: float = RESTORING_FRACTION) -> float:
    """Restoring time of a sampled signal: last time ``|x|`` exceeds ``fraction * max|x|``.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Increasing sample times.
    x : numpy.ndarray, shape (n,)
        Deviation. The signal must have settled within the threshold by ``t[-1]`` (else ``ValueError``).

    Returns
    -------
    float
        The crossing time, linearly interpolated between the bracketing samples.
    """
    fraction = check_fraction(fraction)
    t = np.asarray(t, float)
    ax = np.abs(np.asarray(x, float))
    if not np.all(np.isfinite(ax)):
        raise ValueError("signal contains non-finite values (diverged?)")
    t_rt = last_exceedance(t, ax, fraction * float(np.max(ax)))
    if t_rt is None:
        raise ValueError("signal has not settled within the threshold by the end of the samples")
    return t_rt
