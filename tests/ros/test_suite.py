"""trocar's node suite (capmap_server, port_planner, placement) against rclpy on Fast DDS.

The suite runs from launch_scripts/trocar_suite.sh with small maps and a quick placement search. From
rclpy: the graph (nodes, topics with types as `ros2 topic list -t` shows them, services, the action),
~/metadata and ~/markers, ~/query_reachability, PortTargets → ToolBaseTargets and PlanToolBase, bad
input everywhere, names, namespaces and parameters. The placement action is in test_placement.py and
test_placement_contract.py.
"""

from __future__ import annotations

import math
import os
import random
import re
import subprocess
import time

import numpy as np
import pytest
import yaml
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

from placement_client import LATCHED, RELIABLE
from rosutil import REPO, make_pose, matrix_to_quat, quat_to_matrix, random_quat, spin_until
from suite import NODES, Suite, call, node_binary



# ------------------------------------------------------------------------------------------ graph


PARAMETER_SERVICES = (
    "describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
    "set_parameters", "set_parameters_atomically",
)


def graph_gaps(node, ns: str) -> list[str]:
    """What rclpy's graph still lacks of the suite in namespace `ns`: node names (from each node's
    `ros_discovery_info`), and the request reader and reply writer of every service."""
    gaps = []
    names = set(node.get_node_names_and_namespaces())
    gaps += [f"node {ns}/{n}" for n in NODES if (n, ns) not in names]
    services = {n: [f"{n}/{p}" for p in PARAMETER_SERVICES] for n in NODES}
    services["capmap_server"].append("capmap_server/query_reachability")
    services["port_planner"].append("port_planner/plan_tool_base")
    services["placement"].append("placement/plan_placement/_action/send_goal")
    for srvs in services.values():
        for srv in srvs:
            if not node.get_subscriptions_info_by_topic(f"rq{ns}/{srv}Request", no_mangle=True):
                gaps.append(f"request reader rq{ns}/{srv}Request")
            if not node.get_publishers_info_by_topic(f"rr{ns}/{srv}Reply", no_mangle=True):
                gaps.append(f"reply writer rr{ns}/{srv}Reply")
    return gaps


def test_graph_complete_after_concurrent_starts(ros_node, tmp_path):
    """Regression (CI of 2026-12-16, then 5 of 8 local starts): with the three nodes starting together
    on two loaded cores, rclpy (Fast DDS) acknowledged every SEDP announcement of a node but left some
    endpoints out of its graph for good: a node missing from the node list, a service that never
    became available. The vendored rustdds re-announces its endpoints after discovering a participant
    (nodes/vendor/rustdds/README.trocar.md). Three suites start one after another while this node
    polls the graph (as `ros2 node list` / `wait_for_service` would); each must appear completely."""
    node, executor = ros_node
    for k in range(3):
        ns = f"/concurrent{k}"
        run_dir = tmp_path / ns.strip("/")
        run_dir.mkdir()
        s = Suite(run_dir, extra_args=["-r", f"__ns:={ns}"])
        try:
            complete = spin_until(executor, lambda: not graph_gaps(node, ns), 20)
            assert complete, f"start {k}: still missing after 20 s: {graph_gaps(node, ns)}\n{s.log()[-3000:]}"
        finally:
            rc = s.stop()
        assert rc in (0, 130), f"launcher exited with {rc}:\n{s.log()[-3000:]}"
        # Stopped nodes leave the node list at once (regression: placement's worker thread kept the
        # context alive, so its names stayed until the participant's lease ran out).
        gone = spin_until(executor, lambda: all(n != ns for _, n in node.get_node_names_and_namespaces()), 10)
        assert gone, f"start {k}: still listed after stop: {node.get_node_names_and_namespaces()}"


