#!/usr/bin/env python3
"""Author trocar's robot models from Unitree's public descriptions.

For each robot (g1, h1, h1_2) this script reads the original URDF and its STL meshes (never copied into the
repository), and writes, deterministically:

  robots/<name>/<name>.urdf          kinematic tree with the original joint figures (names, types, parent/child,
                                     origin xyz/rpy strings, axes, limits) and collision primitives fitted here
  robots/<name>/collision_fit.json   per-link fit report (machine readable)
  robots/<name>/collision_fit.md     the same as a table
  robots/<name>/robot.yaml           arms, EE offsets, nominal poses, standing height, footprint, allowed pairs

Usage (from the repository root, venv with requirements.txt installed):
  python robots/tools/fit_primitives.py ../shared/robots/unitree            # all three robots
  python robots/tools/fit_primitives.py ../shared/robots/unitree --robot g1
  python robots/tools/fit_primitives.py SRC --capsules-as-cylinders          # standard-URDF-only variant

Primitive conventions in the written URDF (all in the link frame, through <collision><origin>):
  <sphere radius>, <box size> (full edge lengths), <cylinder radius length> (URDF standard, axis = local z),
  <capsule radius length>: the common extension read by urdf-rs 0.10 (also SDFormat/Drake/FCL): a cylinder of
  `length` along local z, centred at the origin, capped by two hemispheres of `radius`; so the total extent
  along z is length + 2*radius.

Fitting (see robots/README.md): each fitted part is a point set = mesh vertices + area-uniform surface samples of
the link's mesh(es) in the link frame (the visual <origin> applied). For a candidate primitive type, its pose is
optimised (Nelder-Mead from PCA / link-frame / min-volume-OBB starts) to minimise volume subject to covering at
least FIT_TARGET of the points; a link may be split by planes into up to `max_parts` parts when that shrinks the
union volume enough. Right-side links reuse the mirrored (y -> -y) left-side fit, or the same primitives when
both sides share one mesh file; the report evaluates every link against its own mesh.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np
import trimesh

import hull_cover
from scipy.optimize import minimize
from scipy.spatial import cKDTree

try:
    import fcl  # python-fcl, used for the self-collision analysis
except ImportError:  # pragma: no cover
    fcl = None

HERE = os.path.dirname(os.path.abspath(__file__))
ROBOTS_DIR = os.path.dirname(HERE)

FIT_TARGET = 0.985      # fraction of the fitting points a part's primitive must cover
VERTEX_TARGET = 0.97    # minimum final vertex coverage per link (primitives inflated until reached)
N_SAMPLES = 20000       # area-uniform surface samples per link mesh (seeded)
N_FIT = 2500            # points of each kind used while optimising
# kind "hulls" (hull_cover.py): per-part overshoot targets, below the model's bounds (p95 <= 10 mm, max <= 20 mm)
# so that the whole link's measure, taken on the union, stays inside them; parts and vertices per hull bounded
HULL_P95_MM = 8.0
HULL_MAX_MM = 17.0
HULL_MAX_PARTS = 16
HULL_MAX_VERTICES = 48
SEED = 0

# ----------------------------------------------------------------------------------------------------------
# Per-robot configuration
# ----------------------------------------------------------------------------------------------------------
ARM7 = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll", "wrist_pitch", "wrist_yaw"]
ARM4 = ARM7[:4]

# link -> fit spec. Keys: kind ("auto" | "box" | "capsule" | "sphere" | "cylinder" | "parts"),
# max_parts (auto), sym (central link: keep the fit mirror-symmetric in y), merge (fixed-child links whose meshes
# are added to this link's point set), parts (list of {kind, where:[axis, "<"|">", value]} in the link frame).
CONFIG = {
    "g1": {
        "src": "g1_description/g1_29dof_rev_1_0.urdf",
        "title": "Unitree G1 29-DoF rev 1.0",
        "height": 1.32, "arm_length": 0.45,
        "foot": "left_ankle_roll_link",
        "fit": {
            "pelvis": {"kind": "auto", "max_parts": 2, "sym": True, "merge": ["pelvis_contour_link"]},
            "waist_yaw_link": {"kind": "cylinder", "sym": True},
            "torso_link": {"kind": "auto", "max_parts": 3, "keep": 0.95, "sym": True, "merge": ["logo_link"], "hull_parts": 32, "hull_p95_mm": 7.0},
            "head_link": {"kind": "auto", "max_parts": 2, "sym": True, "hull_parts": 32, "hull_p95_mm": 7.0},
            "left_hip_pitch_link": {"kind": "auto", "max_parts": 2},
            "left_hip_roll_link": {"kind": "auto", "max_parts": 2},
            "left_hip_yaw_link": {"kind": "auto", "max_parts": 2, "hull_parts": 32, "hull_p95_mm": 7.0},
            "left_knee_link": {"kind": "auto", "max_parts": 2},
            "left_shoulder_pitch_link": {"kind": "auto", "max_parts": 1},
            "left_shoulder_roll_link": {"kind": "auto", "max_parts": 2},
            "left_shoulder_yaw_link": {"kind": "auto", "max_parts": 2, "hull_parts": 32, "hull_p95_mm": 7.0},
            "left_elbow_link": {"kind": "auto", "max_parts": 2},
            "left_wrist_roll_link": {"kind": "auto", "max_parts": 1},
            "left_wrist_pitch_link": {"kind": "auto", "max_parts": 1},
            "left_wrist_yaw_link": {"kind": "auto", "max_parts": 1},
            "left_rubber_hand": {"kind": "box"},
        },
        "arms": {"tip": "wrist_yaw_link", "joints": ARM7},
        # G1: the original's palm frame (left_hand_palm_joint, fixed, wrist_yaw -> rubber hand)
        "ee_offset": {"xyz": [0.0415, 0.003, 0.0], "rpy": [0.0, 0.0, 0.0],
                      "why": "left_hand_palm_joint origin of the original (wrist_yaw_link -> palm frame)"},
        # left arm, in ARM7 order; the right arm is mirrored (roll/yaw negated, pitch kept)
        "nominal_left": [0.0, 0.25, 0.0, 1.2, 0.0, 0.0, 0.0],
    },
    "h1": {
        "src": "h1_description/urdf/h1.urdf",
        "title": "Unitree H1",
        "height": 1.52, "arm_length": 0.338,
        "foot": "left_ankle_link",
        "fit": {
            "pelvis": {"kind": "auto", "max_parts": 2, "sym": True},
            "torso_link": {"kind": "auto", "max_parts": 4, "sym": True, "merge": ["logo_link"]},
            "left_hip_yaw_link": {"kind": "auto", "max_parts": 2},
            "left_hip_roll_link": {"kind": "auto", "max_parts": 2},
            "left_hip_pitch_link": {"kind": "auto", "max_parts": 3, "keep": 0.92},
            "left_knee_link": {"kind": "auto", "max_parts": 3, "keep": 0.92},
            "left_shoulder_pitch_link": {"kind": "auto", "max_parts": 1},
            "left_shoulder_roll_link": {"kind": "auto", "max_parts": 2},
            "left_shoulder_yaw_link": {"kind": "auto", "max_parts": 2},
            "left_elbow_link": {"kind": "auto", "max_parts": 2},
        },
        "arms": {"tip": "elbow_link", "joints": ARM4},
        "ee_offset": "forearm_end",  # computed from the left_elbow_link mesh, see ee_offset_forearm_end()
        "nominal_left": [0.0, 0.2, 0.0, 1.2],
    },
    "h1_2": {
        "src": "h1_2_description/h1_2_handless.urdf",
        "title": "Unitree H1-2 (handless)",
        "height": 1.503, "arm_length": 0.685,
        "foot": "left_ankle_roll_link",
        "fit": {
            "pelvis": {"kind": "auto", "max_parts": 2, "sym": True},
            "torso_link": {"kind": "auto", "max_parts": 4, "sym": True, "merge": ["logo_link"]},
            "left_hip_yaw_link": {"kind": "auto", "max_parts": 2},
            "left_hip_pitch_link": {"kind": "auto", "max_parts": 2},
            "left_hip_roll_link": {"kind": "auto", "max_parts": 3, "keep": 0.92},
            "left_knee_link": {"kind": "auto", "max_parts": 3, "keep": 0.92},
            "left_shoulder_pitch_link": {"kind": "auto", "max_parts": 2},
            "left_shoulder_roll_link": {"kind": "auto", "max_parts": 2},
            "left_shoulder_yaw_link": {"kind": "auto", "max_parts": 2},
            "left_elbow_link": {"kind": "auto", "max_parts": 2},
            "left_wrist_roll_link": {"kind": "auto", "max_parts": 1},
            "left_wrist_pitch_link": {"kind": "auto", "max_parts": 1},
            "left_wrist_yaw_link": {"kind": "auto", "max_parts": 1},
        },
        "arms": {"tip": "wrist_yaw_link", "joints": ARM7},
        "ee_offset": "flange_x",  # +x extent of the wrist_yaw mesh, rounded to mm
        "nominal_left": [0.0, 0.2, 0.0, 1.2, 0.0, 0.0, 0.0],
    },
}

# ----------------------------------------------------------------------------------------------------------
# Small math helpers
# ----------------------------------------------------------------------------------------------------------

def parse_vec(s, n=3, default=0.0):
    if s is None:
        return np.full(n, default, dtype=float)
    v = [float(x) for x in s.split()]
    assert len(v) == n, s
    return np.array(v, dtype=float)


def rpy_to_R(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def R_to_rpy(R):
    # inverse of R = Rz(y) Ry(p) Rx(r)
    sp = -R[2, 0]
    sp = max(-1.0, min(1.0, sp))
    p = math.asin(sp)
    if abs(sp) < 1 - 1e-9:
        r = math.atan2(R[2, 1], R[2, 2])
        y = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock
        r = 0.0
        y = math.atan2(-R[0, 1], R[1, 1])
    return np.array([r, p, y])


def axis_angle(axis, q):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K


def rotvec(v):
    th = np.linalg.norm(v)
    if th < 1e-12:
        return np.eye(3)
    return axis_angle(v / th, th)


def Tmat(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def xform(T, P):
    return P @ T[:3, :3].T + T[:3, 3]


def perp_basis(d):
    d = d / np.linalg.norm(d)
    a = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2


def rot_with_z(d):
    """A rotation whose z column is d (deterministic choice of x, y)."""
    d = d / np.linalg.norm(d)
    e1, e2 = perp_basis(d)
    R = np.column_stack([e1, e2, d])
    if np.linalg.det(R) < 0:
        R[:, 0] = -R[:, 0]
    return R


S_MIRROR = np.diag([1.0, -1.0, 1.0])

# ----------------------------------------------------------------------------------------------------------
# Original URDF (parsed with ElementTree: tolerates <material> without name, as in H1-2)
# ----------------------------------------------------------------------------------------------------------

class Original:
    def __init__(self, urdf_path, src_root):
        self.path = urdf_path
        self.dir = os.path.dirname(urdf_path)
        self.src_root = src_root
        root = ET.parse(urdf_path).getroot()
        self.name = root.get("name")
        self.links = []          # ordered names
        self.visual_meshes = {}  # link -> [(T_link_mesh, path)]
        for l in root.findall("link"):
            n = l.get("name")
            self.links.append(n)
            vm = []
            for v in l.findall("visual"):
                g = v.find("geometry")
                m = g.find("mesh") if g is not None else None
                if m is None:
                    continue
                o = v.find("origin")
                T = Tmat(rpy_to_R(parse_vec(o.get("rpy") if o is not None else None)),
                         parse_vec(o.get("xyz") if o is not None else None))
                vm.append((T, self.resolve(m.get("filename")), m.get("filename")))
            self.visual_meshes[n] = vm
        self.joints = []
        for j in root.findall("joint"):
            o = j.find("origin")
            a = j.find("axis")
            lim = j.find("limit")
            self.joints.append({
                "name": j.get("name"), "type": j.get("type"),
                "parent": j.find("parent").get("link"), "child": j.find("child").get("link"),
                "xyz": " ".join(o.get("xyz", "0 0 0").split()) if o is not None else None,
                "rpy": " ".join(o.get("rpy", "0 0 0").split()) if o is not None else None,
                "axis": " ".join(a.get("xyz").split()) if a is not None else None,
                "limit": dict(lim.attrib) if lim is not None else None,
            })
        self.jmap = {j["name"]: j for j in self.joints}
        self.parent_joint = {j["child"]: j for j in self.joints}
        self.children = {}
        for j in self.joints:
            self.children.setdefault(j["parent"], []).append(j)
        roots = [l for l in self.links if l not in self.parent_joint]
        assert len(roots) == 1, roots
        self.root = roots[0]

    def resolve(self, fn):
        if fn.startswith("package://"):
            pkg, rest = fn[len("package://"):].split("/", 1)
            return os.path.join(self.src_root, pkg, rest)
        return os.path.join(self.dir, fn)

    def joint_T(self, j, q=0.0):
        T = Tmat(rpy_to_R(parse_vec(j["rpy"])), parse_vec(j["xyz"]))
        if j["type"] in ("revolute", "continuous") and q != 0.0:
            T = T @ Tmat(axis_angle(parse_vec(j["axis"]), q), np.zeros(3))
        return T

    def fk(self, q=None):
        """Pose of every link in the root frame for joint values q (dict name -> rad, missing = 0)."""
        q = q or {}
        out = {self.root: np.eye(4)}
        stack = [self.root]
        while stack:
            p = stack.pop()
            for j in self.children.get(p, []):
                out[j["child"]] = out[p] @ self.joint_T(j, q.get(j["name"], 0.0))
                stack.append(j["child"])
        return out

    def fixed_T(self, parent, child):
        """Transform parent->child for a chain of fixed joints."""
        T = np.eye(4)
        path = []
        c = child
        while c != parent:
            j = self.parent_joint[c]
            assert j["type"] == "fixed", (parent, child)
            path.append(j)
            c = j["parent"]
        for j in reversed(path):
            T = T @ self.joint_T(j)
        return T


_mesh_cache = {}


def load_mesh(path):
    if path not in _mesh_cache:
        _mesh_cache[path] = trimesh.load(path, force="mesh")
    return _mesh_cache[path]


def link_mesh(orig, link, merge=()):
    """The link's visual mesh(es) in the link frame, plus merged fixed children."""
    parts = []
    for T, p, _ in orig.visual_meshes[link]:
        m = load_mesh(p).copy()
        m.apply_transform(T)
        parts.append(m)
    for c in merge:
        Tc = orig.fixed_T(link, c)
        for T, p, _ in orig.visual_meshes[c]:
            m = load_mesh(p).copy()
            m.apply_transform(Tc @ T)
            parts.append(m)
    if not parts:
        return None
    return trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]


