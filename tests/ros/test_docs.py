"""docs/ros.md's rclpy examples, run in order against the launched suite: every fenced block marked
`python run` must exit 0 (a guide that rots fails here)."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from rosutil import REPO

GUIDE = REPO / "docs" / "ros.md"


def examples() -> list[str]:
    text = GUIDE.read_text()
    return re.findall(r"^```python run\n(.*?)^```$", text, flags=re.M | re.S)


def test_the_guide_has_examples():
    assert len(examples()) >= 5, "docs/ros.md lost its runnable examples"


@pytest.mark.parametrize("index", range(len(examples())))
def test_guide_example_runs_against_the_suite(suite, index):
    code = examples()[index]
    env = dict(os.environ, TROCAR_BAG_DIR=str(suite.tmp / "bags"))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"example {index} of {GUIDE.name} failed:\n{code}\n--- stdout\n{out.stdout}\n--- stderr\n{out.stderr[-3000:]}"
    assert out.stdout.strip(), f"example {index} printed nothing"
