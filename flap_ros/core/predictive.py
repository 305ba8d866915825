r"""The delay-compensating (predictive) controller law: efference copy + forward model, once per stroke.

Why. The nodes' loop reads states one stroke old and holds one command per stroke, so a command acts
on average 1.5 strokes after the state it came from; no PD of the readings restores the fast DoFs
within the thesis' 10 strokes in that timing (docs/validation.md: 14.3 strokes for any PD cascade on
the canonical plant, 17.6 for any static feedback of the bumblebee's readings). An insect can do what
a PD cannot: predict. This law keeps a copy of the commands it sent (an efference copy) and a forward
model of the hovering insect, predicts the present state from the stroke-old reading, and feeds the
prediction back (the Smith-predictor idea; ``flap-ros design bound --feedback predicted`` is the same
loop, linearised). The sensor delay stays one stroke.

Model (nondimensional, the thesis' units: length ``c_m``, velocity ``U_ref``, time ``c_m/U_ref``)
---------------------------------------------------------------------------------------------
Deviation state ``s = (x, y, z, theta_x, theta_y, theta_z, v_x, v_y, v_z, w_x, w_y, w_z)``
(:data:`flap_ros.control.sampled_loop.STATES`) of a reading from the hover the model was identified
at: position from the reference position (world W, / c_m), attitude ``theta_B = log(q_h^-1 q_WB)``
(body-axis rotation vector from the hover's stroke-boundary attitude ``q_h``), CoM velocity
``(v_W - v_h,W) / U_ref``, body rate ``(w_B - w_h,B) c_m / U_ref``. Command deviation
``du = u - u_h`` from the hover command ``u_h`` (rad, :mod:`flap_ros.core.commands` layout).

Forward model: the per-stroke map of the nodes' physics at that hover, identified by central
differences (:func:`flap_ros.control.sampled_loop.identified_stroke_map`; it includes the wing
inertia, the within-stroke forces and the 0.1 T blending of each command from the one before)::

    s_{n+1} = A s_n + B0 du_n + B1 du_{n-1}

The reading of stroke ``n`` carries ``s_{n-1}`` (one-stroke delay); the commands ``du_{n-1}``,
``du_{n-2}`` are the efference copy. The prediction and the law::

    s_hat_n = s_{n-1} + beta_n c_n,        c_n = (A - I) s_{n-1} + B0 du_{n-1} + B1 du_{n-2}
    u_n = u_h - G s_hat_n                  (G: 5 x 12, any static feedback; limits of section 5.3.3)

Physics forward model (``model.kind: physics_one_stroke``): the prediction is the insect's own nonlinear
dynamics run over the stroke since the reading, from the read body state with the commands the efference
copy holds (:class:`flap_ros.core.internal_model.OneStrokeModel`, the compiled core, about one stroke of
physics per update)::

    s_hat_n = s_{n-1} + beta_n c_n,        c_n = dev(Phi(x_{n-1}; u_{n-2} -> u_{n-1})) - s_{n-1}

It predicts what the linear map leaves out (the second-order couplings of the hover, the aerodynamics'
nonlinearity in large commands); ``A``, ``B0``, ``B1`` stay in the file as its linearisation (the design,
the recursion radius). The model is of the insect ``model.insect`` names (the gains' design insect), not of
the insect flown: another mass or CDAM is model mismatch for it too. Where the physics cannot predict (a
state beyond the integrator's bounds) the linear map does, with a note.

Blend (``fallback``, optional): far from hover the linear model and the feedback designed on it do not
hold (a 10x kick drives them past the wing-command limits, where the prediction from the commands
sent no longer matches, and the loop tumbles). Beyond ``blend_from`` small-kick state scales of the
reading's deviation the command goes over linearly to the thesis PD's (the PD whose hover the model
was identified at, kept in the file), entirely at ``blend_to``, and back as the insect returns: the
law is never worse than the PD where the PD is the better law. The PD runs every stroke (its state
kept current). The deviation that sets the blend is that of the attitude, velocity and rate states,
not of the position: the dynamics, and so the model, are the same at any position, and a position the
PD alone holds off its reference (its steady-state error, 4.4 mm at its periodic hover) must not keep
the law in the PD.

Bounded correction (``prediction.max_correction``): large perturbations leave the linear model's
range, where a wrong prediction can push harder than the reading alone. The correction ``c_n`` is
scaled by ``beta_n = min(1, r / |c_n|_inf)`` (``r`` = ``max_correction``, per nondimensional state
unit, after each state is divided by its ``prediction.state_scale``): within the range the prediction
is the model's, beyond it its size is capped (its direction kept). The efference copy holds the
commands as applied (after the limits), so a saturated stroke is predicted with what the wings did.

Scheduled feedback (``feedback.structure: scheduled``, optional): one gain near hover, another away from
it. A feedback fast enough to restore the fast DoFs within 10 strokes of a small kick drives the commands
beyond the wing limits when the deviation is several small-kick scales (a 10x kick), and its efference-copy
recursion (next paragraph) need not contract. The scheduled law feeds back ``feedback.G`` while the larger
of the reading's and the prediction's deviation (attitude, velocity, rate, in ``prediction.state_scale``) is
below ``feedback.far.blend_from``, ``feedback.far.G`` (a slower, contractive feedback) beyond
``feedback.far.blend_to``, and their linear mix in between; the blend into the PD (above) then works on the
far feedback, measured in ``fallback.state_scale`` (the far design's scales). The prediction counts in the
size because a reading near hover can carry a large predicted change (the efference copy of large commands).

Efference-copy recursion. With the reading frozen (``s_{n-1} = s`` every stroke, as when the sensor
stops changing or the plant does not respond), the law is a recursion on its own past commands::

    du_n = -G (A s + B0 du_{n-1} + B1 du_{n-2})

whose matrix on ``(du_{n-1}, du_{n-2})`` is ``[[-G B0, -G B1], [I, 0]]`` (10 x 10). Its spectral radius
(:func:`efference_recursion_radius`, :meth:`PredictiveGains.recursion_spectral_radius`) below 1 means the
commands settle on their own to :meth:`PredictiveController.steady_command`; above 1 the law's loop is
stable only through the plant's response to the commands. The closed loop with the plant is a separate
property (the design's). Not refused at load (a file may be designed either way); the designs report
it, and ``design tune --law predictive`` keeps it at or below a bound
(:mod:`flap_ros.control.predictive_tuning`).

The hover the model was identified at is in the gains file (``hover``: the stroke-boundary attitude,
velocity, rate and command, and the wingbeat frequency, amplitude, ``c_m``, ``U_ref`` it was made
for); a gains file whose hover does not match the insect (another frequency, amplitude or unit
system: the map's time base and commands would mean something else) is refused with the key named
(:meth:`PredictiveController.from_insect`). Another mass or CDAM is not refused: that is model
mismatch, which the law must tolerate (docs/validation.md measures it).

Interface: the same per-stroke step as :class:`flap_ros.core.controller.HierarchicalPD` (a reading
in, a :class:`~flap_ros.core.controller.ControllerOutput` out, its own state), so every loop
(``LoopController``, the nodes, a fast in-process loop) calls either law once per stroke.

Pure numpy; no ROS import.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np

from flap_ros.core.commands import N_COMMAND, apply_limits
from flap_ros.core.config import ConfigError, field_spec, from_mapping
from flap_ros.core.controller import ControllerLimits, ControllerOutput, NondimUnits, _NO_SAT, begin_update
from flap_ros.core.sensor import quat_conj, quat_log, quat_mul

__all__ = ["N_STATE_REDUCED", "FORWARD_MODELS", "MAX_RECURSION_RADIUS", "efference_recursion_radius", "PredictiveHover", "ForwardModel", "PredictiveFeedback", "PredictionBound",
           "Provenance", "Fallback", "PredictiveGains", "PredictiveController", "reduced_deviation", "model_insect"]

N_STATE_REDUCED = 12

Matrix = tuple[tuple[float, ...], ...]
Vec3 = tuple[float, float, float]

#: default bound of the efference-copy recursion's spectral radius that the designs and tunings keep
#: (module docstring, "Efference-copy recursion"; a margin below 1)
MAX_RECURSION_RADIUS = 0.95

#: the forward models a gains file may name (``model.kind``)
FORWARD_MODELS = ("identified_stroke_map", "physics_one_stroke")

#: relative tolerance of the hover match (frequency, amplitude, units) between gains and insect
HOVER_MATCH_RTOL = 1e-6


@dataclasses.dataclass(frozen=True)
class PredictiveHover:
    """The hover the forward model was identified at (module docstring), SI.

    frequency_hz, phi_amplitude_rad : the insect's trimmed hover kinematics (wingbeat frequency,
    peak-to-peak positional amplitude); mean_chord_m, reference_velocity_m_s : the units ``c_m``,
    ``U_ref``; q_WB : (4,) stroke-boundary attitude (w, x, y, z), world frame; v_WB_W_m_s : (3,)
    stroke-boundary CoM velocity, world frame; w_WB_B_rad_s : (3,) stroke-boundary body rate;
    command_rad : (5,) the command held there (offsets to the trimmed kinematics).
    """

    frequency_hz: float = field_spec(positive=True)
    phi_amplitude_rad: float = field_spec(positive=True)
    mean_chord_m: float = field_spec(positive=True)
    reference_velocity_m_s: float = field_spec(positive=True)
    q_WB: tuple[float, float, float, float] = field_spec()
    v_WB_W_m_s: Vec3 = field_spec()
    w_WB_B_rad_s: Vec3 = field_spec()
    command_rad: tuple[float, float, float, float, float] = field_spec()


@dataclasses.dataclass(frozen=True)
class ForwardModel:
    """The forward model (module docstring).

    kind : ``identified_stroke_map`` (the prediction is ``s_{n+1} = A s_n + B0 du_n + B1 du_{n-1}``) or
        ``physics_one_stroke`` (the nonlinear physics of the insect ``insect`` one stroke ahead,
        :class:`flap_ros.core.internal_model.OneStrokeModel`; ``A``, ``B0``, ``B1`` are then its linearisation
        at the hover, which the design and the efference-copy recursion use);
    A (12, 12), B0 and B1 (12, 5); ``rate_delay_strokes``: the sensor delay it predicts over (one stroke);
    insect : the insect file the physics model is of (``physics_one_stroke``; relative to the gains
        file's folder; None: the shipped bumblebee). Another insect may be flown (model mismatch).
    """

    kind: Literal["identified_stroke_map", "physics_one_stroke"]
    A: Matrix
    B0: Matrix
    B1: Matrix
    rate_delay_strokes: float = field_spec(1.0, positive=True)
    insect: str | None = None


@dataclasses.dataclass(frozen=True)
class FarFeedback:
    """The feedback a ``scheduled`` law goes over to away from hover (module docstring, "Scheduled feedback").

    G : (5, 12) the far feedback; blend_from, blend_to : deviation sizes (``prediction.state_scale`` units, the
    larger of the reading's and the prediction's, attitude, velocity and rate) between which the gain goes over
    linearly from ``feedback.G`` to this ``G``.
    """

    G: Matrix
    blend_from: float = field_spec(positive=True)
    blend_to: float = field_spec(positive=True)

    def __post_init__(self):
        if not self.blend_to > self.blend_from:
            raise ConfigError("", "feedback.far.blend_to", f"must be > blend_from ({self.blend_from})")


@dataclasses.dataclass(frozen=True)
class PredictiveFeedback:
    """``u = u_h - G s_hat``; ``G`` (5, 12), rows the command entries, columns the deviation states.
    ``structure: scheduled`` adds ``far`` (:class:`FarFeedback`): ``G`` near hover, ``far.G`` away from it."""

    structure: Literal["static", "scheduled"]
    G: Matrix
    far: Any = None                 # FarFeedback (structure: scheduled only)

    def __post_init__(self):
        if self.structure == "static" and self.far is not None:
            raise ConfigError("", "feedback.far", "only for structure: scheduled")
        if isinstance(self.far, dict):
            object.__setattr__(self, "far", from_mapping(FarFeedback, self.far, source="", prefix="feedback.far"))
        elif self.far is not None:
            raise ConfigError("", "feedback.far", f"expected a mapping (G, blend_from, blend_to), got {self.far!r}")
        if self.structure == "scheduled" and self.far is None:
            raise ConfigError("", "feedback.far", "missing required key (structure: scheduled needs the far "
                                                  "feedback: G, blend_from, blend_to)")


@dataclasses.dataclass(frozen=True)
class PredictionBound:
    """Bound of the prediction's correction (module docstring).

    state_scale : (12,) nondimensional scale of each deviation state (the correction is measured in it);
    max_correction : largest ``|c / state_scale|_inf`` used as the model gives it (larger ones are
    scaled down to it); ``.inf`` for an unbounded prediction.
    """

    state_scale: tuple[float, ...] = field_spec(positive=True)
    max_correction: float = field_spec(math.inf, positive=True)


@dataclasses.dataclass(frozen=True)
class Fallback:
    """The thesis PD the law blends into far from hover (module docstring, "Blend").

    blend_from, blend_to : deviation sizes ``|s / state_scale|_inf`` of the reading's attitude, velocity and rate (in small-kick state scales)
    between which the command goes over linearly from the predictive law's to the PD's;
    thesis_pd : the PD's gains (the schema of :class:`flap_ros.core.controller.ControllerGains`);
    state_scale : (12,) the scales the blend's deviation is measured in (default ``prediction.state_scale``; a
    scheduled file keeps the far feedback's, so that the far law blends into the PD where it was designed to).
    """

    blend_from: float = field_spec(positive=True)
    blend_to: float = field_spec(positive=True)
    thesis_pd: Any = None
    state_scale: tuple[float, ...] | None = field_spec(None, positive=True)

    def __post_init__(self):
        from flap_ros.core.controller import ControllerGains

        if isinstance(self.thesis_pd, dict):
            pre = "fallback.thesis_pd"
            try:
                object.__setattr__(self, "thesis_pd", from_mapping(ControllerGains, self.thesis_pd, source="", prefix=pre))
            except ConfigError as exc:         # (its cross-field checks name keys of its own file)
                key = exc.key if exc.key.startswith(pre) else f"{pre}.{exc.key}" if exc.key else pre
                raise ConfigError("", key, str(exc).split(": ", 2)[-1]) from None
        if self.thesis_pd is None:
            raise ConfigError("", "fallback.thesis_pd", "missing required key (the PD's gains)")
        if not self.blend_to > self.blend_from:
            raise ConfigError("", "fallback.blend_to", f"must be > blend_from ({self.blend_from})")


@dataclasses.dataclass(frozen=True)
class Provenance:
    """Where a predictive gains file comes from: the command, the plant it was designed on, the date."""

    command: str
    plant: str
    date: str


@dataclasses.dataclass(frozen=True)
class PredictiveGains:
    """Contents of a gains file with ``law: predictive`` (strict schema; module docstring)."""

    law: Literal["predictive"]
    units: Literal["thesis_nondimensional"]
    source: str
    hover: PredictiveHover
    model: ForwardModel
    feedback: PredictiveFeedback
    prediction: PredictionBound
    provenance: Any = None         # Provenance (required; loaded with its dotted key)
    fallback: Any = None           # Fallback or None
    limits: ControllerLimits = dataclasses.field(default_factory=ControllerLimits)

    def __post_init__(self):
        if isinstance(self.provenance, dict):
            object.__setattr__(self, "provenance", from_mapping(Provenance, self.provenance, source="",
                                                                prefix="provenance"))
        if isinstance(self.fallback, dict):
            object.__setattr__(self, "fallback", from_mapping(Fallback, self.fallback, source="", prefix="fallback"))

    def validate(self) -> None:
        if not self.source.strip():
            raise ConfigError("", "source", "must name where the gains come from (non-empty)")
        if self.provenance is None:
            raise ConfigError("", "provenance", "missing required key (command, plant, date)")
        n, m = N_STATE_REDUCED, N_COMMAND
        mats = [("model.A", self.model.A, (n, n)), ("model.B0", self.model.B0, (n, m)),
                ("model.B1", self.model.B1, (n, m)), ("feedback.G", self.feedback.G, (m, n))]
        if self.feedback.far is not None:
            mats.append(("feedback.far.G", self.feedback.far.G, (m, n)))
        for key, M, shape in mats:
            a = _matrix(key, M)
            if a.shape != shape:
                raise ConfigError("", key, f"must be a {shape[0]}x{shape[1]} matrix, got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ConfigError("", key, "has non-finite entries")
        if len(self.prediction.state_scale) != n:
            raise ConfigError("", "prediction.state_scale", f"must have {n} entries, got "
                                                            f"{len(self.prediction.state_scale)}")
        fb = self.fallback
        if fb is not None and fb.state_scale is not None and len(fb.state_scale) != n:
            raise ConfigError("", "fallback.state_scale", f"must have {n} entries, got {len(fb.state_scale)}")
        q = np.array(self.hover.q_WB, float)
        if not abs(np.linalg.norm(q) - 1.0) < 1e-6:
            raise ConfigError("", "hover.q_WB", f"must be a unit quaternion, got norm {np.linalg.norm(q):.6g}")
        lim = self.limits
        if lim.amplitude_min_ratio > lim.amplitude_max_ratio:
            raise ConfigError("", "limits.amplitude_min_ratio",
                              f"must be <= amplitude_max_ratio ({lim.amplitude_max_ratio})")

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B0, B1, G)`` as arrays."""
        return (np.array(self.model.A, float), np.array(self.model.B0, float), np.array(self.model.B1, float),
                np.array(self.feedback.G, float))

    def recursion_spectral_radius(self, feedback: str = "near") -> float:
        """Spectral radius of the efference-copy recursion with the reading frozen (module docstring), of
        ``feedback.G`` (``"near"``) or, for a scheduled file, of ``feedback.far.G`` (``"far"``)."""
        _, B0, B1, G = self.arrays()
        if feedback == "far":
            if self.feedback.far is None:
                raise ValueError("a static feedback has no far feedback")
            G = np.array(self.feedback.far.G, float)
        elif feedback != "near":
            raise ValueError(f"feedback must be 'near' or 'far', got {feedback!r}")
        return efference_recursion_radius(G, B0, B1)


def efference_recursion_radius(G, B0, B1) -> float:
    """Spectral radius of ``du_n = -G (B0 du_{n-1} + B1 du_{n-2}) + const`` (the law with the reading frozen;
    module docstring, "Efference-copy recursion"): the largest eigenvalue modulus of
    ``[[-G B0, -G B1], [I, 0]]``. ``G`` (m, n), ``B0`` and ``B1`` (n, m)."""
    G, B0, B1 = (np.asarray(a, float) for a in (G, B0, B1))
    m = G.shape[0]
    if G.ndim != 2 or B0.shape != (G.shape[1], m) or B1.shape != B0.shape:
        raise ValueError(f"G (m, n) and B0, B1 (n, m) expected, got {G.shape}, {B0.shape}, {B1.shape}")
    M = np.block([[-G @ B0, -G @ B1], [np.eye(m), np.zeros((m, m))]])
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def _matrix(key: str, M) -> np.ndarray:
    try:
        a = np.array(M, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("", key, "must be a matrix of numbers (rows of equal length)") from None
    return a if a.ndim == 2 else a.reshape(0, 0) if a.size == 0 else a.reshape(1, -1) if a.ndim == 1 else a


def predictive_gains_from_mapping(data, source: str = "gains", base_dir=None) -> PredictiveGains:
    """:class:`PredictiveGains` from a mapping, strictly, and validated (errors name the file and the dotted key).

    ``base_dir``: the folder a relative ``model.insect`` is resolved against (the gains file's); the resolved path
    must exist."""
    from pathlib import Path

    try:
        g = from_mapping(PredictiveGains, data, source=source)       # (calls validate)
        g.validate()
    except ConfigError as exc:
        if exc.source == "":
            raise ConfigError(source, exc.key, str(exc).split(": ", 2)[-1]) from None
        raise
    if g.model.insect is not None:
        path = Path(g.model.insect)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        if not path.is_file():
            raise ConfigError(source, "model.insect", f"insect file {str(path)!r} not found")
        g = dataclasses.replace(g, model=dataclasses.replace(g.model, insect=str(path.resolve())))
    return g


def model_insect(gains: PredictiveGains):
    """The insect a ``physics_one_stroke`` model is of (:class:`flap_ros.core.params.InsectParams`)."""
    from flap_ros.core.params import load_insect

    return load_insect(gains.model.insect)


def _size(s: np.ndarray, scale: np.ndarray) -> float:
    """``|s / scale|_inf`` of the attitude, velocity and rate states (not the position: module docstring, "Blend")."""
    return float(np.max(np.abs(s[3:] / scale[3:])))


def _ramp(size: float, lo: float, hi: float) -> float:
    """1 up to ``lo``, 0 from ``hi``, linear in between: the weight of the near-hover law in a blend."""
    return min(1.0, max(0.0, (hi - size) / (hi - lo)))


def reduced_deviation(p_W_m, q_WB, v_W_m_s, w_B_rad_s, p_ref_W_m, hover: PredictiveHover) -> np.ndarray:
    """Deviation state ``s`` (12,) of a reading from the hover (module docstring), nondimensional."""
    L, U = hover.mean_chord_m, hover.reference_velocity_m_s
    s = np.empty(N_STATE_REDUCED)
    s[0:3] = (np.asarray(p_W_m, float) - np.asarray(p_ref_W_m, float)) / L
    s[3:6] = quat_log(quat_mul(quat_conj(np.asarray(hover.q_WB, float)), np.asarray(q_WB, float)))
    s[6:9] = (np.asarray(v_W_m_s, float) - np.asarray(hover.v_WB_W_m_s, float)) / U
    s[9:12] = (np.asarray(w_B_rad_s, float) - np.asarray(hover.w_WB_B_rad_s, float)) * (L / U)
    return s


class PredictiveController:
    """The predictive law (module docstring), SI in and out; the interface of ``HierarchicalPD``.

    Parameters
    ----------
    gains : PredictiveGains
    units : NondimUnits
    hover_amplitude_rad : float
        Peak-to-peak positional amplitude of the trimmed hover (for the limits).
    p_ref_W_m : array_like (3,)
        Position to hold, world frame, m.
    period_s : float, optional
        Stroke period (s), to compare the sensor's delays with the model's.

    State
    -----
    The efference copy (the last two applied commands; before the first, the hover command), the
    last stroke index, consecutive saturated strokes, notes.
    """

    def __init__(self, gains: PredictiveGains, units: NondimUnits, hover_amplitude_rad: float,
                 p_ref_W_m=(0.0, 0.0, 0.0), period_s: float | None = None, internal_model=None):
        gains.validate()
        if gains.model.kind == "physics_one_stroke" and internal_model is None:
            raise ValueError("a physics_one_stroke forward model needs its internal model (OneStrokeModel of the "
                             "gains' insect): build the controller with PredictiveController.from_insect")
        self.internal_model = internal_model if gains.model.kind == "physics_one_stroke" else None
        self.model_failures = 0
        if not (math.isfinite(hover_amplitude_rad) and hover_amplitude_rad > 0):
            raise ValueError(f"hover_amplitude_rad must be finite and > 0, got {hover_amplitude_rad!r}")
        self.gains = gains
        self.units = units
        self.hover_amplitude_rad = float(hover_amplitude_rad)
        self.A, self.B0, self.B1, self.G = gains.arrays()
        self.A_minus_I = self.A - np.eye(N_STATE_REDUCED)
        self.u_h = np.array(gains.hover.command_rad, float)
        self.scale = np.array(gains.prediction.state_scale, float)
        self.max_correction = float(gains.prediction.max_correction)
        self.command_limits = gains.limits.command_limits()
        self.period_s = None if period_s is None else float(period_s)
        self.set_reference(p_ref_W_m)
        self.last_command = self.u_h.copy()
        self.prev_command = self.u_h.copy()
        self.last_stroke: int | None = None
        self.consecutive_saturated = 0
        self.last_correction_scale = 1.0
        self.last_blend = 1.0
        self.notes: list[str] = []
        self._checked_delays = False
        far = gains.feedback.far
        self.G_far = None if far is None else np.array(far.G, float)
        self.schedule = None if far is None else (float(far.blend_from), float(far.blend_to))
        self.last_schedule = 1.0
        self.fallback = None
        fb = gains.fallback
        self.fallback_scale = self.scale if fb is None or fb.state_scale is None else np.array(fb.state_scale, float)
        if fb is not None:
            from flap_ros.core.controller import HierarchicalPD

            self.fallback = HierarchicalPD(fb.thesis_pd, units, hover_amplitude_rad, p_ref_W_m, period_s)

    @classmethod
    def from_insect(cls, gains: PredictiveGains, insect, p_ref_W_m=(0.0, 0.0, 0.0)) -> "PredictiveController":
        """From :class:`flap_ros.core.params.InsectParams`; refuses gains whose ``hover`` was made for another
        wingbeat (frequency, amplitude) or another unit system (``c_m``, ``U_ref``), naming the key."""
        hover = insect.hover()
        m = insect.morphology
        for key, want in (("frequency_hz", float(hover.frequency_hz)), ("phi_amplitude_rad", float(hover.phi_amplitude)),
                          ("mean_chord_m", float(m.mean_chord_m)),
                          ("reference_velocity_m_s", float(m.reference_velocity_m_s))):
            got = float(getattr(gains.hover, key))
            if not abs(got - want) <= HOVER_MATCH_RTOL * abs(want):
                raise ConfigError("", f"hover.{key}", f"{got!r} does not match the insect's {want!r}: the forward "
                                                      f"model was identified on another hover (redesign with "
                                                      f"`flap-ros design pd --law predictive`)")
        model = None
        if gains.model.kind == "physics_one_stroke":
            from flap_ros.core.internal_model import OneStrokeModel

            model = OneStrokeModel(model_insect(gains))
            model.warm_up()                  # its kernels compiled or loaded before the first reading
        return cls(gains, NondimUnits.from_morphology(m), float(hover.phi_amplitude), p_ref_W_m,
                   period_s=insect.period_s, internal_model=model)

    def set_reference(self, p_ref_W_m) -> None:
        """Set the position to hold (world frame, m)."""
        p = np.array(p_ref_W_m, float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"p_ref_W_m must be a finite (3,) vector, got {p_ref_W_m!r}")
        self.p_ref_W_m = p
        if getattr(self, "fallback", None) is not None:
            self.fallback.set_reference(p)

    def check_sensor_delays(self, rate_delay_s: float, position_delay_s: float) -> list[str]:
        """Notes (and returns) a sensor delay other than the one-stroke delay the model predicts over."""
        self._checked_delays = True
        if self.period_s is None:
            return []
        before = len(self.notes)
        d = self.gains.model.rate_delay_strokes
        for what, dl in (("rate", rate_delay_s), ("position", position_delay_s)):
            if abs(dl - d * self.period_s) > 1e-9 * self.period_s:
                self.notes.append(f"sensor {what} delay {dl / self.period_s:.3g} strokes differs from the "
                                  f"{d:.3g} stroke(s) the predictive law's forward model predicts over")
        return self.notes[before:]

    def deviation(self, reading) -> np.ndarray:
        """Deviation state of a :class:`flap_ros.core.sensor.SensorReading` (module docstring)."""
        return reduced_deviation(reading.p_WB_W_m, reading.q_WB, reading.v_WB_W_m_s, reading.w_WB_B_rad_s,
                                 self.p_ref_W_m, self.gains.hover)

    def _correction(self, s: np.ndarray, du1: np.ndarray, du2: np.ndarray, reading) -> np.ndarray:
        """``c_n``: the predicted change of the deviation state over the stroke since the reading."""
        if self.internal_model is not None:
            u1, u2 = self.u_h + du1, self.u_h + du2
            nxt = self.internal_model.predict(reading.p_WB_W_m, reading.q_WB, reading.v_WB_W_m_s,
                                              reading.w_WB_B_rad_s, u2, u1)
            if nxt is not None:
                return reduced_deviation(*nxt, self.p_ref_W_m, self.gains.hover) - s
            self.model_failures += 1
            if self.model_failures == 1:
                self.notes.append("the physics forward model left its bounds; the linear map predicted instead")
        return self.A_minus_I @ s + self.B0 @ du1 + self.B1 @ du2

    def _predict(self, s: np.ndarray, du1: np.ndarray, du2: np.ndarray, reading) -> tuple[np.ndarray, float]:
        c = self._correction(s, du1, du2, reading)
        size = float(np.max(np.abs(c / self.scale)))
        beta = 1.0 if size <= self.max_correction else self.max_correction / size
        return s + beta * c, beta

    def steady_command(self, reading) -> np.ndarray:
        """The command a constant reading settles to (``u_n = u_{n-1} = u_{n-2}``; unlimited), rad (a scheduled file:
        with the gain :meth:`feedback_gain` gives for the reading's deviation taken as its prediction too): solves
        ``du = -G (A s + (B0 + B1) du)`` (the periodic-hover solver's law at a fixed point); with the physics
        model ``du = -G s_hat(s, du, du)``, its prediction of the stroke with ``du`` held."""
        s = self.deviation(reading)
        G, _ = self.feedback_gain(s, s)         # (a scheduled file: the gain of the reading's own size)
        M = np.eye(N_COMMAND) + G @ (self.B0 + self.B1)
        du = np.linalg.solve(M, -G @ (self.A @ s))
        if self.internal_model is not None:        # the same fixed point with the physics' prediction (Newton,
            for _ in range(8):                       # the linear map's Jacobian)
                r = du + G @ (s + self._correction(s, du, du, reading))
                if float(np.max(np.abs(r))) <= 1e-15 * max(1.0, float(np.max(np.abs(du)))):
                    break
                du = du - np.linalg.solve(M, r)
        return self.u_h + du

    def feedback_gain(self, s: np.ndarray, s_hat: np.ndarray) -> tuple[np.ndarray, float]:
        """``(G, phi)``: the feedback for the reading's deviation ``s`` and its prediction ``s_hat``, and the weight
        ``phi`` of ``feedback.G`` in it. A static file: ``feedback.G``, 1. A scheduled one: ``feedback.G`` up to
        ``far.blend_from`` of the larger of the two deviations' sizes (attitude, velocity and rate, in
        ``prediction.state_scale``), ``far.G`` beyond ``far.blend_to``, linear in between (module docstring)."""
        if self.schedule is None:
            return self.G, 1.0
        phi = _ramp(max(_size(s, self.scale), _size(s_hat, self.scale)), *self.schedule)
        if phi == 1.0:
            return self.G, phi
        if phi == 0.0:
            return self.G_far, phi
        return self.G_far + phi * (self.G - self.G_far), phi

    def _hold(self, reason: str, stroke) -> ControllerOutput:
        nan = np.full(6, np.nan)
        return ControllerOutput(self.last_command.copy(), self.last_command.copy(), _NO_SAT, False,
                                self.consecutive_saturated, 0.0, 0.0, nan, nan, False, reason, stroke)

    def update(self, reading, stroke: int | None = None) -> ControllerOutput:
        """Command for the next stroke from a sensor reading (once per stroke); the contract of
        :meth:`flap_ros.core.controller.HierarchicalPD.update` (``error``: the predicted position and
        attitude deviation (6,), ``error_rate``: the predicted velocity and rate deviation (6,))."""
        held = begin_update(self, reading, stroke)
        if held is not None:
            return held
        vals = [np.asarray(v, float) for v in (reading.q_WB, reading.w_WB_B_rad_s, reading.p_WB_W_m,
                                                 reading.v_WB_W_m_s)]
        if not all(np.all(np.isfinite(v)) for v in vals):
            return self._hold("non-finite sensor reading", stroke)
        if not self._checked_delays:
            self.check_sensor_delays(reading.rate_delay_s, reading.position_delay_s)
        s = self.deviation(reading)
        s_hat, beta = self._predict(s, self.last_command - self.u_h, self.prev_command - self.u_h, reading)
        self.last_correction_scale = beta
        G, self.last_schedule = self.feedback_gain(s, s_hat)
        u = self.u_h - G @ s_hat
        if self.fallback is not None:
            fb = self.gains.fallback
            w = _ramp(_size(s, self.fallback_scale), fb.blend_from, fb.blend_to)
            u_pd = self.fallback.update(reading, stroke).command_unlimited
            self.last_blend = w
            if w < 1.0:
                u = w * u + (1.0 - w) * u_pd
        if not np.all(np.isfinite(u)):
            return self._hold("non-finite command from the predictive law", stroke)
        u_applied, sat = apply_limits(u, self.hover_amplitude_rad, self.command_limits)
        self.consecutive_saturated = self.consecutive_saturated + 1 if sat.any else 0
        self.prev_command, self.last_command = self.last_command, u_applied
        return ControllerOutput(u_applied.copy(), u, sat, sat.any, self.consecutive_saturated, 0.0, 0.0,
                                s_hat[0:6].copy(), s_hat[6:12].copy(), True, "", stroke)