def point_sets(mesh):
    V = np.asarray(mesh.vertices, float)
    S, _ = trimesh.sample.sample_surface(mesh, N_SAMPLES, seed=SEED)
    return V, np.asarray(S, float)

# ----------------------------------------------------------------------------------------------------------
# Primitives
# ----------------------------------------------------------------------------------------------------------
# A primitive: {"type": sphere|box|capsule|cylinder, "pos": [3], "R": 3x3, "radius", "length", "size": [3]}


def prim_sdf(pr, P):
    t = pr["type"]
    if t == "hull":  # exact inside, a lower bound of the distance outside
        n, d, _ = hull_cover.hull_planes(pr["V"])
        return np.concatenate([(P[i:i + 20000] @ n.T - d).max(axis=1) for i in range(0, len(P), 20000)])
    Q = (P - pr["pos"]) @ pr["R"]  # local coordinates
    if t == "sphere":
        return np.linalg.norm(Q, axis=1) - pr["radius"]
    if t == "box":
        h = np.asarray(pr["size"]) / 2
        d = np.abs(Q) - h
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    if t == "capsule":
        z = np.clip(Q[:, 2], -pr["length"] / 2, pr["length"] / 2)
        return np.linalg.norm(Q - np.column_stack([np.zeros_like(z), np.zeros_like(z), z]), axis=1) - pr["radius"]
    if t == "cylinder":
        rho = np.linalg.norm(Q[:, :2], axis=1) - pr["radius"]
        dz = np.abs(Q[:, 2]) - pr["length"] / 2
        d = np.column_stack([rho, dz])
        return np.linalg.norm(np.maximum(d, 0), axis=1) + np.minimum(d.max(axis=1), 0)
    raise ValueError(t)


def union_sdf(prims, P):
    return np.min(np.stack([prim_sdf(p, P) for p in prims]), axis=0)


def prim_volume(pr):
    t = pr["type"]
    if t == "hull":
        return float(hull_cover.ConvexHull(pr["V"]).volume)
    if t == "sphere":
        return 4 / 3 * math.pi * pr["radius"] ** 3
    if t == "box":
        return float(np.prod(pr["size"]))
    if t == "capsule":
        return math.pi * pr["radius"] ** 2 * pr["length"] + 4 / 3 * math.pi * pr["radius"] ** 3
    if t == "cylinder":
        return math.pi * pr["radius"] ** 2 * pr["length"]
    raise ValueError(t)


