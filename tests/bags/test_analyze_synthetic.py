"""A synthetic recorded flight with a known analytic response, written by flap_ros' BagWriter.

Not a test module: the bag builder and the analytic references shared by tests/bags/test_analyze*.py
and tests/ros/test_play.py. Messages are serialized with rclpy's serializer (the tests importing
this skip without rclpy); the analysis under test reads them without rclpy.

The flight: stroke period T = 1/139 s, ``samples_per_stroke`` state samples per stroke, a
perturbation at stroke ``kick_stroke`` announced on /flap/applied/velocity_kick. After it,
each DoF follows a closed form (deviation ``s = t - t_p`` seconds after the kick, zero before):

=====  ======================================================  =================================
x      A e^(-sigma s) sin(omega s)   (damped oscillation)      overshoot e^(-sigma pi / omega)
y      the same with other constants
z      A (e^(-s / tau1) - e^(-s / tau2))   (overdamped)         no overshoot, slow tau1
roll   A e^(-sigma s) sin(omega s)
pitch  -45 deg (hover chi = 45 deg nose-up) + a damped oscillation
yaw    a slow ramp that never returns in the record             not restored
=====  ======================================================  =================================

plus, on every DoF, a ripple that is exactly periodic with the stroke (the flapping oscillation).
The references (:func:`reference`) are computed from the closed forms on a fine grid,
independently of the sampled bag and of the code under test.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

T_S = 1.0 / 139.0
HOVER_PITCH_RAD = -math.radians(45.0)   # REP-103 pitch of the 45 deg nose-up hover body
COMMAND_NAMES = ("amplitude", "mean_positional", "amplitude_rl", "mean_feathering_rl", "mean_feathering")
JOINTS = ("left_phi", "left_theta", "left_eta", "right_phi", "right_theta", "right_eta")   # msg_docs/wing_joints.md
TOPIC_TYPES = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/flap/state": "nav_msgs/msg/Odometry",
    "/flap/wing_joints": "sensor_msgs/msg/JointState",
    "/flap/aero_wrench": "geometry_msgs/msg/WrenchStamped",
    "/flap/wing_command": "sensor_msgs/msg/JointState",
    "/flap/stroke_power": "geometry_msgs/msg/Vector3Stamped",
    "/flap/applied/velocity_kick": "geometry_msgs/msg/TwistStamped",
    "/flap/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


def qos_dict(reliability: str = "reliable", durability: str = "volatile", depth: int = 0) -> dict:
    """An offered QoS profile as rosbag2 (version 9) records it (history unknown, as rmw reports it)."""
    inf = {"sec": 9223372036, "nsec": 854775807}
    return {"history": "unknown", "depth": depth, "reliability": reliability, "durability": durability,
            "deadline": dict(inf), "lifespan": dict(inf), "liveliness": "automatic",
            "liveliness_lease_duration": dict(inf), "avoid_ros_namespace_conventions": False}

#: closed-form responses: kind and constants (SI: m, rad, s; sigma, omega in 1/s via strokes)
RESPONSES = {
    "x": ("osc", dict(A=2e-3, sigma=1 / (6 * T_S), omega=2 * math.pi / (20 * T_S))),
    "y": ("osc", dict(A=-1e-3, sigma=1 / (5 * T_S), omega=2 * math.pi / (25 * T_S))),
    "z": ("over", dict(A=1.5e-3, tau1=4 * T_S, tau2=1 * T_S)),
    "roll": ("osc", dict(A=0.2, sigma=1 / (2.5 * T_S), omega=2 * math.pi / (9 * T_S))),
    "pitch": ("osc", dict(A=-0.05, sigma=1 / (3 * T_S), omega=2 * math.pi / (12 * T_S))),
    "yaw": ("ramp", dict(rate=0.01 / T_S)),
}
#: ripple amplitudes (same unit as the DoF), periodic with T
RIPPLE = {"x": 5e-5, "y": 2e-5, "z": 8e-5, "roll": 2e-3, "pitch": 8e-3, "yaw": 1e-3}


def deviation(dof: str, s, time_scale: float = 1.0) -> np.ndarray:
    """Closed-form deviation of ``dof`` at ``s`` seconds after the kick (0 for s < 0).

    ``time_scale`` stretches the response in time (every time constant times it).
    """
    s = np.asarray(s, float) / time_scale
    kind, c = RESPONSES[dof]
    sp = np.clip(s, 0.0, None)
    if kind == "osc":
        d = c["A"] * np.exp(-c["sigma"] * sp) * np.sin(c["omega"] * sp)
    elif kind == "over":
        d = c["A"] * (np.exp(-sp / c["tau1"]) - np.exp(-sp / c["tau2"]))
    else:
        d = c["rate"] * sp
    return np.where(s >= 0, d, 0.0)


def ripple(dof: str, t) -> np.ndarray:
    """Stroke-periodic ripple (two harmonics)."""
    ph = 2 * math.pi * np.asarray(t, float) / T_S
    return RIPPLE[dof] * (np.sin(ph) + 0.3 * np.cos(2 * ph + 0.4))


@dataclass
class Reference:
    """Analytic restoring metrics of one DoF (times in s after the kick)."""

    peak: float
    t_peak: float
    t_restore_s: float | None
    overshoot: float
    tau_s: float | None


def reference(dof: str, t_end_s: float, fraction: float = 0.05, time_scale: float = 1.0) -> Reference:
    """Metrics of the closed form on a fine grid up to ``t_end_s`` after the kick."""
    s = np.linspace(0.0, t_end_s, 2_000_001)
    d = deviation(dof, s, time_scale)
    i = int(np.argmax(np.abs(d)))
    peak = float(d[i])
    above = np.flatnonzero(np.abs(d) > fraction * abs(peak))
    t_rt = None if above[-1] == s.size - 1 else float(s[above[-1]])
    kind, c = RESPONSES[dof]
    if kind == "osc":
        over, tau = math.exp(-c["sigma"] * math.pi / c["omega"]), time_scale / c["sigma"]
    elif kind == "over":
        over, tau = 0.0, time_scale * c["tau1"]
    else:
        over, tau = 0.0, None
    return Reference(peak, float(s[i]), t_rt, over, tau)


@dataclass
class SyntheticFlight:
    """What was written: the bag path and the values needed to check any reader of it."""

    path: Path
    strokes: int
    samples_per_stroke: int
    kick_stroke: int
    t_state_s: np.ndarray
    values: dict                      # dof -> (N,) written (with ripple)
    saturated: dict                   # stroke -> list of saturated command names
    power_w: np.ndarray               # (strokes,)
    command_rad: np.ndarray           # (strokes, 5) applied
    command_unlimited_rad: np.ndarray  # (strokes, 5)
    timeouts_at_stroke: list = field(default_factory=list)
    rejected_at_stroke: list = field(default_factory=list)
    topics: dict = field(default_factory=dict)   # topic -> message count

    @property
    def t_kick_s(self) -> float:
        return self.kick_stroke * T_S

    @property
    def message_count(self) -> int:
        return sum(self.topics.values())


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def _stamp(msg, t_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(t_ns), 1_000_000_000)


def write_synthetic_flight(path, strokes: int = 60, samples_per_stroke: int = 20, kick_stroke: int = 10,
                           topics: tuple | None = None, chunk_size_bytes: int = 16 * 1024,
                           ripple_on: bool = True, offered_qos: dict | None = None,
                           custom_data: dict | None = None, time_scale: float = 1.0,
                           scenario_name: str | None = None) -> SyntheticFlight:
    """Write the synthetic flight bag directory ``path`` (see the module docstring).

    ``topics`` restricts which topics are written (default all of them); ``offered_qos`` gives
    ``{topic: rosbag2 QoS dict}`` recorded as the publishers' offered QoS (default: none recorded);
    ``custom_data`` is the rosbag2 custom_data; ``time_scale`` stretches the responses (see
    :func:`deviation`); ``scenario_name`` goes into the physics' ``run`` diagnostic.
    """
    import pytest

    pytest.importorskip("rclpy")
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from flap_ros.core.frames import euler_rpy_to_quat
    from flap_ros.ros.bag_writer import BagWriter

    def want(topic: str) -> bool:
        return topics is None or topic in topics

    n = strokes * samples_per_stroke + 1
    t = np.arange(n) * (T_S / samples_per_stroke)
    t_p = kick_stroke * T_S
    base = {"x": 0.0, "y": 0.0, "z": 0.0, "roll": 0.0, "pitch": HOVER_PITCH_RAD, "yaw": 0.0}
    values = {d: base[d] + deviation(d, t - t_p, time_scale) + (ripple(d, t) if ripple_on else 0.0)
              for d in base}
    q = euler_rpy_to_quat(values["roll"], values["pitch"], values["yaw"])    # (N, 4) w, x, y, z
    sat = {kick_stroke: ["amplitude"], kick_stroke + 1: ["amplitude"], kick_stroke + 2: ["mean_positional"]}
    k = np.arange(strokes)
    power = 1e-3 * (1.0 + 0.05 * np.sin(2 * math.pi * k / 17.0)) + 2e-4 * np.isin(k, list(sat))
    unl = np.zeros((strokes, 5))
    unl[:, 0] = 0.02 * np.exp(-np.clip(k - kick_stroke, 0, None) / 3.0) * (k >= kick_stroke)
    unl[:, 1] = -0.01 * (k >= kick_stroke) * np.exp(-np.clip(k - kick_stroke, 0, None) / 5.0)
    unl[:, 2] = 0.003 * np.sin(k / 3.0)
    unl[:, 3] = -0.002 * np.cos(k / 4.0)
    cmd = unl.copy()
    for s_idx, names in sat.items():
        for name in names:
            cmd[s_idx, COMMAND_NAMES.index(name)] *= 0.5
    timeouts, rejected = [kick_stroke + 15], [kick_stroke + 25]
    counts: dict[str, int] = {}

    def put(bag, topic, msg, t_ns):
        bag.write(topic, msg, log_time_ns=t_ns)
        counts[topic] = counts.get(topic, 0) + 1

    path = Path(path)
    with BagWriter(path, chunk_size_bytes=chunk_size_bytes, flush_interval_s=None,
                   custom_data=custom_data) as bag:
        for topic, qos in (offered_qos or {}).items():
            if want(topic):
                bag.add_topic(topic, TOPIC_TYPES[topic], offered_qos_profiles=[qos])
        # events by time: interleave like a recorder would
        events = []
        for i in range(n):
            events.append((_ns(t[i]), 0, "state", i))
        for s_idx in range(strokes):
            events.append((_ns(s_idx * T_S), 1, "command", s_idx))
            events.append((_ns(s_idx * T_S), 2, "power", s_idx))
        events.append((0, 3, "applied_zero", 0))
        events.append((_ns(t_p), 3, "applied", 0))
        for s_idx in timeouts:
            events.append((_ns(s_idx * T_S), 4, "timeout", s_idx))
        for s_idx in rejected:
            events.append((_ns(s_idx * T_S + 0.3 * T_S), 4, "rejected", s_idx))
        events.append((_ns(0.0), 4, "run", 0))
        events.append((_ns((kick_stroke + 30) * T_S), 4, "late", kick_stroke + 30))
        events.sort()
        for t_ns, _prio, kind, i in events:
            if kind == "state":
                if want("/clock"):
                    c = Clock()
                    c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
                    put(bag, "/clock", c, t_ns)
                if want("/flap/state"):
                    m = Odometry()
                    _stamp(m, t_ns)
                    m.header.frame_id, m.child_frame_id = "world", "body"
                    p = m.pose.pose.position
                    p.x, p.y, p.z = float(values["x"][i]), float(values["y"][i]), float(values["z"][i])
                    o = m.pose.pose.orientation
                    o.w, o.x, o.y, o.z = (float(v) for v in q[i])
                    m.twist.twist.linear.x = float(i)
                    put(bag, "/flap/state", m, t_ns)
                if want("/flap/wing_joints"):
                    js = JointState()
                    _stamp(js, t_ns)
                    ph = 2 * math.pi * t[i] / T_S
                    amp = math.radians(60.0)
                    js.name = list(JOINTS)
                    js.position = [amp * math.cos(ph), 0.0, math.radians(90) + math.radians(40) * math.sin(ph),
                                   amp * math.cos(ph), 0.0, math.radians(90) + math.radians(40) * math.sin(ph)]
                    js.velocity = [-amp * 2 * math.pi / T_S * math.sin(ph), 0.0, 0.0,
                                   -amp * 2 * math.pi / T_S * math.sin(ph), 0.0, 0.0]
                    put(bag, "/flap/wing_joints", js, t_ns)
                if want("/flap/aero_wrench"):
                    w = WrenchStamped()
                    _stamp(w, t_ns)
                    w.header.frame_id = "body"
                    w.wrench.force.z = 6e-3
                    put(bag, "/flap/aero_wrench", w, t_ns)
            elif kind == "command" and want("/flap/wing_command"):
                js = JointState()
                _stamp(js, t_ns)
                js.name = list(COMMAND_NAMES)
                js.position = [float(v) for v in cmd[i]]
                js.velocity = [float(v) for v in unl[i]]
                js.effort = [1.0 if nm in sat.get(i, []) else 0.0 for nm in COMMAND_NAMES]
                put(bag, "/flap/wing_command", js, t_ns)
            elif kind == "power" and want("/flap/stroke_power"):
                v = Vector3Stamped()
                _stamp(v, t_ns)
                v.vector.x = 0.4 * float(power[i])         # left wing aerodynamic power (msg_docs/stroke_power.md)
                v.vector.y = float(power[i]) - v.vector.x   # right wing
                v.vector.z = 1.3 * float(power[i])          # positive actuator power, both wings
                put(bag, "/flap/stroke_power", v, t_ns)
            elif kind in ("applied", "applied_zero") and want("/flap/applied/velocity_kick"):
                tw = TwistStamped()
                _stamp(tw, t_ns)
                tw.header.frame_id = "body"
                if kind == "applied":
                    tw.twist.angular.x = 5.0
                put(bag, "/flap/applied/velocity_kick", tw, t_ns)
            elif kind in ("timeout", "rejected", "late", "run") and want("/flap/diagnostics"):
                da = DiagnosticArray()
                _stamp(da, t_ns)
                st = DiagnosticStatus()
                st.hardware_id = "flap_ros"
                kv = {"stroke": str(i), "t_s": repr(t_ns * 1e-9)}
                if kind == "timeout":        # msg_docs/diagnostics.md: flap_ros/<node>/<what>
                    st.level, st.name = DiagnosticStatus.WARN, "flap_ros/physics/lockstep"
                    st.message = f"no wing command for stroke {i} within 2.0 s; keeping the last command"
                    kv.update(missing="wing_command", waited_s="2.0", kept_command="[0, 0, 0, 0, 0]")
                elif kind == "rejected":
                    st.level, st.name = DiagnosticStatus.WARN, "flap_ros/gust_injector/perturbation"
                    st.message = "rejected velocity kick: delta_v_m_s[0] is NaN"
                    kv.update(topic="/flap/inject/velocity_kick", reason="non-finite value", stamp_s="0.2")
                elif kind == "late":         # a perturbation applied later than stamped: not a rejection
                    st.level, st.name = DiagnosticStatus.WARN, "flap_ros/physics/perturbation"
                    st.message = "velocity kick stamped 0.1 s applied at 0.1001 s"
                    kv.update(applied_at_s="0.1001")
                else:
                    st.level, st.name, st.message = DiagnosticStatus.OK, "flap_ros/physics/run", "started"
                    kv.update(strokes=str(strokes), scenario=scenario_name or "")
                st.values = [KeyValue(key=k, value=v) for k, v in kv.items()]
                da.status = [st]
                put(bag, "/flap/diagnostics", da, t_ns)
    return SyntheticFlight(path=path, strokes=strokes, samples_per_stroke=samples_per_stroke,
                           kick_stroke=kick_stroke, t_state_s=t, values=values, saturated=sat, power_w=power,
                           command_rad=cmd, command_unlimited_rad=unl, timeouts_at_stroke=timeouts,
                           rejected_at_stroke=rejected, topics=counts)


# ----------------------------------------------------------------------------- the references themselves
def test_reference_overshoot_and_envelope_agree_with_the_fine_grid():
    """The closed-form overshoot e^(-sigma pi / omega) and decay 1/sigma are what the grid shows."""
    for dof in ("x", "y", "roll", "pitch"):
        _kind, c = RESPONSES[dof]
        ref = reference(dof, 80 * T_S)
        s = np.linspace(0.0, 80 * T_S, 2_000_001)
        d = deviation(dof, s)
        after = d[np.argmax(np.abs(d)):] * -np.sign(ref.peak)
        assert after.max() / abs(ref.peak) == pytest.approx(ref.overshoot, rel=1e-6)
        # the peak of A e^-st sin(wt) is at atan(w/s)/w
        assert ref.t_peak == pytest.approx(math.atan(c["omega"] / c["sigma"]) / c["omega"], abs=1e-7)


def test_reference_restoring_time_of_the_overdamped_response():
    """z: the 5 % time solves A (e^-s/t1 - e^-s/t2) = 0.05 peak on the slow tail (root finder, independent)."""
    from scipy.optimize import brentq

    ref = reference("z", 80 * T_S)
    s = brentq(lambda s: float(deviation("z", s)) - 0.05 * ref.peak, ref.t_peak, 80 * T_S, xtol=1e-15)
    assert ref.t_restore_s == pytest.approx(s, abs=2 * 80 * T_S / 2e6)


import pytest  # noqa: E402  (after the builder, which imports pytest lazily for importorskip)