def test_graph_lists_nodes_topics_services_and_action(ros_node, suite):
    node, executor = ros_node
    want_topics = {
        "/capmap_server/metadata": "trocar_msgs/msg/CapabilityMapList",
        "/capmap_server/markers": "visualization_msgs/msg/MarkerArray",
        "/port_planner/port_targets": "trocar_msgs/msg/PortTargets",
        "/port_planner/tool_base_targets": "trocar_msgs/msg/ToolBaseTargets",
        "/tf_static": "tf2_msgs/msg/TFMessage",
        "/placement/plan_placement/_action/feedback": "trocar_msgs/action/PlanPlacement_FeedbackMessage",
        "/placement/plan_placement/_action/status": "action_msgs/msg/GoalStatusArray",
        "/rosout": "rcl_interfaces/msg/Log",
    }
    want_services = {
        "/capmap_server/query_reachability": "trocar_msgs/srv/QueryReachability",
        "/port_planner/plan_tool_base": "trocar_msgs/srv/PlanToolBase",
        "/placement/plan_placement/_action/send_goal": "trocar_msgs/action/PlanPlacement_SendGoal",
        "/placement/plan_placement/_action/get_result": "trocar_msgs/action/PlanPlacement_GetResult",
        "/placement/plan_placement/_action/cancel_goal": "action_msgs/srv/CancelGoal",
        "/capmap_server/get_parameters": "rcl_interfaces/srv/GetParameters",
    }

    def seen():
        topics = dict(node.get_topic_names_and_types())  # what `ros2 topic list -t` prints
        services = dict(node.get_service_names_and_types())
        return all(t in topics.get(n, []) for n, t in want_topics.items()) and all(
            t in services.get(n, []) for n, t in want_services.items()
        )

    assert spin_until(executor, seen, 30), (
        f"topics {node.get_topic_names_and_types()}\nservices {node.get_service_names_and_types()}"
    )
    nodes = node.get_node_names_and_namespaces()
    for n in NODES:
        assert (n, "/") in nodes, nodes
    # `ros2 topic info -v`: the metadata publisher is reliable and transient-local.
    info = node.get_publishers_info_by_topic("/capmap_server/metadata")
    assert info and info[0].qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert info[0].qos_profile.reliability == ReliabilityPolicy.RELIABLE


def test_parameters_visible_through_the_parameter_services(ros_node, suite):
    from rcl_interfaces.srv import GetParameters

    node, executor = ros_node
    client = node.create_client(GetParameters, "/capmap_server/get_parameters")
    try:
        assert client.wait_for_service(timeout_sec=20)
        req = GetParameters.Request()
        req.names = ["robots", "grid.voxel", "query.max_poses"]
        resp = call(executor, client, req)
        robots, voxel, max_poses = resp.values
        # small_maps.yaml overrides trocar.yaml.
        assert list(robots.string_array_value) == ["g1", "h1"]
        assert voxel.double_value == pytest.approx(0.1)
        assert max_poses.integer_value == 20000
    finally:
        node.destroy_client(client)


def test_rosout_carries_node_logs(ros_node, suite):
    _, executor = ros_node
    assert spin_until(executor, lambda: {m.name for m in suite.rosout} >= set(NODES), 20), (
        f"rosout records from {sorted({m.name for m in suite.rosout})}"
    )


# ------------------------------------------------------------------------------------ capmap_server


def metadata(ros_node, robots=("g1", "h1")):
    from trocar_msgs.msg import CapabilityMapList

    node, executor = ros_node
    got = []
    sub = node.create_subscription(CapabilityMapList, "/capmap_server/metadata", got.append, LATCHED)
    try:
        assert spin_until(
            executor, lambda: got and {m.robot for m in got[-1].maps} >= set(robots), 60
        ), "no complete metadata"
        return got[-1]
    finally:
        node.destroy_subscription(sub)


