# From ros2/geometry2 jazzy (0.36.4), tf2_msgs/msg/TFMessage.msg; the fields are upstream's.
# The transforms of one update of the tf tree (what /tf and /tf_static carry).
geometry_msgs/TransformStamped[] transforms
