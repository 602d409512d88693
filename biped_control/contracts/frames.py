"""
The frame names of the floating base's messages and of the recorded ``/tf``.

A contract shared by the plant (which stamps its messages with them), the controller, the
recorder and the bag readers; plain strings, so that a bag tool can name a frame without
loading a message package.
"""

#: The fixed world frame: the floating base's pose, the foot wrenches and pushes are in it.
WORLD_FRAME = 'world'
#: The torso's frame: the floating base's child frame and the IMU's frame.
TORSO_FRAME = 'torso'
#: Frame ids a push may be given in (empty: world, as a quick ``topic pub`` leaves it).
PUSH_FRAMES = (WORLD_FRAME, '')
