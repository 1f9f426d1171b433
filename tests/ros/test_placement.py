"""The placement node against rclpy: the PlanPlacement action (feedback, result and its code, cancel,
busy, bad goals), its latched outputs and the recorded bag. The suite runs as in test_suite.py."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from placement_client import (
    STATUS_ABORTED, STATUS_CANCELED, STATUS_SUCCEEDED, Client, bag_dir_of, make_goal, moved_port_spec, tf_static, LATCHED,
)
from rosutil import diff, make_pose, matrix_to_quat, spin_until, to_plain
from suite import call
from test_suite import endoscope_targets, plan_tool_base, port_targets_msg, query


# ---------------------------------------------------------------------------------------- placement


@pytest.fixture(scope="module")
def planned(ros_node, suite):
    """One successful quick goal: (goal, result, feedback, client-side seconds)."""
    c = Client(ros_node)
    try:
        goal = make_goal()
        feedback = []
        t = time.monotonic()
        _, r = c.run(goal, feedback)
        seconds = time.monotonic() - t
        spin_until(c.executor, lambda: len(feedback) >= 3, 5)
        assert r.status == STATUS_SUCCEEDED, (r.status, r.result.message, suite.log()[-3000:])
        return goal, r.result, feedback, seconds
    finally:
        c.destroy()


def test_plan_placement_feedback_and_result(planned):
    goal, result, feedback, seconds = planned
    assert result.success and result.code == result.SUCCESS, result.message
    assert [p.name for p in result.placements] == ["g1_0", "g1_1"]
    ports = sorted((pr.port, pr.arm) for p in result.placements for pr in p.ports)
    assert ports == [(1, "right"), (2, "left"), (3, "right"), (4, "left")]  # cholecystectomy's assignment
    for p in result.placements:
        assert p.robot == "g1" and p.base.header.frame_id == "world"
        q = p.base.pose.orientation
        assert abs(q.x) < 1e-9 and abs(q.y) < 1e-9 and abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1) < 1e-9
        assert 0.6 <= p.table_height <= 1.0
        for side, m in (("left", p.left_mount), ("right", p.right_mount)):
            assert m.header.frame_id == f"{p.name}/{side}_ee" and m.child_frame_id == f"{p.name}/{side}_tool_base"
        for pr in p.ports:
            assert pr.n_targets == goal.n_targets
            assert 0.0 <= pr.verified_reach <= 1.0 and 0.0 <= pr.predicted_reach <= 1.0
    # Feedback: phases in order, progress monotone and ending at 1.
    phases = [f.phase.split()[0] for f in feedback]
    assert phases[0] == "loading" and "optimising" in phases and phases[-1] == "verifying", phases
    progress = [f.progress for f in feedback]
    assert progress == sorted(progress) and progress[-1] == pytest.approx(1.0)
    assert all(0.0 <= f.best_score <= 1.0 for f in feedback)
    # The result arrives within the library time plus 10 % (plus a fixed allowance for DDS and
    # the feedback-subscription wait of the node).
    print(f"placement goal: client {seconds:.3f} s, library {result.elapsed_s:.3f} s")
    assert seconds <= 1.1 * result.elapsed_s + 4.0


def test_tf_static_carries_the_placed_frames(ros_node, planned):
    _, result, _, _ = planned
    frames = tf_static(ros_node, ["g1_0/pelvis", "g1_1/pelvis", "g1_0/left_tool_base", "g1_1/right_tool_base"])
    for p in result.placements:
        t = frames[f"{p.name}/pelvis"]
        assert t.header.frame_id == "world"
        tr, pose = t.transform, p.base.pose
        assert (tr.translation.x, tr.translation.y, tr.translation.z) == pytest.approx(
            (pose.position.x, pose.position.y, pose.position.z))
        assert (tr.rotation.z, tr.rotation.w) == pytest.approx((pose.orientation.z, pose.orientation.w))
        for side in ("left", "right"):
            assert frames[f"{p.name}/{side}_ee"].header.frame_id == f"{p.name}/pelvis"
            assert frames[f"{p.name}/{side}_tool_base"].header.frame_id == f"{p.name}/{side}_ee"


def test_placements_are_latched_per_humanoid(ros_node, planned):
    from trocar_msgs.msg import HumanoidPlacement

    node, executor = ros_node
    _, result, _, _ = planned
    for p in result.placements:
        got = []
        sub = node.create_subscription(HumanoidPlacement, f"/placement/placements/{p.name}", got.append, LATCHED)
        try:
            assert spin_until(executor, lambda: got, 20), p.name
            problems = diff(to_plain(p), to_plain(got[-1]))
            assert not problems, problems
        finally:
            node.destroy_subscription(sub)


def test_recorded_bag_decodes_to_the_same_values(planned):
    """The run's rosbag2 bag, read with two independent readers (mcap-ros2-support, rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    goal, result, feedback, _ = planned
    bag = bag_dir_of(result)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == 9
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    want = {
        "/placement/plan_placement/goal": "trocar_msgs/action/PlanPlacement_Goal",
        "/placement/plan_placement/feedback": "trocar_msgs/action/PlanPlacement_Feedback",
        "/placement/plan_placement/result": "trocar_msgs/action/PlanPlacement_Result",
        "/placement/plan_placement/inputs/port_1": "trocar_msgs/msg/PortTargets",
        "/placement/placements/g1_0": "trocar_msgs/msg/HumanoidPlacement",
        "/tf_static": "tf2_msgs/msg/TFMessage",
    }
    for name, ty in want.items():
        assert topics[name]["topic_metadata"]["type"] == ty, name
    mcap_file = bag / meta["relative_file_paths"][0]

    decoded = {}
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        for schema, channel, _, msg in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            decoded.setdefault(channel.topic, []).append(msg)
        assert reader.get_summary().statistics.message_count == meta["message_count"]

    def plain_ns(v):  # mcap_ros2 decodes to objects with __slots__
        if hasattr(v, "__slots__") and not isinstance(v, (str, bytes, int, float)):
            return {k: plain_ns(getattr(v, k)) for k in v.__slots__}
        if isinstance(v, (list, tuple)):
            return [plain_ns(x) for x in v]
        if isinstance(v, bytes):
            return list(v)
        return v

    res = plain_ns(decoded["/placement/plan_placement/result"][0])
    problems = diff(to_plain(result), res)
    assert not problems, problems
    problems = diff(to_plain(goal), plain_ns(decoded["/placement/plan_placement/goal"][0]))
    assert not problems, problems
    fb = [plain_ns(m) for m in decoded["/placement/plan_placement/feedback"]]
    received = [to_plain(f) for f in feedback]
    assert all(r in fb for r in received), "every feedback the client got is in the bag"
    assert len(decoded["/placement/plan_placement/inputs/port_1"][0].tip_targets.poses) == goal.n_targets

    # rosbags reads the same directory (metadata.yaml + MCAP) with the type definitions from the bag.
    with AnyReader([bag]) as r:
        conns = {c.topic: c for c in r.connections}
        assert conns["/tf_static"].msgtype == "tf2_msgs/msg/TFMessage"
        seen = {}
        for conn, _, raw in r.messages(connections=list(conns.values())):
            seen.setdefault(conn.topic, []).append(r.deserialize(raw, conn.msgtype))
        assert r.message_count == meta["message_count"]
    g0 = seen["/placement/placements/g1_0"][0]
    assert g0.name == "g1_0" and g0.base.pose.position.x == pytest.approx(result.placements[0].base.pose.position.x)
    assert seen["/placement/plan_placement/result"][0].elapsed_s == result.elapsed_s


