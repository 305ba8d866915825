"""launch/flap_ros.launch.xml (for full ROS installs): every executable it names is in setup.py, every
parameter it sets is one the node declares, and physics' start barrier is the one ``flap-ros sim`` uses."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from flap_ros.ros.sim import NODES, barrier_entries
from tests.ros.test_ament_layout import node_executables

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "launch" / "flap_ros.launch.xml"


def _nodes():
    root = ET.parse(LAUNCH).getroot()
    assert root.tag == "launch"
    return root.findall("node")


def test_every_executable_of_the_launch_file_is_in_setup_py():
    execs = node_executables()
    nodes = _nodes()
    assert sorted(n.get("exec") for n in nodes) == sorted(NODES)
    for n in nodes:
        assert n.get("pkg") == "flap_ros"
        assert n.get("exec") in execs, f"{n.get('exec')} is not in setup.py NODE_EXECUTABLES"


def _table(src: str) -> set:
    """Keys of a node module's ``PARAMETERS = {...}`` (the parameters it declares in a loop), if it has one."""
    import ast

    for node in ast.parse(src).body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "PARAMETERS" for t in node.targets):
            return set(ast.literal_eval(node.value))
    return set()


def test_parameters_are_declared_by_the_nodes_and_use_sim_time_is_on():
    args = {a.get("name") for a in ET.parse(LAUNCH).getroot().findall("arg")}
    for n in _nodes():
        src = (REPO / "flap_ros" / "nodes" / f"{n.get('exec')}.py").read_text()
        declared = set(re.findall(r'declare_parameter\("([a-z_]+)"', src)) | {"use_sim_time"} | _table(src)
        params = {p.get("name"): p.get("value") for p in n.findall("param")}
        assert params.get("use_sim_time") == "true"
        assert set(params) <= declared, f"{n.get('exec')}: undeclared {set(params) - declared}"
        for v in params.values():
            for var in re.findall(r"\$\(var ([a-z_]+)\)", v):
                assert var in args


def test_physics_start_barrier_matches_flap_ros_sim():
    """The physics' barrier is flap-ros sim's; haltere, controller and gust injector take the same (their first
    publication waits for its readers)."""
    for exe in ("physics", "haltere", "controller", "gust_injector"):
        (node,) = [n for n in _nodes() if n.get("exec") == exe]
        (b,) = [p for p in node.findall("param") if p.get("name") == "start_barrier"]
        assert b.get("value").split(b.get("value-sep")) == barrier_entries(), exe
