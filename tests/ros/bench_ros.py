"""ROS benchmarks of BENCHMARKS.md ("ROS"): the query_reachability round trip for 10^4 poses from rclpy,
a placement goal's result time against the library time the node reports (elapsed_s), and the time
from a cancel at a random moment of a long every-port goal to its CANCELED result and to a new goal
being accepted and executing (its first feedback).

    . tests/ros/env.sh && python tests/ros/bench_ros.py [--queries 50] [--goals 3] [--n-targets 200] [--cancels 10]

Runs the suite from launch_scripts/trocar_suite.sh with the test settings (small maps, quick search) on a
random ROS_DOMAIN_ID; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 101)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from rosutil import spin_until  # noqa: E402
from suite import Suite, call, wait_ready  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=50)
    ap.add_argument("--goals", type=int, default=3)
    ap.add_argument("--n-targets", type=int, default=200)
    ap.add_argument("--cancels", type=int, default=10)
    a = ap.parse_args()
    from geometry_msgs.msg import Pose, PoseArray
    from trocar_msgs.action import PlanPlacement
    from trocar_msgs.srv import QueryReachability

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("trocar_bench", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    tmp = Path(tempfile.mkdtemp(prefix="trocar_bench_"))
    suite = Suite(tmp)
    out = {"domain_id": int(os.environ["ROS_DOMAIN_ID"])}
    try:
        wait_ready(node, ex)
        rng = np.random.default_rng(1)
        req = QueryReachability.Request()
        req.robot, req.arm = "g1", "left"
        req.poses = PoseArray()
        req.poses.header.frame_id = "pelvis"
        for _ in range(10_000):
            p = Pose()
            p.position.x, p.position.y, p.position.z = rng.uniform(-0.2, 0.6), rng.uniform(-0.2, 0.7), rng.uniform(-0.5, 0.5)
            q = rng.normal(size=4)
            q /= np.linalg.norm(q)
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = map(float, q)
            req.poses.poses.append(p)
        client = node.create_client(QueryReachability, "/capmap_server/query_reachability")
        assert client.wait_for_service(timeout_sec=30)
        call(ex, client, req, timeout=20)
        times = []
        for _ in range(a.queries):
            t = time.perf_counter()
            r = call(ex, client, req, timeout=20)
            times.append(time.perf_counter() - t)
            assert r.success
        out["query_10k_ms"] = {
            "median": 1e3 * statistics.median(times),
            "p90": 1e3 * sorted(times)[int(0.9 * len(times))],
            "min": 1e3 * min(times),
            "n": len(times),
        }

        ac = ActionClient(node, PlanPlacement, "/placement/plan_placement")
        assert ac.wait_for_server(timeout_sec=30)
        goals = []
        for i in range(a.goals):
            g = PlanPlacement.Goal()
            g.procedure, g.robots, g.method, g.n_targets, g.seed = "cholecystectomy", ["g1", "g1"], "base-mount", a.n_targets, i
            t = time.perf_counter()
            f = ac.send_goal_async(g)
            assert spin_until(ex, f.done, 30)
            rf = f.result().get_result_async()
            assert spin_until(ex, rf.done, 600)
            client_s = time.perf_counter() - t
            res = rf.result().result
            assert res.success, res.message
            goals.append({"client_s": client_s, "library_s": res.elapsed_s, "ratio": client_s / res.elapsed_s})
        out["placement_goals"] = goals
        out["placement_ratio_max"] = max(g["ratio"] for g in goals)
        out["cancel"] = cancels(ex, ac, PlanPlacement, a.cancels)
    finally:
        suite.stop()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    print(json.dumps(out, indent=1))


def cancels(ex, ac, PlanPlacement, n: int) -> dict:
    """n cancels at a random moment (0.2-6 s) of an every-port goal with 3000 IK targets per port; a
    new goal is sent as soon as the canceled result arrives."""
    rng = random.Random(7)
    to_result, to_accepted, to_running, phases = [], [], [], []
    for i in range(n):
        g = PlanPlacement.Goal()
        g.procedure, g.robots, g.method, g.n_targets, g.seed = "cholecystectomy", ["g1", "g1"], "every-port", 3000, 100 + i
        fb = []
        f = ac.send_goal_async(g, feedback_callback=lambda m: fb.append(m.feedback))
        assert spin_until(ex, f.done, 30) and f.result().accepted
        spin_until(ex, lambda: False, rng.uniform(0.2, 6.0))
        phases.append(fb[-1].phase if fb else "none")
        t = time.perf_counter()
        cf = f.result().cancel_goal_async()
        rf = f.result().get_result_async()
        assert spin_until(ex, rf.done, 30)
        to_result.append(time.perf_counter() - t)
        res = rf.result().result
        assert res.code == res.CANCELED, (res.code, res.message)
        assert cf.done()
        g2 = PlanPlacement.Goal()
        g2.procedure, g2.robots, g2.method, g2.n_targets, g2.seed = "cholecystectomy", ["g1", "g1"], "base-mount", 10, i
        fb2 = []
        f2 = ac.send_goal_async(g2, feedback_callback=lambda m: fb2.append(m.feedback))
        assert spin_until(ex, f2.done, 30) and f2.result().accepted
        to_accepted.append(time.perf_counter() - t)
        assert spin_until(ex, lambda: fb2, 30)
        to_running.append(time.perf_counter() - t)
        rf2 = f2.result().get_result_async()
        assert spin_until(ex, rf2.done, 120)
        assert rf2.result().result.code == res.SUCCESS, rf2.result().result.message

    def stats(v):
        return {"median_ms": 1e3 * statistics.median(v), "max_ms": 1e3 * max(v), "n": len(v)}

    return {
        "phases": phases,
        "cancel_to_result": stats(to_result),
        "cancel_to_new_goal_accepted": stats(to_accepted),
        "cancel_to_new_goal_first_feedback": stats(to_running),
    }


if __name__ == "__main__":
    main()
