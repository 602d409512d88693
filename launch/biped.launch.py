"""
Launch the biped pipeline: planner, computed-torque controller and MuJoCo plant.

The standard ROS 2 launch file for full ROS installs (`ros2 launch biped_control
biped.launch.py`); `biped_launch` does the same where the `launch` package is missing. Both
take the node set and its launch arguments from :mod:`biped_control.params.node_set`, so they
start the same nodes with the same parameters (``ros2 launch -s`` lists the arguments):
params_file, mode, end_time (empty: the parameter files decide), record, bag,
robot_state_publisher.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch_ros.actions import Node

from biped_control.params.node_set import (
    LAUNCH_ARGUMENTS, NODES, PACKAGE, RECORDER, check_node_set, is_true, node_ros_arguments,
    recorder_arguments)


def _robot_state_publisher(params_file: str) -> list:
    """Return robot_state_publisher with the package's URDF, or a line saying it is missing."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    from biped_control.config import load_config
    from biped_control.urdf import build_urdf
    try:
        get_package_prefix('robot_state_publisher')
    except (PackageNotFoundError, OSError):   # OSError: no AMENT_PREFIX_PATH at all
        return [LogInfo(msg='robot_state_publisher:=true, but robot_state_publisher is not '
                            'installed: not started (biped_urdf writes the URDF)')]
    urdf = build_urdf(load_config(params_file or None).robot)
    return [Node(package='robot_state_publisher', executable='robot_state_publisher',
                 parameters=[{'robot_description': urdf}], output='screen')]


def _node_set(context) -> list:
    """Build the processes from the launch arguments' values, as biped_launch does."""
    values = {argument.name: context.launch_configurations[argument.name]
              for argument in LAUNCH_ARGUMENTS}
    actions = []
    # robot_state_publisher, where it is installed, publishes the frames instead of the plant.
    publisher = (_robot_state_publisher(values['params_file'])
                 if is_true(values['robot_state_publisher']) else [])
    frames = (['mujoco_plant:publish_tf:=false']
              if any(isinstance(action, Node) for action in publisher) else [])
    if is_true(values['record']):
        base = check_node_set(values)['mujoco_plant']['base']
        actions.append(Node(package=PACKAGE, executable=RECORDER.executable,
                            arguments=recorder_arguments(values, base), output='screen'))
    for spec in NODES:
        actions.append(Node(package=PACKAGE, executable=spec.executable, output='screen',
                            ros_arguments=node_ros_arguments(spec.executable, values, frames)))
    return actions + publisher


def generate_launch_description():
    """Declare the node set's launch arguments and build its nodes from their values."""
    arguments = [DeclareLaunchArgument(argument.name, default_value=argument.default,
                                       description=argument.description)
                 for argument in LAUNCH_ARGUMENTS]
    return LaunchDescription([*arguments, OpaqueFunction(function=_node_set)])
