"""The placement node's RViz outputs, decoded in rclpy: per humanoid the prefixed URDF on
<h>/robot_description and the planned posture on <h>/joint_states (the robot_state_publisher
convention), and the scene MarkerArray on /placement/scene. The URDF is read with urdf_parser_py (the
ROS URDF parser); its forward kinematics at the joint states must give the <h>/<side>_ee frames that
/tf_static carries, as a robot_state_publisher fed with both would."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from placement_client import LATCHED, STATUS_SUCCEEDED, Client, make_goal, tf_static
from rosutil import REPO, quat_to_matrix, spin_until

HUMANOIDS = ("g1_0", "g1_1")
SIDES = ("left", "right")


@pytest.fixture(scope="module")
def planned(ros_node, suite):
    c = Client(ros_node)
    try:
        _, r = c.run(make_goal())
        assert r.status == STATUS_SUCCEEDED, (r.status, r.result.message, suite.log()[-3000:])
        return r.result
    finally:
        c.destroy()


def latest(ros_node, msg_type, topic, timeout=20):
    node, executor = ros_node
    got = []
    sub = node.create_subscription(msg_type, topic, got.append, LATCHED)
    try:
        assert spin_until(executor, lambda: bool(got), timeout), f"nothing on {topic}"
        return got[-1]
    finally:
        node.destroy_subscription(sub)


@pytest.fixture(scope="module")
def views(ros_node, planned):
    """Per humanoid: (parsed URDF, URDF text, JointState)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from urdf_parser_py.urdf import URDF

    out = {}
    for h in HUMANOIDS:
        text = latest(ros_node, String, f"/{h}/robot_description").data
        js = latest(ros_node, JointState, f"/{h}/joint_states")
        out[h] = (URDF.from_xml_string(text), text, js)
    return out


@pytest.fixture(scope="module")
def frames(ros_node, planned):
    want = [f"{h}/{s}_{f}" for h in HUMANOIDS for s in SIDES for f in ("ee", "tool_base")]
    return tf_static(ros_node, want + ["table", "port_1"])


def test_outputs_are_latched_like_robot_state_publisher(ros_node, planned):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    node, _ = ros_node
    for topic in ["/g1_0/robot_description", "/g1_0/joint_states", "/placement/scene"]:
        pubs = node.get_publishers_info_by_topic(topic)
        assert pubs, f"no publisher on {topic}"
        for p in pubs:
            assert p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
            assert p.qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic


def source_links(robot: str) -> list[str]:
    """Link names of robots/<robot>/<urdf> (plain XML: its capsules are beyond urdf_parser_py)."""
    cfg = yaml.safe_load((REPO / "robots" / robot / "robot.yaml").read_text())
    root = ET.parse(REPO / "robots" / robot / cfg["urdf"]).getroot()
    return [l.get("name") for l in root.findall("link")]


def test_robot_description_parses_and_every_name_carries_the_prefix(views):
    for h, (urdf, text, _) in views.items():
        assert urdf.name == h
        assert all(l.name.startswith(f"{h}/") for l in urdf.links), h
        assert all(j.name.startswith(f"{h}/") for j in urdf.joints), h
        assert urdf.get_root() == f"{h}/pelvis"
        want = {f"{h}/{n}" for n in source_links("g1")} | {f"{h}/{s}_ee" for s in SIDES}
        assert {l.name for l in urdf.links} == want
        # Nothing outside the repository: no meshes, and every shape standard.
        assert "<mesh" not in text and "<capsule" not in text and "package://" not in text
        assert any(l.visual for l in urdf.links), "no visuals: RViz would draw nothing"


def moving_joints(urdf):
    return [j for j in urdf.joints if j.type != "fixed" and j.mimic is None]


def test_joint_states_name_the_urdf_joints_within_their_limits(views, planned):
    cfg = yaml.safe_load((REPO / "robots" / "g1" / "robot.yaml").read_text())
    for p in planned.placements:
        urdf, _, js = views[p.name]
        assert sorted(js.name) == sorted(j.name for j in moving_joints(urdf))
        assert len(js.position) == len(js.name)
        q = dict(zip(js.name, js.position))
        for j in moving_joints(urdf):
            if j.type in ("revolute", "prismatic"):
                assert j.limit.lower - 1e-9 <= q[j.name] <= j.limit.upper + 1e-9, (j.name, q[j.name])
        # The arms are at HumanoidPlacement.<side>_joints, in robot.yaml's joint order.
        for side, planned_q in (("left", p.left_joints), ("right", p.right_joints)):
            names = [f"{p.name}/{n}" for n in cfg["arms"][side]["joints"]]
            assert [q[n] for n in names] == pytest.approx(list(planned_q), abs=1e-12)


