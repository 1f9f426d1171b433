#!/usr/bin/env python3
"""Check trocar's authored robot models against Unitree's original descriptions.

  python robots/tools/check_against_original.py ../shared/robots/unitree [--robot g1 ...]

For every robot it checks, independently of fit_primitives.py:
  * the same links and joints exist (names), with the same type, parent and child;
  * joint origins (xyz, rpy) are numerically identical to the original's (parsed floats compared with ==),
    and so are axes and limits (lower, upper, effort, velocity) of every non-fixed joint;
  * forward kinematics of every link agrees at the zero pose and at 20 random poses within the limits;
  * the authored URDF references no mesh and uses only sphere / box / cylinder / capsule with positive sizes;
  * robot.yaml is consistent: arm joints form the chain base_frame -> tip_link in order, nominal poses lie within
    the limits, the right arm mirrors the left (ee_offset y negated; roll/yaw angles negated, others kept),
    and every allowed_collisions link exists.
Exits non-zero on any failure; the last line reads 'N passed, N failed'.
"""
import argparse
import math
import os
import sys
import xml.etree.ElementTree as ET

import numpy as np
import yaml

HERE = os.path.dirname(os.path.abspath(__file__))
ROBOTS_DIR = os.path.dirname(HERE)
SOURCES = {
    "g1": "g1_description/g1_29dof_rev_1_0.urdf",
    "h1": "h1_description/urdf/h1.urdf",
    "h1_2": "h1_2_description/h1_2_handless.urdf",
}


def vec(s, default="0 0 0"):
    return [float(x) for x in (s if s is not None else default).split()]


def load(path):
    """ElementTree parse (tolerates H1-2's nameless <material>)."""
    r = ET.parse(path).getroot()
    links = {l.get("name"): l for l in r.findall("link")}
    joints = {}
    for j in r.findall("joint"):
        o, a, lim = j.find("origin"), j.find("axis"), j.find("limit")
        joints[j.get("name")] = {
            "type": j.get("type"), "parent": j.find("parent").get("link"), "child": j.find("child").get("link"),
            "xyz": vec(o.get("xyz") if o is not None else None), "rpy": vec(o.get("rpy") if o is not None else None),
            "axis": vec(a.get("xyz")) if a is not None else None,
            "limit": {k: float(v) for k, v in lim.attrib.items()} if lim is not None else None,
        }
    return links, joints


def rot(rpy):
    r, p, y = rpy
    Rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    Ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    Rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def aa(axis, q):
    a = np.array(axis) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K


def fk(joints, q):
    child_of = {}
    for n, j in joints.items():
        child_of.setdefault(j["parent"], []).append(n)
    roots = {j["parent"] for j in joints.values()} - {j["child"] for j in joints.values()}
    (root,) = roots
    T = {root: np.eye(4)}
    stack = [root]
    while stack:
        p = stack.pop()
        for n in child_of.get(p, []):
            j = joints[n]
            M = np.eye(4)
            M[:3, :3] = rot(j["rpy"])
            M[:3, 3] = j["xyz"]
            if j["type"] != "fixed" and q.get(n, 0.0):
                R = np.eye(4)
                R[:3, :3] = aa(j["axis"], q[n])
                M = M @ R
            T[j["child"]] = T[p] @ M
            stack.append(j["child"])
    return root, T


class Checker:
    def __init__(self):
        self.passed = 0
        self.failed = 0
        self.msgs = []

    def check(self, ok, what):
        if ok:
            self.passed += 1
        else:
            self.failed += 1
            self.msgs.append("FAIL " + what)
        return ok


