"""Trained policies outside training: `save_policy` (called at every checkpoint) and
`load_policy(workdir)`, a numpy callable for analysis (no JAX needed to act)."""

import os
import zipfile

import numpy as np

from agents import files
from agents.environments import ActionMap
from agents.mpo import acting
from agents.workdir import CONFIG_FILE, POLICY_FILE, load_config

SNAPSHOT_DIR = "snapshots"  # policies kept along the run (TrainConfig.snapshot_every)


def snapshot_path(workdir, step):
    """Where the policy of training step `step` (env steps) is kept."""
    return os.path.join(os.fspath(workdir), SNAPSHOT_DIR, f"policy_{int(step):010d}.npz")


def snapshot_steps(workdir):
    """The training steps (env steps, ascending) whose policies `workdir` keeps as snapshots."""
    folder = os.path.join(os.fspath(workdir), SNAPSHOT_DIR)
    if not os.path.isdir(folder):
        return []
    steps = []
    for name in os.listdir(folder):
        stem = name[len("policy_") : -len(".npz")]
        if name.startswith("policy_") and name.endswith(".npz") and stem.isdigit():
            steps.append(int(stem))
    return sorted(steps)


def save_policy(path, trainer):
    """Writes the trainer's current actor and observation statistics atomically."""
    actor = trainer._actor
    arrays = {
        "obs_mean": trainer.normalizer.mean,
        "obs_std": trainer.normalizer.std,
        "std_min": np.float32(trainer.config.mpo.std_min),
        "std_max": np.float32(trainer.config.mpo.std_max),
        "steps": np.int64(trainer.steps),
        "action_minimum": trainer.interface.action_map.minimum,
        "action_maximum": trainer.interface.action_map.maximum,
    }
    for i, (w, b) in enumerate(actor["hidden"]):
        arrays[f"hidden_{i}_w"], arrays[f"hidden_{i}_b"] = w, b
    for head in ("mean", "std"):
        arrays[f"{head}_w"], arrays[f"{head}_b"] = actor[head]
    files.write_npz_atomic(path, arrays)


class LoadedPolicy:
    """A trained actor: `policy(obs (N, obs_dim), deterministic=True, rng=None) -> (N, A)`
    environment actions in the action spec's [minimum, maximum] (arm_suite: muscle commands in
    [0, 1]). `obs` is the environment's policy observation
    (`agents.environments.get(env_name).interface(env).observation`; for arm_suite also
    `arm_suite.policy_observation`). `deterministic` acts with the run's `greedy_action` (the
    Gaussian mean, or the mean of the executed clipped action: `agents.mpo.acting.greedy`);
    otherwise samples with `rng` (a np.random.Generator)."""

    def __init__(self, arrays, env_name, seed, steps, greedy_action="mean"):
        hidden, i = [], 0
        while f"hidden_{i}_w" in arrays:
            hidden.append((arrays[f"hidden_{i}_w"], arrays[f"hidden_{i}_b"]))
            i += 1
        self._params = {
            "hidden": hidden,
            "mean": (arrays["mean_w"], arrays["mean_b"]),
            "std": (arrays["std_w"], arrays["std_b"]),
        }
        self._obs_mean, self._obs_std = arrays["obs_mean"], arrays["obs_std"]
        self._std_range = (float(arrays["std_min"]), float(arrays["std_max"]))
        self.env_name, self.seed, self.steps = env_name, seed, steps
        self.greedy_action = acting.check_greedy_action(greedy_action)
        self.obs_dim = int(self._obs_mean.shape[0])
        self.action_dim = int(self._params["mean"][1].shape[0])
        # Policies saved before the bounds were recorded all come from arm_suite's [0, 1] box.
        self.action_map = ActionMap(
            arrays.get("action_minimum", np.zeros(self.action_dim)),
            arrays.get("action_maximum", np.ones(self.action_dim)),
        )

    def mean_std(self, obs):
        """Gaussian (mean, std) in agent space [-1, 1], each (N, A)."""
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"obs must have shape (N, {self.obs_dim}), got {obs.shape}")
        return acting.policy_mean_std(
            self._params, self._obs_mean, self._obs_std, obs, *self._std_range
        )

    def __call__(self, obs, deterministic=True, rng=None):
        mean, std = self.mean_std(obs)
        if deterministic:
            return self.action_map(acting.greedy(mean, std, self.greedy_action))
        if rng is None:
            raise ValueError("sampling (deterministic=False) needs rng, a np.random.Generator")
        return self.action_map(acting.sample(mean, std, rng))


def load_policy(workdir, greedy_action=None, step=None):
    """The latest saved policy of the run in `workdir` (see `agents.workdir`), or with `step`
    the snapshot kept at that training step (env steps; `snapshot_steps` lists them). Its
    deterministic action is the run's `greedy_action` (runs that predate the setting: 'mean'),
    or `greedy_action` if given."""
    if greedy_action is not None:  # checked here: inside the try below it would read as corruption
        acting.check_greedy_action(greedy_action)
    config_path = os.path.join(workdir, CONFIG_FILE)
    if step is None:
        path = os.path.join(workdir, POLICY_FILE)
    else:
        path = snapshot_path(workdir, step)
        if not os.path.exists(path):
            kept = snapshot_steps(workdir)
            raise FileNotFoundError(
                f"{workdir} keeps no policy snapshot of step {step}; kept steps: "
                + (
                    ", ".join(map(str, kept))
                    if kept
                    else "none (train with --set snapshot_every=N)"
                )
            )
    if not os.path.exists(path) or not os.path.exists(config_path):
        raise FileNotFoundError(
            f"{workdir} holds no trained policy ({POLICY_FILE} and "
            f"{CONFIG_FILE} are written by agents.train at each checkpoint)"
        )
    try:
        run = load_config(workdir)
        env_name, seed = run["env"], run["seed"]
        saved_greedy = run.get("config", {}).get("greedy_action", "mean")
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as e:
        raise UnreadableRunFile(f"{config_path} is unreadable ({type(e).__name__}: {e})") from None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        policy = LoadedPolicy(
            arrays, env_name, seed, int(arrays["steps"]), greedy_action or saved_greedy
        )
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
        raise UnreadableRunFile(
            f"{path} is truncated or corrupted ({type(e).__name__}: {e}); agents.train "
            "rewrites it with every checkpoint"
        ) from None
    return policy


class UnreadableRunFile(ValueError):
    """A run file (policy.npz, config.json) exists but cannot be read."""
