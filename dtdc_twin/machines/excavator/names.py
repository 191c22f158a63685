"""Every MJCF name of `models/excavator`, as constants.

Tuples are ordered boom, stick, bucket: index i of every (3,) array in this package.
"""

from __future__ import annotations

# Bodies.
BASE = "base"
BOOM = "boom"
STICK = "stick"
BUCKET = "bucket"
PAYLOAD = "payload"
LINKS = (BOOM, STICK, BUCKET)
BARRELS = ("boom_cyl_barrel", "stick_cyl_barrel", "bucket_cyl_barrel")
RODS = ("boom_cyl_rod", "stick_cyl_rod", "bucket_cyl_rod")

# Joints: the arm hinges (joint i turns link i), the barrel pivots and the cylinder slides.
HINGES = ("boom", "stick", "bucket")
PIVOTS = ("boom_cyl_pivot", "stick_cyl_pivot", "bucket_cyl_pivot")
SLIDES = ("boom_cyl_slide", "stick_cyl_slide", "bucket_cyl_slide")

# Sites: the two pins of cylinder i (base pin on the parent of link i, rod pin on link i), the
# rod end that the loop closure pins to the rod pin, the bucket tip and the payload.
BASE_PINS = ("boom_cyl_base_pin", "stick_cyl_base_pin", "bucket_cyl_base_pin")
ROD_PINS = ("boom_cyl_rod_pin", "stick_cyl_rod_pin", "bucket_cyl_rod_pin")
ROD_ENDS = ("boom_cyl_rod_end", "stick_cyl_rod_end", "bucket_cyl_rod_end")
TIP = "tip"
PAYLOAD_SITE = "payload"

# Geoms.
LINK_GEOMS = ("turret", "boom_foot", "boom", "stick", "bucket_back", "bucket_floor", "bucket_lug")
CYLINDER_GEOMS = (
    "boom_cyl_barrel",
    "boom_cyl_rod",
    "stick_cyl_barrel",
    "stick_cyl_rod",
    "bucket_cyl_barrel",
    "bucket_cyl_rod",
)

# Loop closures (equality connect) and contact exclusions.
LOOPS = ("boom_cyl_loop", "stick_cyl_loop", "bucket_cyl_loop")
EXCLUDES = ("base_boom", "base_stick", "base_bucket", "boom_bucket")

# Actuators: intvelocity on each slide, ctrl = commanded rod speed [m/s].
ACTUATORS = ("boom_cyl", "stick_cyl", "bucket_cyl")

# Sensors. STROKE_SENSORS are the only measurement a controller gets; the others are truth.
STROKE_SENSORS = ("boom_stroke", "stick_stroke", "bucket_stroke")
ANGLE_SENSORS = ("boom_angle", "stick_angle", "bucket_angle")
RATE_SENSORS = ("boom_rate", "stick_rate", "bucket_rate")
STROKE_RATE_SENSORS = ("boom_stroke_rate", "stick_stroke_rate", "bucket_stroke_rate")
FORCE_SENSORS = ("boom_cyl_force", "stick_cyl_force", "bucket_cyl_force")
TIP_POS_SENSOR = "tip_pos"
TIP_VEL_SENSOR = "tip_vel"  # world-frame linear velocity of the tip [m/s]
BUCKET_XAXIS_SENSOR = "bucket_xaxis"

# Keyframe (excavator.xml) and scene elements (scene.xml).
HOME_KEY = "home"
FLOOR = "floor"
STAND = "stand"