def check_robot(name, src_root, C):
    ours_path = os.path.join(ROBOTS_DIR, name, f"{name}.urdf")
    oL, oJ = load(os.path.join(src_root, SOURCES[name]))
    nL, nJ = load(ours_path)
    p0, f0 = C.passed, C.failed
    C.check(set(oL) == set(nL), f"{name}: link sets differ: {set(oL) ^ set(nL)}")
    C.check(set(oJ) == set(nJ), f"{name}: joint sets differ: {set(oJ) ^ set(nJ)}")
    n_fixed_axis = 0
    for jn in sorted(set(oJ) & set(nJ)):
        o, n = oJ[jn], nJ[jn]
        for k in ("type", "parent", "child", "xyz", "rpy"):
            C.check(o[k] == n[k], f"{name}/{jn}: {k} {o[k]} != {n[k]}")
        if o["type"] == "fixed":
            n_fixed_axis += o["axis"] is not None
            continue
        C.check(o["axis"] == n["axis"], f"{name}/{jn}: axis {o['axis']} != {n['axis']}")
        C.check(o["limit"] == n["limit"], f"{name}/{jn}: limit {o['limit']} != {n['limit']}")
    # forward kinematics
    rng = np.random.default_rng(0)
    worst = 0.0
    for k in range(21):
        q = {}
        if k:
            for jn, j in oJ.items():
                if j["type"] in ("revolute", "prismatic"):
                    q[jn] = float(rng.uniform(j["limit"]["lower"], j["limit"]["upper"]))
        _, To = fk(oJ, q)
        _, Tn = fk(nJ, q)
        for l in To:
            worst = max(worst, float(np.abs(To[l] - Tn[l]).max()))
    C.check(worst == 0.0, f"{name}: FK differs by {worst}")
    # geometry
    root = ET.parse(ours_path).getroot()
    n_prim = 0
    C.check(not root.findall(".//mesh"), f"{name}: the authored URDF references meshes")
    for g in root.iter("geometry"):
        for e in g:
            n_prim += 1
            ok = e.tag in ("sphere", "box", "cylinder", "capsule")
            vals = [float(x) for a in ("radius", "length", "size") if e.get(a) for x in e.get(a).split()]
            C.check(ok and vals and all(v > 0 for v in vals), f"{name}: bad geometry {e.tag} {e.attrib}")
    # robot.yaml
    y = yaml.safe_load(open(os.path.join(ROBOTS_DIR, name, "robot.yaml")))
    C.check(y["urdf"] == f"{name}.urdf" and y["base_frame"] in nL, f"{name}: robot.yaml urdf/base_frame")
    parent_joint = {j["child"]: jn for jn, j in nJ.items()}
    for side in ("left", "right"):
        arm = y["arms"][side]
        chain = []
        l = arm["tip_link"]
        while l != y["base_frame"]:
            jn = parent_joint[l]
            chain.append(jn)
            l = nJ[jn]["parent"]
        chain = [j for j in reversed(chain) if nJ[j]["type"] != "fixed"]
        arm_j = [j for j in chain if j in arm["joints"]]
        C.check(arm_j == arm["joints"], f"{name}/{side}: joints {arm['joints']} not in chain order {chain}")
        C.check(all(j in chain for j in arm["joints"]), f"{name}/{side}: joint not on the chain")
        C.check(len(arm["nominal"]) == len(arm["joints"]), f"{name}/{side}: nominal length")
        for jn, v in zip(arm["joints"], arm["nominal"]):
            lim = nJ[jn]["limit"]
            C.check(lim["lower"] <= v <= lim["upper"], f"{name}/{jn}: nominal {v} outside {lim}")
    L, R = y["arms"]["left"], y["arms"]["right"]
    C.check(R["ee_offset"]["xyz"] == [L["ee_offset"]["xyz"][0], -L["ee_offset"]["xyz"][1], L["ee_offset"]["xyz"][2]]
            or R["ee_offset"]["xyz"][1] == -L["ee_offset"]["xyz"][1] == 0,
            f"{name}: right ee_offset is not the mirror of the left")
    for jl, jr, vl, vr in zip(L["joints"], R["joints"], L["nominal"], R["nominal"]):
        neg = jl.split("_")[-2] in ("roll", "yaw")
        C.check(vr == (-vl if neg else vl), f"{name}: nominal {jr}={vr} not the mirror of {jl}={vl}")
    for a, b in y["allowed_collisions"]:
        C.check(a in nL and b in nL, f"{name}: allowed pair [{a}, {b}] names an unknown link")
    print(f"{name}: {len(nL)} links, {len(nJ)} joints ({sum(j['type'] != 'fixed' for j in nJ.values())} movable), "
          f"{n_prim} collision primitives; FK max diff {worst:g} over 21 poses; "
          f"{C.passed - p0} checks passed, {C.failed - f0} failed"
          + (f" (original axis on {n_fixed_axis} fixed joints not reproduced: unused)" if n_fixed_axis else ""))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src", help="folder holding g1_description/, h1_description/, h1_2_description/")
    ap.add_argument("--robot", action="append", choices=sorted(SOURCES))
    a = ap.parse_args()
    C = Checker()
    for r in a.robot or ["g1", "h1", "h1_2"]:
        check_robot(r, a.src, C)
    for m in C.msgs:
        print(m)
    print(f"{C.passed} passed, {C.failed} failed")
    sys.exit(1 if C.failed else 0)


if __name__ == "__main__":
    main()
