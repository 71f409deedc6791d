"""The arm as a composer entity in other scenes, honest timesteps, substep batching, and the
study's trajectories kept bit for bit (tests/data/reach_golden.npz)."""

import os
import subprocess
import sys

from dm_control import composer
from dm_control.locomotion.arenas import floors
import numpy as np
import pytest

import arm_suite
from arm_suite import arm as arm_lib
from arm_suite import reach

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOLDEN = os.path.join(os.path.dirname(__file__), "data", "reach_golden.npz")
GOLDEN_CASES = {
    "hybrid_pos_vel_acc_id3": {},
    "execution_noise_pos_id2": {"target_distribution": "joint"},
}
GOLDEN_STEPS, GOLDEN_EVERY = 320, 8


def golden_rollout(load, name, **overrides):
    """Flat signals every GOLDEN_EVERY steps, and every reward, of a seeded random-command run
    through one time-limit reset. `load` is `arm_suite.load` (or that of an older checkout,
    which is how the stored file was made: by the code before the arm became an entity)."""
    env = load(name, seed=11, observation_mode="flat", **overrides)
    rng = np.random.RandomState(5)
    signals, rewards = [env.reset().observation["signals"]], []
    for _ in range(GOLDEN_STEPS):
        ts = env.step(rng.uniform(0, 1, 6))
        signals.append(ts.observation["signals"])
        rewards.append(ts.reward)
        if ts.last():
            signals.append(env.reset().observation["signals"])
    return np.array(signals[::GOLDEN_EVERY]), np.array(rewards)


def test_default_scene_reproduces_the_study_trajectories_bit_for_bit():
    golden = np.load(GOLDEN)
    for name, overrides in GOLDEN_CASES.items():
        signals, rewards = golden_rollout(arm_suite.load, name, **overrides)
        np.testing.assert_array_equal(signals, golden[f"{name}/signals"], err_msg=name)
        np.testing.assert_array_equal(rewards, golden[f"{name}/rewards"], err_msg=name)


def test_arm_mjcf_is_radian_and_sets_no_global_option():
    arm = arm_lib.Arm()
    assert arm.mjcf_model.compiler.angle == "radian"
    option = arm.mjcf_model.option
    assert option.timestep is None and option.gravity is None and option.flag.contact is None
    np.testing.assert_allclose(arm.mjcf_model.default.joint.range, np.deg2rad([0, 120]))
    # And it attaches to composer's base arena, which builds an environment from it.
    arena = composer.Arena()
    arena.attach(arm)
    env = composer.Environment(_Idle(arena))
    assert env.physics.model.nu == 6 and env.physics.model.nv == 2
    assert [a.name for a in arm.actuators] == list(arm_lib.MUSCLES)
    assert [j.name for j in arm.joints] == list(arm_lib.JOINTS)
    assert [t.name for t in arm.tendons] == list(arm_lib.MUSCLES)
    assert {"base", "hand", "s0", "x1"} <= {s.name for s in arm.sites}


class _Idle(composer.Task):
    """A scene with no task logic; puts the arm (if given) in the reach task's start posture."""

    def __init__(self, arena, arm=None):
        self._arena, self._arm = arena, arm

    @property
    def root_entity(self):
        return self._arena

    def get_reward(self, physics):
        return 0.0

    def initialize_episode(self, physics, random_state):
        if self._arm is not None:
            self._arm.set_joint_state(physics, reach.START_JOINTS)


def _floor_scene():
    """A z-up floor arena with a free box falling onto it and the arm hung 1.5 m up."""
    arena = floors.Floor(size=(2.0, 2.0))
    box = arena.mjcf_model.worldbody.add("body", name="box", pos=(0.6, -0.4, 0.3))
    box.add("freejoint")
    box.add("geom", type="box", size=(0.05, 0.05, 0.05), mass=0.5)
    arm = arm_lib.Arm()
    frame = arena.attach(arm)
    frame.pos, frame.quat = (0.0, 0.0, 1.5), arm_lib.Z_UP_MOUNT_QUAT
    return arena, arm, box


