"""flap_ros: an ament_python package (the repository root is the package root)."""
import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "flap_ros"

# Executables installed into lib/flap_ros (setup.cfg), where `ros2 run flap_ros <exe>` finds them.
NODE_EXECUTABLES: dict[str, str] = {
    "topic_probe": "flap_ros.nodes.topic_probe:main",
    "physics": "flap_ros.nodes.physics:main",
    "haltere": "flap_ros.nodes.haltere:main",
    "controller": "flap_ros.nodes.controller:main",
    "gust_injector": "flap_ros.nodes.gust_injector:main",
    "recorder": "flap_ros.nodes.recorder:main",
    "visualizer": "flap_ros.nodes.visualizer:main",
    "flight": "flap_ros.nodes.flight:main",
}


def tree(src):
    """(install_dir, files) pairs for every file under ``src``, keeping the folder layout."""
    out = []
    for root, _dirs, files in os.walk(src):
        if files:
            out.append((os.path.join("share", PACKAGE, root), [os.path.join(root, f) for f in files]))
    return out


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["flap_ros", "flap_ros.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
    ] + tree("config") + tree("msg_docs") + [("share/" + PACKAGE + "/launch", glob("launch/*"))],
    python_requires=">=3.11",
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "pyyaml>=6",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "control>=0.10",
        "cma>=3.3",
        "matplotlib>=3.7",
        "numba>=0.59",
        "dask>=2024.1",
        "distributed>=2024.1",
        "imageio-ffmpeg>=0.4",      # flap-ros render: mp4 with its own ffmpeg binary
        "tqdm>=4.60",               # progress on a terminal
    ],
    extras_require={
        # rclpy and the message packages from PyPI (a full ROS 2 Jazzy install provides them instead)
        "ros-pypi": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "test": ["pytest>=7", "rosbags>=0.9", "colcon-common-extensions", "setuptools<80", "gymnasium>=1.0",
                 "py-spy>=0.3"],      # py-spy: profiling the nodes (docs/speed.md)
        # the Gymnasium environment (flap_ros.control.gym_env)
        "gym": ["gymnasium>=1.0"],
    },
    zip_safe=True,
    maintainer="flap_ros developers",
    description="A virtual bumblebee on ROS 2 (CDAM aerodynamics, delayed PD flight control, gusts, bags)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": ["flap-ros = flap_ros.cli.main:main"]
        + [f"{name} = {target}" for name, target in NODE_EXECUTABLES.items()],
    },
)
