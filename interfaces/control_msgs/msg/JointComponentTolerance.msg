# From ros-controls/control_msgs 5.8.0 (jazzy), control_msgs/msg/JointComponentTolerance.msg; the
# fields and constants are upstream's.
# JointTolerance for a joint with several degrees of freedom: the tolerance applies to one
# component of the difference. X_AXIS, Y_AXIS, Z_AXIS: that axis alone; TRANSLATION: the
# Euclidean distance (m, m/s, m/s^2; Z_AXIS only for a floating joint, not a planar one);
# ROTATION: the angle between the quaternions (rad, rad/s, rad/s^2).

uint16 X_AXIS=1
uint16 Y_AXIS=2
uint16 Z_AXIS=3
uint16 TRANSLATION=4
uint16 ROTATION=5

string joint_name
uint16 component
float64 position
float64 velocity
float64 acceleration