def prim_aabb(pr):
    t = pr["type"]
    if t == "hull":
        return pr["V"].min(axis=0), pr["V"].max(axis=0)
    if t == "sphere":
        e = np.full(3, pr["radius"])
    elif t == "box":
        e = np.abs(pr["R"]) @ (np.asarray(pr["size"]) / 2)
    else:
        z = pr["R"][:, 2]
        e = np.abs(z) * pr["length"] / 2 + pr["radius"] * np.sqrt(np.maximum(1 - z ** 2, 0))
        if t == "capsule":
            e = np.abs(z) * pr["length"] / 2 + pr["radius"]
    return pr["pos"] - e, pr["pos"] + e


def union_volume(prims, n=400000):
    if len(prims) == 1:
        return prim_volume(prims[0])
    lo = np.min([prim_aabb(p)[0] for p in prims], axis=0)
    hi = np.max([prim_aabb(p)[1] for p in prims], axis=0)
    rng = np.random.default_rng(SEED)
    P = lo + rng.random((n, 3)) * (hi - lo)
    return float(np.mean(union_sdf(prims, P) <= 0) * np.prod(hi - lo))


def _fib_sphere(n):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = math.pi * (1 + 5 ** 0.5) * i
    return np.column_stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)])


def prim_surface(pr, spacing=0.002):
    """Deterministic, roughly uniform samples on the primitive's surface (root frame of the primitive pose)."""
    t = pr["type"]
    if t == "hull":
        return hull_cover.hull_surface(pr["V"], spacing=spacing)
    if t == "sphere":
        r = pr["radius"]
        Q = _fib_sphere(max(50, int(4 * math.pi * r * r / spacing ** 2))) * r
    elif t in ("capsule", "cylinder"):
        r, L = pr["radius"], pr["length"]
        nth = max(16, int(2 * math.pi * r / spacing))
        nz = max(2, int(L / spacing) + 1)
        th = np.linspace(0, 2 * math.pi, nth, endpoint=False)
        z = np.linspace(-L / 2, L / 2, nz)
        TH, Z = np.meshgrid(th, z)
        side = np.column_stack([r * np.cos(TH.ravel()), r * np.sin(TH.ravel()), Z.ravel()])
        if t == "capsule":
            s = _fib_sphere(max(50, int(4 * math.pi * r * r / spacing ** 2))) * r
            caps = np.vstack([s[s[:, 2] >= 0] + [0, 0, L / 2], s[s[:, 2] < 0] - [0, 0, L / 2]])
        else:
            nr = max(2, int(r / spacing))
            pts = []
            for k in range(nr + 1):
                rr = r * k / nr
                m = max(1, int(2 * math.pi * rr / spacing))
                a = np.linspace(0, 2 * math.pi, m, endpoint=False)
                pts.append(np.column_stack([rr * np.cos(a), rr * np.sin(a), np.zeros(m)]))
            disc = np.vstack(pts)
            caps = np.vstack([disc + [0, 0, L / 2], disc - [0, 0, L / 2]])
        Q = np.vstack([side, caps])
    elif t == "box":
        h = np.asarray(pr["size"]) / 2
        faces = []
        for ax in range(3):
            a1, a2 = [a for a in range(3) if a != ax]
            u = np.linspace(-h[a1], h[a1], max(2, int(2 * h[a1] / spacing) + 1))
            v = np.linspace(-h[a2], h[a2], max(2, int(2 * h[a2] / spacing) + 1))
            U, W = np.meshgrid(u, v)
            for sgn in (-1, 1):
                F = np.zeros((U.size, 3))
                F[:, a1] = U.ravel()
                F[:, a2] = W.ravel()
                F[:, ax] = sgn * h[ax]
                faces.append(F)
        Q = np.vstack(faces)
    else:
        raise ValueError(t)
    return Q @ pr["R"].T + pr["pos"]


def mirror_prim(pr):
    q = dict(pr)
    if pr["type"] == "hull":
        q["V"] = pr["V"] @ S_MIRROR
        return q
    q["pos"] = S_MIRROR @ pr["pos"]
    q["R"] = S_MIRROR @ pr["R"] @ S_MIRROR
    return q


def _signed_perms():
    out = []
    import itertools
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            P = np.zeros((3, 3))
            for i, (j, s) in enumerate(zip(perm, signs)):
                P[j, i] = s
            if np.linalg.det(P) > 0:
                out.append(P)
    return out


SIGNED_PERMS = _signed_perms()
SNAP = math.radians(0.5)


def min_rot_to(d):
    """Smallest rotation taking e_z to the unit vector d."""
    d = d / np.linalg.norm(d)
    ez = np.array([0.0, 0.0, 1.0])
    ax = np.cross(ez, d)
    s, c = np.linalg.norm(ax), float(ez @ d)
    if s < 1e-12:
        return np.eye(3) if c > 0 else axis_angle([1.0, 0, 0], math.pi)
    return axis_angle(ax / s, math.atan2(s, c))


def canonical(pr):
    """Same solid, simplest orientation: box axes permuted/flipped to be closest to the link frame,
    cylinder/capsule axis pointing to +z-ish with the minimal rotation; near-axis orientations snapped."""
    q = dict(pr)
    R = np.asarray(pr["R"], float)
    if pr["type"] == "sphere":
        q["R"] = np.eye(3)
    elif pr["type"] == "box":
        best = max(SIGNED_PERMS, key=lambda P: np.trace(R @ P))
        R2 = R @ best
        size = np.asarray(pr["size"])
        q["size"] = [float(size[np.argmax(np.abs(best[:, i]))]) for i in range(3)]
        # snap a rotation within 0.5 deg of identity, or of a pure rotation about one frame axis
        ang = math.acos(max(-1.0, min(1.0, (np.trace(R2) - 1) / 2)))
        if ang < SNAP:
            R2 = np.eye(3)
        else:
            for i in range(3):
                if R2[i, i] > math.cos(SNAP):
                    j, k = [a for a in range(3) if a != i]
                    th = math.atan2(R2[k, j], R2[j, j])
                    e = np.zeros(3)
                    e[i] = 1
                    R2 = axis_angle(e, th)
                    break
        q["R"] = R2
    else:
        d = R[:, 2].copy()
        i = int(np.argmax(np.abs(d)))
        if d[i] < 0:
            d = -d
        for a in range(3):
            if abs(d[a]) > math.cos(SNAP):
                d = np.zeros(3)
                d[a] = 1.0
        q["R"] = min_rot_to(d)
    return q


def round_prim(pr):
    """Round for the URDF text: positions to 0.1 mm, angles to 1e-6 rad, sizes up to the next 0.1 mm (a hull:
    vertices to float32, as its STL file holds them)."""
    if pr["type"] == "hull":
        return dict(pr, V=pr["V"].astype(np.float32).astype(float), rpy=np.zeros(3))
    pr = canonical(pr)
    q = dict(pr)
    q["pos"] = np.round(np.asarray(pr["pos"]), 4) + 0.0
    rpy = np.round(R_to_rpy(pr["R"]), 6) + 0.0
    q["rpy"] = rpy
    q["R"] = rpy_to_R(rpy)
    up = lambda x: math.ceil(x * 1e4 - 1e-6) / 1e4
    if "radius" in pr:
        q["radius"] = up(pr["radius"])
    if "length" in pr:
        q["length"] = max(up(pr["length"]), 1e-4)
    if "size" in pr:
        q["size"] = [up(s) for s in pr["size"]]
    return q


def inflate(pr, d):
    q = dict(pr)
    if q["type"] == "hull":
        q["V"] = hull_cover.offset(pr["V"], d)
        return q
    if "radius" in q:
        q["radius"] = q["radius"] + d
    if "size" in q:
        q["size"] = [s + 2 * d for s in q["size"]]
    if q["type"] == "cylinder":
        q["length"] = q["length"] + 2 * d
    return q

# ----------------------------------------------------------------------------------------------------------
# Fitting
# ----------------------------------------------------------------------------------------------------------

def _budget(n, target):
    return int(math.floor((1 - target) * n))


def capsule_eval(P, d, c, target, cyl=False):
    """Best capsule (or cylinder) with axis direction d through c covering >= target of P: (volume, prim)."""
    d = d / np.linalg.norm(d)
    X = P - c
    t = X @ d
    rad = np.linalg.norm(X - np.outer(t, d), axis=1)
    n = len(P)
    k = _budget(n, target)
    rs = np.quantile(rad, np.linspace(target, 1.0, 14))
    best = (np.inf, None)
    for r in rs:
        ok = rad <= r + 1e-12
        u = n - int(ok.sum())
        kk = k - u
        if kk < 0:
            continue
        if cyl:
            lo_v = t[ok]
            hi_v = t[ok]
        else:
            h = np.sqrt(np.maximum(r * r - rad[ok] ** 2, 0))
            lo_v = t[ok] + h
            hi_v = t[ok] - h
        m = len(lo_v)
        for f in (0.0, 0.25, 0.5, 0.75, 1.0):
            k1 = int(round(kk * f))
            k2 = kk - k1
            a = np.partition(lo_v, k1)[k1]
            b = np.partition(hi_v, m - 1 - k2)[m - 1 - k2]
            L = max(b - a, 0.0)
            vol = math.pi * r * r * L + (0.0 if cyl else 4 / 3 * math.pi * r ** 3)
            if vol < best[0]:
                mid = (a + b) / 2 if b >= a else (a + b) / 2
                best = (vol, {"type": "cylinder" if cyl else "capsule", "pos": c + mid * d,
                              "R": rot_with_z(d), "radius": float(r), "length": float(max(L, 1e-4))})
    return best


