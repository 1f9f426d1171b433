"""Wire compatibility of the trocar-msgs Rust types with rclpy (Fast DDS).

The Rust peer (msgs/rust/examples/msgs_interop_peer.rs) publishes latched topics, serves a
QueryReachability service and a PlanPlacement action, and prints everything it sent and received
as JSON. These tests decode the same data with rclpy and compare field by field, both directions.
"""

from __future__ import annotations

import os
import time

import pytest
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rosutil import Peer, diff, example_binary, spin_until, to_plain

NS = "/trocar_interop"
PEER_TIMEOUT_S = 180  # the peer's own deadline; it normally stops when the fixture closes its stdin
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


@pytest.fixture(scope="module")
def peer(ros_node, tmp_path_factory):
    binary = example_binary("msgs_interop_peer")
    if not binary.exists():
        pytest.fail(f"{binary} is missing: build it with cargo build --release -p trocar-msgs --examples")
    from rcl_interfaces.msg import Log

    node, _ = ros_node
    # Subscribe to /rosout before the peer starts: ros2-client's rosout writer is transient-local
    # with depth 1 and a 10 s lifespan, so a late subscriber may find nothing.
    rosout = []
    rosout_qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    rosout_sub = node.create_subscription(
        Log, "/rosout", lambda m: rosout.append(m) if "msgs_interop_peer" in m.name else None, rosout_qos
    )
    log = tmp_path_factory.mktemp("peer") / "msgs_interop_peer.stderr"
    p = Peer([str(binary), "--timeout-s", str(PEER_TIMEOUT_S)], dict(os.environ), log)
    p.rosout = rosout
    try:
        p.wait_for(lambda e: e["event"] == "ready", timeout=30)
        yield p
    finally:
        node.destroy_subscription(rosout_sub)
        rc = p.stop()
        errors = p.find(lambda e: e["event"] in ("error", "unparsed"))
        stderr = log.read_text()[-4000:] if log.exists() else ""
        assert rc == 0, f"peer exited with {rc}; stderr tail:\n{stderr}"
        assert not errors, f"peer reported errors: {errors}\nstderr tail:\n{stderr}"


def published(peer, topic):
    return peer.wait_for(lambda e: e["event"] == "published" and e["topic"] == topic, 5)["msg"]


def test_graph_shows_peer_node_and_typed_topics(ros_node, peer):
    node, executor = ros_node
    want = {
        f"{NS}/capability_maps": "trocar_msgs/msg/CapabilityMapList",
        f"{NS}/markers": "visualization_msgs/msg/MarkerArray",
        f"{NS}/tf_static": "tf2_msgs/msg/TFMessage",
    }

    def seen():
        topics = dict(node.get_topic_names_and_types())
        nodes = node.get_node_names_and_namespaces()
        return ("msgs_interop_peer", NS) in nodes and all(
            want_type in topics.get(t, []) for t, want_type in want.items()
        )

    assert spin_until(executor, seen, 20), (
        f"nodes {node.get_node_names_and_namespaces()}, topics {node.get_topic_names_and_types()}"
    )


@pytest.mark.parametrize(
    "topic, module, type_name",
    [
        ("capability_maps", "trocar_msgs.msg", "CapabilityMapList"),
        ("markers", "visualization_msgs.msg", "MarkerArray"),
        ("tf_static", "tf2_msgs.msg", "TFMessage"),
    ],
)
def test_latched_topic_decodes_to_what_was_sent(ros_node, peer, topic, module, type_name):
    node, executor = ros_node
    msg_type = getattr(__import__(module, fromlist=[type_name]), type_name)
    received = []
    sub = node.create_subscription(msg_type, f"{NS}/{topic}", received.append, LATCHED)
    try:
        assert spin_until(executor, lambda: received, 20), f"nothing received on {NS}/{topic}"
        expected = published(peer, f"{NS}/{topic}")
        problems = diff(expected, to_plain(received[0]))
        assert not problems, "\n".join(problems)
    finally:
        node.destroy_subscription(sub)


def test_capability_map_values_spot_check(ros_node, peer):
    """Independent of the JSON: a few values written literally in the peer."""
    from trocar_msgs.msg import CapabilityMapList

    node, executor = ros_node
    received = []
    sub = node.create_subscription(CapabilityMapList, f"{NS}/capability_maps", received.append, LATCHED)
    try:
        assert spin_until(executor, lambda: received, 20)
        left, right = received[0].maps
        assert (left.arm, right.arm, left.mirrored, right.mirrored) == ("left", "right", False, True)
        assert list(left.dims) == [20, 16, 24]
        assert left.samples == 2**64 - 2 and left.reachable_bins == 123_456_789_012
        assert list(left.convergence_reachable_bins) == [10, 19, 27]
        assert left.header.frame_id == "pelvis" and left.header.stamp.nanosec == 5
        assert left.voxel_size == 0.05 and right.origin.y == -0.9
    finally:
        node.destroy_subscription(sub)


