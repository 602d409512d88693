<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- From ros-controls/control_msgs 5.8.0 (jazzy): only FollowJointTrajectory and its messages. -->
<package format="3">
  <name>control_msgs</name>
  <version>5.8.0</version>
  <description>
    The FollowJointTrajectory action of control_msgs (ros-controls/control_msgs 5.8.0, Jazzy)
    and the messages it contains, generated where no ROS distribution provides control_msgs.
    With a ROS install, use the distribution's control_msgs instead.
  </description>
  <maintainer email="maintainers@example.com">biped_control maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros-controls/control_msgs</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>trajectory_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
