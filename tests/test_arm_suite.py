"""arm_suite: the arm model, the reach task's reward and termination, noise, and the suite API."""

import os

from dm_env import test_utils
import mujoco
import numpy as np
import pytest

import arm_suite
from arm_suite import arm as arm_lib
from arm_suite import noise, reach, rewards


class ComposerConformanceTest(test_utils.EnvironmentTestMixin):
    """dm_env's own checks: specs, and first/mid/last steps of real episodes."""

    def make_object_under_test(self):
        return arm_suite.load("hybrid_pos_vel_acc_id3", seed=0, time_limit=0.2)


class FlatConformanceTest(test_utils.EnvironmentTestMixin):
    def make_object_under_test(self):
        return arm_suite.load("baseline_pos_id2", seed=0, time_limit=0.2, observation_mode="flat")


def _run_conformance(cls):
    import unittest

    suite = unittest.defaultTestLoader.loadTestsFromTestCase(
        type(cls.__name__, (cls, unittest.TestCase), {})
    )
    result = unittest.TextTestRunner(verbosity=0).run(suite)
    assert result.wasSuccessful(), result.failures + result.errors


def test_dm_env_conformance_dict_and_flat():
    _run_conformance(ComposerConformanceTest)
    _run_conformance(FlatConformanceTest)


def test_muscle_length_ranges_match_mujoco_computation():
    model = mujoco.MjModel.from_xml_string(
        arm_lib.build_arm_mjcf(compute_length_ranges=True).to_xml_string()
    )
    for i, name in enumerate(arm_lib.MUSCLES):
        np.testing.assert_allclose(
            model.actuator_lengthrange[i], arm_lib.MUSCLE_LENGTH_RANGES[name], atol=1e-6
        )


def test_arm_geometry_start_hand_and_action_spec():
    env = arm_suite.load("baseline_pos_id2", seed=0)
    ts = env.reset()
    np.testing.assert_allclose(ts.observation["hand_position"], [0.5, 0.5, 0.0], atol=1e-9)
    np.testing.assert_allclose(ts.observation["joint_position"], [0.0, np.pi / 2])
    spec = env.action_spec()
    assert spec.shape == (6,)
    np.testing.assert_array_equal(spec.minimum, 0.0)
    np.testing.assert_array_equal(spec.maximum, 1.0)
    model = env.physics.model
    np.testing.assert_allclose(model.opt.gravity, [9.81, 0, 0])
    assert model.opt.timestep == pytest.approx(0.002)
    assert env.control_timestep() == pytest.approx(0.01)
    # With no commands the arm must fall back towards hanging (gravity along +x).
    for _ in range(50):
        ts = env.step(np.zeros(6))
    assert ts.observation["joint_position"][1] < np.pi / 2 - 0.3


def test_fk_ik_roundtrip_and_joint_limits():
    s, e = np.deg2rad(57.0), np.deg2rad(74.0)
    x, y = arm_lib.hand_position_fk(s, e)
    s2, e2 = arm_lib.inverse_kinematics(x, y)
    np.testing.assert_allclose([s2, e2], [s, e], atol=1e-9)
    assert arm_lib.within_joint_limits(s2, e2)
    assert not arm_lib.within_joint_limits(*arm_lib.inverse_kinematics(0.0, -0.8))
    assert np.isnan(arm_lib.inverse_kinematics(2.0, 0.0)[1])


def test_evaluation_target_is_0p63_m_from_start_and_reachable():
    env = arm_suite.load("baseline_pos_id5", seed=3, evaluation=True)
    ts = env.reset()
    goal, hand = ts.observation["goal_position"], ts.observation["hand_position"]
    assert np.linalg.norm(goal - hand) == pytest.approx(0.63, abs=5e-4)
    assert goal[0] < 0  # above the shoulder (+x is down)
    shoulder, elbow = arm_lib.inverse_kinematics(goal[0], goal[1])
    assert arm_lib.within_joint_limits(shoulder, elbow)
    assert np.rad2deg([shoulder, elbow]) == pytest.approx([57, 74], abs=1.0)


def test_training_targets_are_reachable_and_vary():
    task = reach.ReachTask(index_of_difficulty=2)
    rs = np.random.RandomState(0)
    targets = np.array([task.sample_target(rs) for _ in range(300)])
    radius = np.hypot(targets[:, 0], targets[:, 1])
    assert radius.min() >= 0.5 and radius.max() <= 0.95
    assert arm_lib.within_joint_limits(
        *arm_lib.inverse_kinematics(targets[:, 0], targets[:, 1])
    ).all()
    assert np.hypot(targets[:, 0] - 0.5, targets[:, 1] - 0.5).min() >= reach.MIN_TARGET_DISTANCE
    assert targets[:, 0].std() > 0.1 and targets[:, 1].std() > 0.05


