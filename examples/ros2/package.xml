<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>detservo_bringup</name>
  <version>0.1.0</version>
  <description>
    Launches detservo's visual servo as a ROS 2 node (detservo ros2). detservo itself is a
    Python package installed with pip (pip install 'detservo[ros2]'), not built by colcon;
    this package only holds the launch file and a topic configuration for a robot.
  </description>
  <maintainer email="maintainer@example.com">detservo maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>

  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <!-- the message packages of the node's topics -->
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>vision_msgs</exec_depend>
  <!-- with transport dds the graph must run on Cyclone DDS to see the node -->
  <exec_depend>rmw_cyclonedds_cpp</exec_depend>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
