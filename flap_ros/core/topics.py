"""The topic contract: names, types and who publishes/subscribes what (``msg_docs/README.md``); no ROS import.

Names are relative (``flap/state``) so that ``-r __ns:=/x`` moves a whole graph; ``/clock`` is global.
Used by the nodes (through :mod:`flap_ros.ros.node_common`), by ``flap-ros sim`` (the start barrier)
by the bag analysis (the default names, :data:`flap_ros.bags.metrics.TOPICS`) and by the tests (the launch
file, the contract).
"""
from __future__ import annotations

__all__ = ["TOPICS", "TOPIC_TYPES", "NODE_TOPICS", "FLIGHT_ROLES", "absolute"]

#: contract topic -> relative name
TOPICS = {
    "clock": "/clock",
    "state": "flap/state",
    "wing_joints": "flap/wing_joints",
    "aero_wrench": "flap/aero_wrench",
    "aero_wrench_left": "flap/aero_wrench/left",
    "aero_wrench_right": "flap/aero_wrench/right",
    "stroke_power": "flap/stroke_power",
    "wing_command": "flap/wing_command",
    "wing_command_unlimited": "flap/wing_command/unlimited",
    "haltere": "flap/haltere",
    "vision": "flap/vision",
    "inject_velocity_kick": "flap/inject/velocity_kick",
    "inject_wind": "flap/inject/wind",
    "inject_wrench": "flap/inject/wrench",
    "perturbation_velocity_kick": "flap/perturbation/velocity_kick",
    "perturbation_wind": "flap/perturbation/wind",
    "perturbation_wrench": "flap/perturbation/wrench",
    "perturbation_horizon": "flap/perturbation/horizon",
    "applied_velocity_kick": "flap/applied/velocity_kick",
    "applied_wind": "flap/applied/wind",
    "applied_wrench": "flap/applied/wrench",
    "diagnostics": "flap/diagnostics",
    "markers": "flap/markers",
}

#: contract topic -> message type
TOPIC_TYPES = {
    "clock": "rosgraph_msgs/msg/Clock",
    "state": "nav_msgs/msg/Odometry",
    "wing_joints": "sensor_msgs/msg/JointState",
    "aero_wrench": "geometry_msgs/msg/WrenchStamped",
    "aero_wrench_left": "geometry_msgs/msg/WrenchStamped",
    "aero_wrench_right": "geometry_msgs/msg/WrenchStamped",
    "stroke_power": "geometry_msgs/msg/Vector3Stamped",
    "wing_command": "sensor_msgs/msg/JointState",
    "wing_command_unlimited": "sensor_msgs/msg/JointState",
    "haltere": "sensor_msgs/msg/Imu",
    "vision": "nav_msgs/msg/Odometry",
    "inject_velocity_kick": "geometry_msgs/msg/TwistStamped",
    "inject_wind": "geometry_msgs/msg/Vector3Stamped",
    "inject_wrench": "geometry_msgs/msg/WrenchStamped",
    "perturbation_velocity_kick": "geometry_msgs/msg/TwistStamped",
    "perturbation_wind": "geometry_msgs/msg/Vector3Stamped",
    "perturbation_wrench": "geometry_msgs/msg/WrenchStamped",
    "perturbation_horizon": "rosgraph_msgs/msg/Clock",
    "applied_velocity_kick": "geometry_msgs/msg/TwistStamped",
    "applied_wind": "geometry_msgs/msg/Vector3Stamped",
    "applied_wrench": "geometry_msgs/msg/WrenchStamped",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "markers": "visualization_msgs/msg/MarkerArray",
}


#: who publishes / subscribes what (the discovery barrier of flap-ros sim and the launch file)
NODE_TOPICS = {
    "physics": {"pub": ["clock", "state", "wing_joints", "aero_wrench", "aero_wrench_left", "aero_wrench_right",
                        "stroke_power", "applied_velocity_kick",
                        "applied_wind", "applied_wrench", "diagnostics"],
                "sub": ["wing_command", "perturbation_velocity_kick", "perturbation_wind", "perturbation_wrench",
                        "perturbation_horizon"]},
    "haltere": {"pub": ["haltere", "vision", "diagnostics"], "sub": ["state"]},
    "controller": {"pub": ["wing_command", "wing_command_unlimited", "diagnostics"], "sub": ["haltere", "vision", "diagnostics"]},
    "gust_injector": {"pub": ["perturbation_velocity_kick", "perturbation_wind", "perturbation_wrench",
                              "perturbation_horizon", "diagnostics"],
                      "sub": ["clock", "inject_velocity_kick", "inject_wind", "inject_wrench"]},
    "visualizer": {"pub": ["markers"],
                   "sub": ["state", "wing_joints", "aero_wrench", "applied_velocity_kick", "applied_wind",
                           "applied_wrench", "diagnostics"]},
    "recorder": {"pub": [], "sub": [k for k in TOPICS]},
}
#: the flight node (:mod:`flap_ros.nodes.flight`): physics, haltere, controller and gust injector in one loop, their
#: writers and the injector's ``flap/inject/*`` readers (the links between the four are function calls)
#: the lockstep nodes the flight node plays
FLIGHT_ROLES = ("physics", "haltere", "controller", "gust_injector")
NODE_TOPICS["flight"] = {
    "pub": list(dict.fromkeys(k for n in FLIGHT_ROLES for k in NODE_TOPICS[n]["pub"])),
    "sub": ["inject_velocity_kick", "inject_wind", "inject_wrench"]}


def absolute(key: str, namespace: str = "") -> str:
    """The full name of contract topic ``key`` in ``namespace`` (``/clock`` stays global):
    ``absolute("state") == "/flap/state"``, ``absolute("state", "/bee1") == "/bee1/flap/state"``."""
    name = TOPICS[key]
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}" if ns else f"/{name}"