def box_eval(P, R, target, sym=False, step=0.0005):
    """Greedy face peeling of the axis-aligned (in R) bounding box of P down to >= target coverage."""
    Q = P @ R
    n = len(Q)
    k = _budget(n, target)
    lo = Q.min(axis=0).copy()
    hi = Q.max(axis=0).copy()
    if sym:  # y-symmetric about 0 (R is a rotation about y)
        m = max(-lo[1], hi[1])
        lo[1], hi[1] = -m, m
    inside = np.ones(n, bool)
    removed = 0
    while True:
        ext = hi - lo
        best = None
        for ax in range(3):
            area = np.prod(np.delete(ext, ax))
            for side in (0, 1):
                if ext[ax] <= 2 * step:
                    continue
                if sym and ax == 1:
                    if side == 1:
                        continue
                    sl = inside & ((Q[:, 1] < lo[1] + step) | (Q[:, 1] > hi[1] - step))
                    gain = 2 * step * area
                else:
                    sl = inside & ((Q[:, ax] < lo[ax] + step) if side == 0 else (Q[:, ax] > hi[ax] - step))
                    gain = step * area
                cnt = int(sl.sum())
                if removed + cnt > k:
                    continue
                score = gain / (cnt + 0.5)
                if best is None or score > best[0]:
                    best = (score, ax, side, sl, cnt)
        if best is None:
            break
        _, ax, side, sl, cnt = best
        if sym and ax == 1:
            lo[1] += step
            hi[1] -= step
        elif side == 0:
            lo[ax] += step
        else:
            hi[ax] -= step
        inside &= ~sl
        removed += cnt
    size = hi - lo
    centre = R @ ((lo + hi) / 2)
    return float(np.prod(size)), {"type": "box", "pos": centre, "R": R.copy(), "size": [float(s) for s in size]}


def sphere_eval(P, c, target):
    r = float(np.quantile(np.linalg.norm(P - c, axis=1), target))
    return 4 / 3 * math.pi * r ** 3, {"type": "sphere", "pos": np.asarray(c, float), "R": np.eye(3), "radius": r}


def Ry(a):
    return rpy_to_R([0.0, a, 0.0])


def fit_kind(P, kind, target, sym=False, refine=True):
    """Minimum-volume primitive of `kind` covering >= target of P. Returns (volume, prim)."""
    c0 = P.mean(axis=0)
    if sym:
        c0[1] = 0.0
    C = np.cov((P - c0).T)
    w, U = np.linalg.eigh(C)
    pca = [U[:, i] for i in (2, 1, 0)]
    frame = [np.eye(3)[:, i] for i in range(3)]
    if kind == "sphere":
        f = lambda x: sphere_eval(P, c0 + (np.array([x[0], 0.0, x[1]]) if sym else x), target)
        x0 = np.zeros(2 if sym else 3)
        if refine:
            res = minimize(lambda x: f(x)[0], x0, method="Nelder-Mead",
                           options={"xatol": 1e-4, "fatol": 1e-9, "maxiter": 300})
            x0 = res.x
        return f(x0)
    if kind in ("capsule", "cylinder"):
        cyl = kind == "cylinder"
        best = (np.inf, None)
        if sym:
            # axis in the xz plane (angle th from x towards z) through (x, 0, z); or along y through (x, ?, z)
            def f_xz(x):
                d = np.array([math.cos(x[0]), 0.0, math.sin(x[0])])
                c = c0 + np.array([x[1], 0.0, x[2]])
                return capsule_eval(P, d, c, target, cyl)

            def f_y(x):
                return capsule_eval(P, np.array([0.0, 1.0, 0.0]), c0 + np.array([x[0], 0.0, x[1]]), target, cyl)

            starts = [(f_xz, np.array([a, 0.0, 0.0])) for a in (0.0, math.pi / 2)]
            for v in pca:
                if abs(v[1]) < 0.9:
                    starts.append((f_xz, np.array([math.atan2(v[2], v[0]), 0.0, 0.0])))
            starts.append((f_y, np.zeros(2)))
        else:
            def mk(d0):
                e1, e2 = perp_basis(d0)

                def f(x):
                    d = d0 + x[0] * e1 + x[1] * e2
                    c = c0 + x[2] * e1 + x[3] * e2
                    return capsule_eval(P, d, c, target, cyl)
                return f
            starts = [(mk(d), np.zeros(4)) for d in pca + frame]
        scored = sorted(((f(x)[0], i) for i, (f, x) in enumerate(starts)))
        for _, i in scored[: (2 if refine else 1)]:
            f, x0 = starts[i]
            x = x0
            if refine:
                res = minimize(lambda x: f(x)[0], x0, method="Nelder-Mead",
                               options={"xatol": 1e-4, "fatol": 1e-10, "maxiter": 400})
                x = res.x
            r = f(x)
            if r[0] < best[0]:
                best = r
        return best
    if kind == "box":
        best = (np.inf, None)
        if sym:
            f = lambda x: box_eval(P, Ry(x[0]), target, sym=True)
            starts = [np.zeros(1)] + [np.array([math.atan2(-v[2], v[0])]) for v in pca if abs(v[1]) < 0.9]
            scored = sorted((f(x)[0], i) for i, x in enumerate(starts))
            x0 = starts[scored[0][1]]
            if refine:
                res = minimize(lambda x: f(x)[0], x0, method="Nelder-Mead",
                               options={"xatol": 1e-3, "fatol": 1e-10, "maxiter": 60})
                x0 = res.x if res.fun <= f(x0)[0] else x0
            return f(x0)
        Rs = [np.eye(3), U[:, ::-1] * np.array([1, 1, np.sign(np.linalg.det(U[:, ::-1]))])]
        try:
            obb = trimesh.bounds.oriented_bounds(P)[0]
            Rs.append(np.linalg.inv(obb)[:3, :3])
        except Exception:
            pass
        for R0 in Rs:
            f = lambda x, R0=R0: box_eval(P, R0 @ rotvec(x), target)
            x0 = np.zeros(3)
            if refine:
                res = minimize(lambda x: f(x)[0], x0, method="Nelder-Mead",
                               options={"xatol": 1e-3, "fatol": 1e-10, "maxiter": 120})
                x0 = res.x if res.fun <= f(x0)[0] else x0
            r = f(x0)
            if r[0] < best[0]:
                best = r
        return best
    raise ValueError(kind)


KINDS = ("capsule", "box", "sphere", "cylinder")


def fit_best(P, target, sym, kinds=KINDS, refine=True):
    best = (np.inf, None)
    for k in kinds:
        r = fit_kind(P, k, target, sym, refine)
        if r[0] < best[0]:
            best = r
    return best


def split_axes(P, sym):
    if sym:
        return [np.array([1.0, 0, 0]), np.array([0, 0, 1.0])]
    w, U = np.linalg.eigh(np.cov((P - P.mean(0)).T))
    axes = [U[:, 2], U[:, 1], np.eye(3)[0], np.eye(3)[1], np.eye(3)[2]]
    return axes


def fit_auto(P, target, sym, max_parts, kinds=KINDS, depth=0, keep=0.85):
    """Single primitive, or a planar split into parts fitted recursively when the union volume of the parts
    is at most `keep` times the single primitive's."""
    single = fit_best(P, target, sym, kinds)
    if max_parts <= 1 or len(P) < 400:
        return single[0], [single[1]]
    best_split = None
    for ax in split_axes(P, sym):
        t = P @ ax
        for qf in (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8):
            cut = np.quantile(t, qf)
            A, B = P[t <= cut], P[t > cut]
            if len(A) < 200 or len(B) < 200:
                continue
            va = fit_best(A, target, sym, kinds, refine=False)[0]
            vb = fit_best(B, target, sym, kinds, refine=False)[0]
            if best_split is None or va + vb < best_split[0]:
                best_split = (va + vb, ax, cut)
    if best_split is None or best_split[0] > keep * single[0]:
        return single[0], [single[1]]
    _, ax, cut = best_split
    t = P @ ax
    A, B = P[t <= cut], P[t > cut]
    # distribute the remaining part budget: the bigger side may split again
    va, pa = fit_auto(A, target, sym, max_parts - 1, kinds, depth + 1, keep) if max_parts > 2 else \
        (lambda r: (r[0], [r[1]]))(fit_best(A, target, sym, kinds))
    vb, pb = fit_auto(B, target, sym, max_parts - len(pa), kinds, depth + 1, keep) if max_parts - len(pa) > 1 else \
        (lambda r: (r[0], [r[1]]))(fit_best(B, target, sym, kinds))
    if va + vb > keep * single[0]:
        return single[0], [single[1]]
    return va + vb, pa + pb


