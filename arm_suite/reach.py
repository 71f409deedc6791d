"""ReachTask: point the arm26 hand at a target, under one of the paper's task requirements.

Model frame: +x down, +y forward (see `arm.py`). Every physical signal is computed once per
control step in `_update_signals` and shared by the observables, the reward and termination.
"""

import collections

from dm_control import composer
from dm_control.composer.observation import observable
from dm_control.composer.variation import distributions
import mujoco
import numpy as np

from arm_suite import arm as arm_lib
from arm_suite import noise as noise_lib
from arm_suite import rewards

MODELS = ("baseline", "execution_noise", "optimality_principles", "hybrid")
INDEX_OF_DIFFICULTY = (2, 3, 4, 5)
EVALUATION_DISTANCE = 0.63  # m, the paper's D
CONTROL_TIMESTEP = 0.01  # s
PHYSICS_TIMESTEP = arm_lib.PHYSICS_TIMESTEP  # s
VELOCITY_TOLERANCE = 0.20  # m/s
ACCELERATION_TOLERANCE = 1.00  # m/s^2
START_JOINTS = (0.0, np.pi / 2)  # rad: upper arm hanging, forearm forward
START_HAND = tuple(arm_lib.hand_position_fk(*START_JOINTS))  # (0.5, 0.5) m
# "29.5 cm to the left and 55.7 cm upward relative to the tip of the forelimb".
EVALUATION_TARGET = (START_HAND[0] - 0.557, START_HAND[1] + 0.295, 0.0)
# Training targets: uniform in this box (m), kept when 0.5-0.95 m from the shoulder, inside the
# joint limits and at least MIN_TARGET_DISTANCE from the start hand.
TARGET_BOX = ((-0.25, 0.45), (0.45, 0.9))
TARGET_RADIUS = (0.5, 0.95)
MIN_TARGET_DISTANCE = 0.1
# 'box': uniform in TARGET_BOX (lies wholly above the start hand: every target is a long reach).
# 'joint': uniform in joint space over both joint ranges, i.e. the whole reachable workspace,
# near-start targets included (BUILD_NOTES.md: measured effect on the hard cells).
TARGET_DISTRIBUTIONS = ("box", "joint")

# Every per-control-step signal, in the order of the flat `signals` vector. The policy sees the
# first block (the paper's observation list); the rest is for logging and analysis.
SIGNAL_SIZES = collections.OrderedDict(
    [
        ("hand_position", 3),
        ("hand_velocity", 3),
        ("hand_acceleration", 3),
        ("hand_jerk", 3),
        ("joint_position", 2),
        ("joint_velocity", 2),
        ("joint_acceleration", 2),
        ("joint_jerk", 2),
        ("muscle_activation", 6),
        ("muscle_force", 6),
        ("muscle_length", 6),
        ("muscle_velocity", 6),
        ("mechanical_power", 1),
        ("goal_position", 3),
        ("muscle_command", 6),
        ("r_sparse", 1),
        ("r_effort", 1),
        ("r_jerk", 1),
        ("r_work", 1),
        ("r_optimal", 1),
        ("success", 1),
    ]
)
POLICY_OBSERVATIONS = tuple(SIGNAL_SIZES)[:14]
REWARD_TERMS = ("r_sparse", "r_effort", "r_jerk", "r_work", "r_optimal")
OBSERVABLES = tuple(SIGNAL_SIZES)
SIGNAL_SLICES = {}
_start = 0
for _name, _size in SIGNAL_SIZES.items():
    SIGNAL_SLICES[_name] = slice(_start, _start + _size)
    _start += _size
SIGNALS_SIZE = _start
POLICY_SIZE = SIGNAL_SLICES[POLICY_OBSERVATIONS[-1]].stop
OBSERVATION_MODES = ("dict", "flat")


def unflatten_signals(signals):
    """Splits flat signal vectors (..., SIGNALS_SIZE) into a dict of named views (..., size)."""
    signals = np.asarray(signals)
    if signals.shape[-1] != SIGNALS_SIZE:
        raise ValueError(f"signals must have last dimension {SIGNALS_SIZE}, got {signals.shape}")
    return {name: signals[..., sl] for name, sl in SIGNAL_SLICES.items()}


