#!/usr/bin/env python3
"""Generate independent forward-kinematics reference fixtures with Pinocchio.

The fixtures are computed from Unitree's ORIGINAL URDFs (not from trocar's
authored models in robots/), so they are an independent reference for the Rust
FK in core/.

Robots (name -> file, relative to the --shared directory, i.e.
shared/robots/unitree):

    g1    g1_description/g1_29dof_rev_1_0.urdf
    h1    h1_description/urdf/h1.urdf
    h1_2  h1_2_description/h1_2_handless.urdf

For each robot and each arm (left, right) the script samples the arm joints and
records the pose of the arm's tip link in the pelvis frame:

    g1, h1_2  tip {side}_wrist_yaw_link, joints {side}_{shoulder_pitch,
              shoulder_roll, shoulder_yaw, elbow, wrist_roll, wrist_pitch,
              wrist_yaw}_joint (7)
    h1        tip {side}_elbow_link, joints {side}_{shoulder_pitch,
              shoulder_roll, shoulder_yaw, elbow}_joint (4)

Model
-----
The URDF is loaded with ``pinocchio.buildModelFromXML`` WITHOUT a floating base:
the root link ``pelvis`` is fixed, so every pose is ᴮT_tip with B = pelvis. All
joints that are not arm joints (legs, waist / torso) are held at 0. The pose is
``data.oMf[frame]`` of the tip link's BODY frame, which in URDF coincides with
the frame of the joint whose child the tip link is.

URDF sanitization (in memory; the files in shared/ are read-only and untouched)
-------------------------------------------------------------------------------
The XML text is parsed with ElementTree and re-serialized before it is handed to
Pinocchio. Two things happen:

* Every ``<material>`` element that has no ``name`` attribute gets a unique
  name ``trocar_unnamed_material_<i>``. Unitree's h1_2_handless.urdf writes
  ``<material><color rgba=.../></material>`` inside each ``<visual>``; urdfdom
  rejects that ("Visual material must contain a name attribute") and drops the
  visual. Materials only affect visuals, so this changes no kinematics; it just
  makes the file parse cleanly. (Checked with pin 4.1.0: the unsanitized file
  still loads, with one urdfdom error per link, and gives bit-identical joint
  placements; the sanitized one loads without errors.) G1 and H1 have no
  unnamed materials (H1 uses ``name=""``, which urdfdom accepts), so they pass
  through unchanged apart from the ElementTree round trip.
* XML comments are dropped by the ElementTree round trip. The only kinematic
  content in comments is the ``world`` link + ``floating_base_joint`` that all
  three files carry commented out ("uncomment when convert to mujoco"); it stays
  out, which is what we want (fixed pelvis root). The ``<mujoco>`` element is
  ignored by urdfdom.

No other element needed handling. After loading, the script asserts that the
model has exactly the revolute joints of the URDF (no free-flyer) and that the
Pinocchio joint limits equal the ones read from the XML.

Sampling
--------
Per robot/arm, the first sample is the all-zero configuration, followed by
N=1000 configurations drawn uniformly within the URDF joint limits with
``numpy.random.default_rng(20261212 + k)``,
``rng.uniform(lower, upper, size=(N, n_joints))``, where
``k = 2 * robot_index + arm_index``, robot_index g1=0, h1=1, h1_2=2 and
arm_index left=0, right=1. Each arm has 1001 samples.

Output
------
One compact JSON file per robot, ``<out>/fk_pinocchio_<robot>.json``::

    {"generator": "...", "pinocchio_version": "...", "numpy_version": "...",
     "source_urdf": "<path relative to shared/robots/unitree>",
     "source_urdf_sha256": "...", "base_link": "pelvis",
     "quaternion_order": "xyzw", "samples_per_arm": 1001,
     "arms": {"left": {"tip_link": ..., "joints": [...],
                       "limits": [[lo, hi], ...], "seed": ...,
                       "samples": [{"q": [...], "position": [x, y, z],
                                    "quaternion": [qx, qy, qz, qw]}, ...]},
              "right": {...}}}

Numbers are Python float repr (shortest round-trip, full double precision).
Quaternions are unit, x-y-z-w, sign-canonicalized to qw >= 0 (q and -q are the
same rotation; consumers should compare with |dot| or via rotation matrices).

Self-check
----------
For every sample, the pose is recomputed with a small independent numpy URDF
FK (ElementTree parse of the ORIGINAL file, T = Π T_origin(xyz, R = Rz*Ry*Rx)
· T_axis(q) from the pelvis down to the tip) and compared to Pinocchio; the
script fails if the position or rotation-matrix difference exceeds 1e-12.

Usage (from the repository root):

    /work/venv-pin/bin/python tests/scripts/gen_fk_fixture.py \
        --shared ../shared/robots/unitree --out tests/fixtures
"""