def test_cancel_a_running_goal(ros_node, suite, planned):
    c = Client(ros_node)
    try:
        feedback = []
        # More targets so the run lasts; the worker is idle after `planned`.
        deadline = time.monotonic() + 60
        while True:
            h = c.send(make_goal(n_targets=3000, seed=9), feedback)
            assert h.accepted
            spin_until(c.executor, lambda: feedback, 20)
            if feedback:
                break
            r = c.result(h)
            assert r.result.message.startswith("busy") and time.monotonic() < deadline, r.result.message
        t = time.monotonic()
        cancel = h.cancel_goal_async()
        assert spin_until(c.executor, cancel.done, 10), "cancel not answered"
        assert len(cancel.result().goals_canceling) == 1
        r = c.result(h, timeout=10)
        assert r.status == STATUS_CANCELED and not r.result.success
        assert r.result.code == r.result.CANCELED and "canceled" in r.result.message
        print(f"cancel to result {time.monotonic() - t:.3f} s")
        # Canceling it again: it is terminated.
        again = h.cancel_goal_async()
        assert spin_until(c.executor, again.done, 10) and again.result().return_code == 3  # GOAL_TERMINATED
        # The node recovers: the next goal succeeds (after the worker reaches its checkpoint).
        _, r = c.run(make_goal(n_targets=10))
        assert r.status == STATUS_SUCCEEDED, r.result.message
    finally:
        c.destroy()


