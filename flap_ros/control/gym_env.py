r"""A Gymnasium environment around the nodes' loop: ``gymnasium.make("flap_ros/Hover-v0")``.

Importing this module registers ``flap_ros/Hover-v0`` (or name it in the call:
``gymnasium.make("flap_ros.control.gym_env:flap_ros/Hover-v0")``). One environment step is one wing
stroke of :class:`flap_ros.core.closed_loop.LoopRun`: the same physics (compiled CDAM wing-body
dynamics), the same delayed haltere and vision readings and the same perturbations as the ROS nodes
and :func:`flap_ros.core.closed_loop.run_closed_loop`; the agent takes the controller's place.

Observation (float64, 18): what the controller node receives at the stroke boundary ``n T`` and what it
sent last, i.e. the stroke-old readings of ``/flap/haltere`` and ``/flap/vision`` (``msg_docs/``):
``w_B`` (3, sensed body rate, rad/s, delayed one stroke by default, with the scenario's noise and
bias), ``q_WB`` (4, orientation integrated from the sensed rate, w x y z), ``p_W`` (3, delayed vision
position, m; the run starts on the periodic hover near the origin, or at rest at it), ``v_W`` (3, delayed velocity, m/s), then the last
applied command (5, rad, :mod:`flap_ros.core.commands` layout).

Action (float64, 5): the wing-kinematics offsets of one stroke, ``(amplitude, mean_positional,
amplitude_rl, mean_feathering_rl, mean_feathering)`` in rad, blended in over 0.1 T (section 5.2.2).
The box is the controller's limits (section 5.3.3: each wing's amplitude within ``[0.1, 1.2]`` of hover,
``|dphi_mean| <= 20 deg``; the optional limits of the gains file, else :data:`DEFAULT_FEATHERING_BOUND_DEG`
for the two feathering inputs); every action then goes through
:func:`flap_ros.core.commands.apply_limits` exactly as the PD's law output does, so an action outside
the box is limited as the controller would limit it.

Reward of a stroke (documented, dimensionless)::

    r = -( |p - p_0|^2 / c_m^2 + angle(q_0^-1 q)^2 ) - w_P * P_+ / (m g U_ref)

with the true state at the stroke's end (``p_0``, ``q_0`` the initial hover pose), ``c_m`` the mean chord,
``P_+`` the stroke-mean positive actuator power of both wings (``StrokeResult.power_positive_mean_W``),
``m g U_ref`` the weight times the thesis' reference velocity, ``w_P`` = ``power_weight`` (default
:data:`DEFAULT_POWER_WEIGHT`). Termination: the physics' divergence bounds (position deviation,
attitude deviation, the integrator's rate bounds; :class:`flap_ros.core.physics_stepper.Divergence`)
with the reward :data:`DIVERGENCE_REWARD` (the observation of that step: zeros and the last command, the
reason in ``info["divergence"]``); truncation after ``strokes`` strokes.

``reset(seed=...)`` seeds the run: the scenario seed (sensor noise, turbulence) and, with
``random_kick`` (default for Hover-v0), an angular-velocity kick of random direction and magnitude up to
``kick_max_rad_s`` at stroke ``kick_stroke``; the same seed gives the same episode bit for bit.

Vector environment: ``gymnasium.make_vec("flap_ros/Hover-v0", num_envs=N, vectorization_mode="async")``
flies N insects in N worker processes (parallel over the cores, as :mod:`flap_ros.core.batch`).

:class:`ThesisPDPolicy` is the thesis' hierarchical PD as a policy of this observation (the controller
node's core, :class:`flap_ros.core.closed_loop.LoopController`): flown through the environment it
gives :func:`run_closed_loop` bit for bit (``tests/control/test_gym_env.py``).

Pure (gymnasium + the core); no ROS import.
"""
from __future__ import annotations

import math

import gymnasium
import numpy as np
from gymnasium import spaces

from flap_ros.core.commands import N_COMMAND, apply_limits
from flap_ros.core.lockstep import stroke_stamp_ns

__all__ = ["HoverEnv", "ThesisPDPolicy", "ENV_ID", "DEFAULT_POWER_WEIGHT", "DIVERGENCE_REWARD",
           "DEFAULT_FEATHERING_BOUND_DEG", "N_OBS"]

ENV_ID = "flap_ros/Hover-v0"
DEFAULT_POWER_WEIGHT = 0.1
DIVERGENCE_REWARD = -100.0
DEFAULT_FEATHERING_BOUND_DEG = 20.0
N_OBS = 3 + 4 + 3 + 3 + N_COMMAND


