"""arm_suite: the paper's arm26 reaching study as a dm_control composer domain.

  import arm_suite
  env = arm_suite.load('hybrid_pos_vel_acc_id5', seed=0)

The arm is also a composer entity for other scenes and tasks (`arm_suite.arm.Arm`; README,
"The arm in another composer task"). Importing this package parses no flags; on a machine
without a display and without a MUJOCO_GL of the user's, it selects offscreen GL (EGL, else
OSMesa) before dm_control is first imported, so no GLFW error is printed.
"""

import re

from arm_suite import render as _render

_render.ensure_headless_gl()  # before any dm_control import below: dm_control fixes GL at import

import numpy as np  # noqa: E402

from arm_suite.arm import Arm, ArmObservables, MUSCLES, JOINTS
from arm_suite.environment import Environment
from arm_suite.reach import (
    ACCELERATION_TOLERANCE,
    EVALUATION_TARGET,
    INDEX_OF_DIFFICULTY,
    MODELS,
    OBSERVABLES,
    OBSERVATION_MODES,
    POLICY_OBSERVATIONS,
    POLICY_SIZE,
    REWARD_TERMS,
    SIGNAL_SIZES,
    SIGNAL_SLICES,
    SIGNALS_SIZE,
    START_HAND,
    VELOCITY_TOLERANCE,
    ReachTask,
    default_arena,
    tolerance_for_index,
    unflatten_signals,
)
from arm_suite.rewards import REQUIREMENTS

DEFAULT_TIME_LIMIT = 3.0  # s (300 control steps)

ALL = tuple(
    f"{model}_{requirement}_id{k}"
    for model in MODELS
    for requirement in REQUIREMENTS
    for k in INDEX_OF_DIFFICULTY
)

_NAME = re.compile(
    r"^(?P<model>{})_(?P<requirement>{})_id(?P<id>\d+)$".format(
        "|".join(MODELS), "|".join(sorted(REQUIREMENTS, key=len, reverse=True))
    )
)
_TASK_OVERRIDES = (
    "position_tolerance",
    "velocity_tolerance",
    "acceleration_tolerance",
    "evaluation",
    "target_box",
    "target_radius",
    "min_target_distance",
    "target_distribution",
    "target_joint_margin_deg",
    "noise_signal_dependent_std",
    "noise_constant_std",
    "reward_weights",
    "observation_mode",
)
_ENV_OVERRIDES = ("time_limit", "batch_substeps")


def parse_name(environment_name):
    """'<model>_<requirement>_id<k>' -> dict(model, requirement, index_of_difficulty)."""
    match = _NAME.match(str(environment_name))
    if not match or int(match["id"]) not in INDEX_OF_DIFFICULTY:
        raise ValueError(
            f"unknown environment {environment_name!r}: names are "
            f"<model>_<requirement>_id<k> with model in {MODELS}, requirement in "
            f"{REQUIREMENTS}, k in {INDEX_OF_DIFFICULTY}, e.g. {ALL[0]!r}"
        )
    return dict(
        model=match["model"], requirement=match["requirement"], index_of_difficulty=int(match["id"])
    )


def load(environment_name, seed=None, **overrides):
    """Returns the composer.Environment for one of the 48 study cells.

    Args:
      environment_name: one of `ALL`, e.g. 'baseline_pos_id2'.
      seed: int or None, seeds targets and execution noise.
      **overrides: task settings (`ReachTask` arguments: position_tolerance (m, replaces the ID's),
        evaluation (bool), velocity/acceleration tolerance, target region, noise stds,
        reward_weights) or `time_limit` (s), or `batch_substeps` (default True: run each
        control step's five 2 ms physics steps in one MuJoCo call whenever no hook or observable
        can see the intermediate ones; `arm_suite.environment`. False: composer's own loop, the
        same trajectory ~1.4x slower).
    """
    cell = parse_name(environment_name)
    unknown = set(overrides) - set(_TASK_OVERRIDES) - set(_ENV_OVERRIDES)
    if unknown:
        raise ValueError(
            f"unknown override(s) {sorted(unknown)}; valid: "
            f"{sorted(_TASK_OVERRIDES + _ENV_OVERRIDES)}"
        )
    time_limit = overrides.pop("time_limit", DEFAULT_TIME_LIMIT)
    batch_substeps = overrides.pop("batch_substeps", True)
    if not np.isfinite(time_limit) or time_limit <= 0:
        raise ValueError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
    if "position_tolerance" in overrides:
        cell.pop("index_of_difficulty")
    task = ReachTask(
        requirement=cell["requirement"],
        model=cell["model"],
        index_of_difficulty=cell.get("index_of_difficulty"),
        **overrides,
    )
    # Stop within the last control step: float time accumulates, and an exact comparison at
    # 3.0 s could add a 301st step.
    return Environment(
        task,
        time_limit=time_limit - 0.5 * task.physics_timestep,
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=False,
        batch_substeps=batch_substeps,
    )


def policy_observation(observation):
    """The policy's input (`POLICY_OBSERVATIONS`, in order) -> (POLICY_SIZE,) float32.

    Accepts either observation mode: a dict of named signals or the flat 'signals' vector.
    """
    if "signals" in observation:
        return np.asarray(observation["signals"][..., :POLICY_SIZE], np.float32)
    return np.concatenate(
        [np.asarray(observation[k], np.float32).ravel() for k in POLICY_OBSERVATIONS]
    )


def signal(observation, name):
    """One named signal (see `SIGNAL_SIZES`) from either observation mode."""
    if "signals" in observation:
        return np.asarray(observation["signals"])[..., SIGNAL_SLICES[name]]
    return np.asarray(observation[name])


def muscle_lengths(observation):
    """The (6,) muscle lengths (m) that drive DEP."""
    return signal(observation, "muscle_length")
