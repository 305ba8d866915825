"""Tidy CSV files of a recorded run: one per topic, plus the per-stroke and per-DoF tables of its analysis."""
from __future__ import annotations

from pathlib import Path

def _csv_name(topic: str) -> str:
    return (topic.strip("/").replace("/", "__") or "root") + ".csv"


def write_csv(bag, result, out_dir) -> list[Path]:
    """Tidy CSV files: one per topic (one row per message, or per joint / diagnostic value), plus
    ``strokes.csv`` (one row per stroke) and ``dofs.csv`` (one row per DoF). Returns the paths."""
    import csv

    import numpy as np

    from flap_ros.bags import reader as br
    from flap_ros.core.frames import quat_to_euler_rpy

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def write(name: str, header: list, rows) -> None:
        p = out / name
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in rows:
                w.writerow(row)
        written.append(p)

    tcols = ["t_s", "stamp_ns", "log_time_ns"]
    for topic, info in sorted(bag.topics.items()):
        if info.message_count == 0:
            continue
        t = info.type
        name = _csv_name(topic)
        if t == "nav_msgs/msg/Odometry":
            s = br.odometry(bag, topic)
            rpy = quat_to_euler_rpy(s.quat_xyzw[:, [3, 0, 1, 2]]) if len(s) else np.zeros((0, 3))
            write(name, tcols + ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw", "roll_rad", "pitch_rad", "yaw_rad",
                                 "vx_body_m_s", "vy_body_m_s", "vz_body_m_s",
                                 "wx_body_rad_s", "wy_body_rad_s", "wz_body_rad_s"],
                  _rows(s, s.position_m, s.quat_xyzw, rpy, s.linear_m_s, s.angular_rad_s))
        elif t == "sensor_msgs/msg/Imu":
            s = br.imu(bag, topic)
            write(name, tcols + ["qx", "qy", "qz", "qw", "wx_rad_s", "wy_rad_s", "wz_rad_s",
                                 "ax_m_s2", "ay_m_s2", "az_m_s2"],
                  _rows(s, s.quat_xyzw, s.angular_velocity_rad_s, s.linear_acceleration_m_s2))
        elif t == "sensor_msgs/msg/JointState":
            s = br.joint_state(bag, topic)
            rows = ([float(s.t_s[i]), int(s.stamp_ns[i]), int(s.log_time_ns[i]), n,
                     _c(s.position[i, j]), _c(s.velocity[i, j]), _c(s.effort[i, j])]
                    for i in range(len(s)) for j, n in enumerate(s.names))
            write(name, tcols + ["name", "position", "velocity", "effort"], rows)
        elif t == "geometry_msgs/msg/WrenchStamped":
            s = br.wrench_stamped(bag, topic)
            write(name, tcols + ["fx_N", "fy_N", "fz_N", "tx_N_m", "ty_N_m", "tz_N_m"], _rows(s, s.force_N, s.torque_N_m))
        elif t == "geometry_msgs/msg/Vector3Stamped":
            s = br.vector3_stamped(bag, topic)
            write(name, tcols + ["x", "y", "z"], _rows(s, s.vector))
        elif t == "geometry_msgs/msg/TwistStamped":
            s = br.twist_stamped(bag, topic)
            write(name, tcols + ["vx_m_s", "vy_m_s", "vz_m_s", "wx_rad_s", "wy_rad_s", "wz_rad_s"],
                  _rows(s, s.linear_m_s, s.angular_rad_s))
        elif t == "rosgraph_msgs/msg/Clock":
            s = br.clock(bag, topic)
            write(name, ["clock_s", "clock_ns", "log_time_ns"], _rows(s))
        elif t == "diagnostic_msgs/msg/DiagnosticArray":
            rows = []
            for d in br.diagnostics(bag, topic):
                base = [d["t_s"], d["stamp_ns"], d["log_time_ns"], d["name"], d["level"], d["message"],
                        d["hardware_id"]]
                rows += [base + [k, v] for k, v in d["values"].items()] or [base + ["", ""]]
            write(name, tcols + ["name", "level", "message", "hardware_id", "key", "value"], rows)
        else:
            header, rows = _generic_rows(bag, topic)
            write(name, header, rows)
    rep, s = result.report, result.series
    per = s.get("per_stroke") or []
    if per:
        names = s.get("command_names") or []
        parts = sorted({k for r in per for k in r if k.startswith("power_") and k != "power_w"})
        header = (["stroke", "t_start_s", "duration_s", "power_w"] + parts + [f"{n}_rad" for n in names]
                  + [f"{n}_unlimited_rad" for n in names] + [f"{n}_saturated" for n in names] + ["saturated_time_s"])
        rows = []
        for r in per:
            cmd, unl = r.get("command_rad", {}), r.get("command_unlimited_rad", {})
            rows.append([r["index"], r["t_start_s"], r.get("duration_s"), r.get("power_w")]
                        + [r.get(p) for p in parts] + [cmd.get(n) for n in names] + [unl.get(n) for n in names]
                        + [int(n in r.get("saturated", [])) if "saturated" in r else None for n in names]
                        + [r.get("saturated_time_s")])
        write("strokes.csv", header, rows)
    if rep.get("dofs"):
        keys = ["unit", "value_before", "peak", "t_peak", "t_peak_strokes", "t_restore_s", "t_restore_strokes",
                "restored", "overshoot", "overshoot_abs", "time_constant_s", "time_constant_strokes",
                "t_perturbation_s", "cycle_averaged"]
        write("dofs.csv", ["dof"] + keys, ([d] + [m.get(k) for k in keys] for d, m in rep["dofs"].items()))
    return written


def _c(v):
    import math as _m

    v = float(v)
    return "" if not _m.isfinite(v) else repr(v)


def _rows(series, *blocks):
    """Rows ``t_s, stamp_ns, log_time_ns, *values``: the times of a StampedSeries (integers kept
    exact) followed by the columns of the (N, k) float ``blocks``."""
    import numpy as np

    vals = np.column_stack([np.asarray(b, float).reshape(len(series), -1) for b in blocks]) if blocks \
        else np.zeros((len(series), 0))
    for t, st, lg, row in zip(series.t_s.tolist(), series.stamp_ns.tolist(), series.log_time_ns.tolist(),
                              vals.tolist()):
        yield [t, int(st), int(lg)] + row


def _generic_rows(bag, topic):
    """Flatten the scalar fields of any decoded message type (nested fields dotted, arrays indexed)."""
    header, rows = ["log_time_ns"], []
    for m in bag.messages(topic):
        flat = {}
        _flatten(m.message, "", flat)
        for k in flat:
            if k not in header:
                header.append(k)
        rows.append(dict(flat, log_time_ns=m.log_time_ns))
    return header, ([r.get(k, "") for k in header] for r in rows)


def _flatten(obj, prefix: str, out: dict) -> None:
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        for name in slots:
            _flatten(getattr(obj, name), f"{prefix}{name}.", out)
        return
    key = prefix[:-1]
    if isinstance(obj, (bool, int, float, str)):
        out[key] = obj
    elif isinstance(obj, (bytes, bytearray)):
        out[key] = obj.hex()
    else:
        try:
            seq = list(obj)
        except TypeError:
            out[key] = str(obj)
            return
        for i, v in enumerate(seq):
            _flatten(v, f"{key}[{i}].", out)
