#!/usr/bin/env bash
# Start trocar's ROS 2 node suite (capmap_server, port_planner, placement) with config/ros/trocar.yaml;
# stop it with Ctrl-C (or SIGTERM/SIGHUP to this script): the signal is passed to every node, which
# shut down cleanly; a node that does not exit within 10 s is killed. If one node exits by itself, the
# others are stopped too and its exit code is returned.
#
#   launch_scripts/trocar_suite.sh [options] [-- ROS_ARGS...]
#     --params FILE      an extra params file, after config/ros/trocar.yaml (repeatable), e.g.
#                        config/ros/small_maps.yaml for small, fast maps
#     --ns NAMESPACE     run the nodes in this namespace (-r __ns:=NAMESPACE)
#     --bin-dir DIR      where the node binaries are (default $TROCAR_BIN_DIR; else, installed as
#                        <prefix>/share/trocar/launch_scripts/, <prefix>/lib/trocar; else target/release,
#                        else target/debug); build them with: cargo build --release -p trocar-capmap-server
#                        -p trocar-port-planner -p trocar-placement-node
#     --only NODES       comma-separated subset of capmap_server,port_planner,placement
#     ROS_ARGS           extra ROS arguments for every node (e.g. -p name:=value, --log-level debug)
#
# The domain is ROS_DOMAIN_ID (default 0). Example:
#   ROS_DOMAIN_ID=7 launch_scripts/trocar_suite.sh --params config/ros/small_maps.yaml
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
REPO=$(cd "$HERE/.." && pwd)

params=("$REPO/config/ros/trocar.yaml")
ns=""
bin_dir=${TROCAR_BIN_DIR:-}
only="capmap_server,port_planner,placement"
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --params) params+=("$2"); shift 2 ;;
    --ns) ns=$2; shift 2 ;;
    --bin-dir) bin_dir=$2; shift 2 ;;
    --only) only=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n '2,20p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "trocar_suite.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [ -z "$bin_dir" ]; then
  if [ -x "$REPO/../../lib/trocar/placement" ]; then bin_dir=$(cd "$REPO/../../lib/trocar" && pwd)
  elif [ -x "$REPO/target/release/placement" ]; then bin_dir=$REPO/target/release; else bin_dir=$REPO/target/debug; fi
fi
for f in "${params[@]}"; do
  [ -f "$f" ] || { echo "trocar_suite.sh: params file '$f' not found" >&2; exit 2; }
done

ros_args=()
for f in "${params[@]}"; do ros_args+=(--params-file "$f"); done
[ -n "$ns" ] && ros_args+=(-r "__ns:=$ns")
ros_args+=("${extra[@]}")

pids=()
names=()
stopping=0
stop_all() { # $1: signal to pass on
  [ "$stopping" = 1 ] && return
  stopping=1
  local sig=${1:-TERM} p
  for p in "${pids[@]}"; do kill -s "$sig" "$p" 2>/dev/null || true; done
  local deadline=$((SECONDS + 10))
  for p in "${pids[@]}"; do
    while kill -0 "$p" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.1; done
    if kill -0 "$p" 2>/dev/null; then
      echo "trocar_suite.sh: pid $p did not stop in 10 s: killing it" >&2
      kill -s KILL "$p" 2>/dev/null || true
    fi
  done
}
trap 'stop_all INT; exit 130' INT
trap 'stop_all TERM; exit 143' TERM
trap 'stop_all HUP; exit 129' HUP

IFS=, read -r -a wanted <<<"$only"
for n in "${wanted[@]}"; do
  case "$n" in capmap_server|port_planner|placement) ;; *) echo "trocar_suite.sh: unknown node '$n'" >&2; exit 2 ;; esac
  exe=$bin_dir/$n
  [ -x "$exe" ] || { echo "trocar_suite.sh: $exe not found (see --help for the build command)" >&2; stop_all TERM; exit 2; }
  "$exe" --ros-args "${ros_args[@]}" &
  pids+=($!)
  names+=("$n")
  echo "trocar_suite.sh: started $n (pid $!, domain ${ROS_DOMAIN_ID:-0})" >&2
done

# Wait for the first node to exit (or a signal), then stop the rest.
set +e
wait -n "${pids[@]}"
rc=$?
set -e
echo "trocar_suite.sh: a node exited with code $rc; stopping the suite" >&2
stop_all TERM
exit "$rc"