def subsample(X, n, rng):
    if len(X) <= n:
        return X
    return X[np.sort(rng.choice(len(X), n, replace=False))]


def fit_hulls(mesh, V, S, spec):
    """hull_cover.decompose of the link's points, cached under ~/.cache/trocar/hullfit by the mesh, the spec
    and the hull settings (a re-run refits only what changed)."""
    import hashlib
    settings = [HULL_P95_MM, HULL_MAX_MM, spec.get("hull_parts", HULL_MAX_PARTS), HULL_MAX_VERTICES,
                spec.get("hull_p95_mm"), N_SAMPLES, SEED]
    key = hashlib.sha256(np.asarray(mesh.vertices, float).tobytes() + np.asarray(mesh.faces).tobytes()
                         + json.dumps(settings).encode() + open(hull_cover.__file__, "rb").read()).hexdigest()
    path = os.path.join(os.path.expanduser("~/.cache/trocar/hullfit"), key[:32] + ".npz")
    if os.path.isfile(path):
        z = np.load(path)
        return [z[k] for k in sorted(z.files, key=int)]
    dense, _ = trimesh.sample.sample_surface(mesh, 400000, seed=SEED)
    tree = cKDTree(np.vstack([dense, mesh.vertices]))
    hulls = hull_cover.decompose(np.vstack([V, S]), tree, spec.get("hull_p95_mm", HULL_P95_MM), HULL_MAX_MM,
                                 spec.get("hull_parts", HULL_MAX_PARTS), HULL_MAX_VERTICES)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, **{str(i): W for i, W in enumerate(hulls)})
    return hulls


def fit_link(mesh, spec):
    V, S = point_sets(mesh)
    rng = np.random.default_rng(SEED)
    P = np.vstack([subsample(V, N_FIT, rng), subsample(S, N_FIT, rng)])
    sym = spec.get("sym", False)
    kind = spec.get("kind", "auto")
    if kind == "hulls":
        return [round_prim({"type": "hull", "V": W, "pos": np.zeros(3), "R": np.eye(3)})
                for W in fit_hulls(mesh, V, S, spec)]
    if kind == "auto":
        _, prims = fit_auto(P, FIT_TARGET, sym, spec.get("max_parts", 2), keep=spec.get("keep", 0.85))
    else:
        prims = [fit_kind(P, kind, FIT_TARGET, sym)[1]]
    prims = [round_prim(p) for p in prims]
    # guarantee the final coverage on all vertices and samples
    for _ in range(100):
        cv = coverage(prims, V)
        cs = coverage(prims, S)
        if cv >= VERTEX_TARGET and cs >= VERTEX_TARGET:
            break
        prims = [round_prim(inflate(p, 0.0005)) for p in prims]
    return prims

# ----------------------------------------------------------------------------------------------------------
# Evaluation
# ----------------------------------------------------------------------------------------------------------

def coverage(prims, P, tol=1e-6):
    return float(np.mean(union_sdf(prims, P) <= tol))


def dist_to_surface(mesh, X, n_dense=400000, n_exact=400):
    """Unsigned distance of points X to a mesh surface: nearest of dense surface samples (error below the
    sample spacing, ~1 mm here), with the n_exact largest values replaced by exact closest-point queries."""
    dense, _ = trimesh.sample.sample_surface(mesh, n_dense, seed=SEED)
    tree = cKDTree(np.vstack([dense, mesh.vertices]))
    d, _ = tree.query(X)
    order = np.argsort(-d, kind="stable")[:n_exact]
    _, dex, _ = trimesh.proximity.closest_point(mesh, X[order])
    d[order] = dex
    return d


def evaluate(prims, mesh):
    V, S = point_sets(mesh)
    sdfV = union_sdf(prims, V)
    hull = mesh.convex_hull.volume
    # overshoot: points on the union's outer surface, distance to the mesh surface
    surf = []
    for i, p in enumerate(prims):
        X = prim_surface(p)
        others = [q for j, q in enumerate(prims) if j != i]
        if others:
            X = X[union_sdf(others, X) > 1e-9]
        surf.append(X)
    X = np.vstack(surf)
    d = dist_to_surface(mesh, X)
    uv = np.maximum(sdfV, 0)
    vol = union_volume(prims)
    # overshoot beyond the convex hull: 0 inside the hull, else distance to the hull surface
    hullm = mesh.convex_hull
    off = np.sum(hullm.face_normals * hullm.triangles[:, 0, :], axis=1)
    outside = np.concatenate([(X[i:i + 4000] @ hullm.face_normals.T - off).max(axis=1) > 1e-9
                              for i in range(0, len(X), 4000)])
    dh = np.zeros(len(X))
    if outside.any():
        dh[outside] = dist_to_surface(hullm, X[outside])
    return {
        "vertex_coverage": float(np.mean(sdfV <= 1e-6)),
        "sample_coverage": coverage(prims, S),
        "max_uncovered_mm": float(uv.max() * 1e3),
        "max_overshoot_mm": float(d.max() * 1e3),
        "p95_overshoot_mm": float(np.quantile(d, 0.95) * 1e3),
        "max_overshoot_hull_mm": float(dh.max() * 1e3),
        "p95_overshoot_hull_mm": float(np.quantile(dh, 0.95) * 1e3),
        "primitive_volume_cm3": float(vol * 1e6),
        "hull_volume_cm3": float(hull * 1e6),
        "volume_ratio": float(vol / hull),
        "n_vertices": int(len(V)),
    }

# ----------------------------------------------------------------------------------------------------------
# Output
# ----------------------------------------------------------------------------------------------------------

def fmt(x, nd=6):
    s = f"{x:.{nd}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def fmtv(v, nd=6):
    return " ".join(fmt(float(x), nd) for x in v)


def geom_xml(pr, capsules_as_cylinders=False):
    t = pr["type"]
    if t == "hull":
        return [f'<mesh filename="{pr["file"]}"/>']
    if t == "sphere":
        return [f'<sphere radius="{fmt(pr["radius"], 4)}"/>']
    if t == "box":
        return [f'<box size="{fmtv(pr["size"], 4)}"/>']
    if t == "cylinder":
        return [f'<cylinder radius="{fmt(pr["radius"], 4)}" length="{fmt(pr["length"], 4)}"/>']
    if t == "capsule":
        return [f'<capsule radius="{fmt(pr["radius"], 4)}" length="{fmt(pr["length"], 4)}"/>']
    raise ValueError(t)


def collision_xml(link, prims, capsules_as_cylinders):
    out = []
    k = 0
    for pr in prims:
        items = [(pr, pr["pos"])]
        if pr["type"] == "capsule" and capsules_as_cylinders:
            z = pr["R"][:, 2] * pr["length"] / 2
            cyl = dict(pr, type="cylinder")
            sph = dict(type="sphere", radius=pr["radius"], R=np.eye(3), rpy=np.zeros(3))
            items = [(cyl, pr["pos"]), (dict(sph, pos=pr["pos"] + z), pr["pos"] + z),
                     (dict(sph, pos=pr["pos"] - z), pr["pos"] - z)]
        for it, pos in items:
            if it["type"] == "hull":
                it["file"] = f"hulls/{link}_c{k}.stl"
                pos = np.zeros(3)
            rpy = it.get("rpy", R_to_rpy(it["R"]))
            out.append(f'    <collision name="{link}_c{k}">')
            out.append(f'      <origin xyz="{fmtv(pos, 4)}" rpy="{fmtv(rpy, 6)}"/>')
            out.append("      <geometry>")
            out += ["        " + g for g in geom_xml(it)]
            out.append("      </geometry>")
            out.append("    </collision>")
            k += 1
    return out


