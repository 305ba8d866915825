"""A real rclpy node started with the project's DDS profile binds every UDP socket to 127.0.0.1."""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import textwrap
import time

from flap_ros.ros.dds_env import FLAP_ROS_DOMAIN_ID, dds_environment, profile_path

NODE_SCRIPT = textwrap.dedent("""
    import sys, time
    import rclpy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node("dds_loopback_probe")
    pub = node.create_publisher(String, "/flap/dds_probe", 10)
    sub = node.create_subscription(String, "/flap/dds_probe", lambda m: None, 10)
    for _ in range(20):
        pub.publish(String(data="probe"))
        rclpy.spin_once(node, timeout_sec=0.05)
    print("READY", flush=True)
    sys.stdin.readline()        # keep the sockets open until the test has looked
    node.destroy_node()
    rclpy.shutdown()
""")


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    return inodes


def _udp_sockets(pid: int) -> list[tuple[str, str]]:
    """(local address hex, family) of every UDP socket owned by ``pid``, from /proc/net/udp{,6}."""
    inodes = _socket_inodes(pid)
    found = []
    for fam, table in (("ipv4", "/proc/net/udp"), ("ipv6", "/proc/net/udp6")):
        with open(table) as fh:
            next(fh)
            for line in fh:
                cols = line.split()
                if cols[9] in inodes:
                    found.append((cols[1].split(":")[0], fam))
    return found


def test_profile_is_localhost_only():
    text = profile_path().read_text()
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in text
    assert "<type>SHM</type>" in text
    assert "multicast" not in text.lower().replace("no multicast", "")
    env = dds_environment({})
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(profile_path())
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["ROS_DOMAIN_ID"] == str(FLAP_ROS_DOMAIN_ID)


@contextlib.contextmanager
def _running_node():
    """A real rclpy node in a subprocess with the project's DDS environment, up (``READY``) while the block runs;
    told to exit, and killed if it does not, afterwards."""
    proc = subprocess.Popen([sys.executable, "-c", NODE_SCRIPT], env=dds_environment(),
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.strip() == "READY", proc.stderr.read() if proc.poll() is not None else line
        yield proc
    finally:
        try:
            proc.stdin.write("\n")
            proc.stdin.flush()
        except (BrokenPipeError, ValueError):
            pass
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_real_node_binds_udp_to_loopback_only():
    with _running_node() as proc:
        time.sleep(0.2)
        socks = _udp_sockets(proc.pid)
        assert socks, "the node opened no UDP socket at all (is Fast DDS running?)"
        loopback_v4 = "0100007F"  # 127.0.0.1, little-endian hex as in /proc/net/udp
        bad = [s for s in socks if s != (loopback_v4, "ipv4")]
        assert not bad, f"UDP sockets not bound to 127.0.0.1: {bad} (all: {socks})"


def test_real_node_listens_on_shared_memory():
    """Samples between processes of this host go through shared memory: the node maps a Fast DDS SHM port (its
    listening queue) besides its segment. With a ``defaultUnicastLocatorList`` of UDP locators in the profile
    it maps no port, and every sample goes over UDP loopback at several times the CPU per sample
    (docs/speed.md)."""
    with _running_node() as proc:
        with open(f"/proc/{proc.pid}/maps") as fh:
            shm = {ln.split()[-1] for ln in fh if "/dev/shm/fastrtps" in ln}
        ports = sorted(p for p in shm if "/fastrtps_port" in p)
        assert ports, f"the node maps no Fast DDS shared-memory port (mapped: {sorted(shm)}): samples would go over UDP"
