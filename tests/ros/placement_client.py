"""The placement action from rclpy, shared by the test modules: the quick goal, an action client that
retries while the node is busy, and /tf_static."""

from __future__ import annotations

import json
import re
import subprocess
import tempfile
import time
from pathlib import Path

from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rosutil import make_pose, spin_until, target_dir

LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
)
STATUS_SUCCEEDED, STATUS_CANCELED, STATUS_ABORTED = 4, 5, 6
# The quick goal of these tests: cholecystectomy, two G1, small maps, 40 IK targets per port.
GOAL = dict(procedure="cholecystectomy", robots=["g1", "g1"], method="base-mount", n_targets=40, seed=3)


def make_goal(**kw):
    from trocar_msgs.action import PlanPlacement

    g = PlanPlacement.Goal()
    for k, v in {**GOAL, **kw}.items():
        setattr(g, k, v)
    return g


def moved_port_spec(port, tool, humanoid, arm, shift, n):
    """A PortSpec for port `port` of cholecystectomy, held by `humanoid`'s `arm`, moved by `shift`
    (m, world): its own cone targets (`n`, sampled by `trocar procedure sample`) and its RCM, shifted."""
    from trocar_msgs.msg import PortSpec

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "targets.json"
        subprocess.run([str(target_dir() / "release" / "trocar"), "procedure", "sample", "cholecystectomy",
                        "--port", str(port), "-n", str(n), "--out", str(out)], check=True, capture_output=True)
        sampled = json.loads(out.read_text())
    v = [float(x) for x in shift]
    s = PortSpec()
    s.id, s.tool, s.humanoid, s.arm = port, tool, humanoid, arm
    s.rcm.x, s.rcm.y, s.rcm.z = (a + b for a, b in zip(sampled["rcm"], v))
    s.tip_targets.header.frame_id = "world"
    s.tip_targets.poses = [
        make_pose(*(a + b for a, b in zip(t["world_from_tip"][:3], v)), t["world_from_tip"][3:])
        for t in sampled["targets"]
    ]
    return s


class Client:
    def __init__(self, ros_node):
        from trocar_msgs.action import PlanPlacement

        self.node, self.executor = ros_node
        self.client = ActionClient(self.node, PlanPlacement, "/placement/plan_placement")
        assert self.client.wait_for_server(timeout_sec=30), "action server not discovered"

    def send(self, goal, feedback=None, attempts=3):
        for _ in range(attempts):
            cb = (lambda fb: feedback.append(fb.feedback)) if feedback is not None else None
            f = self.client.send_goal_async(goal, feedback_callback=cb)
            if spin_until(self.executor, f.done, 8):
                return f.result()
        raise TimeoutError("goal request not answered")

    def result(self, handle, timeout=120):
        f = handle.get_result_async()
        assert spin_until(self.executor, f.done, timeout), "no result"
        return f.result()

    def run(self, goal, feedback=None, timeout=120, retry_busy=60.0):
        """Send `goal`; while the node reports busy (a previous goal still finishing), retry."""
        deadline = time.monotonic() + retry_busy
        while True:
            h = self.send(goal, feedback)
            assert h.accepted
            r = self.result(h, timeout)
            if r.result.code == r.result.BUSY and time.monotonic() < deadline:
                spin_until(self.executor, lambda: False, 0.5)
                continue
            return h, r

    def destroy(self):
        self.client.destroy()


def tf_static(ros_node, want_frames, timeout=20):
    from tf2_msgs.msg import TFMessage

    node, executor = ros_node
    got = []
    sub = node.create_subscription(TFMessage, "/tf_static", got.append, LATCHED)
    try:
        frames = lambda: {t.child_frame_id for m in got[-1:] for t in m.transforms}  # noqa: E731
        assert spin_until(executor, lambda: got and frames() >= set(want_frames), timeout), frames()
        return {t.child_frame_id: t for t in got[-1].transforms}
    finally:
        node.destroy_subscription(sub)


def bag_dir_of(result):
    m = re.search(r"recorded to (\S+)$", result.message)
    assert m, result.message
    return Path(m.group(1))