def write_urdf(path, robot, orig, cfg, prims_by_link, capsules_as_cylinders):
    L = ['<?xml version="1.0"?>',
         "<!--",
         f"  trocar robot model: {robot} ({cfg['title']}).",
         "  GENERATED by robots/tools/fit_primitives.py - do not edit by hand; re-run the script instead.",
         f"  Kinematics (joint names, types, parent/child, origins, axes, limits) reproduce the figures of",
         f"  Unitree's {os.path.basename(orig.path)} (unitree_ros, BSD-3-Clause,",
         "  Copyright (c) 2016-2022 HangZhou YuShu TECHNOLOGY CO.,LTD. (\"Unitree Robotics\")).",
         "  Collision geometry: primitives fitted by trocar to the original meshes (meshes not included);",
         "  see collision_fit.md. No visual or inertial elements.",
         "  <capsule radius length>: urdf-rs extension; cylinder of `length` along local z capped by two",
         "  hemispheres of `radius` (total extent length + 2 radius)." if not capsules_as_cylinders else
         "  Capsules are written as cylinder + two spheres (standard URDF only).",
         "-->",
         f'<robot name="{robot}">']
    hull_dir = os.path.join(os.path.dirname(path), "hulls")
    if os.path.isdir(hull_dir):
        for f in os.listdir(hull_dir):
            os.remove(os.path.join(hull_dir, f))
    for ln in orig.links:
        prims = prims_by_link.get(ln)
        if not prims:
            L.append(f'  <link name="{ln}"/>')
            continue
        L.append(f'  <link name="{ln}">')
        L += collision_xml(ln, prims, capsules_as_cylinders)
        L.append("  </link>")
        for pr in prims:
            if pr["type"] == "hull":
                os.makedirs(hull_dir, exist_ok=True)
                trimesh.convex.convex_hull(pr["V"]).export(os.path.join(os.path.dirname(path), pr["file"]))
    for j in orig.joints:
        L.append(f'  <joint name="{j["name"]}" type="{j["type"]}">')
        if j["xyz"] is not None:
            L.append(f'    <origin xyz="{j["xyz"]}" rpy="{j["rpy"]}"/>')
        L.append(f'    <parent link="{j["parent"]}"/>')
        L.append(f'    <child link="{j["child"]}"/>')
        if j["type"] != "fixed":
            L.append(f'    <axis xyz="{j["axis"]}"/>')
            lim = j["limit"]
            L.append(f'    <limit lower="{lim["lower"]}" upper="{lim["upper"]}" effort="{lim["effort"]}" '
                     f'velocity="{lim["velocity"]}"/>')
        L.append("  </joint>")
    L.append("</robot>")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def prim_json(pr):
    if pr["type"] == "hull":
        return {"type": "hull", "file": pr.get("file"), "vertices": int(len(pr["V"]))}
    d = {"type": pr["type"], "xyz": [float(x) for x in pr["pos"]], "rpy": [float(x) for x in pr["rpy"]]}
    for k in ("radius", "length"):
        if k in pr:
            d[k] = float(pr[k])
    if "size" in pr:
        d["size"] = [float(x) for x in pr["size"]]
    return d


def prim_str(pr):
    t = pr["type"]
    if t == "hull":
        return f"hull {pr['vertices']}v"
    if t == "sphere":
        return f"sphere r={pr['radius']*1e3:.1f}"
    if t == "box":
        return "box " + "x".join(f"{s*1e3:.1f}" for s in pr["size"])
    return f"{t} r={pr['radius']*1e3:.1f} l={pr['length']*1e3:.1f}"

# ----------------------------------------------------------------------------------------------------------
# Self-collision analysis (python-fcl)
# ----------------------------------------------------------------------------------------------------------

def fcl_obj(pr, T_link):
    t = pr["type"]
    if t == "hull":
        h = trimesh.convex.convex_hull(pr["V"])
        faces = np.hstack([np.full((len(h.faces), 1), 3), h.faces]).ravel()
        g = fcl.Convex(np.asarray(h.vertices, float), len(h.faces), faces)
    elif t == "sphere":
        g = fcl.Sphere(pr["radius"])
    elif t == "box":
        g = fcl.Box(*pr["size"])
    elif t == "capsule":
        g = fcl.Capsule(pr["radius"], pr["length"])
    elif t == "cylinder":
        g = fcl.Cylinder(pr["radius"], pr["length"])
    T = T_link @ Tmat(pr["R"], pr["pos"])
    return fcl.CollisionObject(g, fcl.Transform(T[:3, :3], T[:3, 3]))


NEAR_MM = 5.0
# Pairs whose fitted primitives collide over a large share of random in-limit configurations although the
# real parts cannot (found with `cargo run --release -p trocar-core --example collision_pairs -- g1 left`):
# G1's head shell primitive reaches down over the shoulder actuators, and its wrist roll and wrist yaw
# housings (one short link apart) overlap at wrist-pitch extremes. Without these, ~97% of random G1
# configurations would count as self-colliding.
MANUAL_ALLOWED = {
    "g1": [("head_link", "left_shoulder_pitch_link"), ("head_link", "left_shoulder_roll_link"),
           ("head_link", "right_shoulder_pitch_link"), ("head_link", "right_shoulder_roll_link"),
           ("left_wrist_roll_link", "left_wrist_yaw_link"), ("right_wrist_roll_link", "right_wrist_yaw_link")],
}


def joint_distance(orig, a, b):
    """Number of joints on the tree path between links a and b."""
    def up(l):
        path = [l]
        while l in orig.parent_joint:
            l = orig.parent_joint[l]["parent"]
            path.append(l)
        return path
    pa, pb = up(a), up(b)
    common = next(l for l in pa if l in pb)
    return pa.index(common) + pb.index(common)


def pair_distances(orig, prims_by_link, q):
    """Minimum distance between every pair of links with geometry (negative / 0 if overlapping)."""
    poses = orig.fk(q)
    objs = {l: [fcl_obj(p, poses[l]) for p in ps] for l, ps in prims_by_link.items() if ps}
    names = [l for l in orig.links if l in objs]
    out = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            dmin = np.inf
            hit = False
            for oa in objs[a]:
                for ob in objs[b]:
                    if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
                        hit = True
                    res = fcl.DistanceResult()
                    dd = fcl.distance(oa, ob, fcl.DistanceRequest(), res)
                    dmin = min(dmin, dd)
            out[(a, b)] = -1.0 if hit else float(dmin)
    return out

# ----------------------------------------------------------------------------------------------------------
# robot.yaml quantities
# ----------------------------------------------------------------------------------------------------------

def arm_joint_names(side, cfg):
    return [f"{side}_{j}_joint" for j in cfg["arms"]["joints"]]


def mirror_nominal(cfg, left):
    out = []
    for j, v in zip(cfg["arms"]["joints"], left):
        kind = j.split("_")[-1]  # pitch / roll / yaw / elbow
        out.append(-v if kind in ("roll", "yaw") else v)
    return [0.0 if x == 0 else x for x in out]


def nominal_q(cfg):
    left = cfg["nominal_left"]
    q = dict(zip(arm_joint_names("left", cfg), left))
    q.update(dict(zip(arm_joint_names("right", cfg), mirror_nominal(cfg, left))))
    return q


def ee_offset_forearm_end(orig):
    """H1: the far end of the forearm along its long axis. The long axis is the left_elbow_link x axis (the PCA
    main axis of the mesh is within a few degrees of it); E = (max x of the mesh, centre of the last 10 mm
    cross-section in y and z), rounded to mm."""
    m = link_mesh(orig, "left_elbow_link")
    V, S = point_sets(m)
    P = np.vstack([V, S])
    w, U = np.linalg.eigh(np.cov((P - P.mean(0)).T))
    d = U[:, 2] * np.sign(U[0, 2])
    xmax = float(P[:, 0].max())
    end = P[P[:, 0] > xmax - 0.01]
    c = (end.min(0) + end.max(0)) / 2
    xyz = [round(xmax, 3), round(float(c[1]), 3), round(float(c[2]), 3)]
    return {"axis": d, "xyz": [x + 0.0 for x in xyz]}


def standing_height(orig, foot):
    poses = orig.fk({})
    m = link_mesh(orig, foot)
    zmin = xform(poses[foot], np.asarray(m.vertices)).min(axis=0)[2]
    return -zmin


def body_links(orig, cfg):
    """Links of the body: everything but the arms from the shoulder yaw joint on (upper arm, forearm, wrist,
    hand), which move and reach over the table. The shoulder pitch/roll links sit at the torso and stay."""
    moving = list(cfg["arms"]["joints"])[2:] + ["rubber_hand"]
    is_arm = lambda l: any(l in (f"left_{a}_link", f"right_{a}_link", f"left_{a}", f"right_{a}") for a in moving)
    return [l for l in orig.links if not is_arm(l)]


def footprint(orig, q, links):
    poses = orig.fk(q)
    allP = []
    for l in links:
        m = link_mesh(orig, l)
        if m is None:
            continue
        allP.append(xform(poses[l], np.asarray(m.vertices)))
    P = np.vstack(allP)
    return P.min(0), P.max(0)


def ceil_cm(x):
    return math.ceil(x * 100 - 1e-9) / 100


def floor_cm(x):
    return math.floor(x * 100 + 1e-9) / 100

# ----------------------------------------------------------------------------------------------------------
# Main per robot
# ----------------------------------------------------------------------------------------------------------

