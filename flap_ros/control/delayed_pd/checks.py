"""Argument checks and the types shared by the delayed-PD modules (nondimensional units of section 4.2)."""
from __future__ import annotations

from typing import Literal

from flap_ros.bags.signals import check_fraction
from flap_ros.core.config import finite_number

InitialCondition = Literal["rate", "angle"]
History = Literal["constant", "inactive"]


#: ``value`` as a finite float, else ValueError naming ``name``
finite = finite_number


def nonnegative_delay(name: str, value) -> float:
    v = finite(name, value)
    if v < 0:
        raise ValueError(f"{name} (feedback delay) must be >= 0, got {v!r}: a negative delay is acausal")
    return v


def positive_delay(name: str, value) -> float:
    v = nonnegative_delay(name, value)
    if v == 0:
        raise ValueError(f"{name} must be > 0: without feedback delay the gains that minimise the "
                         "closed-loop/restoring time are unbounded (no finite optimum)")
    return v


def _initial(initial: str) -> tuple[float, float]:
    if initial == "rate":
        return 0.0, 1.0
    if initial == "angle":
        return 1.0, 0.0
    raise ValueError(f"initial must be 'rate' (xi(0)=0, xi'(0)=1) or 'angle' (xi(0)=1, xi'(0)=0), "
                     f"got {initial!r}")


def _history(history: str) -> str:
    if history not in ("constant", "inactive"):
        raise ValueError(f"history must be 'constant' or 'inactive', got {history!r}")
    return history


_fraction = check_fraction
