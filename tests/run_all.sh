#!/usr/bin/env bash
# The full test run: Rust unit, integration and doc tests (release profile: the numerics are heavy),
# then the ROS 2 interop tests against a real ROS 2 Jazzy (they install their own Python environment).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --release --all-targets
cargo test --workspace --release --doc
if [ -x tests/ros/run.sh ] && [ "${TROCAR_SKIP_ROS:-0}" != 1 ]; then
  tests/ros/run.sh
  # The colcon install (ros/trocar; cargo reuses target/, so it costs seconds): every ROS test again,
  # against the nodes installed under PREFIX/lib/trocar, finding their robots and config in
  # PREFIX/share/trocar.
  prefix=$(tests/ros/colcon_install.sh --packages-select trocar)
  tests/ros/run.sh --installed "$prefix"
fi