def build_fit_table(orig, cfg, hulls=False):
    """Fit left/central links, derive right links; returns {link: prims}, {link: info}. With `hulls`, every link
    is covered by convex hulls (kind "hulls") instead of the per-link primitive kinds of CONFIG."""
    fits, info = {}, {}
    for link, spec in cfg["fit"].items():
        if hulls:
            spec = {**spec, "kind": "hulls"}
        mesh = link_mesh(orig, link, spec.get("merge", ()))
        print(f"  fitting {link} ({spec.get('kind')}) ...", flush=True)
        fits[link] = fit_link(mesh, spec)
        info[link] = {"spec": spec, "derived_from": None}
        if link.startswith("left_"):
            rl = "right_" + link[len("left_"):]
            lfile = [p for _, p, _ in orig.visual_meshes[link]]
            rfile = [p for _, p, _ in orig.visual_meshes[rl]]
            if lfile == rfile:
                fits[rl] = [dict(p) for p in fits[link]]
                info[rl] = {"spec": spec, "derived_from": f"{link} (same mesh file)"}
            else:
                fits[rl] = [round_prim(mirror_prim(p)) for p in fits[link]]
                info[rl] = {"spec": spec, "derived_from": f"{link} (mirrored y -> -y)"}
            # make sure the derived primitives cover the right mesh too
            rmesh = link_mesh(orig, rl, spec.get("merge", ()))
            V, S = point_sets(rmesh)
            for _ in range(100):
                if coverage(fits[rl], V) >= VERTEX_TARGET and coverage(fits[rl], S) >= VERTEX_TARGET:
                    break
                fits[rl] = [round_prim(inflate(p, 0.0005)) for p in fits[rl]]
    return fits, info


def is_arm_body(pair, cfg):
    """True for a pair made of one arm link (shoulder pitch .. hand) and one non-arm link."""
    arm_parts = list(cfg["arms"]["joints"]) + ["rubber_hand"]
    is_arm = lambda l: any(l in (f"left_{a}_link", f"right_{a}_link", f"left_{a}", f"right_{a}") for a in arm_parts)
    return is_arm(pair[0]) != is_arm(pair[1])


