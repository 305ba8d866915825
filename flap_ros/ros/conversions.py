"""Messages <-> numpy for every flap_ros topic (``msg_docs/`` is the contract).

Each ``fill_*`` function writes into an existing message object (the nodes reuse one object per topic:
rclpy serializes on ``publish``, so reuse is safe and saves the constructor cost at 20 samples per
stroke); each ``*_from_*`` function reads one. Times are integer nanoseconds of sim time
(:func:`flap_ros.core.lockstep.ns_to_s` turns them into seconds the one way every node does).
Quaternions are (w, x, y, z) in numpy (the core's order) and (x, y, z, w) in messages.
"""
from __future__ import annotations

import struct

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from flap_ros.core.cdam_fast import fast_njit
from flap_ros.core.commands import COMMAND_NAMES
from flap_ros.core.dynamics import SL

__all__ = [
    "WORLD", "BODY", "WING_JOINT_NAMES", "COMMAND_NAMES", "set_time", "time_ns", "stamp_ns", "clock_msg",
    "fill_state", "state_from_odometry", "state_from_cdr", "CdrTemplate", "state_template",
    "wing_joints_template", "wrench_template", "fill_wing_joints", "fill_wrench", "wrench_from_msg", "wrench_from_cdr",
    "joint_positions_from_cdr", "fill_stroke_power",
    "fill_wing_command", "fill_wing_command_unlimited", "wing_command_from_msg", "fill_imu", "fill_vision", "wire_from_msgs", "imu_template", "vision_template",
    "encode_imu", "encode_vision", "cdr_stamp_ns", "imu_from_cdr", "vision_from_cdr", "wire_from_cdr", "fill_twist",
    "twist_from_msg", "fill_vector3", "vector3_from_msg", "diagnostic_array", "diagnostic_from_msg",
    "clock_template", "stroke_power_template", "encode_stroke_power", "wing_command_template", "encode_wing_command",
    "encode_wing_command_unlimited",
]

WORLD = "world"
BODY = "body"
#: /flap/wing_joints names (msg_docs/wing_joints.md)
WING_JOINT_NAMES = ("left_phi", "left_theta", "left_eta", "right_phi", "right_theta", "right_eta")


# ----------------------------------------------------------------------------- time
def set_time(t: Time, t_ns: int) -> Time:
    """Write ``t_ns`` (ns, >= 0) into a builtin_interfaces/Time."""
    t_ns = int(t_ns)
    t.sec, t.nanosec = divmod(t_ns, 1_000_000_000)
    return t


