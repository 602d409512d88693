"""
Launch the biped pipeline: planner, computed-torque controller and MuJoCo plant.

The standard ROS 2 launch file for full ROS installs (`ros2 launch biped_control
biped.launch.py`); `biped_launch` does the same where the `launch` package is missing.

Launch arguments:
  params_file  ROS parameter file (default: the package's config/biped.yaml)
  mode         plant mode: lockstep | realtime
  end_time     sim time [s] at which the plant stops stepping (0: run until stopped)
  record       'true' to record every pipeline topic with bag_recorder
  bag          output directory of the recording
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    """Declare the arguments and the three nodes (plus the optional recorder)."""
    params_file = LaunchConfiguration('params_file')
    overrides = {'mode': LaunchConfiguration('mode'),
                 'end_time': LaunchConfiguration('end_time')}
    arguments = [
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution(
                [FindPackageShare('biped_control'), 'config', 'biped.yaml']),
            description='ROS parameter file with the robot model and node settings'),
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='plant mode: lockstep or realtime'),
        DeclareLaunchArgument('end_time', default_value='0.0',
                              description='sim time [s] at which the plant stops (0: never)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='record every pipeline topic into a bag'),
        DeclareLaunchArgument('bag', default_value='biped_bag',
                              description='output directory of the recording'),
    ]
    nodes = [
        Node(package='biped_control', executable='bag_recorder', name='bag_recorder',
             arguments=['-o', LaunchConfiguration('bag')], output='screen',
             condition=IfCondition(LaunchConfiguration('record'))),
        Node(package='biped_control', executable='trajectory_planner',
             name='trajectory_planner', parameters=[params_file], output='screen'),
        Node(package='biped_control', executable='computed_torque_controller',
             name='computed_torque_controller', parameters=[params_file], output='screen'),
        Node(package='biped_control', executable='mujoco_plant', name='mujoco_plant',
             parameters=[params_file, overrides], output='screen'),
    ]
    return LaunchDescription(arguments + nodes)
