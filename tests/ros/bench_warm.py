"""BENCHMARKS.md (warm re-plan through ROS): the placement node alone with its default parameters
(config/ros/trocar.yaml: the reference maps, from the same cache as `trocar place`), and from rclpy
the goal-sent-to-result time of: a cold every-port goal (cholecystectomy, G1 + G1, 200 targets per
port), the same goal again, and port 2 moved 2 cm and 5 cm (its own cone targets from
`trocar procedure sample`, shifted). Prints one JSON object.

    cargo build --release --workspace --bins && . tests/ros/env.sh && python tests/ros/bench_warm.py
"""
import json, os, random, signal, subprocess, sys, time
from pathlib import Path
REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tests" / "ros"))
os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
import rclpy
from rclpy.executors import SingleThreadedExecutor
from placement_client import Client, make_goal, moved_port_spec

import tempfile
tmp = Path(tempfile.mkdtemp(prefix="trocar-bench-warm-"))
(tmp / "p.yaml").write_text(f"""placement:
  ros__parameters:
    bag_dir: {tmp / 'bags'}
""")
log = open(tmp / "node.log", "w")
proc = subprocess.Popen([str(REPO / "launch_scripts" / "trocar_suite.sh"), "--bin-dir", str(REPO / "target" / "release"),
                         "--params", str(REPO / "config" / "ros" / "trocar.yaml"), "--params", str(tmp / "p.yaml"),
                         "--only", "placement"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
rclpy.init()
node = rclpy.create_node("warm_bench")
ex = SingleThreadedExecutor(); ex.add_node(node)
out = {}
try:
    c = Client((node, ex))
    def timed(goal, name):
        t = time.monotonic(); _, r = c.run(goal, timeout=600); s = time.monotonic() - t
        assert r.result.code == 0, r.result.message
        worst = min(pr.verified_reach for p in r.result.placements for pr in p.ports)
        out[name] = dict(client_s=round(s, 3), library_s=round(r.result.elapsed_s, 3), warm=r.result.warm_start, worst=round(worst, 3))
        print(name, out[name], flush=True)
    base = dict(method="every-port", n_targets=200, seed=0)
    timed(make_goal(**base), "cold (maps loaded)")
    timed(make_goal(**base), "same goal again")
    for cm in (2, 5):
        s = moved_port_spec(2, "endoscope", "g1_0", "left", (cm / 100, 0.0, 0.0), 200)
        timed(make_goal(**base, ports=[s]), f"port 2 moved {cm} cm")
finally:
    os.killpg(proc.pid, signal.SIGINT); proc.wait(30)
    rclpy.shutdown()
print(json.dumps(out))
