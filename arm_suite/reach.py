"""ReachTask: point the arm26 hand at a target, under one of the paper's task requirements.

Positions and velocities are in the arm's base frame: +x down, +y forward (see `arm.py`). Every
physical signal is computed once per control step in `_update_signals` and shared by the
observables, the reward and termination. The task touches only the arm's own elements (through
index arrays bound once per compiled physics), so the arm may share its scene with other bodies.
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
# near-start targets included (docs/decisions.md, "Training-target distribution": its measured
# effect on the hard cells).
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


def default_arena():
    """The scene `ReachTask` builds when given none: a bare `composer.Arena` with gravity along
    +x (the arm's down), no contacts, plain implicit-free settings, a light and the `side` camera.

    Every global setting here reproduces the arm26 model the study was trained on, where the arm
    was the whole model; none of it belongs to the arm entity itself.
    """
    arena = composer.Arena(name="arm26_arena")
    # The arm's static attachment frame is fused into the world, so the compiled model has the
    # study's body tree (a frame body changes MuJoCo's COM reference point: ~1e-17 differences
    # per step). Mount the arm in an arena of your own to move it (`Entity.set_pose`).
    arena.mjcf_model.compiler.fusestatic = True
    option = arena.mjcf_model.option
    option.timestep = PHYSICS_TIMESTEP
    option.gravity = arm_lib.GRAVITY
    # Nothing in this scene can touch; skipping collision detection makes stepping ~1.3x faster.
    option.flag.contact = "disable"
    # composer.Arena's contact settings (elliptic cones, 5 no-slip iterations) are reset to
    # MuJoCo's defaults, which the study's trajectories were computed with.
    option.cone = "pyramidal"
    option.noslip_iterations = 0
    arena.mjcf_model.visual.quality.shadowsize = 0
    wb = arena.mjcf_model.worldbody
    wb.add("light", pos=(0.3, 0.3, 3.0), dir=(0, 0, -1), directional=True)
    # Side view: image right = +y (forward), image up = -x (up).
    wb.add("camera", name="side", pos=(0.15, 0.35, 2.6), xyaxes=(0, 1, 0, -1, 0, 0), fovy=45)
    return arena


def _index(ids):
    """A slice for contiguous ids (a view, ~3x cheaper to read than fancy indexing), else ids."""
    ids = np.atleast_1d(np.asarray(ids, int))
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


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
        target_joint_margin_deg=0.0,
        noise_signal_dependent_std=noise_lib.SIGNAL_DEPENDENT_STD,
        noise_constant_std=noise_lib.CONSTANT_STD,
        reward_weights=(rewards.C1, rewards.C2, rewards.C3, rewards.C4, rewards.C5),
        observation_mode="dict",
        arm=None,
        arena=None,
    ):
        """Args (units m, s):
        requirement: 'pos', 'pos_vel' or 'pos_vel_acc'.
        model: which of the paper's models: switches execution noise and r_optimal.
        position_tolerance: p_tol in m; or give index_of_difficulty (2-5) instead.
        evaluation: if True every episode uses the paper's fixed target (D = 0.63 m).
        target_distribution: training targets 'box' (uniform in `target_box`) or 'joint'
          (uniform in joint angles over the joint ranges); both keep `target_radius` (m from
          the shoulder) and `min_target_distance` (m from the start hand).
        target_joint_margin_deg: training targets keep both joint angles at least this far
          (degrees) inside both ends of the joint range (0-120 degrees): at the flexed end of
          the range a hand held still is pressed against the stop or needs the policy's noise
          (docs/decisions.md, "Joint margin").
        observation_mode: 'dict' enables one observable per signal (`OBSERVABLES`); 'flat'
          enables a single 'signals' vector (`SIGNAL_SIZES` order; `unflatten_signals` splits
          it), which is what training uses: composer's per-observable bookkeeping costs more
          than the physics.
        arm: the `arm.Arm` entity to drive (default: a new one). If it is not attached yet it
          is attached to `arena` at the origin; attach it yourself first to mount it elsewhere
          (gravity must point along its base frame's +x for the paper's task).
        arena: the scene, a composer entity (default: `default_arena()`). The task sets its
          timesteps (physics 2 ms, control 10 ms) and no other global option.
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
        half_range = (arm_lib.JOINT_RANGE_DEG[1] - arm_lib.JOINT_RANGE_DEG[0]) / 2
        if not (np.isfinite(target_joint_margin_deg) and 0 <= target_joint_margin_deg < half_range):
            raise ValueError(
                f"target_joint_margin_deg must be in [0, {half_range:g}) degrees (half the "
                f"joint range {arm_lib.JOINT_RANGE_DEG}), got {target_joint_margin_deg!r}"
            )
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
        self._target_joint_margin = float(np.deg2rad(target_joint_margin_deg))
        joint_lo, joint_hi = np.deg2rad(arm_lib.JOINT_RANGE_DEG)
        self._target_joint = distributions.Uniform(
            joint_lo + self._target_joint_margin, joint_hi - self._target_joint_margin
        )

        self._arm = arm_lib.Arm() if arm is None else arm
        self._arena = default_arena() if arena is None else arena
        if self._arm.parent is None:
            self._arena.attach(self._arm)
        # A marker in the scene (the arm's own model stays untouched), placed in world coordinates.
        self._target_site = self._arena.mjcf_model.worldbody.add(
            "site",
            name="target",
            type="sphere",
            size=[self.position_tolerance],
            rgba=(0, 0.8, 0, 0.4),
            group=0,
        )
        self.set_timesteps(control_timestep=CONTROL_TIMESTEP, physics_timestep=PHYSICS_TIMESTEP)
        self._goal = np.array(EVALUATION_TARGET)
        self._command = np.zeros(len(arm_lib.MUSCLES))
        self._signals = None  # the flat signal vector of the latest control step
        self._velocity = self._acceleration = np.zeros(5)  # hand (3) and joint (2), for differences
        self._dt = CONTROL_TIMESTEP
        self._ids = None  # index arrays into MjData, bound once per compiled physics
        self._observables = collections.OrderedDict()
        for name, sl in SIGNAL_SLICES.items():
            self._observables[name] = observable.Generic(
                lambda physics, sl=sl: self._signal(physics)[sl]
            )
            self._observables[name].enabled = observation_mode == "dict"
        self._observables["signals"] = observable.Generic(self._signal)
        self._observables["signals"].enabled = observation_mode == "flat"

    @property
    def reward_weights(self):
        """(c1, c2, c3, c4, c5): c1 scales r_sparse, so a success step earns c1 more than any
        other step of the same episode (what hindsight relabelling adds to a replayed step)."""
        return self._weights

    @property
    def root_entity(self):
        return self._arena

    @property
    def arm(self):
        """The `arm.Arm` entity the task drives."""
        return self._arm

    @property
    def task_observables(self):
        return self._observables

    @property
    def goal(self):
        """(3,) target position in m (the arm's base frame)."""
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
                and arm_lib.within_joint_limits(
                    *arm_lib.inverse_kinematics(x, y), margin=self._target_joint_margin
                )
            ):
                return np.array([x, y, 0.0])
        raise ValueError("no reachable target in target_box/target_radius; widen the region")

    def after_compile(self, physics, random_state):
        # Binding costs ~10-50 us per call, the whole signal update ~40 us: bind once per
        # compiled physics and keep plain indices into MjData.
        arm = self._arm
        joints, actuators = physics.bind(arm.joints), physics.bind(arm.actuators)
        self._ids = dict(
            qpos=_index(joints.qposadr),
            dof=_index(joints.dofadr),
            actuator=_index(actuators.element_id),
            act=_index(actuators.actadr),
            hand=int(physics.bind(arm.hand).element_id),
            base=int(physics.bind(arm.base_site).element_id),
        )
        self._jac = np.zeros((3, physics.model.nv))
        # Timesteps take effect at compile time, for composer's substep count as for these
        # finite differences (accelerations, jerks over one control step).
        self._dt = float(self.control_timestep)
        physics.forward()
        self._read_base(physics)

    def _read_base(self, physics):
        """Caches the base frame; a base welded to the world at the origin needs no transform."""
        data, base = physics.data.ptr, self._ids["base"]
        self._base_pos = data.site_xpos[base].copy()
        self._base_rot = data.site_xmat[base].reshape(3, 3).copy()
        model = physics.model.ptr
        self._base_moves = model.body_weldid[model.site_bodyid[base]] != 0
        self._base_is_world = (
            not self._base_moves
            and not self._base_pos.any()
            and np.array_equal(self._base_rot, np.eye(3))
        )

    def initialize_episode(self, physics, random_state):
        self._goal = (
            np.array(EVALUATION_TARGET) if self.evaluation else self.sample_target(random_state)
        )
        ids, data = self._ids, physics.data.ptr
        data.qpos[ids["qpos"]] = START_JOINTS
        data.qvel[ids["dof"]] = 0.0
        data.act[ids["act"]] = 0.0
        data.ctrl[ids["actuator"]] = 0.0
        if self._base_moves:
            physics.forward()
            self._read_base(physics)
        physics.bind(self._target_site).pos = (
            self._goal if self._base_is_world else self._base_pos + self._base_rot @ self._goal
        )
        physics.forward()
        self._command = np.zeros(len(arm_lib.MUSCLES))
        self._update_signals(physics, reset=True)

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
        physics.data.ptr.ctrl[self._ids["actuator"]] = executed

    def after_step(self, physics, random_state):
        self._update_signals(physics)

    def _update_signals(self, physics, reset=False):
        """Reads the physics once per control step into the flat signal vector.

        Accelerations and jerks are finite differences over the control step (10 ms), the same
        differences r_jerk and the acceleration requirement use; all are zero at reset.
        This runs every control step: it is written as few numpy calls (each costs ~1 us).
        """
        # The raw MjData: dm_control's wrapper adds ~1 us per attribute access.
        data, dt, ids = physics.data.ptr, self._dt, self._ids
        dof, actuator = ids["dof"], ids["actuator"]
        # v_hand = J_site(q) qdot at the forearm tip. The Jacobian spans the whole model, but its
        # columns of other bodies' dofs are exactly zero, so the product is exact.
        mujoco.mj_jacSite(data.model, data, self._jac, None, ids["hand"])
        hand_velocity = self._jac @ data.qvel
        hand_position = data.site_xpos[ids["hand"]]
        if not self._base_is_world:
            if self._base_moves:
                self._read_base(physics)
            hand_position = (hand_position - self._base_pos) @ self._base_rot
            hand_velocity = hand_velocity @ self._base_rot
        qvel = data.qvel[dof]
        # Hand (3) and joint (2) velocities side by side: one difference gives both derivatives.
        velocity = np.concatenate([hand_velocity, qvel])
        if reset:
            acceleration = jerk = np.zeros(5)
        else:
            acceleration = (velocity - self._velocity) / dt
            jerk = (acceleration - self._acceleration) / dt
        hand_acc = acceleration[:3]
        previous_hand_acc = hand_acc if reset else self._acceleration[:3]
        self._velocity, self._acceleration = velocity, acceleration
        torque = data.qfrc_actuator[dof]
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
        work = rewards.work_cost(qvel, torque)
        optimal = rewards.optimal_cost(effort, jerk_term, work, c3, c4, c5)
        sparse = rewards.sparse_reward(success)
        # Order of SIGNAL_SIZES; muscles pull with negative actuator force: report tension.
        self._signals = np.concatenate(
            [
                hand_position,
                hand_velocity,
                hand_acc,
                jerk[:3],
                data.qpos[ids["qpos"]],
                qvel,
                acceleration[3:],
                jerk[3:],
                data.act[ids["act"]],
                -data.actuator_force[actuator],
                data.actuator_length[actuator],
                data.actuator_velocity[actuator],
                (work * rewards.WORK_NORMALISER,),
                self._goal,
                data.ctrl[actuator],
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