def test_second_goal_while_busy_is_aborted_with_the_reason(ros_node, suite, planned):
    c = Client(ros_node)
    try:
        fb = []
        h1 = c.send(make_goal(n_targets=3000, seed=21), fb)
        assert h1.accepted and spin_until(c.executor, lambda: fb, 20)
        h2 = c.send(make_goal(n_targets=10))
        assert h2.accepted
        r2 = c.result(h2, timeout=10)
        assert r2.status == STATUS_ABORTED and r2.result.message.startswith("busy"), r2.result.message
        assert r2.result.code == r2.result.BUSY and not r2.result.success
        cancel = h1.cancel_goal_async()
        assert spin_until(c.executor, cancel.done, 10)
        assert c.result(h1, timeout=10).status == STATUS_CANCELED
    finally:
        c.destroy()


@pytest.mark.parametrize(
    "kw, pattern",
    [
        (dict(procedure="appendectomy"), r"unknown procedure 'appendectomy'"),
        (dict(procedure=""), r"^procedure: empty"),
        (dict(procedure="../procedures/cholecystectomy"), r"not a name"),
        (dict(robots=[]), r"^robots: empty.*needs 2"),
        (dict(robots=["g1"]), r"^robots: .*4 ports, but 1 robot"),
        (dict(robots=["g1", "nao"]), r"^robots\[1\]: .*unknown robot 'nao'"),
        (dict(method="genetic"), r"^method: .*unknown method 'genetic'"),
        (dict(n_targets=10**6), r"^n_targets: .*limit of 20000"),
    ],
)
def test_bad_goals_are_aborted_with_a_reason(ros_node, suite, planned, kw, pattern):
    c = Client(ros_node)
    try:
        _, r = c.run(make_goal(**kw), timeout=60)
        assert r.status == STATUS_ABORTED and not r.result.success, (r.status, r.result.message)
        assert r.result.code == r.result.BAD_GOAL, (r.result.code, r.result.message)
        assert re.search(pattern, r.result.message), r.result.message
    finally:
        c.destroy()


def test_bad_explicit_ports_are_aborted_with_a_reason(ros_node, suite, planned):
    from trocar_msgs.msg import PortSpec

    def spec(**kw):
        s = PortSpec()
        s.id, s.tool, s.humanoid, s.arm = 2, "endoscope", "g1_0", "left"  # the procedure's
        for k, v in kw.items():
            setattr(s, k, v)
        return s

    nan_tips = port_targets_msg(2, "endoscope", (0, 0, 1), [((math.nan, 0, 0), np.array([0, 0, 0, 1.0]))]).tip_targets
    cases = [
        ([spec(id=9)], r"no port 9"),
        ([spec(tool="wristed")], r"uses tool 'endoscope'"),
        ([spec(humanoid="g1_7")], r"^ports\[0\]\.humanoid: 'g1_7' is not a humanoid of this goal \(g1_0, g1_1\)"),
        ([spec(arm="up")], r"^ports\[0\]\.arm: 'up' is not an arm"),
        ([spec(), spec()], r"^ports\[1\]\.id: port 2 is given twice"),
        ([spec(tip_targets=nan_tips)], r"^ports\[0\]\.tip_targets\[0\]: .*non-finite"),
    ]
    c = Client(ros_node)
    try:
        for ports, pattern in cases:
            _, r = c.run(make_goal(ports=ports), timeout=60)
            assert r.status == STATUS_ABORTED and re.search(pattern, r.result.message), r.result.message
            assert r.result.code == r.result.BAD_GOAL, r.result.message
    finally:
        c.destroy()


def test_explicit_tip_targets_are_used(ros_node, suite, planned):
    """A goal with explicit endoscope targets at port 2: its reach is evaluated on exactly those."""
    from trocar_msgs.msg import PortSpec

    rng = np.random.default_rng(8)
    rcm = (0.18 - 0.0, 0.0, 0.8 + 0.27)  # port 2 of cholecystectomy, roughly (tilted table aside)
    tips = endoscope_targets(rcm, rng, 25)
    s = PortSpec()
    s.id, s.tool, s.humanoid, s.arm = 2, "endoscope", "g1_0", "left"
    s.rcm.x, s.rcm.y, s.rcm.z = rcm
    s.tip_targets = port_targets_msg(2, "endoscope", rcm, tips).tip_targets
    c = Client(ros_node)
    try:
        _, r = c.run(make_goal(ports=[s]))
        assert r.status == STATUS_SUCCEEDED, r.result.message
        port2 = [pr for p in r.result.placements for pr in p.ports if pr.port == 2][0]
        assert port2.n_targets == 25
    finally:
        c.destroy()


