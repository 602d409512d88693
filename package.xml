<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>biped_control</name>
  <version>0.1.0</version>
  <description>
    A ROS 2 pipeline reproducing Bharadwaj and Prateek (2019), "Kinematics and Dynamics of
    Lower Body of Autonomous Humanoid Biped Robot": a 10-DOF lower body (two legs of five
    revolute joints) with Denavit-Hartenberg kinematics, workspace, inverse kinematics and
    Lagrange-Euler dynamics; a quintic joint-trajectory planner, a Pinocchio computed-torque
    (partitioned PD) controller and a MuJoCo plant, connected by ROS 2 topics.
  </description>
  <maintainer email="maintainers@example.com">biped_control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <!--
    Interface packages without a wheel: a ROS distribution provides them; without one, make venv
    (tools/build_interfaces.sh) generates them from their definitions in interfaces/.
  -->
  <depend>tf2_msgs</depend>
  <depend>control_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!--
    Pip-only runtime dependencies (no rosdep keys used): pinocchio (PyPI name "pin"), mujoco,
    rosbags, mcap, matplotlib, scipy, proxsuite (the floating base's QP), ray and pyarrow
    (parameter studies), imageio with imageio-ffmpeg and meshcat (videos and the browser
    player). They are installed from requirements.txt with pip,
    at the exact versions pinned there: pip install -r requirements.txt
  -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
