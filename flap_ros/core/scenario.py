r"""Scenario timelines from YAML: a run's length, seed, timed perturbations and overrides.

A scenario file (``config/scenarios/<name>.yaml``) is read strictly (unknown, missing, mistyped or
out-of-range values are a :class:`~flap_ros.core.config.ConfigError` naming the file and the dotted
key, e.g. ``events[0].delta_v_m_s``)::

    name: kick_vx                       # the file's stem for shipped scenarios
    description: ...                    # what and why
    source: Thesis Fig. 5.8a ...        # where the case comes from
    strokes: 160                        # run length in wing strokes (> 0)
    seed: 0                             # seeds every random stream of the run (optional, default 0)
    events:                             # timed perturbations (optional)
      - kind: velocity_kick
        at_stroke: 10                   # or at_s: 0.0719 (seconds)
        delta_v_m_s: [0.03, 0.0, 0.0]
        frame: world
    sensor: {...}                       # optional SensorConfig overrides (flap_ros.core.sensor)
    controller: {enabled: true, gains_file: null}   # optional
    insect: null                        # optional insect YAML (path), default the shipped bumblebee
    start: periodic                     # periodic | rest (default: periodic, rest when uncontrolled)

Start. ``periodic`` (the default with the controller enabled): the run starts on the periodic hover of the trimmed, controlled insect
(:mod:`flap_ros.core.periodic_hover`: the stroke-boundary state to which the controlled hover returns
after every stroke, solved by Newton shooting on the one-stroke map), so a perturbation at stroke 10
meets the hover, not a start-up transient. ``rest`` (the default of an uncontrolled run, which has no periodic hover): at rest in
the nominal hover attitude, with the trimmed kinematics (the start-up transient moves x by about 4 mm before the hover settles).

Time. Strokes are the primary unit (``at_stroke``, ``duration_strokes``, ``until_stroke``): the loop
runs in lockstep per stroke and the thesis states its cases in stroke cycles; stroke ``n`` starts at
``n T``. Seconds (``at_s``, ``duration_s``, ``until_s``) are accepted instead, for physical durations
(the 5 ms magnetic pulse). Give at most one of each pair. :meth:`Scenario.timeline` converts with the
insect's period ``T``.

Event kinds (fields besides the times; see :mod:`flap_ros.core.gusts` for the models):

=========================  ==================================================================
``velocity_kick``          ``delta_v_m_s`` (3,), ``frame`` world|body (default world); at_*
``angular_velocity_kick``  ``delta_w_B_rad_s`` (3,) body frame; at_*
``steady_wind``            ``velocity_W_m_s`` (3,) from t = 0
``step_wind``              ``velocity_W_m_s``; at_*, optional until_*
``gust_1cos``              ``amplitude_m_s``, ``direction_W`` (3,); at_*, duration_*
``dryden``                 ``sigma_m_s``, ``length_m``, ``mean_wind_W_m_s`` (3,), optional
                           ``airspeed_m_s``, ``dt_s``; optional at_* (default 0), until_*
``wrench_pulse``           ``force_B_N``, ``torque_B_N_m`` (3,) body frame; at_*, duration_*
=========================  ==================================================================

Files. A path the scenario names (``controller.gains_file``, ``insect``) is looked for as given when absolute, else
relative to the scenario file's folder, then to the working directory; :func:`load_scenario` checks that
it exists and loads, and its error names every place it tried.

Seeds. :meth:`Scenario.seed_for` derives an independent, stable seed per component from the
scenario seed and a name (``'sensor'``, ``'events[2]'``), so adding a noisy sensor does not change
the turbulence of the same seed.

Pure Python + numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
import re
import zlib
from pathlib import Path
from typing import Any, Literal

import numpy as np

from flap_ros.core import durations, gusts
from flap_ros.core.config import ConfigError, field_spec, from_mapping, load_yaml
from flap_ros.core.paths import config_dirs
from flap_ros.core.sensor import SensorConfig

__all__ = [
    "Scenario", "ControllerOverrides", "EVENT_KINDS", "load_scenario", "list_scenarios", "scenario_dirs",
    "BUMBLEBEE_PERIOD_S", "VelocityKickEvent", "AngularVelocityKickEvent", "SteadyWindEvent",
    "StepWindEvent", "Gust1CosEvent", "DrydenEvent", "WrenchPulseEvent",
]

#: 1 / 139 Hz (Table 2.1): the period used to validate a scenario when no insect period is given
BUMBLEBEE_PERIOD_S = 1.0 / 139.0

Vec3 = tuple[float, float, float]


def _pair(a_name: str, a, b_name: str, b, required: bool, what: str = "time") -> None:
    try:
        durations.check_pair(a_name, a, b_name, b, required=required, what=what)
    except ValueError as exc:
        raise ConfigError("", "", str(exc)) from None


def _time(strokes, seconds, period_s: float, default: float | None = None) -> float | None:
    return durations.seconds(strokes, seconds, period_s, default_s=default)


@dataclasses.dataclass(frozen=True, kw_only=True)
class _At:
    at_stroke: float | None = field_spec(None, nonnegative=True)
    at_s: float | None = field_spec(None, nonnegative=True)

    #: whether a start time is required
    _start_required = True

    def validate(self) -> None:
        _pair("at_stroke", self.at_stroke, "at_s", self.at_s, self._start_required)

    def start_s(self, period_s: float) -> float:
        return _time(self.at_stroke, self.at_s, period_s, 0.0)

    def time_keys(self) -> dict:
        k = "at_stroke" if self.at_stroke is not None else "at_s"
        return {"t_s": k, "t_start_s": k}


@dataclasses.dataclass(frozen=True, kw_only=True)
class VelocityKickEvent(_At):
    """Instantaneous change of the centre-of-mass velocity (m/s), world (default) or body frame."""

    delta_v_m_s: Vec3 = field_spec()
    frame: Literal["world", "body"] = "world"

    def perturbation(self, period_s: float, seed: int):
        return gusts.VelocityKick(self.start_s(period_s), self.delta_v_m_s, self.frame)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AngularVelocityKickEvent(_At):
    """Instantaneous change of the body angular velocity (rad/s, body frame)."""

    delta_w_B_rad_s: Vec3 = field_spec()

    def perturbation(self, period_s: float, seed: int):
        return gusts.AngularVelocityKick(self.start_s(period_s), self.delta_w_B_rad_s)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SteadyWindEvent:
    """Constant wind (m/s, world frame) for the whole run."""

    velocity_W_m_s: Vec3 = field_spec()

    def perturbation(self, period_s: float, seed: int):
        return gusts.SteadyWind(self.velocity_W_m_s)

    def time_keys(self) -> dict:
        return {}


@dataclasses.dataclass(frozen=True, kw_only=True)
class StepWindEvent(_At):
    """Wind (m/s, world) from the start time (until the end time, if given)."""

    velocity_W_m_s: Vec3 = field_spec()
    until_stroke: float | None = field_spec(None, nonnegative=True)
    until_s: float | None = field_spec(None, nonnegative=True)

    def validate(self) -> None:
        super().validate()
        _pair("until_stroke", self.until_stroke, "until_s", self.until_s, False)

    def perturbation(self, period_s: float, seed: int):
        return gusts.StepWind(self.velocity_W_m_s, self.start_s(period_s),
                              _time(self.until_stroke, self.until_s, period_s))

    def time_keys(self) -> dict:
        return {**super().time_keys(), "t_end_s": "until_stroke" if self.until_stroke is not None else "until_s"}



def _check_duration(event) -> None:
    """Exactly one of ``duration_strokes`` / ``duration_s`` (events with a duration)."""
    _pair("duration_strokes", event.duration_strokes, "duration_s", event.duration_s, True, "duration")

@dataclasses.dataclass(frozen=True, kw_only=True)
class Gust1CosEvent(_At):
    """Full-wave 1-cos gust: amplitude (m/s), direction (world), start and duration."""

    amplitude_m_s: float = field_spec(nonnegative=True)
    direction_W: Vec3 = field_spec()
    duration_strokes: float | None = field_spec(None, positive=True)
    duration_s: float | None = field_spec(None, positive=True)

    def validate(self) -> None:
        super().validate()
        _check_duration(self)

    def perturbation(self, period_s: float, seed: int):
        return gusts.OneMinusCosineGust(self.amplitude_m_s, self.direction_W, self.start_s(period_s),
                                        _time(self.duration_strokes, self.duration_s, period_s))

    def time_keys(self) -> dict:
        return {**super().time_keys(),
                "duration_s": "duration_strokes" if self.duration_strokes is not None else "duration_s"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class DrydenEvent(_At):
    """Seeded Dryden turbulence (MIL-F-8785C forms) plus its mean wind; defaults of
    :data:`flap_ros.core.gusts.DRYDEN_DEFAULTS`. Starts at t = 0 unless a start time is given."""

    sigma_m_s: Vec3 = field_spec(gusts.DRYDEN_DEFAULTS["sigma_m_s"], nonnegative=True)
    length_m: Vec3 = field_spec(gusts.DRYDEN_DEFAULTS["length_m"], positive=True)
    mean_wind_W_m_s: Vec3 = field_spec(gusts.DRYDEN_DEFAULTS["mean_wind_W_m_s"])
    airspeed_m_s: float | None = field_spec(None, positive=True)
    dt_s: float = field_spec(gusts.DRYDEN_DEFAULTS["dt_s"], positive=True)
    until_stroke: float | None = field_spec(None, nonnegative=True)
    until_s: float | None = field_spec(None, nonnegative=True)

    _start_required = False

    def validate(self) -> None:
        super().validate()
        _pair("until_stroke", self.until_stroke, "until_s", self.until_s, False)

    def perturbation(self, period_s: float, seed: int):
        return gusts.DrydenTurbulence(self.sigma_m_s, self.length_m, self.mean_wind_W_m_s, self.airspeed_m_s,
                                      self.dt_s, seed, self.start_s(period_s),
                                      _time(self.until_stroke, self.until_s, period_s))

    def time_keys(self) -> dict:
        return {**super().time_keys(), "t_end_s": "until_stroke" if self.until_stroke is not None else "until_s"}


@dataclasses.dataclass(frozen=True, kw_only=True)
class WrenchPulseEvent(_At):
    """Rectangular external force (N) and torque (N m) in the body frame over a duration."""

    force_B_N: Vec3 = field_spec((0.0, 0.0, 0.0))
    torque_B_N_m: Vec3 = field_spec((0.0, 0.0, 0.0))
    duration_strokes: float | None = field_spec(None, positive=True)
    duration_s: float | None = field_spec(None, positive=True)

    def validate(self) -> None:
        super().validate()
        _check_duration(self)

    def perturbation(self, period_s: float, seed: int):
        return gusts.WrenchPulse(self.start_s(period_s), _time(self.duration_strokes, self.duration_s, period_s),
                                 self.force_B_N, self.torque_B_N_m)

    def time_keys(self) -> dict:
        return {**super().time_keys(),
                "duration_s": "duration_strokes" if self.duration_strokes is not None else "duration_s"}


#: ``kind`` in a scenario file -> event class
EVENT_KINDS: dict[str, type] = {
    "velocity_kick": VelocityKickEvent, "angular_velocity_kick": AngularVelocityKickEvent,
    "steady_wind": SteadyWindEvent, "step_wind": StepWindEvent, "gust_1cos": Gust1CosEvent,
    "dryden": DrydenEvent, "wrench_pulse": WrenchPulseEvent,
}


def _load_event(raw: Any, key: str):
    if not isinstance(raw, dict):
        raise ConfigError("", key, f"an event must be a mapping with a 'kind', got {type(raw).__name__}")
    kind = raw.get("kind")
    if kind not in EVENT_KINDS:
        raise ConfigError("", f"{key}.kind", f"{kind!r} is not one of {sorted(EVENT_KINDS)}")
    body = {k: v for k, v in raw.items() if k != "kind"}
    try:
        return from_mapping(EVENT_KINDS[kind], body, source="", prefix=key)
    except ConfigError as exc:
        if exc.key == "":        # cross-field checks raised without a key
            raise ConfigError("", key, exc.message) from None
        raise


@dataclasses.dataclass(frozen=True)
class ControllerOverrides:
    """Controller settings of a scenario.

    Attributes
    ----------
    enabled : bool
        False for an uncontrolled (open-loop hover) run, as the thesis' dotted "uncontrolled" curves.
    gains_file : str or None
        Gains file for this scenario; a relative path is looked for relative to the scenario file, then to the
        working directory (:meth:`Scenario.file_candidates`); default the shipped one.
    """

    enabled: bool = True
    gains_file: str | None = None


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A scenario (module docstring); ``events`` hold the event dataclasses of :data:`EVENT_KINDS`.

    Attributes
    ----------
    name, description, source : str
    strokes : int
        Run length in strokes.
    seed : int
    events : tuple of events
    sensor : SensorConfig
    controller : ControllerOverrides
    insect : str or None
        Insect YAML of the run (a path, resolved as ``gains_file``; :meth:`insect_path`); default the shipped one.
    start : {'periodic', 'rest'} or None
        Initial state (module docstring); None: periodic when the controller is enabled, rest when not
        (:func:`flap_ros.core.periodic_hover.resolve_start`).
    file : str
        The file it was loaded from ('' if built in Python); set by :func:`load_scenario`.
    """

    name: str
    description: str
    source: str
    strokes: int = field_spec(positive=True)
    seed: int = field_spec(0, nonnegative=True)
    events: tuple[Any, ...] = ()
    sensor: Any = None
    controller: ControllerOverrides = dataclasses.field(default_factory=ControllerOverrides)
    insect: str | None = None
    start: Literal["periodic", "rest"] | None = None
    file: str = dataclasses.field(default="", init=False, compare=False)

    def __post_init__(self):
        if not re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9_.-]*", self.name or ""):
            raise ConfigError("", "name", f"must be a plain identifier (letters, digits, _ . -), got {self.name!r}")
        evs = tuple(e if not isinstance(e, dict) else _load_event(e, f"events[{i}]")
                    for i, e in enumerate(self.events))
        for i, e in enumerate(evs):
            if type(e) not in EVENT_KINDS.values():
                raise ConfigError("", f"events[{i}]", f"not an event: {type(e).__name__}")
        object.__setattr__(self, "events", evs)
        s = self.sensor
        if s is None:
            s = SensorConfig()
        elif isinstance(s, dict):
            s = from_mapping(SensorConfig, s, source="", prefix="sensor")
        elif not isinstance(s, SensorConfig):
            raise ConfigError("", "sensor", f"expected a mapping, got {type(s).__name__}")
        object.__setattr__(self, "sensor", s)

    def file_candidates(self, name: str) -> list[Path]:
        """Where a file the scenario names is looked for: as given when absolute, else relative to the
        scenario file's folder, then to the working directory (the rule of every path in a scenario)."""
        p = Path(name).expanduser()
        if p.is_absolute():
            return [p]
        out = [Path(self.file).resolve().parent / p] if self.file else []
        return out + [Path.cwd() / p]

    def gains_path(self) -> Path | None:
        """``controller.gains_file`` resolved by :meth:`file_candidates`: the first that exists (the first
        candidate when none does; :func:`load_scenario` has refused that already). None: the default gains."""
        g = self.controller.gains_file
        if g is None:
            return None
        cands = self.file_candidates(g)
        return next((c for c in cands if c.is_file()), cands[0])

    def insect_path(self) -> Path | None:
        """``insect`` resolved by :meth:`file_candidates` (as :meth:`gains_path`); None: the shipped insect."""
        if self.insect is None:
            return None
        cands = self.file_candidates(self.insect)
        return next((c for c in cands if c.is_file()), cands[0])

    def with_strokes(self, strokes: int | None, period_s: float = BUMBLEBEE_PERIOD_S) -> "Scenario":
        """The scenario cut (or lengthened) to ``strokes`` (None: as it is), checked as a scenario file with that
        length would be: an event that then starts after the end is the same error (naming it), not dropped."""
        if strokes is None or int(strokes) == self.strokes:
            return self
        if int(strokes) < 1:
            raise ValueError(f"strokes must be >= 1, got {strokes!r}")
        sc = dataclasses.replace(self, strokes=int(strokes))
        object.__setattr__(sc, "file", self.file)
        sc.timeline(period_s)
        return sc

    def duration_s(self, period_s: float) -> float:
        """Run length, s."""
        return self.strokes * float(period_s)

    def seed_for(self, component: str) -> int:
        """Stable independent seed (uint32) of a named component (``'sensor'``, ``'events[2]'``)."""
        ss = np.random.SeedSequence([int(self.seed), zlib.crc32(component.encode())])
        return int(ss.generate_state(1)[0])

    def perturbations(self, period_s: float) -> list:
        """The events as :mod:`flap_ros.core.gusts` objects, times in seconds (not validated)."""
        return [e.perturbation(period_s, self.seed_for(f"events[{i}]")) for i, e in enumerate(self.events)]

    def timeline(self, period_s: float,
                 limits: gusts.PerturbationLimits = gusts.PerturbationLimits()) -> gusts.PerturbationTimeline:
        """A :class:`~flap_ros.core.gusts.PerturbationTimeline` of all events for stroke period ``period_s``.

        Raises
        ------
        ConfigError
            Naming the file and ``events[i]`` (and the field where it can) for an event that the
            validation rejects (out of range, zero direction, ...) or that starts after the run ends.
        """
        if not (isinstance(period_s, (int, float)) and math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s must be a finite number > 0, got {period_s!r}")
        tl = gusts.PerturbationTimeline(limits=limits)
        end = self.duration_s(period_s)
        for i, (e, p) in enumerate(zip(self.events, self.perturbations(period_s))):
            key = f"events[{i}]"
            reason = tl.add(p)
            if reason is not None:
                field = reason.split(" ", 1)[0].strip("|")
                field = e.time_keys().get(field, field)
                fields = {f.name for f in dataclasses.fields(e)}
                raise ConfigError(self.file or "<scenario>", f"{key}.{field}" if field in fields else key, reason)
            starts = [t for t in p.breakpoints()[:1]]
            if starts and starts[0] >= end:
                raise ConfigError(self.file or "<scenario>", key,
                                  f"starts at {starts[0]:g} s, after the end of the run ({self.strokes} strokes "
                                  f"= {end:g} s)")
        return tl


def scenario_dirs() -> list[Path]:
    """Where shipped scenarios are looked up: ``scenarios/`` of every config folder
    (:func:`flap_ros.core.paths.config_dirs`), in that order."""
    return [d / "scenarios" for d in config_dirs()]


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios (file stems), sorted."""
    names = set()
    for d in scenario_dirs():
        if d.is_dir():
            names.update(p.stem for p in d.glob("*.yaml"))
    return sorted(names)


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.is_file() or len(p.parts) > 1:
        return p
    for d in scenario_dirs():
        f = d / f"{name_or_path}.yaml"
        if f.is_file():
            return f
    raise ConfigError(str(name_or_path), "", "no such scenario; shipped: " + ", ".join(list_scenarios()))


def load_scenario(name_or_path: str | Path, period_s: float | None = None) -> Scenario:
    """Load a scenario by shipped name (``'kick_vx'``) or by path, strictly, and validate its events.

    Parameters
    ----------
    name_or_path : str or Path
    period_s : float, optional
        Stroke period used to validate the events (default :data:`BUMBLEBEE_PERIOD_S`); the run
        converts again with its insect's period (:meth:`Scenario.timeline`).

    Raises
    ------
    ConfigError
        Naming the file and the dotted key (e.g. ``events[1].at_stroke``, ``sensor.rate_delay_s``).
    """
    path = _resolve(name_or_path)
    data = load_yaml(path)
    try:
        sc = from_mapping(Scenario, data, source=str(path))
    except ConfigError as exc:
        if exc.source == "":
            raise ConfigError(str(path), exc.key, exc.message) from None
        raise
    object.__setattr__(sc, "file", str(path))
    sc.timeline(BUMBLEBEE_PERIOD_S if period_s is None else period_s)
    _check_named_files(sc)
    return sc


def _find_named(sc: Scenario, key: str, name: str) -> Path:
    cands = sc.file_candidates(name)
    found = [c for c in cands if c.is_file()]
    if not found:
        labels = (["as given"] if Path(name).expanduser().is_absolute()
                  else (["relative to the scenario file"] if sc.file else []) + ["relative to the working directory"])
        where = " and ".join(f"{c} ({label})" for c, label in zip(cands, labels))
        raise ConfigError(sc.file or "<scenario>", key, f"no file {name!r}: tried {where}")
    return found[0]


def _check_named_files(sc: Scenario) -> None:
    """Every file the scenario names exists and loads (before any process starts): ConfigError naming the
    key and every place tried (an error inside the named file names that file and its key)."""
    g = sc.controller.gains_file
    if g is not None:
        from flap_ros.core.laws import load_gains

        load_gains(_find_named(sc, "controller.gains_file", g))
    if sc.insect is not None:
        from flap_ros.core.params import load_insect

        load_insect(_find_named(sc, "insect", sc.insect))
