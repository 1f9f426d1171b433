"""What msgs/trocar_msgs promises about the placement node, checked from rclpy, one test per promise:
open humanoid/arm slots chosen by the planner (and refused by the methods that cannot choose), the
result `code` on every path, bad goals refused naming the field while the node keeps serving, a
connected /tf_static whose composition equals the plan's numbers, the latched base poses, and a cancel
that frees the node within 0.5 s. The suite runs as in test_suite.py."""

from __future__ import annotations

import math
import random
import re
import time

import numpy as np
import pytest

from placement_client import LATCHED, STATUS_ABORTED, STATUS_CANCELED, STATUS_SUCCEEDED, Client, make_goal
from rosutil import quat_to_matrix, spin_until

CANCEL_BUDGET_S = 0.5


def spec(port, humanoid="", arm="", **kw):
    from trocar_msgs.msg import PortSpec

    s = PortSpec()
    s.id, s.humanoid, s.arm = port, humanoid, arm
    for k, v in kw.items():
        setattr(s, k, v)
    return s


def tip_targets(points):
    from geometry_msgs.msg import Pose, PoseArray

    a = PoseArray()
    a.header.frame_id = "world"
    for x, y, z in points:
        p = Pose()
        p.position.x, p.position.y, p.position.z = float(x), float(y), float(z)
        p.orientation.w = 1.0
        a.poses.append(p)
    return a


def assignment(result):
    """{port: (humanoid, arm)} of a result."""
    return {pr.port: (p.name, pr.arm) for p in result.placements for pr in p.ports}


@pytest.fixture(scope="module")
def client(ros_node, suite):
    c = Client(ros_node)
    yield c
    c.destroy()


# ------------------------------------------------------------------------ PortSpec humanoid / arm


def test_an_empty_arm_and_humanoid_are_chosen_by_every_port(client):
    """Port 1 moved to g1_0's left arm (the procedure has it on the right), port 2 left open: the
    only free arm is g1_0's right one (ports 3 and 4 keep g1_1's arms), which the procedure does not
    give port 2: the node must plan the open slot, not substitute the procedure's assignment."""
    goal = make_goal(method="every-port", ports=[spec(1, "g1_0", "left"), spec(2)])
    _, r = client.run(goal)
    assert r.status == STATUS_SUCCEEDED and r.result.code == r.result.SUCCESS, r.result.message
    got = assignment(r.result)
    assert got[1] == ("g1_0", "left") and got[2] == ("g1_0", "right"), got
    assert got[3][0] == got[4][0] == "g1_1", got


def test_all_slots_open_give_a_valid_reported_assignment(client):
    goal = make_goal(method="every-port", n_targets=10, ports=[spec(i) for i in (1, 2, 3, 4)])
    _, r = client.run(goal, timeout=300)
    assert r.result.code == r.result.SUCCESS, r.result.message
    got = assignment(r.result)
    assert sorted(got) == [1, 2, 3, 4], got
    arms = list(got.values())
    assert len(set(arms)) == 4, f"an arm holds two ports: {got}"
    assert {h for h, _ in arms} == {"g1_0", "g1_1"}, got
    # The frames of each humanoid follow its chosen ports.
    for p in r.result.placements:
        for pr in p.ports:
            assert pr.n_targets == 10 and pr.arm in ("left", "right")


@pytest.mark.parametrize("method", ["base-mount", "exact", "heuristic"])
def test_open_slots_with_a_method_that_cannot_choose_are_refused(client, method):
    _, r = client.run(make_goal(method=method, ports=[spec(2, humanoid="g1_0")]), timeout=60)
    assert r.status == STATUS_ABORTED and r.result.code == r.result.BAD_GOAL, r.result.message
    assert r.result.message.startswith("ports[0].arm: "), r.result.message
    assert method in r.result.message and "every-port" in r.result.message


# ------------------------------------------------------------------------------ codes, bad goals


def with_rcm(port_spec, rcm):
    port_spec.rcm.x, port_spec.rcm.y, port_spec.rcm.z = map(float, rcm)
    return port_spec


def bad_goal_cases():
    """(what, goal fields, pattern of the reason: the field first)."""
    nan = (math.nan, 0.0, 1.0)
    tips = tip_targets([(0.2, 0.0, 0.9)])
    return [
        ("unknown method", dict(method="genetic"), r"^method: .*genetic"),
        ("unknown robot", dict(robots=["g1", "nao"]), r"^robots\[1\]: .*nao"),
        ("NaN rcm", dict(ports=[with_rcm(spec(2, "g1_0", "left", tip_targets=tips), nan)]), r"^ports\[0\]\.rcm: "),
        ("NaN tip", dict(ports=[spec(2, "g1_0", "left", tip_targets=tip_targets([nan]))]), r"^ports\[0\]\.tip_targets\[0\]: "),
        ("arm twice", dict(ports=[spec(1, "g1_0", "left"), spec(2, "g1_0", "right"), spec(3, "g1_0", "left")]),
         r"^ports\[2\]\.arm: ports 1 and 3 are both on the left arm of g1_0"),
        ("rcm in the table", dict(ports=[with_rcm(spec(2, "g1_0", "left", tip_targets=tips), (0.0, 0.0, 0.7))]),
         r"^ports\[0\]\.rcm: .*inside the table"),
        ("no procedure", dict(procedure=""), r"^procedure: "),
        ("too many targets", dict(n_targets=10**6), r"^n_targets: "),
    ]