def run_robot(robot, src_root, capsules_as_cylinders=False, hulls=False):
    cfg = CONFIG[robot]
    orig = Original(os.path.join(src_root, cfg["src"]), src_root)
    outdir = os.path.join(ROBOTS_DIR, robot)
    os.makedirs(outdir, exist_ok=True)
    print(f"[{robot}] {orig.path}")
    fits, info = build_fit_table(orig, cfg, hulls)

    # evaluation
    report = {}
    for link in orig.links:
        if link not in fits:
            continue
        spec = info[link]["spec"]
        mesh = link_mesh(orig, link, spec.get("merge", ()))
        ev = evaluate(fits[link], mesh)
        report[link] = {
            "meshes": [fn for _, _, fn in orig.visual_meshes[link]] +
                      [fn for c in spec.get("merge", ()) for _, _, fn in orig.visual_meshes[c]],
            "derived_from": info[link]["derived_from"],
            "primitives": [prim_json(p) for p in fits[link]],
            **ev,
        }
        print(f"  {link:28s} {len(fits[link])} prim  cov={ev['vertex_coverage']:.3f} "
              f"over={ev['max_overshoot_mm']:.1f}mm ratio={ev['volume_ratio']:.2f}")

    urdf_path = os.path.join(outdir, f"{robot}.urdf")
    write_urdf(urdf_path, robot, orig, cfg, fits, capsules_as_cylinders)

    # robot.yaml quantities
    qn = nominal_q(cfg)
    h = standing_height(orig, cfg["foot"])
    fp_lo, fp_hi = footprint(orig, qn, body_links(orig, cfg))
    x_lo, x_hi = floor_cm(fp_lo[0]), ceil_cm(fp_hi[0])
    fp_len = round(x_hi - x_lo, 2)
    fp_off = round((x_hi + x_lo) / 2, 3)
    fp_wid = ceil_cm(2 * max(-fp_lo[1], fp_hi[1]))
    if cfg["ee_offset"] == "forearm_end":
        fe = ee_offset_forearm_end(orig)
        ee_left = {"xyz": fe["xyz"], "rpy": [0.0, 0.0, 0.0]}
        ee_why = (f"far end of the forearm (left_elbow_link mesh): max x, centre of the last 10 mm section in y, z "
                  f"(PCA long axis {np.round(fe['axis'], 3).tolist()}), rounded to mm")
    elif cfg["ee_offset"] == "flange_x":
        m = link_mesh(orig, "left_wrist_yaw_link")
        xmax = float(np.asarray(m.vertices)[:, 0].max())
        ee_left = {"xyz": [round(xmax, 3), 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}
        ee_why = f"flange face of the wrist_yaw mesh: max x = {xmax:.4f} m, rounded to mm"
    else:
        ee_left = {"xyz": cfg["ee_offset"]["xyz"], "rpy": cfg["ee_offset"]["rpy"]}
        ee_why = cfg["ee_offset"]["why"]
    ee_right = {"xyz": [ee_left["xyz"][0], -ee_left["xyz"][1] + 0.0, ee_left["xyz"][2]],
                "rpy": [ee_left["rpy"][0], ee_left["rpy"][1], ee_left["rpy"][2]]}

    # joint limits check of the nominal pose
    for jn, v in qn.items():
        lim = orig.jmap[jn]["limit"]
        assert float(lim["lower"]) <= v <= float(lim["upper"]), (jn, v, lim)

    # self-collision analysis
    adjacent = []
    for j in orig.joints:
        if fits.get(j["parent"]) and fits.get(j["child"]):
            adjacent.append((j["parent"], j["child"]))
    d0 = pair_distances(orig, fits, {})
    dn = pair_distances(orig, fits, qn)
    order = {l: i for i, l in enumerate(orig.links)}
    key = lambda p: tuple(sorted(p, key=lambda l: order[l]))
    adj_set = {key(p) for p in adjacent}
    over0 = {key(p) for p, d in d0.items() if d <= 0}
    overn = {key(p) for p, d in dn.items() if d <= 0}
    # links two joints apart (one link between them) whose primitives come within NEAR_MM at zero or nominal
    # are physically adjacent too (e.g. both sides of a wrist or hip joint pair): never checked either
    near = {key(p) for p in set(d0) | set(dn)
            if joint_distance(orig, *p) == 2 and min(d0[p], dn[p]) < NEAR_MM / 1e3}
    manual = set() if hulls else {key(p) for p in MANUAL_ALLOWED.get(robot, [])}
    extra = sorted((over0 | overn | near | manual) - adj_set, key=lambda p: (order[p[0]], order[p[1]]))
    allowed = sorted(adj_set, key=lambda p: (order[p[0]], order[p[1]])) + extra
    allowed_set = set(allowed)
    # closest non-allowed pairs at nominal (the nominal pose must be collision free)
    free_n = sorted(((d, p) for p, d in dn.items() if key(p) not in allowed_set))
    free_0 = sorted(((d, p) for p, d in d0.items() if key(p) not in allowed_set))
    assert free_n[0][0] > 0 and free_0[0][0] > 0, (free_n[:3], free_0[:3])

    summary = {
        "robot": robot, "source": cfg["src"], "fit_target": FIT_TARGET, "vertex_target": VERTEX_TARGET,
        "links": report,
        "standing_base_height": h,
        "footprint_extent_of_body": {"min": fp_lo.tolist(), "max": fp_hi.tolist()},
        "footprint": {"length": fp_len, "width": fp_wid, "x_offset": fp_off},
        "ee_offset_left": ee_left, "ee_offset_why": ee_why,
        "nominal": qn,
        "allowed_collisions": {"adjacent": [list(p) for p in sorted(adj_set, key=lambda p: order[p[1]])],
                               "overlap_zero_or_nominal": [list(p) for p in extra if p in over0 | overn],
                               "two_joints_apart_within_%gmm" % NEAR_MM: [list(p) for p in extra if p not in over0 | overn]},
        "closest_checked_pairs_nominal": [{"pair": list(p), "distance_m": d} for d, p in free_n[:8]],
        "closest_checked_pairs_zero": [{"pair": list(p), "distance_m": d} for d, p in free_0[:8]],
        "closest_arm_body_pairs_nominal": [{"pair": list(p), "distance_m": d} for d, p in free_n
                                           if is_arm_body(p, cfg)][:6],
    }
    with open(os.path.join(outdir, "collision_fit.json"), "w") as f:
        json.dump(summary, f, indent=1, sort_keys=False, default=float)
        f.write("\n")
    write_md(os.path.join(outdir, "collision_fit.md"), robot, cfg, summary)
    write_yaml(os.path.join(outdir, "robot.yaml"), robot, cfg, orig, summary, ee_left, ee_right, allowed, extra)
    return summary


def totals(summary):
    L = summary["links"].values()
    return {
        "links": len(summary["links"]),
        "primitives": sum(len(l["primitives"]) for l in L),
        "min_vertex_coverage": min(l["vertex_coverage"] for l in L),
        "mean_vertex_coverage": float(np.mean([l["vertex_coverage"] for l in L])),
        "max_overshoot_mm": max(l["max_overshoot_mm"] for l in L),
        "median_max_overshoot_mm": float(np.median([l["max_overshoot_mm"] for l in L])),
        "volume_ratio": sum(l["primitive_volume_cm3"] for l in L) / sum(l["hull_volume_cm3"] for l in L),
    }


def write_md(path, robot, cfg, s):
    t = totals(s)
    L = [f"# Collision fit: {robot} ({cfg['title']})", "",
         "Generated by `robots/tools/fit_primitives.py` (do not edit). Frames: each link's own frame.", "",
         f"- Fit target: each part's primitive covers >= {FIT_TARGET:.1%} of its fitting points (vertices + "
         f"{N_SAMPLES} area-uniform surface samples); final primitives inflated until >= {VERTEX_TARGET:.0%} of "
         "vertices and of samples are covered.",
         "- **coverage**: fraction of the link mesh's vertices inside the union of its primitives.",
         "- **max uncov.**: largest distance of a vertex outside the primitives.",
         "- **overshoot**: distance from points sampled on the primitives' outer surface (2 mm grid, points inside "
         "another primitive of the link dropped) to the mesh surface; max and 95th percentile. It is an upper bound "
         "of how far the primitive reaches beyond the part (surface points inside the mesh count too).",
         "- **vol / hull**: union volume of the primitives (Monte-Carlo for several) / mesh convex-hull volume.",
         "",
         f"Totals: {t['links']} links, {t['primitives']} primitives, vertex coverage min {t['min_vertex_coverage']:.3f} "
         f"/ mean {t['mean_vertex_coverage']:.3f}, max overshoot {t['max_overshoot_mm']:.1f} mm "
         f"(median over links {t['median_max_overshoot_mm']:.1f} mm), total volume / hull {t['volume_ratio']:.2f}.",
         "",
         "| link | primitives | coverage | max uncov. mm | overshoot max / p95 mm | vol cm³ | hull cm³ | vol / hull |",
         "|---|---|---|---|---|---|---|---|"]
    for link, r in s["links"].items():
        prims = "; ".join(prim_str({**p, "size": p.get("size")}) for p in r["primitives"])
        note = f" ({r['derived_from']})" if r["derived_from"] else ""
        L.append(f"| `{link}`{note} | {prims} | {r['vertex_coverage']:.3f} | {r['max_uncovered_mm']:.1f} | "
                 f"{r['max_overshoot_mm']:.1f} / {r['p95_overshoot_mm']:.1f} | {r['primitive_volume_cm3']:.0f} | "
                 f"{r['hull_volume_cm3']:.0f} | {r['volume_ratio']:.2f} |")
    merged = [f"`{l}` <- {', '.join(r['meshes'])}" for l, r in s["links"].items() if len(r["meshes"]) > 1]
    L += ["", "Links fitted to several meshes (fixed decorative children merged): " + ("; ".join(merged) or "none"), ""]
    L += ["## Self-collision analysis", "",
          "Pairs allowed because a joint connects them (both links carry geometry):", ""]
    L += [f"- `{a}` – `{b}`" for a, b in s["allowed_collisions"]["adjacent"]]
    L += ["", "Further pairs whose primitives overlap at the zero or nominal configuration (physically adjacent), "
          f"or that are two joints apart and closer than {NEAR_MM:g} mm there:", ""]
    ac = s["allowed_collisions"]
    L += [f"- `{a}` – `{b}` (overlap)" for a, b in ac["overlap_zero_or_nominal"]]
    L += [f"- `{a}` – `{b}` (two joints apart, < {NEAR_MM:g} mm)" for a, b in ac["two_joints_apart_within_%gmm" % NEAR_MM]]
    L += ["", "Closest checked (not allowed) pairs at the nominal pose:", ""]
    L += [f"- `{c['pair'][0]}` – `{c['pair'][1]}`: {c['distance_m']*1e3:.1f} mm" for c in s["closest_checked_pairs_nominal"][:5]]
    L += ["", "Closest arm – body pairs at the nominal pose (clearance of the nominal arms):", ""]
    L += [f"- `{c['pair'][0]}` – `{c['pair'][1]}`: {c['distance_m']*1e3:.1f} mm" for c in s["closest_arm_body_pairs_nominal"][:4]]
    L += ["", "Closest checked pairs at the zero pose:", ""]
    L += [f"- `{c['pair'][0]}` – `{c['pair'][1]}`: {c['distance_m']*1e3:.1f} mm" for c in s["closest_checked_pairs_zero"][:5]]
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def yl(v, nd=4):
    return "[" + ", ".join(fmt(float(x), nd) if abs(float(x)) > 0 else "0.0" for x in v) + "]"


def write_yaml(path, robot, cfg, orig, s, ee_left, ee_right, allowed, extra):
    qn = s["nominal"]
    fp = s["footprint_extent_of_body"]
    L = [f"# trocar robot description: {cfg['title']}",
         "# GENERATED by robots/tools/fit_primitives.py (values computed from the original URDF + meshes).",
         f"# Reference specs: height {cfg['height']} m, arm length {cfg['arm_length']} m "
         "(G1 1.32 / 0.45, H1 1.52 / 0.338, H1-2 1.503 / 0.685).",
         f"name: {robot}",
         f"urdf: {robot}.urdf",
         "base_frame: pelvis",
         f"# pelvis origin above the floor with all leg joints at 0: -(lowest z of the {cfg['foot']} mesh in the",
         "# pelvis frame), from the URDF chain pelvis -> foot at zero.",
         f"standing_base_height: {s['standing_base_height']:.3f}",
         "crouch_range: [0.0, 0.0]",
         "# floor rectangle of the body (every link mesh but the arms from the shoulder yaw joint on, which reach",
         "# over the table; legs at 0), in B:",
         f"# mesh extents x [{fp['min'][0]:.3f}, {fp['max'][0]:.3f}], y [{fp['min'][1]:.3f}, {fp['max'][1]:.3f}] m;"
         " x range rounded out to cm (length, centre x_offset), width = 2 max|y| rounded up to cm.",
         f"footprint: {{ length: {s['footprint']['length']:.2f}, width: {s['footprint']['width']:.2f}, "
         f"x_offset: {s['footprint']['x_offset']:.3f} }}",
         "locked_joints: {}",
         "arms:"]
    for side, ee in (("left", ee_left), ("right", ee_right)):
        joints = arm_joint_names(side, cfg)
        L += [f"  {side}:",
              f"    tip_link: {side}_{cfg['arms']['tip']}",
              f"    joints: [{', '.join(joints)}]",
              f"    ee_frame: {side}_ee",
              f"    # {s['ee_offset_why']}" + ("" if side == "left" else " (y mirrored)"),
              f"    ee_offset: {{ xyz: {yl(ee['xyz'])}, rpy: {yl(ee['rpy'])} }}",
              f"    nominal: {yl([qn[j] for j in joints])}"]
    L += ["tool_mount:",
          "  # E already sits at the arm's mounting interface (palm frame / flange face / forearm end);",
          "  # tool-specific adapter lengths belong to the tool definitions.",
          "  translation: [0.0, 0.0, 0.0]",
          "# Never checked: links joined by a joint (both with geometry), then pairs whose fitted primitives",
          "# overlap at the zero or nominal pose (physically adjacent parts), then links two joints apart whose",
          f"# primitives are closer than {NEAR_MM:g} mm there. See collision_fit.md.",
          "allowed_collisions:"]
    for a, b in allowed:
        tag = ("  # overlap" if [a, b] in s["allowed_collisions"]["overlap_zero_or_nominal"] else
               f"  # two joints apart, < {NEAR_MM:g} mm" if (a, b) in extra else "")
        L.append(f"  - [{a}, {b}]{tag}")
    with open(path, "w") as f:
        f.write("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="folder holding g1_description/, h1_description/, h1_2_description/")
    ap.add_argument("--robot", choices=sorted(CONFIG), action="append")
    ap.add_argument("--hulls", action="store_true",
                    help="cover each link with convex hulls (hull_cover.py, written as STL under hulls/) instead "
                         "of one or a few primitives (the committed models)")
    ap.add_argument("--capsules-as-cylinders", action="store_true",
                    help="write each capsule as cylinder + 2 spheres (standard URDF only)")
    a = ap.parse_args()
    if fcl is None:
        sys.exit("python-fcl is required (pip install -r robots/tools/requirements.txt)")
    for r in a.robot or ["g1", "h1", "h1_2"]:
        s = run_robot(r, os.path.abspath(a.src), a.capsules_as_cylinders, a.hulls)
        t = totals(s)
        print(f"[{r}] {t}")


if __name__ == "__main__":
    main()