def test_arm_in_floor_arena_with_free_body_observables_in_base_frame():
    arena, arm, box = _floor_scene()
    for obs in arm.observables.proprioception + arm.observables.kinematic_sensors:
        obs.enabled = True
    env = composer.Environment(_Idle(arena, arm), strip_singleton_obs_buffer_dim=True)
    o = env.reset().observation
    physics = env.physics
    assert physics.model.nq == 2 + 7 and physics.model.nv == 2 + 6
    np.testing.assert_allclose(o["arm26/hand_position"], [0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(o["arm26/joint_positions"], reach.START_JOINTS)
    # The hand hangs 0.5 m below the 1.5 m shoulder and 0.5 m forward (+x) in the world.
    np.testing.assert_allclose(physics.bind(arm.hand).xpos, [0.5, 0.0, 1.0], atol=1e-12)
    assert o["arm26/muscle_lengths"].shape == (6,)


def test_reach_in_floor_scene_gives_the_default_trajectory():
    arena, arm, box = _floor_scene()
    kwargs = dict(requirement="pos_vel", model="hybrid", index_of_difficulty=3)
    envs = [
        composer.Environment(reach.ReachTask(**kwargs), random_state=3),
        composer.Environment(reach.ReachTask(arm=arm, arena=arena, **kwargs), random_state=3),
    ]
    rng = np.random.RandomState(0)
    steps = [[env.reset()] for env in envs]
    for _ in range(150):
        action = rng.uniform(0, 1, 6)
        for env, out in zip(envs, steps):
            out.append(env.step(action))
    for a, b in zip(*steps):
        for name in reach.OBSERVABLES:
            # Rotated frames round differently (~1e-16 m); jerks divide by dt^2 = 1e-4.
            np.testing.assert_allclose(a.observation[name], b.observation[name], 1e-6, 1e-6, name)
        assert a.reward == pytest.approx(b.reward, abs=1e-9)
    box_z = envs[1].physics.bind(box).xpos[2]
    assert box_z == pytest.approx(0.05, abs=0.01)  # the box fell onto the floor meanwhile
    # The goal marker sits on the goal in the world.
    physics, task = envs[1].physics, envs[1].task
    pos, rot = arm.base_pose(physics)
    np.testing.assert_allclose(pos + rot @ task.goal, physics.bind(task._target_site).xpos)


def test_honest_timesteps_and_set_timesteps():
    task = reach.ReachTask(index_of_difficulty=2, observation_mode="flat")
    assert task.physics_timestep == pytest.approx(0.002)
    assert task.control_timestep == pytest.approx(0.01)
    assert task.physics_steps_per_control_step == 5
    task.physics_timestep = 0.001  # a settable property again
    assert task.physics_steps_per_control_step == 10
    task.set_timesteps(control_timestep=0.02, physics_timestep=0.002)
    for env in (arm_suite.Environment(task), composer.Environment(task)):
        assert env.control_timestep() == pytest.approx(0.02)
        assert env.physics.timestep() == pytest.approx(0.002)
        env.reset()
        previous = None
        for i in range(1, 6):
            ts = env.step(np.full(6, 0.3))
            assert env.physics.time() == pytest.approx(0.02 * i)
            sig = arm_suite.unflatten_signals(ts.observation["signals"])
            if previous is not None:  # finite differences over the 20 ms control step
                np.testing.assert_allclose(
                    sig["joint_acceleration"],
                    (sig["joint_velocity"] - previous["joint_velocity"]) / 0.02,
                )
            previous = sig


def test_batched_substeps_equal_composer_substeps_bit_for_bit():
    runs = []
    for batch in (True, False):
        env = arm_suite.load("hybrid_pos_id3", seed=2, batch_substeps=batch)
        env.reset()
        assert env.batching_substeps is batch
        rng = np.random.RandomState(1)
        runs.append([env.step(rng.uniform(0, 1, 6)).observation for _ in range(40)])
    for a, b in zip(*runs):
        for name in reach.OBSERVABLES:
            np.testing.assert_array_equal(a[name], b[name])
    # Anything that could see a substep switches batching off.
    env = arm_suite.load("baseline_pos_id2")
    env.add_extra_hook("after_substep", lambda physics, random_state: None)
    env.reset()
    assert not env.batching_substeps


@pytest.mark.parametrize("batch", [True, False])
def test_observable_delays_count_physics_substeps(batch):
    env = arm_suite.load("baseline_pos_id2", seed=0, batch_substeps=batch)
    joints = env.task.arm.observables.joint_positions
    joints.enabled, joints.delay = True, 2  # 2 substeps = 4 ms
    env.reset()
    assert not env.batching_substeps  # a delayed observable needs the intermediate substeps
    # The same commands with one physics step per control step, to read every substep's state.
    fine = reach.ReachTask(index_of_difficulty=2)
    fine.set_timesteps(control_timestep=0.002, physics_timestep=0.002)
    fine_env = composer.Environment(fine, random_state=0, strip_singleton_obs_buffer_dim=True)
    fine_env.reset()
    rng = np.random.RandomState(3)
    for _ in range(6):
        action = rng.uniform(0, 1, 6)
        ts = env.step(action)
        states = [fine_env.step(action).observation["joint_position"] for _ in range(5)]
        # Observed 2 substeps before the control step's end: after its 3rd physics step.
        np.testing.assert_array_equal(ts.observation["arm26/joint_positions"], states[2])
        np.testing.assert_array_equal(ts.observation["joint_position"], states[4])


def test_hold_posture_example_task():
    sys.path.insert(0, os.path.join(ROOT, "examples"))
    try:
        import hold_posture
    finally:
        sys.path.pop(0)
    controlled = hold_posture.main(steps=100)
    env = composer.Environment(hold_posture.HoldPosture(), time_limit=1.0, random_state=0)
    env.reset()
    idle = np.mean([env.step(np.zeros(6)).reward for _ in range(100)])
    assert controlled > 0.3 and controlled > 3 * idle
    # And as a script, with this checkout importable as `pip install -e .` makes it (the
    # script's own folder is examples/, and an installed copy may be another checkout's).
    path = os.pathsep.join(p for p in (ROOT, os.environ.get("PYTHONPATH")) if p)
    out = subprocess.run(
        [sys.executable, os.path.join(ROOT, "examples", "hold_posture.py"), "--steps", "20"],
        check=True,
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=path),
    )
    assert "mean reward" in out.stdout
