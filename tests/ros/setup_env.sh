#!/usr/bin/env bash
# Prepare the Python / ROS 2 Jazzy side of trocar's ROS interop tests.
#
#   tests/ros/setup_env.sh            # creates or reuses the cached env, writes tests/ros/env.sh,
#   . tests/ros/env.sh                #   and prints the same exports on stdout:
#   eval "$(tests/ros/setup_env.sh)"  #   either form works
#
# What it does (every step is skipped when its cache key still matches):
#  1. a venv at ${TROCAR_ROS_VENV:-$HOME/.cache/trocar/ros-venv} with tests/ros/requirements.txt
#     (rclpy + Fast DDS + common_interfaces + colcon/ament/rosidl + rosbags/mcap + pytest).
#     Key: requirements.txt and the interpreter version.
#  2. the wheels' exported CMake targets name /opt/python/cp311-cp311/{include/python3.11,
#     lib/python3.11/site-packages/numpy} (the wheel build machine). Instead of creating those paths as
#     links on this machine, the venv's copies of those CMake files are rewritten to point at this
#     interpreter's include dir and the venv's numpy (same effect, stays inside the venv, no root).
#  3. colcon builds msgs/trocar_msgs and tests/ros/tf2_msgs into ${TROCAR_ROS_WS:-$VENV/ws}/install
#     (set TROCAR_ROS_WS per checkout when several checkouts with different messages share the venv).
#     Key: the venv key plus the contents of both packages.
#  4. checks that msgs/rust/definitions/ (copies of common_interfaces definitions used by the Rust
#     field test) still equal the installed definitions.
# Logs go to stderr; stdout carries only the exports.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)
VENV=${TROCAR_ROS_VENV:-$HOME/.cache/trocar/ros-venv}
WS=${TROCAR_ROS_WS:-$VENV/ws}
log() { echo "[setup_env] $*" >&2; }

