"""Every MJCF name of `models/two_link_arm`, in one place.

Resolve them to ids once (`model.joint(BOOM_JOINT).id`); never index by bare number.
Per-joint tuples are ordered joint 1 (boom) then joint 2 (stick), the order of `qpos`, `ctrl`.
"""

from __future__ import annotations

# Bodies.
BASE_BODY = "base"
BOOM_BODY = "boom"
STICK_BODY = "stick"
BUCKET_BODY = "bucket"
PAYLOAD_BODY = "payload"
BODIES = (BASE_BODY, BOOM_BODY, STICK_BODY, BUCKET_BODY, PAYLOAD_BODY)

# Joints (hinges about -y: positive lifts the distal end toward +z).
BOOM_JOINT = "boom_joint"
STICK_JOINT = "stick_joint"
JOINTS = (BOOM_JOINT, STICK_JOINT)

# Geoms (all visual only: the arm has no contacts).
FLOOR_GEOM = "floor"
BASE_GEOM = "base"
BOOM_GEOMS = ("boom_foot", "boom_head")
STICK_GEOM = "stick"
BUCKET_GEOM = "bucket"
PAYLOAD_GEOM = "payload"
GEOMS = (FLOOR_GEOM, BASE_GEOM, *BOOM_GEOMS, STICK_GEOM, BUCKET_GEOM, PAYLOAD_GEOM)

# Sites.
PAYLOAD_SITE = "stick_tip"
SITES = (PAYLOAD_SITE,)

# Actuators (torque motors, ctrl in N·m).
BOOM_MOTOR = "boom_motor"
STICK_MOTOR = "stick_motor"
ACTUATORS = (BOOM_MOTOR, STICK_MOTOR)

# Sensors. Only the joint positions are available to a controller; the rest are truth.
BOOM_POS_SENSOR = "boom_pos"
STICK_POS_SENSOR = "stick_pos"
BOOM_VEL_SENSOR = "boom_vel"
STICK_VEL_SENSOR = "stick_vel"
BOOM_TORQUE_SENSOR = "boom_torque"
STICK_TORQUE_SENSOR = "stick_torque"
PAYLOAD_POS_SENSOR = "payload_pos"
JOINT_POS_SENSORS = (BOOM_POS_SENSOR, STICK_POS_SENSOR)
JOINT_VEL_SENSORS = (BOOM_VEL_SENSOR, STICK_VEL_SENSOR)
TORQUE_SENSORS = (BOOM_TORQUE_SENSOR, STICK_TORQUE_SENSOR)
SENSORS = (*JOINT_POS_SENSORS, *JOINT_VEL_SENSORS, *TORQUE_SENSORS, PAYLOAD_POS_SENSOR)

# Keyframes.
HOME_KEY = "home"