def test_bad_goals_are_refused_with_bad_goal_naming_the_field_and_the_node_keeps_serving(client):
    for what, kw, pattern in bad_goal_cases():
        _, r = client.run(make_goal(**kw), timeout=60)
        assert r.status == STATUS_ABORTED and not r.result.success, (what, r.result.message)
        assert r.result.code == r.result.BAD_GOAL, (what, r.result.code, r.result.message)
        assert re.search(pattern, r.result.message), (what, r.result.message)
        assert not r.result.placements
    # A good goal right after is served.
    _, r = client.run(make_goal(n_targets=10))
    assert r.status == STATUS_SUCCEEDED and r.result.code == r.result.SUCCESS and r.result.success


def test_an_unreachable_port_is_infeasible_not_a_bad_goal(client):
    # Every port's targets 5 m away from the table: a valid goal no base can serve.
    far = [
        with_rcm(spec(i, h, a, tip_targets=tip_targets([(5.0, 5.0, 0.9)])), (5.0, 5.0, 1.0))
        for i, h, a in ((1, "g1_0", "right"), (2, "g1_0", "left"), (3, "g1_1", "right"), (4, "g1_1", "left"))
    ]
    _, r = client.run(make_goal(method="every-port", ports=far), timeout=120)
    assert r.status == STATUS_ABORTED and r.result.code == r.result.INFEASIBLE, (r.result.code, r.result.message)
    assert r.result.message.startswith("no feasible placement")


# --------------------------------------------------------------------------------- TF tree, poses


def matrix(translation, rotation):
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix((rotation.x, rotation.y, rotation.z, rotation.w))
    m[:3, 3] = (translation.x, translation.y, translation.z)
    return m


def pose_matrix(p):
    return matrix(p.position, p.orientation)


def tf_matrix(t):
    return matrix(t.transform.translation, t.transform.rotation)


@pytest.fixture(scope="module")
def plan(client):
    """A plan and the /tf_static message that follows it."""
    _, r = client.run(make_goal(n_targets=20, seed=5))
    assert r.result.code == r.result.SUCCESS, r.result.message
    return r.result


def latched_sample(ros_node, msg_type, topic, is_it, timeout=20):
    """The first sample of a latched topic for which `is_it(sample)` holds (a late joiner may get
    older samples first)."""
    node, executor = ros_node
    got = []
    sub = node.create_subscription(msg_type, topic, got.append, LATCHED)
    try:
        assert spin_until(executor, lambda: any(is_it(m) for m in got), timeout), (topic, got[-1:])
        return next(m for m in got if is_it(m))
    finally:
        node.destroy_subscription(sub)


def latest_tf(ros_node, result):
    """/tf_static as published after `result` (its table frame has the result's stamp)."""
    from tf2_msgs.msg import TFMessage

    def of_result(m):
        return any(t.child_frame_id == "table" and t.header.stamp == result.table.header.stamp for t in m.transforms)

    return {t.child_frame_id: t for t in latched_sample(ros_node, TFMessage, "/tf_static", of_result).transforms}


def world_from(frames, frame):
    """Compose /tf_static from `frame` up to world (fails on a dangling frame or a cycle)."""
    m, seen = np.eye(4), []
    while frame != "world":
        assert frame in frames, f"frame '{frame}' has no parent on /tf_static (path {seen})"
        assert frame not in seen, f"cycle through {frame}"
        seen.append(frame)
        t = frames[frame]
        m = tf_matrix(t) @ m
        frame = t.header.frame_id
    return m


def named_frames(result):
    names = {result.table.header.frame_id}
    for p in result.placements:
        names.add(p.base.header.frame_id)
        for t in (p.left_ee, p.right_ee, p.left_mount, p.right_mount):
            names |= {t.header.frame_id, t.child_frame_id}
        names |= {f"port_{pr.port}" for pr in p.ports}
    return names


