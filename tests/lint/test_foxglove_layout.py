"""config/foxglove/flap_ros_layout.json: valid JSON, every panel of the layout tree configured, and every topic it
shows is one of the topic contract (flap_ros.core.topics, msg_docs/) with the fields it reads in that type."""
from __future__ import annotations

import json
import re
from pathlib import Path

from flap_ros.core.topics import TOPIC_TYPES, absolute

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "flap_ros_layout.json"
#: the first field each message type has (what the paths start with)
FIELDS = {"nav_msgs/msg/Odometry": "pose", "sensor_msgs/msg/JointState": "position",
          "geometry_msgs/msg/WrenchStamped": "wrench", "visualization_msgs/msg/MarkerArray": None}


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def test_layout_panels_and_topics_are_the_contracts():
    cfg = json.loads(LAYOUT.read_text())
    assert set(_leaves(cfg["layout"])) == set(cfg["configById"])
    contract = {absolute(k): t for k, t in TOPIC_TYPES.items()}
    assert "/flap/markers" in cfg["configById"]["3D!bee"]["topics"]
    seen = set()
    for pid, panel in cfg["configById"].items():
        for p in panel.get("paths", []):
            m = re.match(r"^(/[a-z_/]+)\.([a-z_]+)", p["value"])
            assert m, p["value"]
            topic, field = m.groups()
            assert topic in contract, f"{pid}: {topic} is not a contract topic"
            assert FIELDS[contract[topic]] == field, f"{pid}: {p['value']} does not fit {contract[topic]}"
            seen.add(topic)
    assert {"/flap/state", "/flap/wing_command"} <= seen