@pytest.mark.parametrize("distribution", ["box", "joint"])
def test_a_joint_margin_keeps_training_targets_inside_the_joint_ranges(distribution):
    margin = 10.0
    task = reach.ReachTask(
        index_of_difficulty=5, target_distribution=distribution, target_joint_margin_deg=margin
    )
    rs = np.random.RandomState(0)
    targets = np.array([task.sample_target(rs) for _ in range(300)])
    angles = np.rad2deg(arm_lib.inverse_kinematics(targets[:, 0], targets[:, 1]))
    lo, hi = arm_lib.JOINT_RANGE_DEG
    assert angles.min() >= lo + margin - 1e-6 and angles.max() <= hi - margin + 1e-6
    # Without the margin both distributions do reach into the 10-degree bands it removes.
    plain = reach.ReachTask(index_of_difficulty=5, target_distribution=distribution)
    rs = np.random.RandomState(0)
    targets = np.array([plain.sample_target(rs) for _ in range(300)])
    angles = np.rad2deg(arm_lib.inverse_kinematics(targets[:, 0], targets[:, 1]))
    assert angles.max() > hi - margin


def test_a_zero_joint_margin_draws_the_same_targets_as_before():
    rs_a, rs_b = np.random.RandomState(4), np.random.RandomState(4)
    a = reach.ReachTask(index_of_difficulty=3, target_distribution="joint")
    b = reach.ReachTask(
        index_of_difficulty=3, target_distribution="joint", target_joint_margin_deg=0.0
    )
    for _ in range(50):
        np.testing.assert_array_equal(a.sample_target(rs_a), b.sample_target(rs_b))


@pytest.mark.parametrize("margin", [-1.0, 60.0, float("nan")])
def test_a_bad_joint_margin_says_what_is_valid(margin):
    with pytest.raises(ValueError, match=r"target_joint_margin_deg must be in \[0, 60\) degrees"):
        reach.ReachTask(index_of_difficulty=2, target_joint_margin_deg=margin)


@pytest.mark.parametrize("index, tol", [(2, 0.105), (3, 0.045), (4, 0.021), (5, 0.010161)])
def test_tolerance_from_index_of_difficulty(index, tol):
    assert reach.tolerance_for_index(index) == pytest.approx(tol, abs=1e-4)
    d, w = 0.63, 2 * reach.tolerance_for_index(index)
    assert np.log2(d / w + 1) == pytest.approx(index)


@pytest.mark.parametrize(
    "requirement, v, a, expected",
    [
        ("pos", 5.0, 50.0, True),
        ("pos_vel", 0.1, 50.0, True),
        ("pos_vel", 0.3, 0.0, False),
        ("pos_vel_acc", 0.1, 0.5, True),
        ("pos_vel_acc", 0.1, 1.5, False),
        ("pos_vel_acc", 0.3, 0.5, False),
    ],
)
def test_success_requirements_on_constructed_states(requirement, v, a, expected):
    goal = np.array([0.1, 0.7, 0.0])
    inside, outside = goal + [0.0, 0.04, 0.0], goal + [0.0, 0.06, 0.0]
    vel, acc = np.array([v, 0.0, 0.0]), np.array([0.0, a, 0.0])
    args = (requirement, vel, acc, 0.2, 1.0)
    assert rewards.is_success(inside, goal, 0.05, *args) is expected
    assert rewards.is_success(outside, goal, 0.05, *args) is False
    assert rewards.sparse_reward(rewards.is_success(inside, goal, 0.05, *args)) == (
        0.0 if expected else -1.0
    )


def test_reward_terms_hand_computed():
    assert rewards.effort_cost([0.0, 0.3, 0.6, 0.0, 0.3, 0.6]) == pytest.approx(0.3)
    assert rewards.jerk_cost([3.0, 4.0, 0.0], [0.0, 0.0, 0.0], 0.01) == pytest.approx(0.5)
    assert rewards.work_cost([2.0, -1.0], [3.0, 4.0]) == pytest.approx(0.1)
    assert rewards.optimal_cost(1.0, 0.5, 0.1) == pytest.approx((1.0 + 4.0 + 0.1) / 10)
    assert rewards.total_reward(-1.0, 0.5, True) == pytest.approx(-0.2 - 0.4)
    assert rewards.total_reward(-1.0, 0.5, False) == pytest.approx(-0.2)
    with pytest.raises(ValueError, match="pos_vel_acc"):
        rewards.requirement_met("velocity", [0, 0, 0], [0, 0, 0], 0.2, 1.0)


