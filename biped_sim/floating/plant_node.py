"""
The `mujoco_plant` node of ``base: floating``: the plant node over the floating biped.

:class:`FloatingPlantNode` is :class:`biped_sim.plant_node.MujocoPlantNode` (the same
lockstep machine, commands, services, `joint_states` and `/clock`) running a
:class:`biped_sim.floating.plant.FloatingPlant`, and adds the floating topics of
:mod:`biped_control.contracts.topics`:

- with every state, before its `joint_states` and with its stamp: `base_state`
  (nav_msgs/Odometry, the torso's pose and twist, sim ground truth), `imu`
  (sensor_msgs/Imu of the torso) and `right_foot_wrench` / `left_foot_wrench`
  (geometry_msgs/WrenchStamped, the contact wrench of the step that led to the state), written
  like `joint_states` so that a recorder gets every sample;
- on `/tf`, after each state, ``world`` -> ``torso`` (the pose of `base_state`) beside the
  joints' frames (:mod:`biped_control.ros.tf_broadcaster`);
- `view/base_state`, `view/<leg>_foot_wrench` and `view/push_acting` (the push on the torso
  in the step that led to the state) with the viewers' `view/joint_states`, of the same
  state, so that a live view draws the torso, the contact forces, the ZMP and the push;
- `push` (geometry_msgs/WrenchStamped, a force in world axes at the torso's centre of mass):
  applied from the next step for ``push_duration``; a push in another frame, with
  non-finite or out-of-range values or a torque is refused in one throttled line. The
  deterministic ``push_force`` schedule of the parameters is the plant's own.

The start pose is the first knot of `joint_reference` stood on the ground
(:func:`biped_control.floating.motions.place_on_ground`); a plan whose first knot cannot stand on
both soles is refused. Both modes: in ``mode: realtime`` the plant steps at its wall-clock
deadlines with the latest answer, and holds the posture
(:meth:`~biped_sim.floating.plant.FloatingPlant.hold_torque`) once none is recent enough; the
whole-body controller answers the newest state it has (bench/RESULTS.md section 8 gives how
many steps find a fresh answer). The side messages are written in place
(:class:`~biped_control.ros.floating.state_layouts.FloatingStateBytes`). A lone floating plant
(no controller) applies zero torque and joint damping like the fixed one: the robot falls.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from biped_control.config import LEGS, PlantConfig, RobotDescription
from biped_control.contracts.topics import PUSH_ACTING
from biped_control.floating.motions import MotionError
from biped_control.ros.floating.messages import push_force, wrench_message
from biped_control.ros.floating.state_layouts import FloatingStateBytes
from biped_control.ros.interface import (
    BASE_STATE, FOOT_WRENCHES, IMU, LOOP_PUB_QOS, PUSH, PUSH_QOS, MessageError)
from biped_sim.floating.plant import FloatingPlant
from biped_sim.plant_machine import Phase
from biped_sim.plant_node import MujocoPlantNode

#: The largest push force component [N]: the `push_force` parameter's range.
PUSH_LIMIT = next(field.metadata['high'] for field in dataclasses.fields(PlantConfig)
                  if field.name == 'push_force')


class FloatingPlantNode(MujocoPlantNode):
    """The `mujoco_plant` node over the floating biped (module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self._plant: FloatingPlant = self._machine.plant
        self._side = FloatingStateBytes(len(LEGS))
        self._base_pub = self.create_publisher(Odometry, BASE_STATE, LOOP_PUB_QOS)
        self._imu_pub = self.create_publisher(Imu, IMU, LOOP_PUB_QOS)
        self._wrench_pubs = [self.create_publisher(WrenchStamped, topic, LOOP_PUB_QOS)
                             for topic in FOOT_WRENCHES]
        self.create_subscription(WrenchStamped, PUSH, self._on_push, PUSH_QOS)
        config = self._config
        scheduled = (f'push_force {list(config.push_force)} N from t = {config.push_start:g} s '
                     f'for {config.push_duration:g} s' if np.any(config.push_force)
                     else 'no scheduled push')
        self.get_logger().info(f'floating base: {scheduled}; pushes on '
                               f'{self.resolve_topic_name(PUSH)} act for '
                               f'{config.push_duration:g} s; without a controller the robot '
                               'falls')

    def _make_plant(self, description: RobotDescription, config: PlantConfig) -> FloatingPlant:
        """Return the floating plant of `description` with the plant settings `config`."""
        return FloatingPlant(description, config)

    def _start_pose(self, first_knot: np.ndarray) -> np.ndarray:
        """Return the first knot if it can stand on both soles, else raise MessageError."""
        try:
            self._plant.start_state(first_knot)
        except MotionError as err:
            raise MessageError(f'plan: its first knot cannot be the floating start: {err}'
                               ) from err
        return first_knot

    def publish_state(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray,
                      effort: np.ndarray) -> None:
        """Publish the floating topics of the state, then its `joint_states` and `/clock`."""
        plant, side = self._plant, self._side
        q_base, v_base = plant.base_state()
        side.write(stamp_ns, q_base, v_base, plant.imu(), plant.foot_wrenches)
        self._base_pub.publish(side.base_state)
        self._imu_pub.publish(side.imu)
        for publisher, wrench in zip(self._wrench_pubs, side.wrenches):
            publisher.publish(wrench)
        super().publish_state(stamp_ns, q, qd, effort)
        self._tf.publish_base(stamp_ns, q_base)

    def _view_types(self) -> dict[str, type]:
        """Return the viewers' topics: the joints', the torso's pose, the forces on the feet."""
        return {**super()._view_types(), BASE_STATE: Odometry,
                **{topic: WrenchStamped for topic in FOOT_WRENCHES}, PUSH_ACTING: WrenchStamped}

    def _publish_view(self, stamp_ns: int) -> None:
        """Publish the viewers' copy: the torso, the feet's wrenches, the push, then the joints."""
        plant, side = self._plant, self._side
        self._view.publish(BASE_STATE, side.base_state)
        for topic, wrench in zip(FOOT_WRENCHES, side.wrenches):
            self._view.publish(topic, wrench)
        self._view.publish(PUSH_ACTING, wrench_message(
            stamp_ns, np.concatenate([plant.push_acting, np.zeros(3)])))
        super()._publish_view(stamp_ns)

    def _on_push(self, msg: WrenchStamped) -> None:
        try:
            force = push_force(msg, PUSH_LIMIT)
        except MessageError as err:
            self._throttled.error(f'refused {err}', key='push')
            return
        with self._lock:
            if self._machine.phase is Phase.ENDED:
                self._throttled.error('refused push: end_time reached, nothing steps any more',
                                      key='push')
                return
            push = self._plant.push_now(force)
        self.get_logger().info(f'push {force.tolist()} N from t = {push.start:.3f} s for '
                               f'{push.duration:g} s')