def rpy_matrix(rpy):
    r, p, y = rpy
    cx, sx, cy, sy, cz, sz = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def urdf_fk(urdf, q, root, tip):
    """root_from_tip through the URDF's joints at joint values q (robot_state_publisher's sum)."""
    by_child = {j.child: j for j in urdf.joints}
    m = np.eye(4)
    link = tip
    while link != root:
        j = by_child[link]
        o = np.eye(4)
        o[:3, :3] = rpy_matrix(j.origin.rpy if j.origin else (0, 0, 0))
        o[:3, 3] = j.origin.xyz if j.origin else (0, 0, 0)
        motion = np.eye(4)
        if j.type in ("revolute", "continuous"):
            motion[:3, :3] = axis_angle(j.axis, q[j.name])
        elif j.type == "prismatic":
            motion[:3, 3] = np.asarray(j.axis) / np.linalg.norm(j.axis) * q[j.name]
        m = o @ motion @ m
        link = j.parent
    return m


def tf_matrix(t):
    m = np.eye(4)
    r = t.transform.rotation
    m[:3, :3] = quat_to_matrix((r.x, r.y, r.z, r.w))
    tr = t.transform.translation
    m[:3, 3] = (tr.x, tr.y, tr.z)
    return m


def test_urdf_at_the_joint_states_gives_the_ee_frames_of_tf_static(views, frames):
    for h, (urdf, _, js) in views.items():
        q = dict(zip(js.name, js.position))
        for side in SIDES:
            t = frames[f"{h}/{side}_ee"]
            assert t.header.frame_id == f"{h}/pelvis"
            fk = urdf_fk(urdf, q, f"{h}/pelvis", f"{h}/{side}_ee")
            np.testing.assert_allclose(fk, tf_matrix(t), atol=1e-6, err_msg=f"{h} {side}")


def world_from(frames, frame):
    m = np.eye(4)
    while frame != "world":
        t = frames[frame]
        m = tf_matrix(t) @ m
        frame = t.header.frame_id
    return m


def test_scene_markers_show_table_patient_ports_cones_and_shafts(ros_node, planned, frames):
    from visualization_msgs.msg import Marker, MarkerArray

    scene = latest(ros_node, MarkerArray, "/placement/scene")
    assert scene.markers[0].action == Marker.DELETEALL
    markers = scene.markers[1:]
    by_ns = {}
    for m in markers:
        by_ns.setdefault(m.ns, []).append(m)
        assert m.header.frame_id == "world" or m.header.frame_id in frames, (m.ns, m.id, m.header.frame_id)
    procedure = yaml.safe_load((REPO / "config" / "procedures" / "cholecystectomy.yaml").read_text())
    port_ids = sorted(p["id"] for p in procedure["ports"])
    assert [m.type for m in by_ns["table"]] == [Marker.CUBE, Marker.CUBE]  # top and pedestal
    assert len(by_ns["patient"]) >= len(procedure["patient"]) > 0
    assert sorted(m.id for m in by_ns["ports"]) == port_ids
    assert all(m.type == Marker.SPHERE and m.header.frame_id == f"port_{m.id}" for m in by_ns["ports"])
    assert sorted(m.id for m in by_ns["cones"]) == port_ids
    assert all(m.type == Marker.LINE_LIST and len(m.points) % 2 == 0 and m.points for m in by_ns["cones"])
    # One shaft per arm at an IK solution, through its port's RCM.
    solved = [(p.name, pr) for p in planned.placements for pr in p.ports if pr.ik_solution]
    assert solved, "no arm at an IK solution: the shafts are untested"
    shafts = {m.header.frame_id: m for m in by_ns.get("shafts", [])}
    assert sorted(shafts) == sorted(f"{h}/{pr.arm}_tool_base" for h, pr in solved)
    for h, pr in solved:
        m = shafts[f"{h}/{pr.arm}_tool_base"]
        w = world_from(frames, m.header.frame_id)
        a, b = [(w @ np.array([p.x, p.y, p.z, 1.0]))[:3] for p in m.points]
        rcm = np.array([pr.rcm.x, pr.rcm.y, pr.rcm.z])
        s = np.dot(rcm - a, b - a) / np.dot(b - a, b - a)
        assert 0.0 < s < 1.0, (h, pr.port, s)
        assert np.linalg.norm(a + s * (b - a) - rcm) < 0.01, (h, pr.port)