def test_metadata_lists_both_arms_of_each_robot(ros_node, suite):
    maps = metadata(ros_node).maps
    by = {(m.robot, m.arm): m for m in maps}
    assert set(by) == {("g1", "left"), ("g1", "right"), ("h1", "left"), ("h1", "right")}
    for robot in ("g1", "h1"):
        left, right = by[(robot, "left")], by[(robot, "right")]
        assert (left.mirrored, right.mirrored) == (False, True)
        assert left.header.frame_id == f"{robot}/pelvis"
        assert left.voxel_size == pytest.approx(0.1) and (left.n_directions, left.n_rolls) == (12, 4)
        assert left.samples >= 200000 and left.reachable_bins > 0 and left.reachable_voxels > 0
        assert len(left.convergence_samples) == len(left.convergence_reachable_bins) >= 1
        assert len(left.model_hash) == 64 and len(left.file_hash) == 64
        # The mirror: same counts, grid reflected about y = 0.
        assert right.reachable_bins == left.reachable_bins and list(right.dims) == list(left.dims)
        assert right.origin.y == pytest.approx(-(left.origin.y + left.dims[1] * left.voxel_size))


def test_markers_are_small_messages_of_reachable_voxels(ros_node, suite):
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    node, executor = ros_node
    maps = {(m.robot, m.arm): m for m in metadata(ros_node).maps}
    got = []
    sub = node.create_subscription(MarkerArray, "/capmap_server/markers", got.append, LATCHED)
    try:
        def voxels(ns):
            return sum(len(m.points) for a in got for m in a.markers if m.ns == ns)

        complete = lambda: all(voxels(f"{r}/{a}") == maps[(r, a)].reachable_voxels for r, a in maps)  # noqa: E731
        assert spin_until(executor, complete, 30), {f"{r}/{a}": voxels(f"{r}/{a}") for r, a in maps}
        for a in got:
            assert len(serialize_message(a)) <= 200_000
            for m in a.markers:
                assert m.type == Marker.CUBE_LIST and len(m.colors) == len(m.points) > 0
                assert m.header.frame_id == f"{m.ns.split('/')[0]}/pelvis"
        # Right-arm voxels are the left-arm voxels mirrored about y = 0.
        pts = lambda ns: sorted(  # noqa: E731
            (round(p.x, 6), round(p.y, 6), round(p.z, 6)) for a in got for m in a.markers if m.ns == ns for p in m.points
        )
        assert pts("g1/right") == sorted((x, -y, z) for x, y, z in pts("g1/left"))
    finally:
        node.destroy_subscription(sub)


def query(ros_node, robot, arm, poses, frame="pelvis"):
    from geometry_msgs.msg import PoseArray
    from trocar_msgs.srv import QueryReachability

    node, executor = ros_node
    client = node.create_client(QueryReachability, "/capmap_server/query_reachability")
    try:
        assert client.wait_for_service(timeout_sec=20)
        req = QueryReachability.Request()
        req.robot, req.arm = robot, arm
        req.poses = PoseArray()
        req.poses.header.frame_id = frame
        req.poses.poses = poses
        return call(executor, client, req, timeout=20)
    finally:
        node.destroy_client(client)


def workspace_poses(rng, n, y_sign=1.0):
    """Tool poses around the left arm's workspace (and their mirror images with y_sign = -1)."""
    out = []
    for _ in range(n):
        x, y, z = rng.uniform(-0.2, 0.6), rng.uniform(-0.2, 0.7), rng.uniform(-0.5, 0.5)
        q = random_quat(rng)
        out.append((x, y, z, q))
    return out


def mirrored(x, y, z, q):
    # S R S with S = diag(1, -1, 1): quaternion (x, y, z, w) -> (-x, y, -z, w).
    return (x, -y, z, np.array([-q[0], q[1], -q[2], q[3]]))


