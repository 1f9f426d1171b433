"""Fixtures for trocar's ROS 2 interop tests. Run through tests/ros/run.sh, which prepares the
Python ROS environment (tests/ros/setup_env.sh) and builds the Rust peers first."""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

try:
    import rclpy  # noqa: F401
except ImportError as e:  # pragma: no cover - environment problem, reported clearly
    raise pytest.UsageError(
        f"rclpy is not importable ({e}); run tests/ros/run.sh, or source tests/ros/env.sh "
        "after tests/ros/setup_env.sh"
    ) from e


def _pick_domain_id() -> int:
    # A random domain per test run (0-101 are the ids Linux port ranges allow; skip 0, the
    # default, where other ROS processes on the machine live). TROCAR_ROS_DOMAIN_ID pins it.
    pinned = os.environ.get("TROCAR_ROS_DOMAIN_ID")
    if pinned:
        return int(pinned)
    return random.SystemRandom().randint(1, 101)


from placement_client import LATCHED  # noqa: E402
from suite import NODES, Suite, node_binary, wait_ready  # noqa: E402

DOMAIN_ID = _pick_domain_id()
# Inherited by the Rust peers and read by rclpy.
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DISTRO", "jazzy")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
if os.environ.get("TROCAR_INSTALL_PREFIX"):
    # An installed suite must find its data in PREFIX/share/trocar by itself: nothing may point it
    # at the source tree (core/src/data_dir.rs reads these variables; CARGO marks a run by cargo).
    for var in ("TROCAR_ROBOTS_DIR", "TROCAR_CONFIG_DIR", "CARGO", "CARGO_MANIFEST_DIR"):
        os.environ.pop(var, None)


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"


@pytest.fixture(scope="session")
def domain_id() -> int:
    return DOMAIN_ID


@pytest.fixture(scope="module")
def ros_node(domain_id, request):
    """An rclpy context + node + single-threaded executor on the test domain."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    name = "trocar_test_" + request.module.__name__.rsplit(".", 1)[-1].replace("test_", "")
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=2)
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.fixture(scope="module")
def suite(ros_node, tmp_path_factory):
    for n in NODES:
        if not node_binary(n).exists():
            pytest.fail(f"{node_binary(n)} is missing: run tests/ros/run.sh (it builds the nodes)")
        if os.environ.get("TROCAR_INSTALL_PREFIX"):
            tags = [d for d in node_binary(n).resolve().parents if (d / "CACHEDIR.TAG").exists()]
            assert not tags, f"{node_binary(n)} runs from the cargo target dir {tags[0]}, not an install"
    from rcl_interfaces.msg import Log

    node, executor = ros_node
    rosout = []
    rosout_sub = node.create_subscription(
        Log, "/rosout", lambda m: rosout.append(m) if m.name in NODES else None, LATCHED
    )
    s = Suite(tmp_path_factory.mktemp("suite"))
    s.rosout = rosout
    try:
        wait_ready(node, executor)
        yield s
    finally:
        node.destroy_subscription(rosout_sub)
        rc = s.stop()
        log = s.log()
        assert rc in (0, 130), f"launcher exited with {rc}; log tail:\n{log[-4000:]}"
        # Every node logged its clean shutdown and none crashed.
        for n in NODES:
            assert f"[{n}]: shutting down" in log, f"{n} did not shut down cleanly:\n{log[-4000:]}"
        assert "panicked" not in log, log[-4000:]
