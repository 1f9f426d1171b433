"""The trocar node suite as a test fixture: launched with launch_scripts/trocar_suite.sh (small maps,
quick placement search, caches and bags in a temporary directory), stopped with SIGINT and checked to
exit cleanly. Also the rclpy helpers the suite tests share.

With TROCAR_INSTALL_PREFIX set (tests/ros/run.sh --installed PREFIX) the suite is the colcon install
at PREFIX: binaries from PREFIX/lib/trocar, the launch script and parameter files from
PREFIX/share/trocar, and no TROCAR_ROBOTS_DIR / TROCAR_CONFIG_DIR, so the binaries must find their
data in the install."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

from rosutil import REPO, spin_until, target_dir

ALL_NODES = ("capmap_server", "port_planner", "placement")


def install_prefix() -> Path | None:
    p = os.environ.get("TROCAR_INSTALL_PREFIX")
    return Path(p) if p else None


def bin_dir() -> Path:
    prefix = install_prefix()
    return prefix / "lib" / "trocar" if prefix else target_dir() / "release"


def data_root() -> Path:
    """Where config/ and launch_scripts/ are: the repository, or PREFIX/share/trocar."""
    prefix = install_prefix()
    return prefix / "share" / "trocar" if prefix else REPO


def node_binary(name: str) -> Path:
    return bin_dir() / name


# Every node runs: a missing binary fails the suite fixture (tests/ros/run.sh builds them all).
NODES = ALL_NODES


def write_params(tmp: Path) -> Path:
    """Per-run parameters on top of config/ros/trocar.yaml and small_maps.yaml."""
    p = tmp / "suite_params.yaml"
    p.write_text(
        f"""capmap_server:
  ros__parameters:
    cache_dir: {tmp / "cache_maps"}
placement:
  ros__parameters:
    cache_dir: {tmp / "cache_placement"}
    bag_dir: {tmp / "bags"}
    plan: {{ options_file: {data_root() / "config" / "ros" / "plan_quick.yaml"} }}
    feedback_wait_s: 2.0
"""
    )
    return p


class Suite:
    """launch_scripts/trocar_suite.sh in its own session (so nothing can outlive the test)."""

    def __init__(self, tmp: Path, extra_args: list[str] | None = None):
        self.tmp = tmp
        self.log_path = tmp / "suite.log"
        self._log = open(self.log_path, "w")
        root = data_root()
        argv = [str(root / "launch_scripts" / "trocar_suite.sh")]
        if install_prefix() is None:  # installed, the script finds PREFIX/lib/trocar itself
            argv += ["--bin-dir", str(bin_dir())]
        argv += [
            "--params", str(root / "config" / "ros" / "small_maps.yaml"),
            "--params", str(write_params(tmp)),
            "--only", ",".join(NODES),
        ]
        if extra_args:
            argv += ["--"] + extra_args
        self.proc = subprocess.Popen(
            argv, stdout=self._log, stderr=subprocess.STDOUT, env=dict(os.environ), start_new_session=True
        )

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 20.0) -> int:
        """SIGINT to the launcher (as Ctrl-C would); SIGKILL to the whole session after `timeout`."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode


def call(executor, client, request, attempts: int = 3, timeout: float = 8.0):
    """A service call with retries (the first call to a fresh Rust server can take ~3 s)."""
    for _ in range(attempts):
        future = client.call_async(request)
        if spin_until(executor, future.done, timeout):
            return future.result()
        client.remove_pending_request(future)
    raise TimeoutError(f"no response after {attempts} attempts of {timeout} s")


def wait_ready(node, executor, timeout: float = 60.0) -> None:
    """Until the suite's nodes, services and action are on the graph."""
    want_services = {
        "/capmap_server/query_reachability",
        "/port_planner/plan_tool_base",
        "/placement/plan_placement/_action/send_goal",
    }

    def ready():
        names = set(node.get_node_names_and_namespaces())
        services = {s for s, _ in node.get_service_names_and_types()}
        return all((n, "/") in names for n in NODES) and want_services <= services

    assert spin_until(executor, ready, timeout), (
        f"suite not ready: nodes {node.get_node_names_and_namespaces()}, "
        f"services {sorted(s for s, _ in node.get_service_names_and_types())}"
    )


def wait_until(pred, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return pred()
        time.sleep(step)
    return True