def test_query_reachability_answers_and_mirror_symmetry(ros_node, suite):
    rng = np.random.default_rng(11)
    samples = workspace_poses(rng, 2000)
    left = query(ros_node, "g1", "left", [make_pose(x, y, z, q) for x, y, z, q in samples])
    assert left.success, left.message
    assert len(left.reachable) == len(left.score) == len(left.count) == len(samples)
    reachable = np.array(left.reachable)
    count = np.array(left.count)
    score = np.array(left.score)
    assert 0 < reachable.sum() < len(samples), "the sample should straddle the workspace boundary"
    assert np.all((count > 0) == reachable) and np.all((score >= 0) & (score <= 1))
    assert np.all(score[reachable] > 0)
    # The right arm through the mirror: M_R(S T S) = M_L(T), exactly.
    right = query(ros_node, "g1", "right", [make_pose(*mirrored(*s)) for s in samples])
    assert right.success, right.message
    assert list(right.reachable) == list(left.reachable) and list(right.count) == list(left.count)
    # The prefixed base frame is accepted too; far away is unreachable (an answer, not an error).
    far = query(ros_node, "g1", "left", [make_pose(5.0, 0.0, 0.0)], frame="g1/pelvis")
    assert far.success and list(far.reachable) == [False] and list(far.count) == [0]


def test_query_reachability_bad_input_is_refused_with_a_reason(ros_node, suite):
    ok = [make_pose(0.2, 0.2, 0.0)]
    cases = [
        (("nao", "left", ok, "pelvis"), r"unknown robot 'nao'.*g1, h1"),
        (("g1", "middle", ok, "pelvis"), r"unknown arm 'middle'"),
        (("g1", "left", ok, "world"), r"unknown frame 'world'.*'pelvis'"),
        (("g1", "left", ok, ""), r"unknown frame ''"),
        (("g1", "left", [], "pelvis"), r"poses is empty"),
        (("g1", "left", [make_pose(0.1, math.nan, 0.0)], "pelvis"), r"poses\[0\].*non-finite"),
        (("g1", "left", ok + [make_pose(0, 0, 0, (0, 0, 0, 0))], "pelvis"), r"poses\[1\].*unit quaternion"),
        (("g1", "left", [make_pose(0, 0, 0, (0, math.inf, 0, 1))], "pelvis"), r"non-finite"),
    ]
    for (robot, arm, poses, frame), pattern in cases:
        r = query(ros_node, robot, arm, poses, frame)
        assert not r.success and re.search(pattern, r.message), (robot, arm, frame, r.message)
        assert len(r.reachable) == len(r.score) == len(r.count) == 0
    # Still serving.
    assert query(ros_node, "g1", "left", ok).success


def test_query_of_a_million_poses_is_refused_naming_the_limit(ros_node, suite):
    """10^6 poses (a 56 MB request): refused with the limit, and the server keeps serving."""
    from geometry_msgs.msg import Pose

    poses = [Pose() for _ in range(1_000_000)]
    t = time.monotonic()
    r = query(ros_node, "g1", "left", poses)
    assert not r.success and "limit of 20000" in r.message and "query.max_poses" in r.message, r.message
    print(f"10^6-pose refusal round trip {time.monotonic() - t:.2f} s")
    assert query(ros_node, "g1", "left", [make_pose(0.2, 0.2, 0.0)]).success


