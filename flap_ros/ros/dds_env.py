"""Localhost-only DDS environment for every flap_ros process.

No ROS import here: this module is used *before* rclpy is imported or initialised (by the
``flap-ros`` launcher, the tests, the benchmarks and the node executables themselves).

The profile ``config/dds/localhost_fastdds.xml`` binds every Fast DDS UDP socket to 127.0.0.1,
adds shared memory, disables multicast and names 127.0.0.1 as the only initial peer.
``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` stops rmw_fastrtps from overriding it.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, MutableMapping

from flap_ros.core.paths import config_file

#: The project's own DDS domain (keeps flap_ros traffic apart from other ROS graphs).
FLAP_ROS_DOMAIN_ID = 47

_PROFILE_NAME = "localhost_fastdds.xml"


def profile_path() -> Path:
    """Path of the localhost-only Fast DDS profile, ``config/dds/localhost_fastdds.xml`` where
    :func:`flap_ros.core.paths.config_file` finds the shipped config. Raises FileNotFoundError otherwise."""
    return config_file(f"dds/{_PROFILE_NAME}")


def dds_environment(base: Mapping[str, str] | None = None, domain_id: int | None = None) -> dict:
    """Return a copy of ``base`` (default ``os.environ``) with the localhost-only DDS settings."""
    env = dict(os.environ if base is None else base)
    profile = str(profile_path())
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    else:
        env.setdefault("ROS_DOMAIN_ID", str(FLAP_ROS_DOMAIN_ID))
    return env


def apply_dds_environment(env: MutableMapping[str, str] | None = None) -> None:
    """Set the localhost-only DDS variables in this process (call before ``rclpy.init``)."""
    target = os.environ if env is None else env
    new = dds_environment(target)
    for key in ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS"):
        target.pop(key, None)
    target.update({k: new[k] for k in (
        "FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE",
        "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID")})


class DomainLock:
    """A ROS_DOMAIN_ID held by this process for one run, so that two flap_ros runs started at the same time on
    this machine never share a domain (their lockstep messages would mix). The lock is an ``flock`` on a
    file per domain in the temporary folder: it goes with the process, even when it is killed.

    :meth:`acquire` takes ``preferred`` when no other run holds it, else the first free domain of
    ``spare`` (:attr:`moved` then says so)."""

    def __init__(self):
        self.domain_id: int | None = None
        self.moved = False
        self._fh = None

    def acquire(self, preferred: int, spare=range(200, 233)) -> int:
        import fcntl
        import tempfile

        folder = Path(tempfile.gettempdir()) / "flap_ros_domains"
        folder.mkdir(exist_ok=True)
        for d in [int(preferred)] + [d for d in spare if d != int(preferred)]:
            fh = open(folder / f"{d}.lock", "w")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                continue
            self._fh, self.domain_id, self.moved = fh, d, d != int(preferred)
            return d
        raise RuntimeError(f"no free ROS_DOMAIN_ID among {preferred} and {spare.start}-{spare.stop - 1}")

    def release(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
