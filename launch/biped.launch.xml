<!--
  Launch the biped pipeline, as launch/biped.launch.py does: the same node set, the same
  launch arguments (ros2 launch -s lists them: params_file, every node parameter by its name,
  record, bag, robot_state_publisher), the same end. The node set is written once, in the
  Python launch file (biped_control.params.node_set), which this file includes: the arguments
  given on the command line reach it as they are.

    ros2 launch biped_control biped.launch.xml mode:=realtime end_time:=2.0

  The package is found in the ament index: AMENT_PREFIX_PATH must hold its install space
  (sourcing the workspace's install/setup.sh does it).
-->
<launch>
  <include file="$(find-pkg-share biped_control)/launch/biped.launch.py"/>
</launch>
