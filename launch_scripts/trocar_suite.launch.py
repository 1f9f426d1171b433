"""ros2 launch file of trocar's node suite: capmap_server, port_planner and placement as plain
processes (the nodes are standalone Rust binaries, no ROS package install needed).

    ros2 launch launch_scripts/trocar_suite.launch.py
    ros2 launch launch_scripts/trocar_suite.launch.py extra_params:=config/ros/small_maps.yaml namespace:=/or1

Arguments: bin_dir (default <prefix>/lib/trocar when installed, else <repo>/target/release), params_file (default config/ros/trocar.yaml),
extra_params (an extra params file, optional), namespace (default /), log_level (default info).
Ctrl-C stops every node (launch sends SIGINT, the nodes shut down cleanly).
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction

REPO = Path(__file__).resolve().parents[1]  # the repository, or <prefix>/share/trocar when installed
INSTALLED_BIN = REPO.parents[1] / "lib" / "trocar"  # <prefix>/lib/trocar
NODES = ("capmap_server", "port_planner", "placement")


def _processes(context, *args, **kwargs):
    get = lambda name: context.launch_configurations[name]  # noqa: E731
    bin_dir = Path(get("bin_dir"))
    ros_args = ["--ros-args", "--params-file", get("params_file")]
    if get("extra_params"):
        ros_args += ["--params-file", get("extra_params")]
    if get("namespace") not in ("", "/"):
        ros_args += ["-r", "__ns:=" + get("namespace")]
    ros_args += ["--log-level", get("log_level")]
    return [
        ExecuteProcess(
            cmd=[str(bin_dir / node)] + ros_args,
            name=node,
            output="screen",
            sigterm_timeout="10",
            sigkill_timeout="5",
        )
        for node in NODES
    ]


def _default_bin_dir() -> Path:
    installed = INSTALLED_BIN / "placement"
    return INSTALLED_BIN if installed.is_file() else REPO / "target" / "release"


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("bin_dir", default_value=str(_default_bin_dir())),
            DeclareLaunchArgument("params_file", default_value=str(REPO / "config" / "ros" / "trocar.yaml")),
            DeclareLaunchArgument("extra_params", default_value=""),
            DeclareLaunchArgument("namespace", default_value="/"),
            DeclareLaunchArgument("log_level", default_value="info"),
            OpaqueFunction(function=_processes),
        ]
    )