import argparse
import hashlib
import json
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

N_SAMPLES = 1000
SEED_BASE = 20261212
TOL = 1e-12
BASE_LINK = "pelvis"

ARM7 = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow",
        "wrist_roll", "wrist_pitch", "wrist_yaw"]
ARM4 = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]

# (robot name, URDF path relative to shared/robots/unitree, arm joint stems, tip stem)
ROBOTS = [
    ("g1", "g1_description/g1_29dof_rev_1_0.urdf", ARM7, "wrist_yaw_link"),
    ("h1", "h1_description/urdf/h1.urdf", ARM4, "elbow_link"),
    ("h1_2", "h1_2_description/h1_2_handless.urdf", ARM7, "wrist_yaw_link"),
]
SIDES = ["left", "right"]


# --------------------------------------------------------------------------
# Sanitization
# --------------------------------------------------------------------------
def sanitize_urdf(xml_text):
    """Return (sanitized XML text, number of materials renamed)."""
    root = ET.fromstring(xml_text)
    renamed = 0
    for mat in root.iter("material"):
        if "name" not in mat.attrib:
            mat.set("name", "trocar_unnamed_material_%d" % renamed)
            renamed += 1
    return ET.tostring(root, encoding="unicode"), renamed


# --------------------------------------------------------------------------
# Independent numpy URDF FK (self-check)
# --------------------------------------------------------------------------
def _vec(s, default):
    if s is None:
        return np.array(default, dtype=float)
    return np.array([float(v) for v in s.split()], dtype=float)


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def rpy_matrix(rpy):
    r, p, y = rpy
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def axis_angle(axis, q):
    """Rodrigues rotation about a unit axis."""
    k = axis / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * (K @ K)


def homog(R, p):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


class NumpyUrdf:
    def __init__(self, xml_text):
        root = ET.fromstring(xml_text)
        self.joints = {}      # name -> dict
        self.by_child = {}    # child link -> joint name
        for j in root.findall("joint"):
            o = j.find("origin")
            xyz = _vec(o.get("xyz") if o is not None else None, [0, 0, 0])
            rpy = _vec(o.get("rpy") if o is not None else None, [0, 0, 0])
            a = j.find("axis")
            axis = _vec(a.get("xyz") if a is not None else None, [1, 0, 0])
            lim = j.find("limit")
            d = {
                "name": j.get("name"),
                "type": j.get("type"),
                "parent": j.find("parent").get("link"),
                "child": j.find("child").get("link"),
                "T_origin": homog(rpy_matrix(rpy), xyz),
                "axis": axis,
                "limits": None if lim is None else
                (float(lim.get("lower", "0")), float(lim.get("upper", "0"))),
            }
            self.joints[d["name"]] = d
            self.by_child[d["child"]] = d["name"]

    def chain(self, base, tip):
        """Joint names from base to tip."""
        names = []
        link = tip
        while link != base:
            jn = self.by_child[link]
            names.append(jn)
            link = self.joints[jn]["parent"]
        return names[::-1]

    def fk(self, base, tip, qmap):
        T = np.eye(4)
        for jn in self.chain(base, tip):
            j = self.joints[jn]
            q = qmap.get(jn, 0.0)
            T = T @ j["T_origin"]
            if j["type"] in ("revolute", "continuous"):
                T = T @ homog(axis_angle(j["axis"], q), np.zeros(3))
            elif j["type"] == "prismatic":
                T = T @ homog(np.eye(3), j["axis"] / np.linalg.norm(j["axis"]) * q)
            elif j["type"] != "fixed":
                raise ValueError("unsupported joint type %s" % j["type"])
        return T