def test_query_round_trip_of_ten_thousand_poses(ros_node, suite):
    """The benchmark of BENCHMARKS.md ("ROS"): here only a generous bound (CI machines vary)."""
    from geometry_msgs.msg import PoseArray
    from trocar_msgs.srv import QueryReachability

    node, executor = ros_node
    rng = np.random.default_rng(5)
    req = QueryReachability.Request()
    req.robot, req.arm = "g1", "left"
    req.poses = PoseArray()
    req.poses.header.frame_id = "pelvis"
    req.poses.poses = [make_pose(x, y, z, q) for x, y, z, q in workspace_poses(rng, 10_000)]
    client = node.create_client(QueryReachability, "/capmap_server/query_reachability")
    try:
        assert client.wait_for_service(timeout_sec=20)
        call(executor, client, req, timeout=20)  # warm-up (discovery, first-call latency)
        times = []
        for _ in range(10):
            t = time.perf_counter()
            r = call(executor, client, req, timeout=20)
            times.append(time.perf_counter() - t)
            assert r.success and len(r.reachable) == 10_000
        med = sorted(times)[len(times) // 2]
        print(f"query_reachability 10^4 poses: median {med * 1e3:.1f} ms, min {min(times) * 1e3:.1f} ms")
        assert med < 0.5
    finally:
        node.destroy_client(client)


# ------------------------------------------------------------------------------------- port_planner


def tool_yaml(name):
    return yaml.safe_load((REPO / "config" / "tools" / f"{name}.yaml").read_text())


def endoscope_targets(rcm, rng, n):
    """Tip poses of a 0° endoscope through `rcm`: tip x along the line from the RCM, random roll."""
    out = []
    for _ in range(n):
        d = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), -1.0])
        d /= np.linalg.norm(d)
        tip = np.asarray(rcm) + d * rng.uniform(0.1, 0.3)
        y = np.cross([0, 0, 1.0], d)
        y /= np.linalg.norm(y)
        r = np.column_stack([d, y, np.cross(d, y)])
        roll = rng.uniform(0, 2 * math.pi)
        c, s = math.cos(roll), math.sin(roll)
        r = r @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
        out.append((tip, matrix_to_quat(r)))
    return out


def check_tool_bases(result, tips, rcm, tool):
    """Independent check of every tool-base pose: shaft through the RCM, insertion in range, and for
    the endoscope the tip at the end of the shaft."""
    t = tool_yaml(tool)
    s0, s1 = t["insertion_range"]
    for pose, k in zip(result.tool_base_poses.poses, result.target_index):
        p = np.array([pose.position.x, pose.position.y, pose.position.z])
        a = quat_to_matrix([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])[:, 0]
        v = np.asarray(rcm) - p
        assert np.linalg.norm(np.cross(v, a)) < 1e-6, "shaft misses the RCM"
        assert s0 - 1e-9 <= v @ a <= s1 + 1e-9, "insertion out of range"
        if tool == "endoscope":
            assert np.linalg.norm(p + a * t["shaft_length"] - tips[k][0]) < 1e-6


def port_targets_msg(port, tool, rcm, tips, frame="world"):
    from trocar_msgs.msg import PortTargets

    m = PortTargets()
    m.header.frame_id = frame
    m.port, m.tool = port, tool
    m.rcm.x, m.rcm.y, m.rcm.z = map(float, rcm)
    m.tip_targets.header.frame_id = frame
    m.tip_targets.poses = [make_pose(*tip, q) for tip, q in tips]
    return m


def test_port_targets_topic_gives_tool_base_targets_with_reasons(ros_node, suite):
    from trocar_msgs.msg import PortTargets, ToolBaseTargets

    node, executor = ros_node
    rng = np.random.default_rng(2)
    rcm = (0.18, 0.0, 1.07)
    tips = endoscope_targets(rcm, rng, 20)
    # Bad targets: NaN, an off-axis view (the scope does not look from the RCM), too deep, a zero quaternion.
    bad = [
        ((math.nan, 0.0, 0.9), np.array([0, 0, 0, 1.0])),
        ((0.3, 0.1, 0.9), np.array([0, 0, 0, 1.0])),
        ((0.18, 0.0, 1.07 - 0.45), matrix_to_quat(np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]]))),
        ((0.18, 0.0, 0.9), np.array([0, 0, 0, 0.0])),
    ]
    got = []
    sub = node.create_subscription(ToolBaseTargets, "/port_planner/tool_base_targets", got.append, RELIABLE)
    pub = node.create_publisher(PortTargets, "/port_planner/port_targets", RELIABLE)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0, 20)
        msg = port_targets_msg(2, "endoscope", rcm, tips + bad)
        pub.publish(msg)
        assert spin_until(executor, lambda: any(g.port == 2 for g in got), 15), "no ToolBaseTargets"
        r = next(g for g in got if g.port == 2)
        assert r.header.frame_id == "world" and r.tool_base_poses.header.frame_id == "world"
        assert list(r.target_valid) == [True] * 20 + [False] * 4
        # A roll-free 0° scope gives one tool base per roll sample (the suite's roll_samples: 12).
        per = 12 if tool_yaml("endoscope").get("roll_free") else 1
        assert len(r.tool_base_poses.poses) == 20 * per
        assert list(r.target_index) == [k for k in range(20) for _ in range(per)]
        assert all(x == "" for x in r.target_reason[:20])
        reasons = list(r.target_reason[20:])
        assert "non-finite" in reasons[0]
        assert "misses the RCM" in reasons[1]
        assert "insertion range" in reasons[2]
        assert "unit quaternion" in reasons[3]
        check_tool_bases(r, tips, rcm, "endoscope")

        # Bad messages on the topic: answered with every target invalid and the reason.
        got.clear()
        pub.publish(port_targets_msg(7, "scalpel", rcm, tips[:3]))
        pub.publish(port_targets_msg(8, "endoscope", (math.nan, 0, 1), tips[:2]))
        pub.publish(port_targets_msg(9, "endoscope", rcm, []))
        assert spin_until(executor, lambda: {g.port for g in got} >= {7, 8, 9}, 15), [g.port for g in got]
        by = {g.port: g for g in got}
        assert list(by[7].target_valid) == [False] * 3 and "unknown tool 'scalpel'" in by[7].target_reason[0]
        assert list(by[8].target_valid) == [False] * 2 and "rcm" in by[8].target_reason[0]
        assert len(by[9].target_valid) == 0 and len(by[9].tool_base_poses.poses) == 0
    finally:
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)


