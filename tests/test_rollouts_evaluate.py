"""Tests of analysis.rollouts (batched evaluation rollouts) and analysis.evaluate."""

import json
import math
import os
import subprocess
import sys
import types
import warnings

import numpy as np
import pytest

import arm_suite
from analysis import evaluate
from analysis import rollouts as rollouts_lib

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
REACHING_COMMAND = (1.0, 0.0, 0.0, 1.0, 1.0, 0.0)  # SF, EE, BF: reaches the ID2 target ~0.25 s


class ConstantPolicy:
    """A scripted policy with LoadedPolicy's call signature: the same command every step."""

    obs_dim = arm_suite.POLICY_SIZE

    def __init__(self, command):
        self.command = np.asarray(command, float)
        self.calls = []

    def __call__(self, obs, deterministic=True, rng=None):
        self.calls.append(obs.shape)
        assert obs.dtype == np.float32 and obs.shape[1] == self.obs_dim
        return np.tile(self.command, (obs.shape[0], 1))


class FeedbackPolicy:
    """Row-wise (elementwise) feedback on the observation, so it is exact under batching;
    sampling adds rng noise."""

    obs_dim = arm_suite.POLICY_SIZE

    def __call__(self, obs, deterministic=True, rng=None):
        joints = obs[:, arm_suite.SIGNAL_SLICES["joint_position"]].astype(np.float64)
        base = np.concatenate(
            [
                0.5 + 0.4 * np.sin(3 * joints),
                0.3 + 0.2 * np.cos(joints),
                0.5 + 0.3 * np.sin(joints),
            ],
            axis=1,
        )
        if not deterministic:
            if rng is None:
                raise ValueError("sampling needs rng")
            base = base + 0.1 * rng.standard_normal(base.shape)
        return np.clip(base, 0, 1)


def _assert_same(a, b, exact=True):
    assert a.num_rollouts == b.num_rollouts
    np.testing.assert_array_equal(a.success, b.success)
    for name in rollouts_lib.SIGNALS:
        for x, y in zip(getattr(a, name), getattr(b, name)):
            assert x.shape == y.shape
            if exact:
                np.testing.assert_array_equal(x, y)
            else:
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-6)


def test_rollout_shapes_start_and_evaluation_target():
    policy = ConstantPolicy(np.full(6, 0.3))
    r = rollouts_lib.collect_rollouts(
        "baseline_pos_id2", policy, num_rollouts=3, batch_size=2, time_limit=0.2
    )
    assert len(r) == r.num_rollouts == 3
    np.testing.assert_array_equal(r.lengths, [21, 21, 21])  # 20 control steps + the reset
    for i in range(3):
        T = r.lengths[i]
        assert r.time[i].shape == (T,) and r.speed[i].shape == (T,)
        for name, width in (
            ("hand_position", 3),
            ("hand_velocity", 3),
            ("joint_position", 2),
            ("muscle_command", 6),
            ("muscle_activation", 6),
        ):
            assert getattr(r, name)[i].shape == (T, width), name
        np.testing.assert_allclose(r.time[i], np.arange(T) * 0.01)
        np.testing.assert_allclose(r.hand_position[i][0, :2], arm_suite.START_HAND, atol=1e-9)
        np.testing.assert_allclose(r.speed[i], np.linalg.norm(r.hand_velocity[i], axis=1))
        assert r.speed[i][0] == 0.0
        # Noise-free model: the muscles receive the command (zero at reset).
        np.testing.assert_allclose(r.muscle_command[i][1:], 0.3)
        np.testing.assert_array_equal(r.muscle_command[i][0], 0.0)
        assert np.all((r.muscle_activation[i] >= 0) & (r.muscle_activation[i] <= 1))
    np.testing.assert_allclose(r.target, np.tile(arm_suite.EVALUATION_TARGET, (3, 1)))
    assert not r.success.any()
    np.testing.assert_allclose(r.movement_time, 0.2)
    # Batched: one call per lockstep step, at most batch_size rows.
    assert max(n for n, _ in policy.calls) == 2 and len(policy.calls) == 40