# The ROS wheels are built for CPython 3.11 only.
pick_python() {
  local c
  for c in "${TROCAR_ROS_PYTHON:-}" python3.11 python3; do
    [ -n "$c" ] || continue
    if command -v "$c" >/dev/null 2>&1 &&
      [ "$("$c" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = "3.11" ]; then
      command -v "$c"
      return 0
    fi
  done
  log "no CPython 3.11 found (set TROCAR_ROS_PYTHON); the ROS 2 Jazzy wheels need 3.11"
  return 1
}

hash_files() { # stable hash of the given files' paths (relative to the repo) and contents
  (cd "$REPO" && for f in "$@"; do printf '%s\n' "$f"; cat "$f"; done) | sha256sum | cut -c1-16
}

mkdir -p "$(dirname "$VENV")"
exec 9>"$VENV.lock"
flock 9 # one setup at a time per venv

PY=$(pick_python)
PYVER=$("$PY" -c 'import sys; print(sys.version)')
VENV_KEY=$( (cat "$HERE/requirements.txt"; echo "$PYVER") | sha256sum | cut -c1-16)

# ---------------------------------------------------------------- 1. venv
if [ "$(cat "$VENV/.trocar-venv-key" 2>/dev/null)" != "$VENV_KEY" ]; then
  log "creating venv $VENV (key $VENV_KEY) with $PY ($PYVER)"
  t0=$SECONDS
  if [ -e "$VENV" ] && [ ! -f "$VENV/pyvenv.cfg" ] && [ -n "$(ls -A "$VENV")" ]; then
    log "$VENV exists and is not a venv: refusing to replace it (set TROCAR_ROS_VENV elsewhere)"
    exit 1
  fi
  rm -rf "$VENV"
  "$PY" -m venv "$VENV"
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -r "$HERE/requirements.txt" >&2

  # ------------------------------------------------------------ 2. CMake path fix-up
  pyinc=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
  npdir=$("$VENV/bin/python" -c 'import numpy, os; print(os.path.dirname(numpy.__file__))')
  grep -rlI --include='*.cmake' /opt/python/cp311-cp311/ "$VENV/share" | while read -r f; do
    sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#$pyinc#g" \
      -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy#$npdir#g" "$f"
  done
  echo "$VENV_KEY" >"$VENV/.trocar-venv-key"
  log "venv ready in $((SECONDS - t0)) s"
fi

# ---------------------------------------------------------------- 3. interface packages
mapfile -t PKG_FILES < <(cd "$REPO" && find msgs/trocar_msgs tests/ros/tf2_msgs -type f \
  -not -path '*/build/*' -not -path '*/install/*' -not -path '*/log/*' | LC_ALL=C sort)
WS_KEY=$VENV_KEY-$(hash_files "${PKG_FILES[@]}")
INSTALL=$WS/install
if [ "$(cat "$WS/.trocar-ws-key" 2>/dev/null)" != "$WS_KEY" ]; then
  log "building trocar_msgs and tf2_msgs with colcon (key $WS_KEY)"
  t0=$SECONDS
  rm -rf "$WS"
  mkdir -p "$WS"
  (
    cd "$WS"
    export PATH="$VENV/bin:$PATH" VIRTUAL_ENV="$VENV"
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV"
    "$VENV/bin/colcon" --log-base "$WS/log" build \
      --base-paths "$REPO/msgs/trocar_msgs" "$HERE/tf2_msgs" \
      --build-base "$WS/build" --install-base "$INSTALL" \
      --event-handlers console_cohesion- console_direct- status- \
      --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$VENV/bin/python" \
      -DCMAKE_BUILD_TYPE=Release
  ) >"$WS/colcon.out" 2>&1 || {
    tail -n 60 "$WS/colcon.out" >&2
    log "colcon build failed; full output in $WS/colcon.out"
    exit 1
  }
  echo "$WS_KEY" >"$WS/.trocar-ws-key"
  log "interface packages built in $((SECONDS - t0)) s"
fi

# ---------------------------------------------------------------- exports
SP=lib/python3.11/site-packages
EXPORTS="export TROCAR_ROS_VENV='$VENV'
export TROCAR_ROS_PYTHON='$VENV/bin/python'
export PATH='$VENV/bin':\"\$PATH\"
export AMENT_PREFIX_PATH='$INSTALL/trocar_msgs:$INSTALL/tf2_msgs:$VENV'
export CMAKE_PREFIX_PATH='$INSTALL/trocar_msgs:$INSTALL/tf2_msgs:$VENV'
export PYTHONPATH='$INSTALL/trocar_msgs/$SP:$INSTALL/tf2_msgs/$SP'\${PYTHONPATH:+:\$PYTHONPATH}
export LD_LIBRARY_PATH='$INSTALL/trocar_msgs/lib:$INSTALL/tf2_msgs/lib'\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export ROS_DISTRO=jazzy
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3"

# ---------------------------------------------------------------- 4. definition copies
# msgs/rust/definitions/<pkg>/msg/<Type>.msg must equal the installed <pkg>/msg/<Type>.msg.
mismatch=0
while read -r copy; do
  rel=${copy#"$REPO/msgs/rust/definitions/"}
  pkg=${rel%%/*}
  installed=""
  for prefix in "$INSTALL/$pkg" "$VENV"; do
    if [ -f "$prefix/share/$rel" ]; then
      installed=$prefix/share/$rel
      break
    fi
  done
  if [ -z "$installed" ]; then
    log "definition copy $rel: no installed $rel found"
    mismatch=1
  elif ! cmp -s "$copy" "$installed"; then
    log "definition copy $rel differs from $installed:"
    diff "$installed" "$copy" >&2 || true
    mismatch=1
  fi
done < <(find "$REPO/msgs/rust/definitions" -name '*.msg' -o -name '*.srv' -o -name '*.action' | LC_ALL=C sort)
if [ "$mismatch" != 0 ]; then
  log "msgs/rust/definitions/ is out of date with the installed ROS packages"
  exit 1
fi

# Quick smoke check that the built packages import (cheap, catches a broken cache).
(eval "$EXPORTS" && "$VENV/bin/python" -c 'import rclpy, trocar_msgs.msg, trocar_msgs.srv, trocar_msgs.action, tf2_msgs.msg') || {
  log "the built interface packages do not import; remove $WS and retry"
  exit 1
}

printf '%s\n' "# generated by tests/ros/setup_env.sh; source it" "$EXPORTS" >"$HERE/env.sh"
printf '%s\n' "$EXPORTS"