def plan_tool_base(ros_node, targets, roll_samples=0):
    from trocar_msgs.srv import PlanToolBase

    node, executor = ros_node
    client = node.create_client(PlanToolBase, "/port_planner/plan_tool_base")
    try:
        assert client.wait_for_service(timeout_sec=20)
        req = PlanToolBase.Request()
        req.targets, req.roll_samples = targets, roll_samples
        return call(executor, client, req, timeout=20)
    finally:
        node.destroy_client(client)


def test_plan_tool_base_service_wristed_tool_and_bad_requests(ros_node, suite):
    rng = np.random.default_rng(4)
    rcm = (0.2, -0.05, 1.06)
    # Tips straight below the RCM, pointing down: every roll sample solves.
    tips = [((rcm[0], rcm[1], rcm[2] - d), matrix_to_quat(np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])))
            for d in rng.uniform(0.12, 0.3, 5)]
    r = plan_tool_base(ros_node, port_targets_msg(1, "wristed", rcm, tips), roll_samples=8)
    assert r.success, r.message
    assert list(r.result.target_valid) == [True] * 5
    assert len(r.result.tool_base_poses.poses) >= 5 * 8
    assert sorted(set(r.result.target_index)) == list(range(5))
    check_tool_bases(r.result, tips, rcm, "wristed")
    # A tip too far beyond the RCM for the insertion range, and one the wrist cannot turn to.
    far = ((rcm[0], rcm[1], rcm[2] - 0.6), tips[0][1])
    up = ((rcm[0], rcm[1], rcm[2] - 0.2), matrix_to_quat(np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]])))
    r = plan_tool_base(ros_node, port_targets_msg(1, "wristed", rcm, [far, up]))
    assert r.success and list(r.result.target_valid) == [False, False]
    assert "insertion range" in r.result.target_reason[0]
    assert "wrist's reach" in r.result.target_reason[1]
    cases = [
        (port_targets_msg(1, "laser", rcm, tips), 0, r"unknown tool 'laser'"),
        (port_targets_msg(1, "../tools/wristed", rcm, tips), 0, r"not a tool name"),
        (port_targets_msg(1, "wristed", rcm, []), 0, r"tip_targets is empty"),
        (port_targets_msg(1, "wristed", (0, math.inf, 1), tips), 0, r"rcm"),
        (port_targets_msg(1, "wristed", rcm, tips), 1000, r"roll_samples 1000 exceeds the limit of 360"),
        (port_targets_msg(1, "wristed", rcm, tips * 20), 360, r"limit of 3500 tool-base poses"),
        (port_targets_msg(1, "wristed", rcm, tips * 1001), 0, r"limit of 5000"),
    ]
    for msg, rolls, pattern in cases:
        r = plan_tool_base(ros_node, msg, roll_samples=rolls)
        assert not r.success and re.search(pattern, r.message), r.message
    assert plan_tool_base(ros_node, port_targets_msg(1, "wristed", rcm, tips)).success