def test_batching_matches_batch_size_one():
    policy = FeedbackPolicy()
    for env_name in ("baseline_pos_id2", "hybrid_pos_id2"):
        batched = rollouts_lib.collect_rollouts(
            env_name, policy, num_rollouts=5, batch_size=3, time_limit=0.3
        )
        single = rollouts_lib.collect_rollouts(
            env_name, policy, num_rollouts=5, batch_size=1, time_limit=0.3
        )
        # Rollout i is seeded by (seed, i) alone: even the noisy model is batch independent.
        _assert_same(batched, single)
    # Noise-free and deterministic: every rollout is the same.
    r = rollouts_lib.collect_rollouts(
        "baseline_pos_id2", policy, num_rollouts=3, batch_size=3, time_limit=0.3
    )
    for i in (1, 2):
        np.testing.assert_array_equal(r.hand_position[i], r.hand_position[0])


def test_noise_models_give_differing_rollouts_reproducibly():
    policy = ConstantPolicy(np.full(6, 0.4))
    for env_name in ("execution_noise_pos_id2", "hybrid_pos_vel_id3"):
        r = rollouts_lib.collect_rollouts(
            env_name, policy, num_rollouts=3, batch_size=3, time_limit=0.2, seed=1
        )
        assert not np.allclose(r.hand_position[0], r.hand_position[1])
        assert not np.allclose(r.muscle_command[1][1:], 0.4)  # the muscles got noisy commands
        assert np.all((r.muscle_command[1] >= 0) & (r.muscle_command[1] <= 1))
        again = rollouts_lib.collect_rollouts(
            env_name, policy, num_rollouts=3, batch_size=2, time_limit=0.2, seed=1
        )
        _assert_same(r, again)
        other = rollouts_lib.collect_rollouts(
            env_name, policy, num_rollouts=1, time_limit=0.2, seed=2
        )
        assert not np.allclose(other.hand_position[0], r.hand_position[0])


def test_sampling_uses_a_seeded_generator():
    policy = FeedbackPolicy()
    a = rollouts_lib.collect_rollouts(
        "baseline_pos_id2", policy, num_rollouts=2, deterministic=False, time_limit=0.1, seed=3
    )
    b = rollouts_lib.collect_rollouts(
        "baseline_pos_id2", policy, num_rollouts=2, deterministic=False, time_limit=0.1, seed=3
    )
    _assert_same(a, b)
    assert not np.allclose(a.hand_position[0], a.hand_position[1])
    assert not a.deterministic


def test_movement_time_is_length_times_control_step_for_successes(tmp_path):
    r = rollouts_lib.collect_rollouts(
        "hybrid_pos_id2",
        ConstantPolicy(REACHING_COMMAND),
        num_rollouts=6,
        batch_size=4,
        time_limit=1.0,
    )
    assert r.success.sum() >= 3
    for i in np.nonzero(r.success)[0]:
        assert r.lengths[i] < 101  # terminated before the time limit
        assert math.isclose(r.movement_time[i], (r.lengths[i] - 1) * 0.01)
        hand = r.hand_position[i][-1, :2]
        assert np.linalg.norm(
            hand - np.asarray(arm_suite.EVALUATION_TARGET)[:2]
        ) <= arm_suite.tolerance_for_index(2)
    assert len(set(r.lengths[r.success].tolist())) > 1  # noise varies the success time
    path = r.save(tmp_path / "r.npz")
    loaded = rollouts_lib.Rollouts.load(path)
    _assert_same(r, loaded, exact=False)
    np.testing.assert_array_equal(loaded.seeds, r.seeds)
    assert loaded.env_name == "hybrid_pos_id2" and loaded.dt == 0.01


