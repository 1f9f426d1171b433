cmake_minimum_required(VERSION 3.10)
project(trocar_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# Keep this list in sync with msgs/rust (its test checks every definition file has a Rust type).
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CapabilityMapMetadata.msg"
  "msg/CapabilityMapList.msg"
  "msg/PortTargets.msg"
  "msg/ToolBaseTargets.msg"
  "msg/PortReach.msg"
  "msg/HumanoidPlacement.msg"
  "msg/PortSpec.msg"
  "srv/QueryReachability.srv"
  "srv/PlanToolBase.srv"
  "action/PlanPlacement.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