def test_tf_static_is_one_tree_rooted_at_world_matching_the_plan(ros_node, plan):
    frames = latest_tf(ros_node, plan)
    assert named_frames(plan) - {"world"} <= set(frames), named_frames(plan) - set(frames)
    for f in frames:
        world_from(frames, f)  # every published frame reaches world
    assert np.allclose(world_from(frames, "table"), pose_matrix(plan.table.pose), atol=1e-9)
    solved = 0
    for p in plan.placements:
        base = pose_matrix(p.base.pose)
        assert np.allclose(world_from(frames, f"{p.name}/pelvis"), base, atol=1e-9)
        for side in ("left", "right"):
            ee, mount = getattr(p, f"{side}_ee"), getattr(p, f"{side}_mount")
            assert ee.header.frame_id == f"{p.name}/pelvis" and ee.child_frame_id == mount.header.frame_id
            want = base @ tf_matrix(ee) @ tf_matrix(mount)
            got = world_from(frames, f"{p.name}/{side}_tool_base")
            assert np.allclose(got, want, atol=1e-9), (p.name, side, got - want)
        for pr in p.ports:
            rcm = np.array([pr.rcm.x, pr.rcm.y, pr.rcm.z])
            assert np.allclose(world_from(frames, f"port_{pr.port}")[:3, 3], rcm, atol=1e-9)
            if pr.ik_solution:
                # Independent of the TF code: the IK solution puts the tool shaft (x of the tool
                # base) through the port's RCM, within the IK tolerance.
                solved += 1
                t0 = world_from(frames, f"{p.name}/{pr.arm}_tool_base")
                d = rcm - t0[:3, 3]
                off_axis = np.linalg.norm(d - t0[:3, 0] * d.dot(t0[:3, 0]))
                assert off_axis < 2e-3, (p.name, pr.port, off_axis)
                assert len(getattr(p, f"{pr.arm}_joints")) > 0
    assert solved > 0, "no arm at an IK solution: the TF check of the tool shaft is vacuous"


def test_every_frame_the_suite_names_reaches_world(ros_node, plan):
    """The capability maps' and markers' frames too: /tf_static from every publisher (capmap_server
    and placement), merged as tf2 does."""
    from tf2_msgs.msg import TFMessage
    from trocar_msgs.msg import CapabilityMapList
    from visualization_msgs.msg import MarkerArray

    node, executor = ros_node
    tfs, maps, markers = [], [], []
    subs = [
        node.create_subscription(TFMessage, "/tf_static", tfs.append, LATCHED),
        node.create_subscription(CapabilityMapList, "/capmap_server/metadata", maps.append, LATCHED),
        node.create_subscription(MarkerArray, "/capmap_server/markers", markers.append, LATCHED),
    ]
    try:
        named = named_frames(plan)

        def all_named():
            names = set(named)
            names |= {m.header.frame_id for lst in maps[-1:] for m in lst.maps}
            names |= {m.header.frame_id for a in markers for m in a.markers}
            frames = {t.child_frame_id: t for msg in tfs for t in msg.transforms}
            return names, frames

        def connected():
            names, frames = all_named()
            return maps and markers and names - {"world"} <= set(frames)

        assert spin_until(executor, connected, 30), all_named()[0] - set(all_named()[1])
        names, frames = all_named()
        assert any(n.startswith("g1/") for n in names), names  # the maps' frames were collected
        for n in names:
            world_from(frames, n)
    finally:
        for s in subs:
            node.destroy_subscription(s)


def test_base_pose_is_latched_per_humanoid_in_world(ros_node, plan):
    from geometry_msgs.msg import PoseStamped

    node, _ = ros_node
    for p in plan.placements:
        topic = f"/{p.name}/base_pose"
        got = latched_sample(ros_node, PoseStamped, topic, lambda m: m.header.stamp == p.base.header.stamp)
        assert got.header.frame_id == "world"
        assert np.allclose(pose_matrix(got.pose), pose_matrix(p.base.pose), atol=1e-12)
        info = node.get_publishers_info_by_topic(topic)
        assert info and info[0].topic_type == "geometry_msgs/msg/PoseStamped"


# -------------------------------------------------------------------------------------- cancel


def cancel_during(c, phase, delay, seed):
    """Start a long every-port goal, cancel it `delay` s into `phase`: (result, cancel→result s,
    the cancel's time)."""
    fb = []
    h = c.send(make_goal(method="every-port", n_targets=3000, seed=seed), fb)
    assert h.accepted
    assert spin_until(c.executor, lambda: any(f.phase.startswith(phase) for f in fb), 120), [f.phase for f in fb]
    spin_until(c.executor, lambda: False, delay)
    t = time.monotonic()
    cancel = h.cancel_goal_async()
    assert spin_until(c.executor, cancel.done, 5), "cancel not answered"
    r = c.result(h, timeout=10)
    return r, time.monotonic() - t, t


@pytest.mark.parametrize("phase", ["optimising", "verifying"])
def test_cancel_frees_the_node_within_half_a_second(client, phase):
    rng = random.Random(phase)
    r, latency, t = cancel_during(client, phase, rng.uniform(0.0, 0.3), seed=rng.randrange(1000))
    assert r.status == STATUS_CANCELED and r.result.code == r.result.CANCELED, r.result.message
    print(f"cancel during {phase}: result after {latency:.3f} s")
    assert latency <= CANCEL_BUDGET_S, f"canceled result after {latency:.3f} s"
    if phase == "verifying":
        # The partial best: the plan found, with the ports verified before the cancel.
        assert [p.name for p in r.result.placements] == ["g1_0", "g1_1"], r.result.message
        assert all(pr.n_targets in (0, 3000) for p in r.result.placements for pr in p.ports)
    # A goal sent 0.5 s after the cancel is accepted and planned (no busy retry).
    spin_until(client.executor, lambda: False, max(0.0, t + CANCEL_BUDGET_S - time.monotonic()))
    h = client.send(make_goal(n_targets=10))
    assert h.accepted
    r = client.result(h)
    assert r.result.code == r.result.SUCCESS, r.result.message