def _place(env, qpos, qvel, goal):
    """Puts the arm in a given joint state (rad, rad/s) with a given goal, then refreshes the
    task's signals as a control step would."""
    physics, task = env.physics, env.task
    task._goal = np.asarray(goal, float)
    physics.data.qpos[:] = qpos
    physics.data.qvel[:] = qvel
    physics.forward()
    task.after_step(physics, env.random_state)
    return task


@pytest.mark.parametrize("requirement", ["pos", "pos_vel", "pos_vel_acc"])
def test_termination_and_reward_in_the_environment(requirement):
    env = arm_suite.load(f"optimality_principles_{requirement}_id3", seed=0)
    env.reset()
    goal = np.r_[arm_lib.hand_position_fk(0.3, 1.2), 0.0]
    # At rest on the goal: success for every requirement once the history is at rest too.
    task = _place(env, [0.3, 1.2], [0, 0], goal)
    task = _place(env, [0.3, 1.2], [0, 0], goal)
    assert task.should_terminate_episode(env.physics) and task.get_discount(env.physics) == 0.0
    assert task._signals[reach.SIGNAL_SLICES["r_sparse"]][0] == 0.0
    # Outside the tolerance: no success.
    task = _place(env, [0.3, 1.0], [0, 0], goal)
    assert not task.should_terminate_episode(env.physics)
    assert task.get_discount(env.physics) == 1.0
    # On the goal but moving at ~1 m/s (elbow 2 rad/s x 0.5 m): fails pos_vel and pos_vel_acc.
    task = _place(env, [0.3, 1.2], [0, 2.0], goal)
    assert task.should_terminate_episode(env.physics) is (requirement == "pos")
    # On the goal, slow (0.05 m/s) but decelerating hard from 1 m/s within one 10 ms step.
    task = _place(env, [0.3, 1.2], [0, 2.0], goal)
    task = _place(env, [0.3, 1.2], [0, 0.1], goal)
    assert task.should_terminate_episode(env.physics) is (requirement != "pos_vel_acc")
    sig = reach.unflatten_signals(task._signals)
    expected_jerk = np.linalg.norm(sig["hand_jerk"]) / 1000.0
    assert sig["r_jerk"][0] == pytest.approx(expected_jerk)
    assert task.get_reward(env.physics) == pytest.approx(
        0.2 * sig["r_sparse"][0] - 0.8 * sig["r_optimal"][0]
    )


def test_reward_terms_are_observables_and_reward_matches():
    env = arm_suite.load("hybrid_pos_id2", seed=1)
    env.reset()
    rng = np.random.RandomState(0)
    for _ in range(20):
        ts = env.step(rng.uniform(0, 1, 6))
        obs = ts.observation
        assert set(arm_suite.REWARD_TERMS) <= set(obs)
        optimal = rewards.optimal_cost(obs["r_effort"][0], obs["r_jerk"][0], obs["r_work"][0])
        assert obs["r_optimal"][0] == pytest.approx(optimal)
        assert ts.reward == pytest.approx(0.2 * obs["r_sparse"][0] - 0.8 * optimal)


def test_time_limit_truncates_with_discount_one():
    env = arm_suite.load("baseline_pos_vel_acc_id5", seed=0, time_limit=0.5)
    ts = env.reset()
    steps = 0
    while not ts.last():
        ts = env.step(np.zeros(6))
        steps += 1
    assert steps == 50 and ts.discount == 1.0


def test_execution_noise_statistics():
    rs = np.random.RandomState(0)
    u = np.full(6, 0.5)
    draws = np.array([noise.apply_execution_noise(u, rs) for _ in range(20000)]) - u
    expected_std = np.hypot(0.185, 0.103 * 0.5)  # about 0.192 before clipping
    assert abs(draws.mean()) < 0.005
    assert draws.std() == pytest.approx(expected_std, rel=0.03)
    # Signal dependence: the spread grows with the command.
    low = np.array([noise.apply_execution_noise(np.full(6, 0.3), rs) for _ in range(20000)]) - 0.3
    high = np.array([noise.apply_execution_noise(np.full(6, 0.7), rs) for _ in range(20000)]) - 0.7
    assert high.std() > low.std()
    clipped = noise.apply_execution_noise(np.array([0.0, 1.0] * 3), rs)
    assert clipped.min() >= 0 and clipped.max() <= 1


def test_noise_only_in_noise_models():
    action = np.full(6, 0.4)
    for model, noisy in (
        ("baseline", False),
        ("execution_noise", True),
        ("optimality_principles", False),
        ("hybrid", True),
    ):
        env = arm_suite.load(f"{model}_pos_id2", seed=0)
        env.reset()
        command = env.step(action).observation["muscle_command"]
        assert (not np.allclose(command, action)) is noisy, model


