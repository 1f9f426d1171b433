#!/usr/bin/env bash
# Runs trocar's ROS 2 interop tests: prepares (or reuses) the cached Python ROS 2 Jazzy env,
# builds the Rust peers and the node suite in release mode, runs pytest on tests/ros/.
# Extra arguments go to pytest (e.g. tests/ros/run.sh -k action -v).
# tests/ros/run.sh --installed PREFIX [pytest args]: test the colcon install at PREFIX (the trocar
# package's prefix, e.g. the path tests/ros/colcon_install.sh prints) instead of target/release;
# nothing is built then.
# Exit code: pytest's, except that "no tests collected" (5) is a failure (1).
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/../.." && pwd)

installed=""
if [ "${1:-}" = "--installed" ]; then
  [ -n "${2:-}" ] || { echo "[ros tests] --installed needs the install prefix" >&2; exit 2; }
  installed=$(cd "$2" && pwd)
  shift 2
  [ -x "$installed/lib/trocar/placement" ] || {
    echo "[ros tests] $installed/lib/trocar/placement not found: not a trocar install prefix" >&2
    exit 2
  }
fi

t0=$SECONDS
EXPORTS=$("$HERE/setup_env.sh")
eval "$EXPORTS"
echo "[ros tests] environment ready in $((SECONDS - t0)) s (venv $TROCAR_ROS_VENV)" >&2

if [ -n "$installed" ]; then
  export TROCAR_INSTALL_PREFIX=$installed
  echo "[ros tests] testing the install at $installed" >&2
else
t0=$SECONDS
# Every node of the suite and the msgs peers (the tests fail on a missing binary). Built for the
# whole workspace, so the features match `cargo test --workspace` and nothing is compiled twice.
(cd "$REPO" && cargo build --release --workspace --bins --examples)
echo "[ros tests] Rust peers built in $((SECONDS - t0)) s" >&2
fi

cd "$HERE"
set +e
timeout -k 10 1200 "$TROCAR_ROS_PYTHON" -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "[ros tests] pytest collected no tests: treating as failure" >&2
  exit 1
fi
exit "$rc"