def test_reach_time_is_the_movement_time_of_a_position_only_task():
    # A pos task ends at the hand's first entry into the disc, so nothing is spent stopping
    # in it: reach time and movement time agree rollout by rollout.
    r = rollouts_lib.collect_rollouts(
        "hybrid_pos_id2", ConstantPolicy(REACHING_COMMAND), num_rollouts=6, time_limit=1.0
    )
    assert r.success.sum() >= 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results, _ = evaluate.evaluate_rollouts(r, target_radius=arm_suite.tolerance_for_index(2))
        unknown, _ = evaluate.evaluate_rollouts(r)
    assert results["reach_time"] == pytest.approx(results["movement_time"])
    assert results["reach_time_std"] == pytest.approx(results["movement_time_std"])
    assert results["movement_time_std"] > 0  # the rollouts differ, so the match is not trivial
    assert math.isnan(unknown["reach_time"])  # without the cell's tolerance there is no disc


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_rollouts"):
        rollouts_lib.collect_rollouts("baseline_pos_id2", ConstantPolicy(np.zeros(6)), 0)

    class Wrong(ConstantPolicy):
        obs_dim = 7

    with pytest.raises(ValueError, match="observations"):
        rollouts_lib.collect_rollouts("baseline_pos_id2", Wrong(np.zeros(6)), 1)


def test_render_rollout_video(tmp_path):
    path = rollouts_lib.render_rollout_video(
        "baseline_pos_id2",
        ConstantPolicy(np.full(6, 0.3)),
        tmp_path / "v.gif",
        width=48,
        height=32,
        max_steps=4,
    )
    assert os.path.getsize(path) > 100


def test_evaluate_rollouts_degenerate_inputs():
    policy = ConstantPolicy(REACHING_COMMAND)
    # Identical rollouts (noise-free, deterministic), all successful.
    r = rollouts_lib.collect_rollouts("baseline_pos_id2", policy, num_rollouts=3, time_limit=1)
    with pytest.warns(evaluate.EvaluationWarning, match="identical"):
        results, arrays = evaluate.evaluate_rollouts(r)
    assert results["num_kept"] == 3 and results["success_rate"] == 1.0
    assert results["movement_time"] == pytest.approx(r.movement_time[0])
    assert results["movement_time_std"] == 0.0
    assert math.isfinite(results["p_line"])
    assert arrays["mean_hand_position"].shape == (100, 3)
    # Identical up to the rounding of a batched float32 policy: the filter keeps them all.
    for i in range(3):
        r.hand_position[i] = r.hand_position[i] + i * 1e-9
        r.speed[i] = r.speed[i] * (1 + i * 1e-9)
    with pytest.warns(evaluate.EvaluationWarning, match="identical"):
        results, _ = evaluate.evaluate_rollouts(r)
    assert results["num_kept"] == 3
    # A single rollout that never succeeds.
    r = rollouts_lib.collect_rollouts(
        "hybrid_pos_id2", ConstantPolicy(np.zeros(6)), num_rollouts=1, time_limit=0.1
    )
    with pytest.warns(evaluate.EvaluationWarning) as record:
        results, _ = evaluate.evaluate_rollouts(r, num_points=20)
    messages = " ".join(str(w.message) for w in record)
    assert "single rollout" in messages and "no rollout" in messages
    assert math.isnan(results["movement_time"]) and results["num_kept"] == 1


@pytest.fixture(scope="module")
def tiny_workdir(tmp_path_factory):
    """A tiny-preset workdir (agents.workdir's config.json) holding an untrained actor in the
    policy.npz layout of agents.policy.save_policy (random 16x16 weights: a valid policy that
    never reaches the target). Training it for real takes ~20 s."""
    from agents import workdir as workdir_lib

    workdir = str(tmp_path_factory.mktemp("tiny_run"))
    workdir_lib.resolve_run(workdir, env="hybrid_pos_vel_id3", preset="tiny")
    rng = np.random.default_rng(0)
    n = arm_suite.POLICY_SIZE
    arrays = {
        "obs_mean": np.zeros(n, np.float32),
        "obs_std": np.ones(n, np.float32),
        "std_min": np.float32(1e-4),
        "std_max": np.float32(1.0),
        "steps": np.int64(0),
    }
    for i, (a, b) in enumerate(((n, 16), (16, 16))):
        arrays[f"hidden_{i}_w"] = (0.3 * rng.standard_normal((a, b))).astype(np.float32)
        arrays[f"hidden_{i}_b"] = np.zeros(b, np.float32)
    for head in ("mean", "std"):
        arrays[f"{head}_w"] = (0.3 * rng.standard_normal((16, 6))).astype(np.float32)
        arrays[f"{head}_b"] = np.zeros(6, np.float32)
    np.savez(os.path.join(workdir, "policy.npz"), **arrays)
    return workdir