def test_goal_id_sent_twice_is_rejected(ros_node, suite, planned):
    from trocar_msgs.action import PlanPlacement

    node, executor = ros_node
    client = node.create_client(PlanPlacement.Impl.SendGoalService, "/placement/plan_placement/_action/send_goal")
    try:
        assert client.wait_for_service(timeout_sec=20)
        req = PlanPlacement.Impl.SendGoalService.Request()
        req.goal_id.uuid = np.frombuffer(os.urandom(16), dtype=np.uint8)
        req.goal = make_goal(procedure="appendectomy")  # aborts at once
        first = call(executor, client, req)
        second = call(executor, client, req)
        assert first.accepted and not second.accepted
    finally:
        node.destroy_client(client)


CLIENT_THAT_VANISHES = r"""
import os, sys, time, rclpy
from rclpy.action import ActionClient
from trocar_msgs.action import PlanPlacement
rclpy.init()
n = rclpy.create_node("vanishing_client")
c = ActionClient(n, PlanPlacement, "/placement/plan_placement")
assert c.wait_for_server(timeout_sec=30)
g = PlanPlacement.Goal()
g.procedure, g.robots, g.method, g.n_targets, g.seed = "cholecystectomy", ["g1", "g1"], "base-mount", 3000, 77
fb = []
f = c.send_goal_async(g, feedback_callback=fb.append)
t = time.time()
while time.time() - t < 30 and not fb:
    rclpy.spin_once(n, timeout_sec=0.05)
print("accepted" if f.done() and f.result().accepted else "not accepted", len(fb), flush=True)
os._exit(0)  # gone without canceling, mid-goal
"""


def test_a_client_that_disappears_mid_goal_does_not_hang_the_node(ros_node, suite, planned):
    env = dict(os.environ)
    out = subprocess.run([sys.executable, "-c", CLIENT_THAT_VANISHES], env=env, capture_output=True, text=True, timeout=90)
    assert out.returncode == 0 and out.stdout.startswith("accepted"), (out.stdout, out.stderr[-2000:])
    # Other clients are served meanwhile, by every node.
    assert query(ros_node, "g1", "left", [make_pose(0.2, 0.2, 0.0)]).success
    rcm = (0.2, -0.05, 1.06)
    assert plan_tool_base(ros_node, port_targets_msg(1, "wristed", rcm, [((0.2, -0.05, 0.86), matrix_to_quat(
        np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])))])).success
    c = Client(ros_node)
    try:
        _, r = c.run(make_goal(n_targets=10), retry_busy=90)
        assert r.status == STATUS_SUCCEEDED, r.result.message
    finally:
        c.destroy()


def test_a_moved_port_re_plans_from_the_previous_plan(ros_node, suite, planned):
    """Every-port goals of the same procedure and robots start from the node's previous plan
    (result `warm_start`): the same goal again, then port 2 moved 2 cm (explicit endoscope
    targets). Another method plans from scratch."""
    c = Client(ros_node)
    try:
        goal = make_goal(method="every-port")
        _, r0 = c.run(goal)
        assert r0.status == STATUS_SUCCEEDED, r0.result.message
        _, r1 = c.run(goal)
        assert r1.status == STATUS_SUCCEEDED and r1.result.warm_start, r1.result.message
        # Port 2's own cone targets and RCM, moved 2 cm along x.
        s = moved_port_spec(2, "endoscope", "g1_0", "left", (0.02, 0.0, 0.0), 40)
        t = time.monotonic()
        _, r2 = c.run(make_goal(method="every-port", ports=[s]))
        seconds = time.monotonic() - t
        assert r2.status == STATUS_SUCCEEDED, r2.result.message
        assert r2.result.warm_start, r2.result.message
        print(f"warm re-plan: client {seconds:.3f} s, library {r2.result.elapsed_s:.3f} s")
        _, r3 = c.run(make_goal(method="exact"))
        assert r3.status == STATUS_SUCCEEDED and not r3.result.warm_start, r3.result.message
    finally:
        c.destroy()
