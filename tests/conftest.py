"""Headless rendering for every test process: arm_suite's import chooses the GL backend (EGL,
else OSMesa, unless MUJOCO_GL is set), and it must come before any test module imports
dm_control, which fixes the backend at its own import."""

import arm_suite  # noqa: F401
