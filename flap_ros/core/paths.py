"""Where the shipped configuration lives: the one lookup of the ``config/`` folder.

The folder is searched, in this order, in

1. the source tree (``<repo>/config``, beside the ``flap_ros`` package: a checkout or an editable install);
2. ``<sys.prefix>/share/flap_ros/config`` (``pip install .`` into a virtual environment);
3. ``<prefix>/share/flap_ros/config`` for every prefix of ``AMENT_PREFIX_PATH`` (a colcon or ROS 2
   install after ``source install/setup.bash``, where ``ros2 run`` finds the nodes).

Pure Python; no ROS import (the ament prefixes are read from the environment, as ament_index does).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["config_dirs", "config_file", "PACKAGE"]

PACKAGE = "flap_ros"


def config_dirs() -> list[Path]:
    """The candidate ``config/`` folders, in lookup order (existing or not)."""
    dirs = [Path(__file__).resolve().parents[2] / "config", Path(sys.prefix) / "share" / PACKAGE / "config"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            d = Path(prefix) / "share" / PACKAGE / "config"
            if d not in dirs:
                dirs.append(d)
    return dirs


def config_file(relative: str | os.PathLike) -> Path:
    """The first shipped file ``config/<relative>`` (e.g. ``bumblebee.yaml``, ``dds/localhost_fastdds.xml``).

    Raises
    ------
    FileNotFoundError
        If no candidate folder has it; the message lists every place looked in.
    """
    tried = [d / relative for d in config_dirs()]
    for path in tried:
        if path.is_file():
            return path
    raise FileNotFoundError(f"{PACKAGE} config file {relative} not found; looked in: "
                            + ", ".join(str(p) for p in tried))
