#!/usr/bin/env bash
# Build and install trocar the ROS way: colcon on this repository (packages trocar_msgs and trocar,
# see ros/trocar/), into WS/install (WS: $TROCAR_COLCON_WS, default <venv>/colcon-ws).
#
#   tests/ros/colcon_install.sh [colcon build args...]   e.g. --packages-select trocar
#
# Uses the Python ROS env of tests/ros/setup_env.sh (colcon, ament from PyPI wheels). The cargo build
# reuses $CARGO_TARGET_DIR (default: the repository's target/), so after `cargo build --release
# --workspace --bins --examples` (tests/ros/run.sh) the trocar package costs little more than the copy.
# Prints the install prefix of the trocar package (WS/install/trocar) on stdout; logs go to stderr.
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
eval "$("$HERE/setup_env.sh")"
WS=${TROCAR_COLCON_WS:-$TROCAR_ROS_VENV/colcon-ws}
mkdir -p "$WS"
WS=$(cd "$WS" && pwd)
# A fresh build and install each time (the CMake cache names the source checkout it was made for).
rm -rf "${WS:?}/build" "${WS:?}/install" "${WS:?}/log"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$REPO/target}
t0=$SECONDS
(
  cd "$WS"
  colcon --log-base "$WS/log" build --base-paths "$REPO" \
    --build-base "$WS/build" --install-base "$WS/install" \
    --event-handlers console_cohesion- console_direct- status- "$@" \
    --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$TROCAR_ROS_PYTHON" -DCMAKE_BUILD_TYPE=Release
) >"$WS/colcon.out" 2>&1 || {
  tail -n 60 "$WS/colcon.out" >&2
  echo "[colcon_install] colcon build failed; full output in $WS/colcon.out" >&2
  exit 1
}
echo "[colcon_install] colcon build of $REPO in $((SECONDS - t0)) s (cargo target dir $CARGO_TARGET_DIR)" >&2
echo "$WS/install/trocar"
