<?xml version="1.0"?>
<!-- Makes this folder a ROS package named "fallguard" so that roslaunch can find the
     node: put the folder on ROS_PACKAGE_PATH (see docs/ros.md). The node itself is the
     Python package in ../src, run in the repository's virtual environment. -->
<package format="2">
  <name>fallguard</name>
  <version>0.1.0</version>
  <description>Fall-hazard detection for home service robots: RGB-D in, hazards, RViz markers and alarms out.</description>
  <maintainer email="fallguard@example.org">fallguard developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>message_filters</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
</package>
