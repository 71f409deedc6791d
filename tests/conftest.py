"""Headless rendering for every test process (must precede the first dm_control import)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
