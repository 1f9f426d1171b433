<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>trocar</name>
  <version>0.1.0</version>
  <description>trocar's ROS 2 nodes (capmap_server, port_planner, placement; pure Rust, built with cargo)
    with the robot models and configuration they read, installed under lib/trocar and share/trocar.</description>
  <maintainer email="trocar-maintainers@example.com">trocar maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>

  <!-- The nodes speak DDS themselves (ros2-client + rustdds); trocar_msgs is for ROS peers. -->
  <exec_depend>trocar_msgs</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