def _call_with_retry(executor, client, request, attempts=3, timeout=8.0):
    # The first call right after a Rust server starts can take ~3 s (Fast DDS heartbeat).
    for _ in range(attempts):
        future = client.call_async(request)
        if spin_until(executor, future.done, timeout):
            return future.result()
        client.remove_pending_request(future)
    raise TimeoutError(f"no response after {attempts} attempts of {timeout} s")


def test_query_reachability_roundtrip(ros_node, peer):
    from geometry_msgs.msg import Pose, PoseArray
    from trocar_msgs.srv import QueryReachability

    node, executor = ros_node
    client = node.create_client(QueryReachability, f"{NS}/query_reachability")
    try:
        assert client.wait_for_service(timeout_sec=20), "service not discovered"
        req = QueryReachability.Request()
        req.robot = "interop_bot"
        req.arm = "right"
        req.poses = PoseArray()
        req.poses.header.frame_id = "pelvis"
        req.poses.header.stamp.sec = 11
        for i, (x, y, z) in enumerate([(0.3, -0.1, 0.5), (-0.2, 0.4, 1.5), (0.0, 0.0, -0.25)]):
            p = Pose()
            p.position.x, p.position.y, p.position.z = x, y, z
            p.orientation.x, p.orientation.w = 0.6 * (i % 2), 0.8 if i % 2 else 1.0
            req.poses.poses.append(p)

        resp = _call_with_retry(executor, client, req)

        # What we expect from the peer's documented formula.
        assert resp.success is True
        assert resp.message == "interop_bot:right:pelvis:3"
        assert list(resp.reachable) == [True, False, False]
        assert list(resp.score) == [0.5, 1.0, 0.0]
        assert list(resp.count) == [11, 21, 31]

        # Both directions against the peer's own record of the call.
        ev = peer.wait_for(lambda e: e["event"] == "request", 5)
        problems = diff(ev["request"], to_plain(req)) + diff(ev["response"], to_plain(resp))
        assert not problems, "\n".join(problems)
    finally:
        node.destroy_client(client)


def test_plan_placement_action_roundtrip(ros_node, peer):
    from geometry_msgs.msg import Pose
    from trocar_msgs.action import PlanPlacement
    from trocar_msgs.msg import PortSpec

    node, executor = ros_node
    client = ActionClient(node, PlanPlacement, f"{NS}/plan_placement")
    try:
        assert client.wait_for_server(timeout_sec=20), "action server not discovered"
        goal = PlanPlacement.Goal()
        goal.procedure = "cholecystectomy"
        goal.method = "capability_map"
        goal.n_targets = 64
        goal.seed = 2**63 + 5
        goal.robots = ["nao", "g1"]
        for pid, arm, n_tips in [(1, "left", 2), (4, "", 0)]:
            ps = PortSpec()
            ps.id, ps.tool, ps.arm, ps.humanoid = pid, "endoscope", arm, "nao_0" if arm else ""
            ps.rcm.x, ps.rcm.y, ps.rcm.z = 0.1 * pid, -0.2, 1.05
            ps.tip_targets.header.frame_id = "world"
            for k in range(n_tips):
                tip = Pose()
                tip.position.x = 0.01 * k
                ps.tip_targets.poses.append(tip)
            goal.ports.append(ps)

        feedback = []
        goal_handle = None
        for _ in range(3):  # retry: the first request to a fresh Rust server may be slow
            send = client.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb.feedback))
            if spin_until(executor, send.done, 8):
                goal_handle = send.result()
                break
        assert goal_handle is not None, "goal request not answered"
        assert goal_handle.accepted
        result_future = goal_handle.get_result_async()
        assert spin_until(executor, result_future.done, 20), "no result"
        result = result_future.result()
        assert result.status == 4, f"status {result.status}"  # GoalStatus.STATUS_SUCCEEDED
        spin_until(executor, lambda: len(feedback) >= 2, 5)

        goal_ev = peer.wait_for(lambda e: e["event"] == "goal", 5)
        result_ev = peer.wait_for(lambda e: e["event"] == "result", 5)
        sent_feedback = [e["feedback"] for e in peer.find(lambda e: e["event"] == "feedback")]
        problems = diff(goal_ev["goal"], to_plain(goal)) + diff(result_ev["result"], to_plain(result.result))
        problems += diff(sent_feedback, [to_plain(f) for f in feedback])
        assert not problems, "\n".join(problems)

        # Spot checks independent of the JSON.
        r = result.result
        assert r.success and r.message == f"cholecystectomy via capability_map seed {2**63 + 5}"
        assert [p.name for p in r.placements] == ["nao_0", "g1_1"]
        assert [(p.port, p.arm, p.n_targets) for p in r.placements[0].ports] == [(1, "left", 2), (4, "", 64)]
        assert r.placements[1].left_mount.child_frame_id == "g1/left_tool_base"
    finally:
        client.destroy()


def test_rosout_carries_peer_log(ros_node, peer):
    from rcl_interfaces.msg import Log

    _, executor = ros_node
    assert spin_until(executor, lambda: peer.rosout, 20), "no /rosout record from the peer"
    rec = peer.rosout[0]
    assert rec.msg == "msgs_interop_peer ready" and rec.level == Log.INFO
    assert abs(rec.stamp.sec - time.time()) < 600
