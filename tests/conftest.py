"""Test session set-up: headless MuJoCo (dm_control warns at import without a display)."""

import os

os.environ.setdefault("MUJOCO_GL", "disable")
