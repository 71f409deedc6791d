"""Set-up of a test run.

Headless rendering for every test process: arm_suite's import chooses the GL backend (EGL,
else OSMesa, unless MUJOCO_GL is set), and it must come before any test module imports
dm_control, which fixes the backend at its own import.

One persistent JAX compilation cache for the whole pytest run, shared with every subprocess
through the environment: most slow tests build a learner of the same shapes in a fresh process, and
its compile is ~60 % of a `tiny` run's CPU time. A cache hit loads the executable the miss
compiled, so the numbers are the same. The cache lives in a temporary folder removed at the
end, unless the caller set JAX_COMPILATION_CACHE_DIR (then it is theirs and kept).
"""

import os
import shutil
import tempfile

_OWN_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _OWN_CACHE = tempfile.mkdtemp(prefix="arm-tests-jax-cache-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWN_CACHE
# Cache every executable: the learner's pieces compile in well under JAX's 1 s default.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

import arm_suite  # noqa: E402,F401  (after the environment: it imports dm_control, JAX)


def pytest_sessionfinish(session, exitstatus):  # pytest's hook: the end of the run
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)
