"""The controller laws by name: which law a gains file holds, and the per-stroke controller it makes.

A gains file says its law with ``law:`` (absent = ``thesis_pd``):

- ``thesis_pd``: the hierarchical PD of thesis section 5.3 (:mod:`flap_ros.core.controller`,
  :class:`~flap_ros.core.controller.ControllerGains`, :class:`~flap_ros.core.controller.HierarchicalPD`);
- ``predictive``: efference copy + forward model, delay compensated (:mod:`flap_ros.core.predictive`,
  :class:`~flap_ros.core.predictive.PredictiveGains`, :class:`~flap_ros.core.predictive.PredictiveController`).

Both controllers have one interface: ``update(reading, stroke) -> ControllerOutput`` once per stroke
with their own state, ``set_reference``, ``check_sensor_delays``, ``notes``, ``last_command`` and
``steady_command(reading)`` (the command a constant reading settles to; the periodic-hover solver's).

Pure numpy; no ROS import.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from flap_ros.core.config import ConfigError, load_yaml
from flap_ros.core.controller import ControllerGains, HierarchicalPD, default_gains_path, load_controller_gains
from flap_ros.core.predictive import PredictiveController, PredictiveGains, predictive_gains_from_mapping

__all__ = ["LAWS", "load_gains", "gains_from_data", "make_controller", "law_of"]

LAWS = ("thesis_pd", "predictive")


def law_of(gains) -> str:
    """``'thesis_pd'`` or ``'predictive'``."""
    return "predictive" if isinstance(gains, PredictiveGains) else "thesis_pd"


def gains_from_data(data, source: str = "gains", base_dir=None):
    """Gains of either law from a mapping (strict; ``law`` chooses the schema; ``base_dir``: the folder relative
    paths in it are resolved against, the file's)."""
    from flap_ros.core.controller import gains_from_mapping

    law = data.get("law", "thesis_pd") if isinstance(data, Mapping) else "thesis_pd"
    if law not in LAWS:
        raise ConfigError(source, "law", f"unknown law {law!r} (allowed: {', '.join(LAWS)})")
    if law == "predictive":
        return predictive_gains_from_mapping(data, source=source, base_dir=base_dir)
    g = gains_from_mapping(data, source=source)
    try:
        g.validate()
    except ConfigError as exc:
        raise ConfigError(source, exc.key, str(exc).split(": ", 2)[-1]) from None
    return g


def load_gains(path: str | Path | None = None):
    """Strictly load a gains file of either law (default: the shipped thesis-PD gains).

    Raises
    ------
    ConfigError
        Naming the file and the dotted key (as :func:`flap_ros.core.controller.load_controller_gains`; for
        ``predictive``: a model or feedback matrix of the wrong shape, non-finite entries, a missing
        provenance, ...).
    """
    path = Path(path) if path is not None else default_gains_path()
    data = load_yaml(path)
    if isinstance(data, Mapping) and data.get("law", "thesis_pd") == "thesis_pd":
        return load_controller_gains(path)
    return gains_from_data(data, source=str(path), base_dir=path.parent)


def make_controller(gains, insect, p_ref_W_m=(0.0, 0.0, 0.0)):
    """The per-stroke controller of a gains object for an insect (:class:`HierarchicalPD` or
    :class:`PredictiveController`; the latter refuses a hover that does not match the insect)."""
    if isinstance(gains, PredictiveGains):
        return PredictiveController.from_insect(gains, insect, p_ref_W_m)
    if isinstance(gains, ControllerGains):
        return HierarchicalPD.from_insect(gains, insect, p_ref_W_m)
    raise TypeError(f"not a gains object: {type(gains).__name__}")