class HoverEnv(gymnasium.Env):
    """The bumblebee's hover, one stroke per step (module docstring).

    Parameters
    ----------
    scenario : Scenario, name or path
        Perturbations, sensor and gains file (default ``hover``).
    strokes : int, optional
        Episode length (default the scenario's).
    insect : InsectParams or path, optional
    gains : ControllerGains, optional
        For the action box (its limits) and :class:`ThesisPDPolicy`; default the scenario's.
    random_kick : bool
        Add a seeded random angular-velocity kick at ``kick_stroke`` on reset.
    kick_stroke : float
    kick_max_rad_s : float
    power_weight : float
    samples_per_stroke, wind_samples_per_stroke, lookahead_strokes : int
    max_position_deviation_m, max_attitude_deviation_rad : float
        The divergence bounds (termination).
    start : {'periodic', 'rest'}, optional
        Where each episode starts (default the scenario's, as :func:`~flap_ros.core.closed_loop.run_closed_loop`:
        the periodic hover of the PD with ``gains``).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario="hover", strokes: int | None = None, insect=None, gains=None,
                 random_kick: bool = False, kick_stroke: float = 5.0, kick_max_rad_s: float = 5.0,
                 power_weight: float = DEFAULT_POWER_WEIGHT, samples_per_stroke: int = 10,
                 wind_samples_per_stroke: int = 20, lookahead_strokes: int = 4,
                 max_position_deviation_m: float = 1.0, max_attitude_deviation_rad: float = 2.0,
                 start: str | None = None):
        from flap_ros.core.closed_loop import loop_start
        from flap_ros.core.controller import load_controller_gains
        from flap_ros.core.periodic_hover import resolve_start
        from flap_ros.core.params import load_insect
        from flap_ros.core.scenario import load_scenario

        self.scenario = scenario if hasattr(scenario, "events") else load_scenario(scenario)
        self.insect = insect if hasattr(insect, "morphology") else load_insect(insect)
        self.gains = gains if gains is not None else load_controller_gains(self.scenario.gains_path())
        self.strokes = int(strokes if strokes is not None else self.scenario.strokes)
        if self.strokes < 1:
            raise ValueError(f"strokes must be >= 1, got {strokes!r}")
        for name, v in (("kick_stroke", kick_stroke), ("kick_max_rad_s", kick_max_rad_s),
                        ("power_weight", power_weight)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        self.random_kick = bool(random_kick)
        self.kick_stroke, self.kick_max_rad_s = float(kick_stroke), float(kick_max_rad_s)
        self.power_weight = float(power_weight)
        self.run_options = dict(samples_per_stroke=samples_per_stroke, wind_samples_per_stroke=wind_samples_per_stroke,
                                lookahead_strokes=lookahead_strokes, max_position_deviation_m=max_position_deviation_m,
                                max_attitude_deviation_rad=max_attitude_deviation_rad)
        m = self.insect.morphology
        self.length_m = float(m.mean_chord_m)
        self.power_scale_W = float(m.total_mass_kg) * float(m.gravity_m_s2) * float(m.reference_velocity_m_s)
        from flap_ros.core.controller import HierarchicalPD
        pd = HierarchicalPD.from_insect(self.gains, self.insect)
        self.hover_amplitude_rad = pd.hover_amplitude_rad
        self.command_limits = pd.command_limits
        lim = self.command_limits
        Ph = self.hover_amplitude_rad
        fb = math.radians(DEFAULT_FEATHERING_BOUND_DEG)
        f_rl = lim.feathering_rl_max_rad if lim.feathering_rl_max_rad is not None else fb
        f_m = lim.mean_feathering_max_rad if lim.mean_feathering_max_rad is not None else fb
        span = (lim.amplitude_max_ratio - lim.amplitude_min_ratio) * Ph
        self.action_space = spaces.Box(
            low=np.array([(lim.amplitude_min_ratio - 1.0) * Ph, -lim.mean_positional_max_rad, -span, -f_rl, -f_m]),
            high=np.array([(lim.amplitude_max_ratio - 1.0) * Ph, lim.mean_positional_max_rad, span, f_rl, f_m]),
            dtype=np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(N_OBS,), dtype=np.float64)
        # where every episode starts: as run_closed_loop (the periodic hover of the PD by default)
        self.start = resolve_start(self.scenario, start)
        self.initial, self.reference_pose = loop_start(self.start, self.insect, self.gains, samples_per_stroke,
                                                       self.scenario.controller.enabled)
        self.run = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        from flap_ros.core.closed_loop import LoopRun, scenario_with_seed

        super().reset(seed=seed)
        sc = scenario_with_seed(self.scenario, seed if seed is not None else None)
        self.run = LoopRun(sc, self.insect, initial=self.initial, **self.run_options)
        self.kick = None
        if self.random_kick:
            d = self.np_random.normal(size=3)
            d *= self.kick_max_rad_s * float(self.np_random.uniform()) / max(np.linalg.norm(d), 1e-300)
            t = self.kick_stroke * self.run.period_s
            r = self.run.player.inject_kick(t, np.zeros(3), d, "body")
            if r:
                raise ValueError(f"random kick refused: {r}")
            self.kick = (t, d)
        self.last_command = np.zeros(N_COMMAND)
        self.episode_strokes = 0
        return self._obs(), self._info()

    def step(self, action):
        if self.run is None:
            raise RuntimeError("call reset() before step()")
        if self.run.divergence is not None:
            raise RuntimeError("the episode terminated (divergence): call reset()")
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != (N_COMMAND,):
            raise ValueError(f"action must have {N_COMMAND} components, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        u, sat = apply_limits(a, self.hover_amplitude_rad, self.command_limits)
        self.run.deliver()
        ok = self.run.fly(u)
        self.last_command = u
        self.episode_strokes += 1
        if not ok:
            info = self._info()
            info["divergence"] = str(self.run.divergence)
            return np.concatenate([np.zeros(N_OBS - N_COMMAND), u]), DIVERGENCE_REWARD, True, False, info
        res = self.run.last
        x = res.x[-1]
        st = self.run.stepper
        dp = (x[0:3] - st.x0[0:3]) / self.length_m
        from flap_ros.core.sensor import quat_conj, quat_log, quat_mul
        ang = float(np.linalg.norm(quat_log(quat_mul(quat_conj(st.x0[3:7]), x[3:7]))))
        power = float(res.power_positive_mean_W) / self.power_scale_W
        reward = -(float(dp @ dp) + ang * ang) - self.power_weight * power
        info = self._info()
        info.update(saturation=sat._asdict(), power_positive_mean_W=float(res.power_positive_mean_W))
        truncated = self.episode_strokes >= self.strokes
        return self._obs(), float(reward), False, bool(truncated), info

    # ------------------------------------------------------------------ helpers
    def _obs(self) -> np.ndarray:
        w = self.run.wire
        return np.concatenate([w.w_B_rad_s, w.q_WB, w.p_W_m, w.v_W_m_s,
                               self.last_command]).astype(np.float64)

    def _info(self) -> dict:
        w = self.run.wire
        return {"stroke": self.run.n, "t_ns": None if w is None else int(w.t_ns)}


class ThesisPDPolicy:
    """The hierarchical PD of section 5.3 as a policy of :class:`HoverEnv`'s observation.

    It rebuilds the controller node's input from the observation (the wire reading: stamp ``n T``,
    sensed rate, orientation, vision position and velocity) and runs the controller node's core
    (:class:`flap_ros.core.closed_loop.LoopController`); the action is the PD law's output before the
    limits (the environment applies them, as the controller does).
    """

    def __init__(self, env: HoverEnv):
        from flap_ros.core.closed_loop import LoopController
        base = env.unwrapped
        self.env = base
        self.ctrl = LoopController(base.gains, base.insect, base.scenario.controller.enabled,
                                   reference_pose=base.reference_pose)
        self.ctrl.declare_sensor(base.run.sensor.declaration() if base.run is not None else
                                 {"rate_delay_s": base.scenario.sensor.rate_delay(base.insect.period_s),
                                  "position_delay_s": base.scenario.sensor.position_delay(base.insect.period_s)})
        self.n = 0

    def __call__(self, obs, info=None) -> np.ndarray:
        from flap_ros.core.closed_loop import WireReading
        o = np.asarray(obs, float)
        T = self.env.insect.period_s
        w = WireReading(stroke_stamp_ns(self.n, T), o[0:3].copy(), o[3:7].copy(), o[7:10].copy(), o[10:13].copy())
        out = self.ctrl.on_reading(self.n, w)
        self.n += 1
        return np.asarray(out.command_unlimited, float)


def _register() -> None:
    if ENV_ID not in gymnasium.envs.registry:
        gymnasium.register(id=ENV_ID, entry_point="flap_ros.control.gym_env:HoverEnv",
                           kwargs={"scenario": "hover", "strokes": 200, "random_kick": True})


_register()
