# From ros-controls/control_msgs 5.8.0 (jazzy), control_msgs/msg/JointTolerance.msg; the fields
# are upstream's.
# How far position, velocity and acceleration may stray from the setpoint. Two special values:
# 0 leaves the tolerance at the server's default, -1 removes it (the joint moves unrestricted).

string name
float64 position  # in radians or meters (for a revolute or prismatic joint, respectively)
float64 velocity  # in rad/sec or m/sec
float64 acceleration  # in rad/sec^2 or m/sec^2
