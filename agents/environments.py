"""Environment adapters: the only module of `agents` that knows arm_suite or dm_control's suite.

`get(name)` maps an environment name to an `Environment`: arm_suite cells (`arm_suite.ALL`,
e.g. 'baseline_pos_id2') and dm_control suite tasks named 'dm_control/<domain>-<task>' (e.g.
'dm_control/cartpole-balance'). The rest of `agents` sees only dm_env environments and the
`Interface` built from their specs: a flat float32 policy observation, a bounded continuous
action box that the agent addresses as [-1, 1]^A, and an optional DEP sensor.
"""

import dataclasses
from typing import Callable, Optional, Tuple

import numpy as np

DM_CONTROL_PREFIX = "dm_control/"


class Field:
    """A slice of one observation entry (`key` None: the observation is a single array)."""

    def __init__(self, key: Optional[str], index: slice = slice(None)):
        self.key, self.index = key, index

    def read(self, observation):
        value = observation if self.key is None else observation[self.key]
        return np.asarray(value).reshape(-1)[self.index]


class ActionMap:
    """Agent actions in [-1, 1]^A -> env actions, linear onto [minimum, maximum], clipped.

    Bounds are float32 so that float32 actions stay float32: for arm_suite's [0, 1] box the
    result is then bit-identical to Tonic's (a + 1) / 2 clipped to [0, 1].
    """

    def __init__(self, minimum, maximum):
        self.minimum = np.asarray(minimum, np.float32)
        self.maximum = np.asarray(maximum, np.float32)
        self._scale = self.maximum - self.minimum

    def __call__(self, action):
        return np.clip(
            (np.asarray(action) + 1.0) * 0.5 * self._scale + self.minimum,
            self.minimum,
            self.maximum,
        )


class Interface:
    """What the agent needs of one environment, read from its dm_env specs.

    Attributes: obs_dim, action_dim, action_map (ActionMap), dep_dim (0 without a DEP sensor).
    """

    def __init__(self, env, policy_fields=None, dep_field=None):
        action_spec = env.action_spec()
        shape = tuple(getattr(action_spec, "shape", ()))
        minimum = np.broadcast_to(getattr(action_spec, "minimum", -np.inf), shape)
        maximum = np.broadcast_to(getattr(action_spec, "maximum", np.inf), shape)
        if (
            len(shape) != 1
            or not np.issubdtype(np.dtype(action_spec.dtype), np.floating)
            or not (np.isfinite(minimum).all() and np.isfinite(maximum).all())
            or not (maximum > minimum).all()
        ):
            raise ValueError(
                "the agent needs a bounded continuous 1-D action spec (finite minimum < maximum"
                f"), got {action_spec!r}"
            )
        self.action_dim = shape[0]
        self.action_map = ActionMap(minimum, maximum)
        obs_spec = env.observation_spec()
        if policy_fields is None:
            # Sorted keys, as tree.flatten orders dicts: independent of the dict's insertion.
            keys = sorted(obs_spec) if isinstance(obs_spec, dict) else [None]
            policy_fields = tuple(Field(k) for k in keys)
        self.policy_fields = tuple(policy_fields)
        self.dep_field = dep_field
        zeros = (
            {k: np.zeros(s.shape, s.dtype) for k, s in obs_spec.items()}
            if isinstance(obs_spec, dict)
            else np.zeros(obs_spec.shape, obs_spec.dtype)
        )
        self.obs_dim = self.observation(zeros).shape[0]
        self.dep_dim = 0 if dep_field is None else dep_field.read(zeros).shape[0]

    def observation(self, observation):
        """The policy's float32 input vector from one time step's observation."""
        parts = [f.read(observation) for f in self.policy_fields]
        return (parts[0] if len(parts) == 1 else np.concatenate(parts)).astype(np.float32)

    def dep_sensor(self, observation):
        """DEP's input (the muscle lengths for the arm), float64."""
        return np.asarray(self.dep_field.read(observation), np.float64)


@dataclasses.dataclass(frozen=True)
class Environment:
    """A named environment family member.

    make(seed, time_limit, **overrides) -> a dm_env environment (time_limit None: its own).
    default_time_limit() -> its own episode length, s.
    interface(env) -> its Interface.
    has_dep_sensor: whether DEP can drive it (use_dep).
    has_fixed_target: whether it has the paper's fixed-target evaluation (and so a success
      notion: episodes end in success by termination); `target_success`/`converged` and the
      success columns are left empty for the others.
    overrides(purpose, config): `make` overrides for 'train', 'eval' or 'fixed_target'.
    goal_space: None, or callable(env) -> its `agents.hindsight.GoalSpace` (goal-conditioned
      environments, for hindsight relabelling).
    """

    name: str
    make: Callable
    interface: Callable
    has_dep_sensor: bool
    has_fixed_target: bool
    overrides: Callable = lambda purpose, config: {}
    goal_space: Optional[Callable] = None
    default_time_limit: Optional[Callable] = None