# ------------------------------------------------------------------ names, namespaces, parameters


def test_namespace_node_name_remap_and_parameter_override(ros_node, tmp_path):
    """A second capmap_server: -r __ns, __node, a topic remap and -p overrides are honoured."""
    from suite import write_params

    node, executor = ros_node
    binary = node_binary("capmap_server")
    params = write_params(tmp_path)
    argv = [
        str(binary), "--ros-args",
        "--params-file", str(REPO / "config" / "ros" / "trocar.yaml"),
        "--params-file", str(REPO / "config" / "ros" / "small_maps.yaml"),
        "--params-file", str(params),
        "-r", "__ns:=/or2", "-r", "__node:=maps", "-r", "~/metadata:=/or2/map_list",
        "-p", "robots:=[h1]", "-p", "markers.enabled:=false",
        # The params files' `capmap_server:` sections do not apply to a node renamed `maps` (ROS 2
        # matches sections by node name), so the small grid and the cache go on the command line.
        # Regression: without them this node built a full-resolution map and the test timed out.
        "-p", "grid.voxel:=0.1", "-p", "grid.directions:=12", "-p", "grid.rolls:=4",
        "-p", "build.samples:=200000", "-p", f"cache_dir:={tmp_path / 'cache'}",
    ]
    log = open(tmp_path / "maps.log", "w")
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        def up():
            services = {s for s, _ in node.get_service_names_and_types()}
            return ("maps", "/or2") in node.get_node_names_and_namespaces() and "/or2/maps/query_reachability" in services

        assert spin_until(executor, up, 30), node.get_node_names_and_namespaces()
        from trocar_msgs.msg import CapabilityMapList

        got = []
        sub = node.create_subscription(CapabilityMapList, "/or2/map_list", got.append, LATCHED)
        assert spin_until(executor, lambda: got and got[-1].maps, 30)
        assert {m.robot for m in got[-1].maps} == {"h1"}
        node.destroy_subscription(sub)
        from trocar_msgs.srv import QueryReachability

        client = node.create_client(QueryReachability, "/or2/maps/query_reachability")
        assert client.wait_for_service(timeout_sec=20)
        req = QueryReachability.Request()
        req.robot, req.arm = "g1", "left"
        req.poses.header.frame_id = "pelvis"
        req.poses.poses = [make_pose(0.2, 0.2, 0.0)]
        r = call(executor, client, req)
        assert not r.success and "serves h1" in r.message
        node.destroy_client(client)
    finally:
        proc.send_signal(2)  # SIGINT, as Ctrl-C
        try:
            rc = proc.wait(15)
        finally:
            if proc.poll() is None:
                proc.kill()
        log.close()
    text = (tmp_path / "maps.log").read_text()
    assert rc == 0 and "[or2.maps]: shutting down" in text, text[-3000:]


def test_bad_parameters_stop_the_node_with_a_clear_error(tmp_path):
    for args, pattern in [
        (["-p", "grid.voxel:=fine"], r"grid.voxel.*double"),
        (["-p", "robots:=[]"], r"robots' is empty"),
        (["--bogus"], r"unknown ROS argument '--bogus'"),
        (["-p", "grid.rolls:=0"], r"roll bins"),
    ]:
        out = subprocess.run(
            [str(node_binary("capmap_server")), "--ros-args", *args],
            capture_output=True, text=True, timeout=30, env=dict(os.environ),
        )
        assert out.returncode == 1 and re.search(pattern, out.stderr), (args, out.stderr)