def tolerance_for_index(index_of_difficulty, distance=EVALUATION_DISTANCE):
    """p_tol (m) for ID = log2(D / W + 1) with W = 2 p_tol."""
    if index_of_difficulty not in INDEX_OF_DIFFICULTY:
        raise ValueError(
            f"index_of_difficulty must be one of {INDEX_OF_DIFFICULTY}, got {index_of_difficulty!r}"
        )
    return distance / (2.0 * (2.0**index_of_difficulty - 1.0))


def _check_choice(name, value, valid):
    if value not in valid:
        raise ValueError(f"{name} must be one of {valid}, got {value!r}")


class ReachTask(composer.Task):
    """Reach a target with the hand; success needs position (and velocity, acceleration)."""

    def __init__(
        self,
        requirement="pos",
        model="baseline",
        position_tolerance=None,
        index_of_difficulty=None,
        velocity_tolerance=VELOCITY_TOLERANCE,
        acceleration_tolerance=ACCELERATION_TOLERANCE,
        evaluation=False,
        target_box=TARGET_BOX,
        target_radius=TARGET_RADIUS,
        min_target_distance=MIN_TARGET_DISTANCE,
        target_distribution="box",
        noise_signal_dependent_std=noise_lib.SIGNAL_DEPENDENT_STD,
        noise_constant_std=noise_lib.CONSTANT_STD,
        reward_weights=(rewards.C1, rewards.C2, rewards.C3, rewards.C4, rewards.C5),
        observation_mode="dict",
    ):
        """Args (units m, s):
        requirement: 'pos', 'pos_vel' or 'pos_vel_acc'.
        model: which of the paper's models: switches execution noise and r_optimal.
        position_tolerance: p_tol in m; or give index_of_difficulty (2-5) instead.
        evaluation: if True every episode uses the paper's fixed target (D = 0.63 m).
        target_distribution: training targets 'box' (uniform in `target_box`) or 'joint'
          (uniform in joint angles over the joint ranges); both keep `target_radius` (m from
          the shoulder) and `min_target_distance` (m from the start hand).
        observation_mode: 'dict' enables one observable per signal (`OBSERVABLES`); 'flat'
          enables a single 'signals' vector (`SIGNAL_SIZES` order; `unflatten_signals` splits
          it), which is what training uses: composer's per-observable bookkeeping costs more
          than the physics.
        """
        _check_choice("requirement", requirement, rewards.REQUIREMENTS)
        _check_choice("model", model, MODELS)
        _check_choice("observation_mode", observation_mode, OBSERVATION_MODES)
        _check_choice("target_distribution", target_distribution, TARGET_DISTRIBUTIONS)
        if (position_tolerance is None) == (index_of_difficulty is None):
            raise ValueError(
                "give exactly one of position_tolerance (m) or index_of_difficulty "
                f"{INDEX_OF_DIFFICULTY}"
            )
        if index_of_difficulty is not None:
            position_tolerance = tolerance_for_index(index_of_difficulty)
        for name, value in (
            ("position_tolerance", position_tolerance),
            ("velocity_tolerance", velocity_tolerance),
            ("acceleration_tolerance", acceleration_tolerance),
        ):
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if len(reward_weights) != 5 or min(reward_weights) < 0:
            raise ValueError(
                f"reward_weights must be 5 non-negative numbers (c1..c5), got {reward_weights!r}"
            )
        self.requirement, self.model = requirement, model
        self.position_tolerance = float(position_tolerance)
        self.velocity_tolerance = float(velocity_tolerance)
        self.acceleration_tolerance = float(acceleration_tolerance)
        self.evaluation = bool(evaluation)
        self.execution_noise = model in ("execution_noise", "hybrid")
        self.use_optimality = model in ("optimality_principles", "hybrid")
        self._noise_std = (noise_signal_dependent_std, noise_constant_std)
        self._weights = tuple(float(w) for w in reward_weights)
        self._target_x = distributions.Uniform(*target_box[0])
        self._target_y = distributions.Uniform(*target_box[1])
        self._target_radius = target_radius
        self._min_target_distance = min_target_distance
        self.target_distribution = target_distribution
        joint_lo, joint_hi = np.deg2rad(arm_lib.JOINT_RANGE_DEG)
        self._target_joint = distributions.Uniform(joint_lo, joint_hi)

        self._arm = arm_lib.Arm()
        self._target_site = self._arm.mjcf_model.worldbody.add(
            "site",
            name="target",
            type="sphere",
            size=[self.position_tolerance],
            rgba=(0, 0.8, 0, 0.4),
            group=0,
        )
        self.set_timesteps(control_timestep=CONTROL_TIMESTEP, physics_timestep=PHYSICS_TIMESTEP)
        self._mujoco_timestep = PHYSICS_TIMESTEP
        self._steps_per_control = int(round(CONTROL_TIMESTEP / PHYSICS_TIMESTEP))
        self._goal = np.array(EVALUATION_TARGET)
        self._command = np.zeros(len(arm_lib.MUSCLES))
        self._signals = None  # the flat signal vector of the latest control step
        self._velocity = self._acceleration = np.zeros(5)  # hand (3) and joint (2), for differences
        self._jac = np.zeros((3, 2))
        self._hand_id = None
        self._observables = collections.OrderedDict()
        for name, sl in SIGNAL_SLICES.items():
            self._observables[name] = observable.Generic(
                lambda physics, sl=sl: self._signal(physics)[sl]
            )
            self._observables[name].enabled = observation_mode == "dict"
        self._observables["signals"] = observable.Generic(self._signal)
        self._observables["signals"].enabled = observation_mode == "flat"

    @property
    def root_entity(self):
        return self._arm

    @property
    def task_observables(self):
        return self._observables

    @property
    def goal(self):
        """(3,) target position in m (model frame)."""
        return self._goal.copy()

    def sample_target(self, random_state):
        """A reachable training target (3,) in m, by rejection from the target distribution."""
        for _ in range(10000):
            if self.target_distribution == "joint":
                x, y = arm_lib.hand_position_fk(
                    self._target_joint(random_state=random_state),
                    self._target_joint(random_state=random_state),
                )
            else:
                x, y = (
                    self._target_x(random_state=random_state),
                    self._target_y(random_state=random_state),
                )
            radius = np.hypot(x, y)
            far = np.hypot(x - START_HAND[0], y - START_HAND[1]) >= self._min_target_distance
            if (
                self._target_radius[0] <= radius <= self._target_radius[1]
                and far
                and arm_lib.within_joint_limits(*arm_lib.inverse_kinematics(x, y))
            ):
                return np.array([x, y, 0.0])
        raise ValueError("no reachable target in target_box/target_radius; widen the region")

    def initialize_episode_mjcf(self, random_state):
        self._hand_id = None  # a recompiled model may number sites differently

    def initialize_episode(self, physics, random_state):
        self._goal = (
            np.array(EVALUATION_TARGET) if self.evaluation else self.sample_target(random_state)
        )
        physics.bind(self._target_site).pos = self._goal
        physics.data.qpos[:] = START_JOINTS
        physics.data.qvel[:] = 0.0
        physics.data.act[:] = 0.0
        physics.data.ctrl[:] = 0.0
        physics.forward()
        self._command = np.zeros(len(arm_lib.MUSCLES))
        self._update_signals(physics, reset=True)

    @property
    def physics_timestep(self):
        # Composer runs one Python substep (hooks, observation bookkeeping) per physics step, which
        # costs ~5x a 2 ms MuJoCo step here. The task has no per-substep logic, so composer is shown
        # one 10 ms block and `after_substep` advances the remaining MuJoCo steps in a single call.
        # The physics itself still integrates at PHYSICS_TIMESTEP (the MJCF option).
        return self.control_timestep

    @property
    def mujoco_timestep(self):
        """The true integration step (s): `PHYSICS_TIMESTEP`."""
        return self._mujoco_timestep

    def after_substep(self, physics, random_state):
        # Same sequence as dm_control's Physics.step(nstep) (finish this step, run the rest, then
        # mj_step1 so positions and velocities are current), minus its per-call Python overhead;
        # composer's own physics.step() around this call still checks for divergence.
        data = physics.data.ptr
        model = data.model
        mujoco.mj_step2(model, data)
        mujoco.mj_step(model, data, nstep=self._steps_per_control - 2)
        mujoco.mj_step1(model, data)

    def before_step(self, physics, action, random_state):
        # Checked before any physics: a bad action must not advance the simulation.
        command = np.asarray(action, dtype=float)
        if command.shape != self._command.shape or not np.isfinite(command).all():
            raise ValueError(
                f"action must be a finite array of shape {self._command.shape} (one command "
                f"in [0, 1] per muscle, {', '.join(arm_lib.MUSCLES)}), got "
                f"{np.asarray(action)!r}"
            )
        self._command = command.clip(0.0, 1.0)
        executed = self._command
        if self.execution_noise:
            executed = noise_lib.apply_execution_noise(
                self._command, random_state, *self._noise_std
            )
        physics.data.ptr.ctrl[:] = executed

    def after_step(self, physics, random_state):
        self._update_signals(physics)

    def _update_signals(self, physics, reset=False):
        """Reads the physics once per control step into the flat signal vector.

        Accelerations and jerks are finite differences over the control step (10 ms), the same
        differences r_jerk and the acceleration requirement use; all are zero at reset.
        This runs every control step: it is written as few numpy calls (each costs ~1 us).
        """
        # The raw MjData: dm_control's wrapper adds ~1 us per attribute access.
        data, dt = physics.data.ptr, CONTROL_TIMESTEP
        if self._hand_id is None:  # binding is slow: resolve the site id once per physics
            self._hand_id = physics.bind(self._arm.hand).element_id
        # v_hand = J_site(q) qdot at the forearm tip.
        mujoco.mj_jacSite(data.model, data, self._jac, None, self._hand_id)
        hand_velocity = self._jac @ data.qvel
        # Hand (3) and joint (2) velocities side by side: one difference gives both derivatives.
        velocity = np.concatenate([hand_velocity, data.qvel])
        if reset:
            acceleration = jerk = np.zeros(5)
        else:
            acceleration = (velocity - self._velocity) / dt
            jerk = (acceleration - self._acceleration) / dt
        hand_acc = acceleration[:3]
        previous_hand_acc = hand_acc if reset else self._acceleration[:3]
        self._velocity, self._acceleration = velocity, acceleration
        torque = data.qfrc_actuator
        hand_position = data.site_xpos[self._hand_id]
        success = (not reset) and rewards.is_success(
            hand_position,
            self._goal,
            self.position_tolerance,
            self.requirement,
            hand_velocity,
            hand_acc,
            self.velocity_tolerance,
            self.acceleration_tolerance,
        )
        c1, c2, c3, c4, c5 = self._weights
        effort = 0.0 if reset else rewards.effort_cost(self._command)
        jerk_term = rewards.jerk_cost(hand_acc, previous_hand_acc, dt)
        work = rewards.work_cost(data.qvel, torque)
        optimal = rewards.optimal_cost(effort, jerk_term, work, c3, c4, c5)
        sparse = rewards.sparse_reward(success)
        # Order of SIGNAL_SIZES; muscles pull with negative actuator force: report tension.
        self._signals = np.concatenate(
            [
                hand_position,
                hand_velocity,
                hand_acc,
                jerk[:3],
                data.qpos,
                data.qvel,
                acceleration[3:],
                jerk[3:],
                data.act,
                -data.actuator_force,
                data.actuator_length,
                data.actuator_velocity,
                (work * rewards.WORK_NORMALISER,),
                self._goal,
                data.ctrl,
                (sparse, effort, jerk_term, work, optimal, float(success)),
            ]
        )
        self._reward = rewards.total_reward(sparse, optimal, self.use_optimality, c1, c2)
        self._success = success

    def _signal(self, physics):
        if self._signals is None:  # the environment probes observation specs before any reset
            self._update_signals(physics, reset=True)
        return self._signals

    def get_reward(self, physics):
        return self._reward

    def should_terminate_episode(self, physics):
        return self._success

    def get_discount(self, physics):
        # Success ends the episode (discount 0); the time limit truncates with discount 1.
        return 0.0 if self._success else 1.0