def _arm_environment(name):
    import arm_suite  # deferred: dm_control suite runs must not pay for the arm's import

    arm_suite.parse_name(name)

    def make(seed, time_limit, **overrides):
        if time_limit is not None:
            overrides["time_limit"] = time_limit
        return arm_suite.load(name, seed=seed, observation_mode="flat", **overrides)

    def interface(env):
        return Interface(
            env,
            policy_fields=(Field("signals", slice(0, arm_suite.POLICY_SIZE)),),
            dep_field=Field("signals", arm_suite.SIGNAL_SLICES["muscle_length"]),
        )

    def overrides(purpose, config):
        if purpose == "fixed_target":
            return dict(evaluation=True)
        return dict(
            target_distribution=config.target_distribution,
            target_joint_margin_deg=config.target_joint_margin_deg,
        )

    def goal_space(env):
        from agents.hindsight import GoalSpace
        from arm_suite import rewards

        task, slices = env.task, arm_suite.SIGNAL_SLICES
        # The policy observation is signals[:POLICY_SIZE]: these slices index it unchanged.
        hand, velocity, acceleration = (
            slices[k] for k in ("hand_position", "hand_velocity", "hand_acceleration")
        )

        def success(next_observation, goal):
            return rewards.success_batch(
                next_observation[:, hand],
                goal,
                task.position_tolerance,
                task.requirement,
                next_observation[:, velocity],
                next_observation[:, acceleration],
                task.velocity_tolerance,
                task.acceleration_tolerance,
            )

        return GoalSpace(
            goal=slices["goal_position"],
            achieved=hand,
            success=success,
            success_reward=task.reward_weights[0],
        )

    return Environment(
        name,
        make,
        interface,
        True,
        True,
        overrides,
        goal_space,
        lambda: float(arm_suite.DEFAULT_TIME_LIMIT),
    )


def _dm_control_environment(name):
    from dm_control import suite

    domain, _, task = name[len(DM_CONTROL_PREFIX) :].partition("-")
    if (domain, task) not in suite.ALL_TASKS:
        examples = ", ".join(f"{DM_CONTROL_PREFIX}{d}-{t}" for d, t in suite.ALL_TASKS[:3])
        raise ValueError(
            f"unknown dm_control suite task {name!r}: names are "
            f"'{DM_CONTROL_PREFIX}<domain>-<task>' over dm_control.suite.ALL_TASKS "
            f"(e.g. {examples})"
        )

    def make(seed, time_limit, **overrides):
        # Every suite task takes time_limit (s) and random as task arguments; left out, the
        # task keeps its own limit.
        kwargs = dict(random=seed, **overrides)
        if time_limit is not None:
            kwargs["time_limit"] = time_limit
        return suite.load(domain, task, task_kwargs=kwargs)

    def default_time_limit():
        env = make(0, None)
        return float(round(env._step_limit * env.control_timestep(), 9))

    return Environment(name, make, Interface, False, False, default_time_limit=default_time_limit)


def get(name) -> Environment:
    """The adapter for `name`; ValueError naming the valid forms for an unknown one."""
    if not isinstance(name, str):
        raise ValueError(f"environment name must be a string, got {name!r}")
    if name.startswith(DM_CONTROL_PREFIX):
        return _dm_control_environment(name)
    try:
        return _arm_environment(name)
    except ValueError as e:
        raise ValueError(
            f"{e}; other environments: dm_control suite tasks as "
            f"'{DM_CONTROL_PREFIX}<domain>-<task>', e.g. 'dm_control/cartpole-balance'"
        ) from None


def random_state(env) -> np.random.RandomState:
    """The environment's RandomState (composer: env.random_state; control suite: task.random),
    saved with checkpoints."""
    state = getattr(env, "random_state", None)
    return state if state is not None else env.task.random


def example_names() -> Tuple[str, str]:
    """One arm_suite cell and one dm_control task, for help texts."""
    import arm_suite

    return arm_suite.ALL[0], DM_CONTROL_PREFIX + "cartpole-balance"
