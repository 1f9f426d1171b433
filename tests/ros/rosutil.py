"""Helpers for trocar's ROS 2 interop tests: running a Rust peer process, spinning rclpy with
deadlines, and comparing decoded rclpy messages with the JSON the peer printed."""

from __future__ import annotations

import array
import math
import json
import os
import queue
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[2]


def target_dir() -> Path:
    return Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))


def example_binary(name: str) -> Path:
    """A release example binary of the workspace (built by tests/ros/run.sh)."""
    return target_dir() / "release" / "examples" / name


class Peer:
    """A Rust peer process that prints one JSON object per line on stdout.

    It is stopped by closing its stdin (the peers exit on EOF), then SIGTERM, then SIGKILL, so
    nothing outlives the test even if the peer hangs."""

    def __init__(self, argv: list[str], env: dict[str, str], log_path: Path):
        self.events: list[dict[str, Any]] = []
        self._cond = threading.Condition()
        self._log = open(log_path, "w")
        self.proc = subprocess.Popen(
            argv,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env=env,
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            line = line.strip()
            if not line:
                continue
            try:
                ev = json.loads(line)
            except json.JSONDecodeError:
                ev = {"event": "unparsed", "line": line}
            with self._cond:
                self.events.append(ev)
                self._cond.notify_all()

    def wait_for(self, pred: Callable[[dict[str, Any]], bool], timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for ev in self.events:
                    if pred(ev):
                        return ev
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None and not self._reader.is_alive():
                    raise TimeoutError(f"peer event not seen in {timeout} s; events: {self.events!r}")
                self._cond.wait(min(left, 0.5))

    def find(self, pred: Callable[[dict[str, Any]], bool]) -> list[dict[str, Any]]:
        with self._cond:
            return [ev for ev in self.events if pred(ev)]

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.close()
            except (BrokenPipeError, OSError):
                pass
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                try:
                    self.proc.wait(5)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(5)
        self._reader.join(5)
        self._log.close()
        return self.proc.returncode


def spin_until(executor, cond: Callable[[], bool], timeout: float, step: float = 0.05) -> bool:
    """Spins `executor` until `cond()` holds or `timeout` seconds pass; returns `cond()`."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() >= deadline:
            return cond()
        executor.spin_once(timeout_sec=step)
    return True


def to_plain(value: Any) -> Any:
    """An rclpy message (or field value) as plain Python: dicts, lists, ints, floats, str, bool."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: to_plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple, array.array)):
        return [to_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return to_plain(value.tolist())
    return value


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def diff(expected: Any, actual: Any, path: str = "") -> list[str]:
    """Differences between two plain values. Floats are equal when equal as float64 or, for
    float32 fields (JSON prints the shortest float32 text), when equal after rounding to float32."""
    where = path or "<root>"
    if isinstance(expected, dict):
        if not isinstance(actual, dict):
            return [f"{where}: expected a message, got {actual!r}"]
        out = []
        if set(expected) != set(actual):
            out.append(f"{where}: fields {sorted(expected)} vs {sorted(actual)}")
        for k in expected:
            if k in actual:
                out += diff(expected[k], actual[k], f"{path}.{k}" if path else k)
        return out
    if isinstance(expected, list):
        if not isinstance(actual, list) or len(actual) != len(expected):
            return [f"{where}: expected {expected!r}, got {actual!r}"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual)):
            out += diff(e, a, f"{where}[{i}]")
        return out
    if isinstance(expected, bool) or isinstance(actual, bool):
        ok = type(expected) is type(actual) and expected == actual
    elif isinstance(expected, float) or isinstance(actual, float):
        ok = isinstance(actual, (int, float)) and (
            float(expected) == float(actual) or _f32(float(expected)) == _f32(float(actual))
        )
    else:
        ok = type(expected) is type(actual) and expected == actual
    return [] if ok else [f"{where}: expected {expected!r}, got {actual!r}"]


def make_pose(x, y, z, q=(0.0, 0.0, 0.0, 1.0)):
    from geometry_msgs.msg import Pose

    p = Pose()
    p.position.x, p.position.y, p.position.z = float(x), float(y), float(z)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = map(float, q)
    return p


def random_quat(rng):
    v = rng.normal(size=4)
    v /= np.linalg.norm(v)
    return v  # x, y, z, w


def quat_to_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r):
    w = math.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return np.array([x, y, z, w])