def time_ns(t: Time) -> int:
    """builtin_interfaces/Time -> integer ns."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def stamp_problem(t: Time) -> str | None:
    """Why a builtin_interfaces/Time is not a valid stamp (None if it is): ``nanosec`` must be below 1e9 (a
    non-normalised stamp such as ``{sec: 1, nanosec: 4e9}`` would silently mean 5 s)."""
    if int(t.nanosec) >= 1_000_000_000:
        return f"header.stamp.nanosec = {int(t.nanosec)} is not normalised (must be < 1000000000)"
    if int(t.sec) < 0:
        return f"header.stamp.sec = {int(t.sec)} is negative"
    return None


def stamp_ns(msg) -> int:
    """``msg.header.stamp`` in integer ns."""
    return time_ns(msg.header.stamp)


def clock_msg(t_ns: int, msg: Clock | None = None) -> Clock:
    """rosgraph_msgs/Clock at ``t_ns``."""
    msg = msg if msg is not None else Clock()
    set_time(msg.clock, t_ns)
    return msg


def _v3(dst, a) -> None:
    dst.x, dst.y, dst.z = float(a[0]), float(a[1]), float(a[2])


def _a3(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


# ----------------------------------------------------------------------------- physics outputs
def new_state_msg() -> Odometry:
    m = Odometry()
    m.header.frame_id = WORLD
    m.child_frame_id = BODY
    return m


def fill_state(msg: Odometry, t_ns: int, x) -> Odometry:
    """/flap/state from the 25-state ``x`` (p_WB_W, q_WB (w, x, y, z), v_B, w_WB_B, ...)."""
    set_time(msg.header.stamp, t_ns)
    p = msg.pose.pose.position
    p.x, p.y, p.z = float(x[0]), float(x[1]), float(x[2])
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = float(x[3]), float(x[4]), float(x[5]), float(x[6])
    _v3(msg.twist.twist.linear, x[SL.v])
    _v3(msg.twist.twist.angular, x[SL.w])
    return msg


def state_from_odometry(msg: Odometry):
    """``(t_ns, p_WB_W (3,), q_WB (4,) w-first, v_B (3,), w_WB_B (3,))`` of a /flap/state message."""
    p = msg.pose.pose.position
    o = msg.pose.pose.orientation
    return (stamp_ns(msg), np.array([p.x, p.y, p.z]), np.array([o.w, o.x, o.y, o.z]),
            _a3(msg.twist.twist.linear), _a3(msg.twist.twist.angular))


_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_ODOM_POSE = struct.Struct("<7d")
_ODOM_TWIST_OFFSET = 8 * (7 + 36)
_ODOM_TWIST = struct.Struct("<6d")


def state_from_cdr(data: bytes):
    """:func:`state_from_odometry` straight from the CDR bytes of a nav_msgs/Odometry (raw subscription).

    Reads only the stamp, pose and twist (little-endian XCDR1, the rmw's encoding), skipping the
    Python message object (the haltere takes every state sample, so this is its hot path).
    Falls back to ``deserialize_message`` for anything but a little-endian plain-CDR payload.
    Returns ``(t_ns, p_WB_W, q_WB (w, x, y, z), v_B, w_WB_B)``.
    """
    mv = memoryview(data)
    if len(mv) < 4 or mv[1] != 0x01:          # encapsulation: 0x0001 = CDR little-endian
        from rclpy.serialization import deserialize_message

        return state_from_odometry(deserialize_message(bytes(data), Odometry))
    b = mv[4:]
    sec, nsec = _STAMP.unpack_from(b, 0)
    off = 8
    (n1,) = _U32.unpack_from(b, off)
    off = (off + 4 + n1 + 3) & ~3
    (n2,) = _U32.unpack_from(b, off)
    off = (off + 4 + n2 + 7) & ~7
    px, py, pz, qx, qy, qz, qw = _ODOM_POSE.unpack_from(b, off)
    vx, vy, vz, wx, wy, wz = _ODOM_TWIST.unpack_from(b, off + _ODOM_TWIST_OFFSET)
    return (int(sec) * 1_000_000_000 + int(nsec), np.array([px, py, pz]), np.array([qw, qx, qy, qz]),
            np.array([vx, vy, vz]), np.array([wx, wy, wz]))


_F6 = struct.Struct("<6d")


def wrench_from_cdr(data: bytes):
    """:func:`wrench_from_msg` straight from the CDR bytes of a WrenchStamped (raw subscription):
    ``(t_ns, frame_id, force (3,), torque (3,))``."""
    got = _cdr_body(data)
    if got is None:
        from rclpy.serialization import deserialize_message

        return wrench_from_msg(deserialize_message(bytes(data), WrenchStamped))
    b, off = got
    sec, nsec = _STAMP.unpack_from(b, 0)
    (n1,) = _U32.unpack_from(b, 8)
    frame = bytes(b[12:12 + n1 - 1]).decode("utf-8") if n1 else ""
    f = _F6.unpack_from(b, off)
    return int(sec) * 1_000_000_000 + int(nsec), frame, np.array(f[:3]), np.array(f[3:])


def joint_positions_from_cdr(data: bytes):
    """``(t_ns, position (n,))`` of a sensor_msgs/JointState straight from its CDR bytes (raw subscription; the
    names are skipped)."""
    got = _cdr_body(data)
    if got is None:
        from rclpy.serialization import deserialize_message

        m = deserialize_message(bytes(data), JointState)
        return stamp_ns(m), np.array(m.position, float)
    b, _off = got
    sec, nsec = _STAMP.unpack_from(b, 0)
    (n1,) = _U32.unpack_from(b, 8)
    off = (12 + n1 + 3) & ~3
    (n_names,) = _U32.unpack_from(b, off)
    off += 4
    for _ in range(n_names):
        (n,) = _U32.unpack_from(b, off)
        off = (off + 4 + n + 3) & ~3
    (n_pos,) = _U32.unpack_from(b, off)
    off = (off + 4 + 7) & ~7 if n_pos else off + 4
    return int(sec) * 1_000_000_000 + int(nsec), np.frombuffer(b, "<f8", n_pos, off).astype(float)


def new_wing_joints_msg() -> JointState:
    m = JointState()
    m.header.frame_id = BODY
    m.name = list(WING_JOINT_NAMES)
    return m


def fill_wing_joints(msg: JointState, t_ns: int, x, tau) -> JointState:
    """/flap/wing_joints: angles ``x[13:19]`` (rad), rates ``x[19:25]`` (rad/s), hinge torques (N m)."""
    set_time(msg.header.stamp, t_ns)
    msg.position = np.asarray(x[SL.angles], float).tolist()
    msg.velocity = np.asarray(x[SL.rates], float).tolist()
    msg.effort = np.asarray(tau, float).tolist()
    return msg


def fill_wrench(msg: WrenchStamped, t_ns: int, w6, frame: str = BODY) -> WrenchStamped:
    """A WrenchStamped from ``(F (N), M (N m))``."""
    set_time(msg.header.stamp, t_ns)
    msg.header.frame_id = frame
    _v3(msg.wrench.force, w6[0:3])
    _v3(msg.wrench.torque, w6[3:6])
    return msg


def wrench_from_msg(msg: WrenchStamped):
    """``(t_ns, frame_id, force (3,), torque (3,))``."""
    return stamp_ns(msg), msg.header.frame_id, _a3(msg.wrench.force), _a3(msg.wrench.torque)


def fill_stroke_power(msg: Vector3Stamped, t_ns: int, p_aero_LR, p_positive: float) -> Vector3Stamped:
    """/flap/stroke_power: x, y = left, right stroke-mean aero power, z = mean positive actuator power (W)."""
    set_time(msg.header.stamp, t_ns)
    msg.header.frame_id = ""
    msg.vector.x, msg.vector.y, msg.vector.z = float(p_aero_LR[0]), float(p_aero_LR[1]), float(p_positive)
    return msg


class CdrTemplate:
    """Fast serialization of one message layout whose size never changes (fixed strings and lengths).

    The message ``msg`` (its strings and sequence lengths as they will always be) is serialized once
    with a distinct marker in each double slot that ``slots`` sets; the markers' byte offsets are
    found in the bytes, and :meth:`encode` then writes the stamp (``header.stamp``, first in every
    stamped message: bytes 4-11 after the encapsulation header) and the doubles into a copy of the
    template. About 3 us per message instead of ~15 us (fill + ``serialize_message``); the bytes go
    to ``Publisher.publish`` as a serialized message. ``tests/ros`` checks ``encode`` against
    ``serialize_message`` + ``deserialize_message``.

    Parameters
    ----------
    msg : message
        A stamped message with every string and sequence as it will always be.
    slots : sequence of callables ``slot(msg, value)``
        One per double, in the order of :meth:`encode`'s ``values``.
    stamp : callable, optional
        ``stamp(msg)``: the message's first field, a ``builtin_interfaces/Time`` (default ``msg.header.stamp``;
        ``rosgraph_msgs/Clock``: ``msg.clock``).
    ends_with_last_slot : bool
        The message ends with the last slot's double: the bytes after it are cut (``serialize_message`` may return
        a longer buffer than the message, e.g. for a JointState with an empty sequence; its publisher sends the
        message's own length).
    """

    def __init__(self, msg, slots, stamp=None, ends_with_last_slot: bool = False):
        from rclpy.serialization import serialize_message

        n = len(slots)
        markers = [float((i + 1) * 2.0 ** 900) for i in range(n)]
        for slot, m in zip(slots, markers):
            slot(msg, m)
        st = msg.header.stamp if stamp is None else stamp(msg)
        st.sec, st.nanosec = 0x12345678, 0x0ABCDEF0
        data = bytes(serialize_message(msg))
        if data[1] != 0x01 or _STAMP.unpack_from(data, 4) != (0x12345678, 0x0ABCDEF0):
            raise ValueError("unexpected CDR layout (little-endian CDR with the stamp first expected)")
        offsets = []
        for m in markers:
            pat = struct.pack("<d", m)
            i = data.find(pat)
            if i < 0 or data.find(pat, i + 1) >= 0:
                raise ValueError("a double slot was not found exactly once in the serialized template")
            offsets.append(i)
        if ends_with_last_slot:
            if not offsets or offsets[-1] != max(offsets):
                raise ValueError("ends_with_last_slot: the last slot must be the message's last double")
            data = data[:offsets[-1] + 8]
        self.template = data
        runs = []                     # contiguous runs of slots: (offset, first index, count)
        for k, off in enumerate(offsets):
            if runs and off == runs[-1][0] + 8 * runs[-1][2] and k == runs[-1][1] + runs[-1][2]:
                runs[-1] = (runs[-1][0], runs[-1][1], runs[-1][2] + 1)
            else:
                runs.append((off, k, 1))
        self._runs = [(off, first, cnt, struct.Struct(f"<{cnt}d")) for off, first, cnt in runs]
        self.n = n
        self._rows = np.frombuffer(data, np.uint8)
        self._offsets = np.array(offsets, np.int64)

    def encode(self, t_ns: int, values) -> bytes:
        """Serialized message with ``header.stamp = t_ns`` and the slots set to ``values`` (n floats)."""
        buf = bytearray(self.template)
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        _STAMP.pack_into(buf, 4, sec, nsec)
        v = [float(a) for a in values]
        for off, first, cnt, st in self._runs:
            st.pack_into(buf, off, *v[first:first + cnt])
        return bytes(buf)

    def encode_many(self, t_ns, values) -> list[bytes]:
        """:meth:`encode` of many messages at once (the same bytes): stamps ``t_ns`` (M,) ns, ``values``
        (M, n) floats. One compiled call for the whole batch (:func:`_fill_rows`) instead of a Python call per
        message."""
        st = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        m = st.size
        vals = np.ascontiguousarray(np.asarray(values, dtype="<f8").reshape(m, self.n))
        buf = np.empty((m, self._rows.size), np.uint8)
        _fill_rows(self._rows, st, vals.view(np.uint8), self._offsets, buf)
        b, L = buf.tobytes(), self._rows.size
        return [b[k:k + L] for k in range(0, m * L, L)]


@fast_njit
def _fill_rows(template, stamps, vals_u8, offsets, out):
    """``out[i]``: ``template`` with ``header.stamp`` (bytes 4-11: seconds as a 32-bit integer, nanoseconds
    unsigned; ``divmod`` by 1e9, floor) from ``stamps[i]`` (ns) and the 8 bytes of ``vals_u8[i, 8 j : 8 j + 8]`` (the
    little-endian double of slot j) at ``offsets[j]``."""
    for i in range(out.shape[0]):
        for b in range(template.shape[0]):
            out[i, b] = template[b]
        s = stamps[i]
        sec = s // 1000000000
        nsec = s - sec * 1000000000
        u = sec & 0xFFFFFFFF
        for b in range(4):
            out[i, 4 + b] = (u >> (8 * b)) & 0xFF
            out[i, 8 + b] = (nsec >> (8 * b)) & 0xFF
        for j in range(offsets.shape[0]):
            o = offsets[j]
            for b in range(8):
                out[i, o + b] = vals_u8[i, 8 * j + b]


def _attr_slot(path: str):
    parts = path.split(".")

    def slot(msg, value):
        obj = msg
        for p in parts[:-1]:
            obj = getattr(obj, p)
        setattr(obj, parts[-1], value)
    return slot


def _seq_slot(name: str, i: int, n: int):
    def slot(msg, value):
        seq = list(getattr(msg, name)) or [0.0] * n
        seq[i] = value
        setattr(msg, name, seq)
    return slot


def state_template() -> CdrTemplate:
    """/flap/state: values = ``x[0:13]`` (p_WB_W, q_WB (w, x, y, z), v_B, w_WB_B)."""
    paths = ["pose.pose.position.x", "pose.pose.position.y", "pose.pose.position.z",
             "pose.pose.orientation.w", "pose.pose.orientation.x", "pose.pose.orientation.y", "pose.pose.orientation.z",
             "twist.twist.linear.x", "twist.twist.linear.y", "twist.twist.linear.z",
             "twist.twist.angular.x", "twist.twist.angular.y", "twist.twist.angular.z"]
    return CdrTemplate(new_state_msg(), [_attr_slot(p) for p in paths])


def wing_joints_template() -> CdrTemplate:
    """/flap/wing_joints: values = angles (6), rates (6), hinge torques (6)."""
    m = new_wing_joints_msg()
    m.position = [0.0] * 6
    m.velocity = [0.0] * 6
    m.effort = [0.0] * 6
    return CdrTemplate(m, [_seq_slot(f, i, 6) for f in ("position", "velocity", "effort") for i in range(6)])


def wrench_template(frame: str = BODY) -> CdrTemplate:
    """WrenchStamped in ``frame``: values = (F (3), M (3))."""
    m = WrenchStamped()
    m.header.frame_id = frame
    return CdrTemplate(m, [_attr_slot(f"wrench.{a}.{c}") for a in ("force", "torque") for c in "xyz"])


def clock_template() -> CdrTemplate:
    """``rosgraph_msgs/Clock`` pre-serialised (``/clock``, ``flap/perturbation/horizon``): no values, the time is
    the stamp."""
    return CdrTemplate(Clock(), [], stamp=lambda m: m.clock)


def stroke_power_template() -> CdrTemplate:
    """/flap/stroke_power pre-serialised (:func:`fill_stroke_power`'s bytes): values = left, right stroke-mean aero
    power, mean positive actuator power (W)."""
    return CdrTemplate(Vector3Stamped(), [_attr_slot(f"vector.{c}") for c in "xyz"])


def encode_stroke_power(template: CdrTemplate, t_ns: int, p_aero_LR, p_positive: float) -> bytes:
    """The bytes of :func:`fill_stroke_power` (``template`` from :func:`stroke_power_template`)."""
    return template.encode(t_ns, [float(p_aero_LR[0]), float(p_aero_LR[1]), float(p_positive)])


# ----------------------------------------------------------------------------- command
def wing_command_template() -> CdrTemplate:
    """/flap/wing_command and /unlimited pre-serialised (:func:`fill_wing_command`'s bytes): values = position (5),
    effort (5)."""
    m = JointState()
    m.name = list(COMMAND_NAMES)
    n = len(COMMAND_NAMES)
    return CdrTemplate(m, [_seq_slot(f, i, n) for f in ("position", "effort") for i in range(n)],
                       ends_with_last_slot=True)


def encode_wing_command(template: CdrTemplate, t_ns: int, applied, unlimited, position=None) -> bytes:
    """The bytes of :func:`fill_wing_command` (``position``: instead of ``applied``, e.g. the unlimited command of
    :func:`fill_wing_command_unlimited`); ``template`` from :func:`wing_command_template`."""
    a, u = np.asarray(applied, float).tolist(), np.asarray(unlimited, float).tolist()
    pos = a if position is None else np.asarray(position, float).tolist()
    return template.encode(t_ns, pos + [1.0 if ai != ui else 0.0 for ai, ui in zip(a, u)])


def encode_wing_command_unlimited(template: CdrTemplate, t_ns: int, applied, unlimited) -> bytes:
    """The bytes of :func:`fill_wing_command_unlimited` (``template`` from :func:`wing_command_template`)."""
    return encode_wing_command(template, t_ns, applied, unlimited, position=unlimited)


def fill_wing_command(msg: JointState, t_ns: int, applied, unlimited) -> JointState:
    """/flap/wing_command: position = applied, velocity empty (it is no rate), effort = 1.0 where the limits
    changed the command (``msg_docs/wing_command.md``)."""
    set_time(msg.header.stamp, t_ns)
    msg.header.frame_id = ""
    msg.name = list(COMMAND_NAMES)
    a = np.asarray(applied, float)
    u = np.asarray(unlimited, float)
    msg.position = a.tolist()
    msg.velocity = []
    msg.effort = [1.0 if ai != ui else 0.0 for ai, ui in zip(a.tolist(), u.tolist())]
    return msg


def fill_wing_command_unlimited(msg: JointState, t_ns: int, applied, unlimited) -> JointState:
    """/flap/wing_command/unlimited: position = the control law's command before the limits, effort as on
    /flap/wing_command (``msg_docs/wing_command_unlimited.md``)."""
    fill_wing_command(msg, t_ns, applied, unlimited)
    msg.position = np.asarray(unlimited, float).tolist()
    return msg


def wing_command_from_msg(msg: JointState):
    """``(t_ns, applied (5,), reason or None)`` of a /flap/wing_command (names must be the layout's)."""
    names = tuple(msg.name)
    if names != COMMAND_NAMES:
        return stamp_ns(msg), None, f"wing_command names {list(names)} are not {list(COMMAND_NAMES)}"
    a = np.array(msg.position, float)
    if a.shape != (len(COMMAND_NAMES),) or not np.all(np.isfinite(a)):
        return stamp_ns(msg), None, f"wing_command position must be {len(COMMAND_NAMES)} finite numbers"
    return stamp_ns(msg), a, None


# ----------------------------------------------------------------------------- sensor
def new_imu_msg() -> Imu:
    m = Imu()
    m.header.frame_id = BODY
    m.linear_acceleration_covariance[0] = -1.0          # REP-145: not provided
    return m


def fill_imu(msg: Imu, w, rate_sigma_rad_s=(0.0, 0.0, 0.0)) -> Imu:
    """/flap/haltere from a :class:`flap_ros.core.closed_loop.WireReading`."""
    set_time(msg.header.stamp, w.t_ns)
    _v3(msg.angular_velocity, w.w_B_rad_s)
    o = msg.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in w.q_WB)
    s = np.asarray(rate_sigma_rad_s, float) ** 2
    msg.angular_velocity_covariance[0], msg.angular_velocity_covariance[4], msg.angular_velocity_covariance[8] = s
    return msg


class _Reading:
    t_ns, w_B_rad_s, q_WB = 0, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)


_ZERO_READING = _Reading()


def new_vision_msg(position_sigma_m=(0.0, 0.0, 0.0), velocity_sigma_m_s=(0.0, 0.0, 0.0)) -> Odometry:
    m = Odometry()
    m.header.frame_id = WORLD
    m.child_frame_id = WORLD
    m.pose.pose.orientation.w = 1.0
    ps = np.asarray(position_sigma_m, float) ** 2
    vs = np.asarray(velocity_sigma_m_s, float) ** 2
    for i in range(3):
        m.pose.covariance[7 * i] = float(ps[i])
        m.twist.covariance[7 * i] = float(vs[i])
        m.pose.covariance[7 * (i + 3)] = -1.0
        m.twist.covariance[7 * (i + 3)] = -1.0
    return m


def fill_vision(msg: Odometry, w) -> Odometry:
    """/flap/vision from a WireReading (position and velocity, world frame)."""
    set_time(msg.header.stamp, w.t_ns)
    _v3(msg.pose.pose.position, w.p_W_m)
    _v3(msg.twist.twist.linear, w.v_W_m_s)
    return msg


def imu_template(rate_sigma_rad_s=(0.0, 0.0, 0.0)) -> CdrTemplate:
    """/flap/haltere pre-serialised (:func:`fill_imu`'s bytes): values = w_B (3), q_WB (w, x, y, z)."""
    m = fill_imu(new_imu_msg(), _ZERO_READING, rate_sigma_rad_s)
    paths = ["angular_velocity.x", "angular_velocity.y", "angular_velocity.z",
             "orientation.w", "orientation.x", "orientation.y", "orientation.z"]
    return CdrTemplate(m, [_attr_slot(p) for p in paths])


def vision_template(position_sigma_m=(0.0, 0.0, 0.0), velocity_sigma_m_s=(0.0, 0.0, 0.0)) -> CdrTemplate:
    """/flap/vision pre-serialised (:func:`fill_vision`'s bytes): values = p_W (3), v_W (3)."""
    m = new_vision_msg(position_sigma_m, velocity_sigma_m_s)
    paths = ["pose.pose.position.x", "pose.pose.position.y", "pose.pose.position.z",
             "twist.twist.linear.x", "twist.twist.linear.y", "twist.twist.linear.z"]
    return CdrTemplate(m, [_attr_slot(p) for p in paths])


def encode_imu(template: CdrTemplate, w) -> bytes:
    """/flap/haltere bytes of a WireReading (``template`` from :func:`imu_template`)."""
    return template.encode(w.t_ns, [*w.w_B_rad_s, *w.q_WB])


def encode_vision(template: CdrTemplate, w) -> bytes:
    """/flap/vision bytes of a WireReading (``template`` from :func:`vision_template`)."""
    return template.encode(w.t_ns, [*w.p_W_m, *w.v_W_m_s])


_IMU_ORIENTATION = struct.Struct("<4d")
_IMU_RATE_OFFSET = 8 * (4 + 9)
_V3D = struct.Struct("<3d")


def _cdr_body(data):
    """The payload after a little-endian CDR encapsulation header and the offset of the first field after the
    header (stamp, frame_id string, aligned to 8), or None for any other encoding."""
    mv = memoryview(data)
    if len(mv) < 4 or mv[1] != 0x01:
        return None
    b = mv[4:]
    (n1,) = _U32.unpack_from(b, 8)
    return b, (8 + 4 + n1 + 7) & ~7


def cdr_stamp_ns(data: bytes) -> int:
    """``header.stamp`` in integer ns of any stamped message's CDR bytes (the stamp comes first)."""
    mv = memoryview(data)
    sec, nsec = (_STAMP if mv[1] & 0x01 else _STAMP_BE).unpack_from(mv, 4)    # encapsulation: LE or BE
    return int(sec) * 1_000_000_000 + int(nsec)


def imu_from_cdr(data: bytes):
    """``(t_ns, w_B (3,), q_WB (4,) w-first)`` of a /flap/haltere message straight from its CDR bytes (raw
    subscription; :func:`wire_from_msgs` reads the same fields from the message object)."""
    got = _cdr_body(data)
    if got is None:
        from rclpy.serialization import deserialize_message

        m = deserialize_message(bytes(data), Imu)
        o = m.orientation
        return stamp_ns(m), _a3(m.angular_velocity), np.array([o.w, o.x, o.y, o.z])
    b, off = got
    sec, nsec = _STAMP.unpack_from(b, 0)
    qx, qy, qz, qw = _IMU_ORIENTATION.unpack_from(b, off)
    return (int(sec) * 1_000_000_000 + int(nsec), np.array(_V3D.unpack_from(b, off + _IMU_RATE_OFFSET)),
            np.array([qw, qx, qy, qz]))


def vision_from_cdr(data: bytes):
    """``(t_ns, p_W (3,), v_W (3,))`` of a /flap/vision message straight from its CDR bytes."""
    t_ns, p, _q, v, _w = state_from_cdr(data)
    return t_ns, p, v


def wire_from_cdr(imu: bytes, vision: bytes):
    """:func:`wire_from_msgs` from the CDR bytes of a /flap/haltere and a /flap/vision message."""
    from flap_ros.core.closed_loop import WireReading

    t_ns, w_B, q = imu_from_cdr(imu)
    _t, p, v = vision_from_cdr(vision)
    return WireReading(t_ns, w_B, q, p, v)


def wire_from_msgs(imu: Imu, vision: Odometry):
    """A :class:`flap_ros.core.closed_loop.WireReading` from a /flap/haltere and a /flap/vision message."""
    from flap_ros.core.closed_loop import WireReading

    o = imu.orientation
    p = vision.pose.pose.position
    return WireReading(stamp_ns(imu), _a3(imu.angular_velocity), np.array([o.w, o.x, o.y, o.z]),
                       np.array([p.x, p.y, p.z]), _a3(vision.twist.twist.linear))


# ----------------------------------------------------------------------------- perturbations
def fill_twist(msg: TwistStamped, t_ns: int, frame: str, linear, angular) -> TwistStamped:
    """A kick: ``twist.linear`` = delta_v (m/s), ``twist.angular`` = delta_w (rad/s), in ``frame`` axes."""
    set_time(msg.header.stamp, t_ns)
    msg.header.frame_id = frame
    _v3(msg.twist.linear, linear)
    _v3(msg.twist.angular, angular)
    return msg


def twist_from_msg(msg: TwistStamped):
    """``(t_ns, frame_id, linear (3,), angular (3,))``."""
    return stamp_ns(msg), msg.header.frame_id, _a3(msg.twist.linear), _a3(msg.twist.angular)


def fill_vector3(msg: Vector3Stamped, t_ns: int, frame: str, v) -> Vector3Stamped:
    """A Vector3Stamped (wind: world frame, m/s)."""
    set_time(msg.header.stamp, t_ns)
    msg.header.frame_id = frame
    _v3(msg.vector, v)
    return msg


def vector3_from_msg(msg: Vector3Stamped):
    """``(t_ns, frame_id, vector (3,))``."""
    return stamp_ns(msg), msg.header.frame_id, _a3(msg.vector)


# ----------------------------------------------------------------------------- diagnostics
_LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}


def diagnostic_array(t_ns: int, node: str, what: str, level: str, message: str, values: dict) -> DiagnosticArray:
    """One-status /flap/diagnostics message (``msg_docs/diagnostics.md``): name ``flap_ros/<node>/<what>``."""
    arr = DiagnosticArray()
    set_time(arr.header.stamp, t_ns)
    st = DiagnosticStatus()
    st.level = _LEVELS[level]
    st.name = f"flap_ros/{node}/{what}"
    st.message = str(message)
    st.hardware_id = "flap_ros"
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


def diagnostic_from_msg(arr: DiagnosticArray) -> list[dict]:
    """``[{t_ns, level, name, message, values}]`` of a DiagnosticArray."""
    t = stamp_ns(arr)
    return [{"t_ns": t, "level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
             "name": s.name, "message": s.message, "values": {kv.key: kv.value for kv in s.values}}
            for s in arr.status]