def _rollout(seed, name="hybrid_pos_vel_id3", steps=120):
    env = arm_suite.load(name, seed=seed, observation_mode="flat")
    rng = np.random.RandomState(42)
    out = [env.reset().observation["signals"]]
    for _ in range(steps):
        ts = env.step(rng.uniform(0, 1, 6))
        out.append(ts.observation["signals"])
        if ts.last():
            out.append(env.reset().observation["signals"])
    return np.array(out)


def test_same_seed_same_rollout_different_seed_differs():
    np.testing.assert_array_equal(_rollout(7), _rollout(7))
    assert not np.allclose(_rollout(7), _rollout(8))


def test_flat_and_dict_modes_agree():
    env_d = arm_suite.load("hybrid_pos_id4", seed=5)
    env_f = arm_suite.load("hybrid_pos_id4", seed=5, observation_mode="flat")
    ts_d, ts_f = env_d.reset(), env_f.reset()
    for _ in range(10):
        np.testing.assert_allclose(
            arm_suite.policy_observation(ts_d.observation),
            arm_suite.policy_observation(ts_f.observation),
        )
        for name in arm_suite.OBSERVABLES:
            np.testing.assert_allclose(
                arm_suite.signal(ts_f.observation, name), ts_d.observation[name]
            )
        ts_d, ts_f = env_d.step(np.full(6, 0.2)), env_f.step(np.full(6, 0.2))
    assert arm_suite.policy_observation(ts_d.observation).shape == (arm_suite.POLICY_SIZE,)


def test_suite_names_and_bad_input():
    assert len(arm_suite.ALL) == 48 and len(set(arm_suite.ALL)) == 48
    assert "hybrid_pos_vel_acc_id5" in arm_suite.ALL
    assert arm_suite.parse_name("execution_noise_pos_vel_id4") == dict(
        model="execution_noise", requirement="pos_vel", index_of_difficulty=4
    )
    for bad in ("hybrid_pos_id6", "fancy_pos_id2", "baseline_vel_id2", "baseline_pos", ""):
        with pytest.raises(ValueError, match="model in"):
            arm_suite.load(bad)
    with pytest.raises(ValueError, match="valid"):
        arm_suite.load("baseline_pos_id2", bogus=1)
    with pytest.raises(ValueError, match="positive"):
        arm_suite.load("baseline_pos_id2", position_tolerance=-0.1)
    with pytest.raises(ValueError, match="time_limit"):
        arm_suite.load("baseline_pos_id2", time_limit=0)
    with pytest.raises(ValueError, match="observation_mode"):
        arm_suite.load("baseline_pos_id2", observation_mode="pixels")
    with pytest.raises(ValueError, match="index_of_difficulty"):
        reach.tolerance_for_index(7)


def test_position_tolerance_override_in_metres():
    env = arm_suite.load("baseline_pos_id2", position_tolerance=0.2)
    assert env.task.position_tolerance == 0.2


def test_import_parses_no_flags_and_leaves_gl_alone_with_a_display():
    import subprocess
    import sys

    # With a display the user's windowed default stays; headless is tested below.
    code = (
        'import os; os.environ.pop("MUJOCO_GL", None); os.environ["DISPLAY"] = ":0"; '
        "import arm_suite; "
        "from absl import flags; assert not flags.FLAGS.is_parsed(); "
        'assert "MUJOCO_GL" not in os.environ'
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_offscreen_render_frames_and_gif(tmp_path):
    import subprocess
    import sys

    # A fresh process: MUJOCO_GL must be set before dm_control is first imported.
    code = f'''
import os
os.environ["MUJOCO_GL"] = "egl"
import numpy as np, arm_suite
from arm_suite import render
env = arm_suite.load("baseline_pos_id2", seed=0, evaluation=True)
frames = render.render_frames(env, lambda ts: np.full(6, 0.3), num_steps=10, width=64, height=48)
assert frames.shape == (11, 48, 64, 3) and frames.dtype == np.uint8, frames.shape
assert frames.std() > 0
render.write_video(frames, r"{tmp_path}/roll.gif")
'''
    subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ, MUJOCO_GL="egl"))
    assert (tmp_path / "roll.gif").stat().st_size > 1000


def test_import_arm_suite_headless_prints_no_glfw_error():
    import subprocess
    import sys

    code = "import os, arm_suite\nprint(os.environ['MUJOCO_GL'])\n"
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")
    }
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "GLFW" not in out.stderr and out.stdout.split() == ["egl"]
    # (A user's explicit MUJOCO_GL winning is tested on render.ensure_headless_gl itself.)