def _strict_json(path):
    def reject(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    with open(path) as f:
        return json.load(f, parse_constant=reject)


@pytest.mark.slow
def test_evaluate_workdir_writes_metrics_and_figures(tiny_workdir):
    with pytest.warns(evaluate.EvaluationWarning, match="no rollout"):
        result = evaluate.evaluate_workdir(
            tiny_workdir, num_rollouts=20, video=False, progress=False
        )
    out = os.path.join(tiny_workdir, "evaluation")
    data = _strict_json(os.path.join(out, "metrics.json"))
    assert (data["model"], data["requirement"], data["index_of_difficulty"]) == (
        "hybrid",
        "pos_vel",
        3,
    )
    assert data["env"] == "hybrid_pos_vel_id3"
    # No machine's path in the record: the run folder's name and relative file names.
    assert data["workdir"] == os.path.basename(tiny_workdir)
    assert data["files"]["metrics"] == os.path.join("evaluation", "metrics.json")
    assert not any(os.path.isabs(p) for p in data["files"].values())
    assert data["num_rollouts"] == 20 and 1 <= data["num_kept"] <= 20
    assert data["success_rate"] == 0.0 and data["num_successful"] == 0
    assert data["movement_time"] is None and math.isnan(result["movement_time"])
    assert any("movement_time" in note for note in data["notes"])
    assert data["u_triphasic"] in (0, 1)
    assert data["u_triphasic_slopes"] in (0, 1)
    assert 0 <= data["u_triphasic_rollout_fraction"] <= 1
    assert set(data["u_triphasic_rollout_fraction_per_pair"]) == {"S", "B", "E"}
    assert set(data["u_triphasic_third_phase"]) == {"S", "B", "E"}
    assert data["hand_speed_peak_mean"] <= data["hand_speed_peak_max"]
    assert data["hand_acceleration_peak_mean"] <= data["hand_acceleration_peak_max"]
    profiles = evaluate.load_profiles(tiny_workdir)
    assert profiles["mean_speed"].shape == (100,) and profiles["mean_activation"].shape == (100, 6)
    assert profiles["movement_time"].shape == (0,)  # no rollout succeeded
    assert set(data["u_triphasic_per_pair"]) == {"S", "B", "E"}
    assert set(data["u_triphasic_sequence"]) == {"S", "B", "E"}
    for name, label in data["u_triphasic_sequence"].items():
        n = data["u_triphasic_phases"][name]
        assert label == ("none" if n == 0 else label) and isinstance(label, str)
        assert data["u_triphasic_per_pair"][name] == (3 <= n <= 4)
    fit = data["v_bell_fit"]
    assert fit["threshold_speed"] == pytest.approx(0.1 * fit["v_peak"])
    margin = min(
        fit["threshold_speed"] - fit["dip_before"], fit["threshold_speed"] - fit["dip_after"]
    )
    assert data["v_bell_margin"] == pytest.approx(margin)
    assert (data["v_bell"] is not None) == (margin >= 0)
    for key in ("p_line", "v_bell"):
        assert data[key] is None or isinstance(data[key], float)
    loaded = evaluate.load_metrics(tiny_workdir)
    assert math.isnan(loaded["movement_time"])
    for name in ("hand_paths", "velocity_profiles", "muscle_patterns"):
        with open(os.path.join(out, f"{name}.png"), "rb") as f:
            png = f.read()
        assert len(png) > 1000 and png[:8] == PNG_MAGIC, name
    assert "hybrid ID3" in open(os.path.join(out, "table.md")).read()
    assert os.path.exists(os.path.join(out, "table.csv"))
    assert not os.path.exists(os.path.join(out, "rollout.gif"))
    r = rollouts_lib.Rollouts.load(os.path.join(out, "rollouts.npz"))
    assert r.num_rollouts == 20


def test_cli_error_for_workdir_without_policy(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "analysis.evaluate",
            "--workdir",
            str(tmp_path),
            "--rollouts",
            "2",
            "--novideo",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "error" in proc.stderr and "policy" in proc.stderr


def test_r_f_values_is_table_ones_r_f():
    """table.r_f_values is the project's one R_F per model x requirement (Table I's row and
    finding (d)): over the IDs with a finite movement time, absent below 3 such IDs."""
    from analysis import table

    cells = [
        dict(
            model="hybrid",
            requirement="pos_vel",
            index_of_difficulty=k,
            movement_time=0.2 + 0.1 * k,
        )
        for k in (2, 3, 4, 5)
    ]
    cells += [
        dict(model="baseline", requirement="pos", index_of_difficulty=2, movement_time=None),
        dict(
            model="baseline", requirement="pos", index_of_difficulty=3, movement_time=float("nan")
        ),
        dict(model="baseline", requirement="pos", index_of_difficulty=4, movement_time=0.5),
    ]
    out = table.r_f_values(cells)
    assert out == {("hybrid", "pos_vel"): pytest.approx(1.0)}
    text, notes = table.format_cells(cells)
    assert text[("R_F", "pos_vel", "hybrid", "all")].startswith("1.000 (")
    assert ("R_F", "pos", "baseline", "all") not in text and any(
        "baseline, pos" in n for n in notes
    )


def test_lockstep_loop_runs_every_episode_once():
    """agents.episodes.run_lockstep (the loop of collect_rollouts and of greedy evaluation):
    episodes start in order, one at a time per environment, an ended episode's environment
    starts the next pending one at once, and each step gets one batched act call."""
    from agents import episodes

    lengths = [3, 1, 4, 1, 5]  # steps of episode i

    class Env:
        def __init__(self):
            self.episode, self.t = None, 0

        def step(self, action):
            self.t += 1
            assert action == (self.episode, self.t - 1)
            return types.SimpleNamespace(last=lambda: self.t == lengths[self.episode])

    envs = [Env(), Env()]
    begun, acted, ended = [], [], []

    def begin(e, episode):
        envs[e].episode, envs[e].t = episode, 0
        begun.append((e, episode))

    def act(active):
        acted.append(list(active))
        return [(envs[e].episode, envs[e].t) for e in active]

    def on_step(e, ts):
        if ts.last():
            ended.append(envs[e].episode)

    episodes.run_lockstep(envs, len(lengths), begin, act, on_step)
    assert begun == [(0, 0), (1, 1), (1, 2), (0, 3), (0, 4)]
    assert sorted(ended) == list(range(len(lengths)))
    assert sum(len(a) for a in acted) == sum(lengths)
    assert acted[:2] == [[0, 1], [0, 1]]


def test_evaluation_video_is_large_and_labelled(tmp_path):
    from PIL import Image

    path = evaluate.render_video(
        "baseline_pos_id2", ConstantPolicy(np.full(6, 0.3)), tmp_path / "v.gif", max_steps=4
    )
    with Image.open(path) as im:
        assert im.size == (480, 360)
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")))
    assert len(frames) == 3  # steps 0, 2, 4: every second control step at 50 fps
    # the label box: near-black background behind white text in the top-left corner
    corner = frames[0][:24, :200].reshape(-1, 3)
    assert (corner.max(axis=1) < 40).mean() > 0.3 and (corner.min(axis=1) > 200).any()
    assert not np.array_equal(frames[0][:24, :200], frames[-1][:24, :200])  # the time moves


def test_ensure_headless_gl_choices():
    from arm_suite import render

    def have(*names):
        return lambda name: name in names

    env = {}
    assert render.ensure_headless_gl(env, have("EGL", "OSMesa")) == "egl" and env == {
        "MUJOCO_GL": "egl"
    }
    env = {}
    assert render.ensure_headless_gl(env, have("OSMesa")) == "osmesa"
    env = {"MUJOCO_GL": "glfw"}  # the user's choice wins
    assert render.ensure_headless_gl(env, have("EGL")) == "glfw" and env["MUJOCO_GL"] == "glfw"
    env = {"DISPLAY": ":0"}  # a display: dm_control's own default stays
    assert render.ensure_headless_gl(env, have("EGL")) == "" and "MUJOCO_GL" not in env
    env = {}
    assert render.ensure_headless_gl(env, have()) == "" and env == {}


def test_headless_import_prints_no_glfw_error():
    import subprocess
    import sys

    # arm_suite/render.py loaded by path (importing arm_suite would import dm_control first)
    code = (
        "import importlib.util, os\n"
        f"spec = importlib.util.spec_from_file_location('r', {os.path.abspath(render_path())!r})\n"
        "r = importlib.util.module_from_spec(spec); spec.loader.exec_module(r)\n"
        "print(r.ensure_headless_gl())\n"
        "from dm_control import mujoco\n"
        "print(os.environ['MUJOCO_GL'])\n"
    )
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")
    }
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "GLFW" not in out.stderr and out.stdout.split() == ["egl", "egl"]
    env["MUJOCO_GL"] = "osmesa"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.split()[0] == "osmesa"  # kept (dm_control may then lack OSMesa here)


def render_path():
    return os.path.join(os.path.dirname(arm_suite.__file__), "render.py")


def test_triphasic_reading_per_rollout_counts_rollouts_and_pairs():
    from tests.test_metrics import ROBUST_PATTERNS

    tri, bi = ROBUST_PATTERNS["triphasic"], ROBUST_PATTERNS["biphasic"]
    col = {m: i for i, m in enumerate(arm_suite.MUSCLES)}

    def rollout(shoulder, elbow):
        a = np.zeros((tri[0].size, 6))
        a[:, col["SF"]], a[:, col["SE"]] = shoulder[:2]
        a[:, col["EF"]], a[:, col["EE"]] = elbow[:2]
        return a

    # Shoulder triphasic in 3 of 4 rollouts, elbow in 1 of 4: the cell's score is 3/4.
    acts = np.stack([rollout(tri, bi), rollout(tri, tri), rollout(tri, bi), rollout(bi, bi)])
    reading = evaluate._triphasic_per_rollout(acts)
    assert reading["score"] == pytest.approx(0.75)
    assert reading["pairs"] == pytest.approx({"S": 0.75, "E": 0.25, "B": 0.0})
    # Identical rollouts are read once, with the same answer.
    same = evaluate._triphasic_per_rollout(np.stack([rollout(tri, bi)] * 3))
    assert same == dict(score=1.0, pairs={"S": 1.0, "B": 0.0, "E": 0.0})


def test_profile_shape_readings_on_known_profiles():
    from analysis import metrics

    t = np.linspace(0, 1, 101)
    bell = np.exp(-((t - 0.5) ** 2) / (2 * 0.12**2))
    early = np.where(t < 0.3, np.exp(-((t - 0.3) ** 2) / (2 * 0.06**2)), 0)
    early = early + np.where(t >= 0.3, np.exp(-((t - 0.3) ** 2) / (2 * 0.2**2)), 0)
    shape_bell = evaluate._profile_shape(bell, metrics.fit_gaussian_profile(bell, 0.01), 101)
    shape_early = evaluate._profile_shape(early, metrics.fit_gaussian_profile(early, 0.01), 101)
    assert abs(shape_bell["v_skewness"]) < 1e-6 and shape_early["v_skewness"] > 0.2
    assert shape_bell["v_bell_misfit_left"] < 1e-3 and shape_bell["v_bell_misfit_right"] < 1e-3
    # The skewed profile: a steep rise fitted by a symmetric Gaussian misfits both flanks.
    assert shape_early["v_bell_misfit_left"] > 0.01 and shape_early["v_bell_misfit_right"] > 0.01


def test_third_phase_duration_of_a_triphasic_pair():
    from analysis import metrics
    from tests.test_metrics import ROBUST_PATTERNS

    a, b, _ = ROBUST_PATTERNS["triphasic"]
    pattern = metrics.phase_changes(a, b)
    duration = evaluate._third_phase(pattern, a.size)
    assert duration == pytest.approx((a.size - 1 - pattern.change_indices[1]) / (a.size - 1))
    assert 0.2 < duration < 0.6  # the closing burst at 0.75 of a 0-1 movement
