"""flap_ros.ros.deferred through real DDS: queued publications arrive complete and in their order (calls expanded
where they were queued), while the caller runs code that released the GIL; a sender's error reaches the caller;
misuse is refused. One rclpy process of its own (the project's localhost DDS environment)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("rclpy")

from flap_ros.ros.dds_env import dds_environment  # noqa: E402

#: a DDS domain of this test process (test_nodes uses 100 + pid % 100)
DOMAIN = 100 + (os.getpid() + 53) % 100

SCRIPT = r"""
import json, sys, threading, time
import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from flap_ros.ros import conversions as cv
from flap_ros.ros.deferred import DeferredPublishing
from flap_ros.ros.launcher import wait_for_matched

rclpy.init()
node = rclpy.create_node("deferred_test")
qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
got = {"a": [], "b": []}
lock = threading.Lock()
enc = cv.wing_joints_template()
Z = [0.0] * enc.n
def stamp(data):
    return cv.cdr_stamp_ns(data)
for k in got:
    node.create_subscription(JointState, f"/deferred_{k}", lambda d, k=k: got[k].append(stamp(d)), qos, raw=True)
pa = node.create_publisher(JointState, "/deferred_a", qos)
pb = node.create_publisher(JointState, "/deferred_b", qos)
wait_for_matched([pa, pb], timeout_s=20)
sending = DeferredPublishing()
a, b = sending.wrap(pa), sending.wrap(pb)
def later(k0):
    # built when the sender gets there: two messages each on a and b
    return [(pa, enc.encode(k0, Z)), (pb, enc.encode(k0, Z)),
            (pa, enc.encode(k0 + 1, Z)), (pb, enc.encode(k0 + 1, Z))]
n = 0
for stroke in range(50):
    a.publish(enc.encode(n, [float(n)] * enc.n)); n += 1
    sending.put_call(later, n); n += 2
    msg = JointState(); msg.header.stamp.sec, msg.header.stamp.nanosec = 0, n; msg.name = ["x"]; msg.position = [1.0]
    b.publish(msg); n += 1
    r = sending.during(time.sleep, 0.002)         # sleeps without the GIL: the sender sends meanwhile
    assert r is None and sending.pending == 0
a.publish(enc.encode(n, Z))
sending.flush()
errors = {}
a.publish(enc.encode(n + 1, Z))
sending.start()
try:
    sending.start()
except RuntimeError as exc:
    errors["start twice"] = str(exc)
sending.wait()
node.destroy_publisher(pb)
b.publish(enc.encode(n + 2, Z))           # the destroyed publisher: the sender fails
try:
    sending.during(time.sleep, 0.001)
except Exception as exc:
    errors["sender"] = type(exc).__name__
sending.close()
a.publish(enc.encode(n + 3, Z))
try:
    sending.during(time.sleep, 0.001)
except RuntimeError as exc:
    errors["closed"] = str(exc)
end = time.monotonic() + 20
while time.monotonic() < end and (len(got["a"]) < 152 or len(got["b"]) < 150):
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps({"got": got, "sent": sending.sent, "errors": errors}))
"""


def test_deferred_publications_arrive_complete_and_in_order():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=dds_environment(domain_id=DOMAIN), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    got = out["got"]
    # each stroke queued: a (n), then a call giving a (n+1), b (n+1), a (n+2), b (n+2), then b (n+3): per topic in order
    want_a = [s for k in range(50) for s in (4 * k, 4 * k + 1, 4 * k + 2)] + [200, 201]
    want_b = [s for k in range(50) for s in (4 * k + 1, 4 * k + 2, 4 * k + 3)]
    assert got["a"] == want_a
    assert got["b"] == want_b
    assert out["sent"] == 50 * 6 + 2
    assert "still being sent" in out["errors"]["start twice"]
    assert out["errors"]["sender"]                      # the destroyed publisher's error, raised in the caller
    assert "closed" in out["errors"]["closed"]           # refused after close, not a wait for a thread that is gone
