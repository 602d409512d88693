"""
Launch the biped pipeline: planner, computed-torque controller and MuJoCo plant.

The standard ROS 2 launch file for full ROS installs (`ros2 launch biped_control
biped.launch.py`; `biped.launch.xml` includes it); `biped_launch` does the same where the
`launch` package is missing. Both take the node set and its launch arguments from
:mod:`biped_control.params.node_set`, so they start the same nodes with the same parameters
(``ros2 launch -s`` lists the arguments): params_file, every node parameter by its name
(``mode``, ``end_time``, ``base``, ``natural_frequency_hz``, ...; empty: the parameter files
decide), record, bag, robot_state_publisher.

Every node's parameters are checked before anything starts: a bad one ends the launch in one
line, exit status 1 (the status `ros2 launch` gives an error). Once running, the launch ends
by itself, as `biped_launch` does:

- when the plant reaches ``end_time`` (its 'end_time reached' line): the nodes are stopped,
  then the recorder, so that the bag has every message; exit status 0;
- when a node exits before the launch stops it, or does not end cleanly when stopped: the
  whole launch is shut down, naming the node and its exit code; exit status 1.
"""

import signal

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler)
from launch.event_handlers import OnProcessExit, OnProcessIO
from launch.events import Shutdown
from launch.events.process import ShutdownProcess
from launch_ros.actions import Node

from biped_control.cli.launch import END_MARKER
from biped_control.contracts.exit_codes import EXIT_INTERRUPTED, EXIT_OK
from biped_control.params.node_set import (
    LAUNCH_ARGUMENTS, NODES, PACKAGE, RECORDER, check_node_set, is_true, node_ros_arguments,
    recorder_arguments)

#: Exit codes of a node that was asked to stop and did: done, or stopped while still starting.
_STOPPED = {EXIT_OK, EXIT_INTERRUPTED, -signal.SIGINT, -signal.SIGTERM}


class NodeFailed(RuntimeError):
    """A node exited before the launch stopped it, or not cleanly when stopped."""


class LaunchEnd:
    """
    When the launch ends: at the plant's end_time, or at any node's exit (see the module).

    `nodes` are the pipeline's processes (stopped first), `recorder` the recorder's (or None,
    stopped last).
    """

    def __init__(self, nodes: list, recorder) -> None:
        """Watch `nodes` and `recorder` (launch actions)."""
        self.nodes, self.recorder = nodes, recorder
        self.ending = False         # end_time reached: the nodes were asked to stop
        self._exited: set[int] = set()
        self._tails = {'stdout': '', 'stderr': ''}

    def handlers(self, plant) -> list:
        """Return the event handlers: the plant's output, every process's exit."""
        return [RegisterEventHandler(OnProcessIO(
                    target_action=plant,
                    on_stdout=lambda event: self.on_output('stdout', event),
                    on_stderr=lambda event: self.on_output('stderr', event))),
                RegisterEventHandler(OnProcessExit(on_exit=self.on_exit))]

    def on_output(self, stream: str, event) -> list | None:
        """On the plant's 'end_time reached': stop the nodes (the recorder once they ended)."""
        text = self._tails[stream] + event.text.decode(errors='replace')
        self._tails[stream] = text[-len(END_MARKER):]
        if self.ending or END_MARKER not in text:
            return None
        self.ending = True
        return [LogInfo(msg='end_time reached: stopping the nodes'),
                EmitEvent(event=ShutdownProcess(
                    process_matcher=lambda action: action in self.nodes))]

    def on_exit(self, event, context) -> list | None:
        """
        On a process's exit: fail the launch if it was not asked to stop; end it at the end.

        Raising is how a launch file makes `ros2 launch` exit 1: the launch logs the error
        in one line and shuts everything down.
        """
        self._exited.add(id(event.action))
        asked = self.ending or context.is_shutdown
        if not asked or event.returncode not in _STOPPED:
            when = 'when stopped' if asked else 'before the launch ended'
            raise NodeFailed(f'{event.process_name} exited with code {event.returncode} '
                             f'{when}: shutting the launch down')
        if self.ending and not context.is_shutdown and all(
                id(node) in self._exited for node in self.nodes):
            return [LogInfo(msg='the nodes have ended: stopping the launch'),
                    EmitEvent(event=Shutdown(reason='end_time reached'))]
        return None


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
    """Check every node's parameters, then build the processes and their end, as biped_launch."""
    values = {argument.name: context.launch_configurations[argument.name]
              for argument in LAUNCH_ARGUMENTS}
    effective = check_node_set(values)      # a ParameterError ends the launch, exit 1
    recorder = None
    if is_true(values['record']):
        recorder = Node(package=PACKAGE, executable=RECORDER.executable, output='screen',
                        arguments=recorder_arguments(values, effective['mujoco_plant']['base']))
    # robot_state_publisher, where it is installed, publishes the frames instead of the plant.
    extra = (_robot_state_publisher(values['params_file'])
             if is_true(values['robot_state_publisher']) else [])
    frames = (['mujoco_plant:publish_tf:=false']
              if any(isinstance(action, Node) for action in extra) else [])
    nodes = [Node(package=PACKAGE, executable=spec.executable, output='screen',
                  ros_arguments=node_ros_arguments(spec.executable, values, frames))
             for spec in NODES]
    nodes += [action for action in extra if isinstance(action, Node)]
    end = LaunchEnd(nodes, recorder)
    plant = nodes[[spec.executable for spec in NODES].index('mujoco_plant')]
    return [*end.handlers(plant), *([recorder] if recorder else []), *nodes,
            *[action for action in extra if not isinstance(action, Node)]]


def generate_launch_description():
    """Declare the node set's launch arguments and build its nodes from their values."""
    arguments = [DeclareLaunchArgument(argument.name, default_value=argument.default,
                                       description=argument.description)
                 for argument in LAUNCH_ARGUMENTS]
    return LaunchDescription([*arguments, OpaqueFunction(function=_node_set)])