# --------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------
def quat_xyzw(R):
    c = pin.Quaternion(R).normalized().coeffs()  # x, y, z, w
    c = np.array(c, dtype=float)
    if c[3] < 0:
        c = -c
    return c


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def generate(shared, out_dir):
    os.makedirs(out_dir, exist_ok=True)
    report = []
    for r_idx, (robot, rel, stems, tip_stem) in enumerate(ROBOTS):
        path = os.path.join(shared, rel)
        with open(path, "r", encoding="utf-8") as f:
            raw = f.read()
        clean, renamed = sanitize_urdf(raw)
        model = pin.buildModelFromXML(clean)  # fixed base: root = pelvis
        data = model.createData()
        ref = NumpyUrdf(raw)

        # Structural checks: no free-flyer, one Pinocchio joint per URDF
        # revolute joint, limits identical to the XML.
        movable = [n for n, j in ref.joints.items() if j["type"] != "fixed"]
        assert all(ref.joints[n]["type"] == "revolute" for n in movable), robot
        assert model.nq == model.nv == len(movable), (robot, model.nq, len(movable))
        assert sorted(model.names[1:]) == sorted(movable), robot
        assert model.frames[model.getFrameId(BASE_LINK)].parentJoint == 0

        doc = {
            "generator": "tests/scripts/gen_fk_fixture.py (Pinocchio buildModelFromXML, fixed base, data.oMf of tip link BODY frame)",
            "pinocchio_version": pin.__version__,
            "numpy_version": np.__version__,
            "source_urdf": rel,
            "source_urdf_sha256": sha256(path),
            "sanitization": "%d <material> elements without a name attribute were given unique names; XML comments dropped" % renamed,
            "base_link": BASE_LINK,
            "quaternion_order": "xyzw",
            "quaternion_sign": "qw >= 0",
            "samples_per_arm": N_SAMPLES + 1,
            "arms": {},
        }
        for a_idx, side in enumerate(SIDES):
            k = 2 * r_idx + a_idx
            seed = SEED_BASE + k
            joints = ["%s_%s_joint" % (side, s) for s in stems]
            tip = "%s_%s" % (side, tip_stem)

            # The chain pelvis -> tip must contain the arm joints in order;
            # everything else on it is fixed or held at zero.
            chain = ref.chain(BASE_LINK, tip)
            assert [j for j in chain if j in joints] == joints, (robot, side, chain)
            assert ref.joints[joints[-1]]["child"] == tip, (robot, side)

            lo = np.array([ref.joints[j]["limits"][0] for j in joints])
            hi = np.array([ref.joints[j]["limits"][1] for j in joints])
            idx_q = []
            for j in joints:
                jid = model.getJointId(j)
                iq = model.joints[jid].idx_q
                assert model.lowerPositionLimit[iq] == ref.joints[j]["limits"][0], j
                assert model.upperPositionLimit[iq] == ref.joints[j]["limits"][1], j
                idx_q.append(iq)
            fid = model.getFrameId(tip, pin.FrameType.BODY)
            assert fid < model.nframes and model.frames[fid].name == tip

            rng = np.random.default_rng(seed)
            qs = np.vstack([np.zeros(len(joints)),
                            rng.uniform(lo, hi, size=(N_SAMPLES, len(joints)))])

            samples = []
            max_dp = max_dR = 0.0
            for qa in qs:
                q = pin.neutral(model)
                q[idx_q] = qa
                pin.framesForwardKinematics(model, data, q)
                M = data.oMf[fid]
                R = np.array(M.rotation)
                p = np.array(M.translation)
                # Link frame == child-joint frame in URDF.
                Mj = data.oMi[model.getJointId(joints[-1])]
                assert np.abs(Mj.homogeneous - M.homogeneous).max() == 0.0

                T = ref.fk(BASE_LINK, tip, dict(zip(joints, qa)))
                max_dp = max(max_dp, float(np.abs(T[:3, 3] - p).max()))
                max_dR = max(max_dR, float(np.abs(T[:3, :3] - R).max()))

                quat = quat_xyzw(R)
                samples.append({
                    "q": [float(v) for v in qa],
                    "position": [float(v) for v in p],
                    "quaternion": [float(v) for v in quat],
                })
            if max_dp > TOL or max_dR > TOL:
                raise SystemExit("self-check FAILED %s %s: max |dp| %.3e max |dR| %.3e"
                                 % (robot, side, max_dp, max_dR))
            doc["arms"][side] = {
                "tip_link": tip,
                "joints": joints,
                "limits": [[float(a), float(b)] for a, b in zip(lo, hi)],
                "seed": seed,
                "samples": samples,
            }
            report.append((robot, side, max_dp, max_dR, samples[0]))

        out = os.path.join(out_dir, "fk_pinocchio_%s.json" % robot)
        with open(out, "w", encoding="utf-8") as f:
            json.dump(doc, f, separators=(",", ":"), allow_nan=False)
            f.write("\n")
        print("wrote %s (%d bytes, %d materials renamed)" % (out, os.path.getsize(out), renamed))

    print("self-check vs independent numpy URDF FK (all samples), tolerance %.0e:" % TOL)
    for robot, side, dp, dR, s0 in report:
        print("  %-5s %-5s max|dp| %.3e  max|dR| %.3e  zero: p=%s q=%s"
              % (robot, side, dp, dR, s0["position"], s0["quaternion"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", required=True,
                    help="directory holding Unitree's descriptions (shared/robots/unitree)")
    ap.add_argument("--out", required=True, help="output directory (tests/fixtures)")
    args = ap.parse_args()
    generate(args.shared, args.out)


if __name__ == "__main__":
    sys.exit(main())
