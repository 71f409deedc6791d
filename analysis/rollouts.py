"""Evaluation rollouts of one agent towards the paper's fixed target, batched.

  rollouts = collect_rollouts('hybrid_pos_vel_id3', agents.load_policy(workdir),
                              num_rollouts=1000)
  rollouts.save('rollouts.npz'); Rollouts.load('rollouts.npz')

``collect_rollouts`` runs ``batch_size`` flat-observation environments (``evaluation=True``: every
episode reaches for ``arm_suite.EVALUATION_TARGET`` from ``arm_suite.START_HAND``) in lockstep
and calls the policy once per control step on the stacked observations of the rollouts still
running; an environment whose rollout ends starts the next pending rollout at once (the loop is
`agents.episodes.run_lockstep`).

Reproducibility (choices, see docs/design.md, "Analysis"):
- Rollout ``i`` re-seeds its environment's random state with ``rollout_seed(seed, i)`` before its
  reset, so the execution noise of rollout ``i`` depends only on (seed, i), never on the batch
  size or on which environment ran it.
- ``deterministic=True`` acts with the policy mean.  On a noise-free model (baseline,
  optimality_principles) the arm is deterministic too, so all rollouts are then identical; only
  the execution-noise models (execution_noise, hybrid) vary across rollouts.  "Identical" is up
  to float rounding: the policy's float32 matrix products can round a row differently with the
  batch composition (BLAS blocking), so identical inputs may differ by ~1e-9 in a command and
  ~1e-8 m in the hand path; the same holds between batch sizes.
- ``deterministic=False`` samples actions with one ``np.random.default_rng(seed)`` shared by the
  batch (one policy call per step), so sampled rollouts depend on ``batch_size``; deterministic
  ones do not.

Each rollout holds every control step including the initial state (T = episode length + 1
samples, 301 for a 3 s time limit without success).  The movement time is the episode length
times the control step (0.01 s); for a successful rollout that is the time of success (the
episode terminates at the first successful step), for a failed one the time limit.
"""

import dataclasses
import os
import sys
from typing import Callable, Dict, List, Optional

# Rendering's GL backend is chosen by arm_suite's import (EGL, else OSMesa, unless the user
# set MUJOCO_GL), before its dm_control import.
import numpy as np  # noqa: E402

import arm_suite  # noqa: E402
from agents import episodes  # noqa: E402

__all__ = ["Rollouts", "collect_rollouts", "rollout_seed", "render_rollout_video", "SIGNALS"]

SIGNALS = (
    "time",
    "hand_position",
    "hand_velocity",
    "speed",
    "joint_position",
    "muscle_command",
    "muscle_activation",
)
"""Per-step arrays of a `Rollouts`, each a list of N arrays with leading dim T_i."""

_SIGNAL_WIDTH = {
    "time": None,
    "hand_position": 3,
    "hand_velocity": 3,
    "speed": None,
    "joint_position": 2,
    "muscle_command": 6,
    "muscle_activation": 6,
}


def rollout_seed(seed: int, index: int) -> int:
    """The environment seed (uint32) of rollout `index` of a collection seeded with `seed`."""
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(index)]).generate_state(1)[0])


@dataclasses.dataclass
class Rollouts:
    """N evaluation rollouts of one agent; rollouts differ in length T_i.

    Attributes (per rollout i, T_i samples, the first at reset):
      time: (T_i,) s, k * dt.
      hand_position, hand_velocity: (T_i, 3) m, m/s (model frame: +x down, +y forward).
      speed: (T_i,) m/s, |hand_velocity|.
      joint_position: (T_i, 2) rad (shoulder, elbow).
      muscle_command: (T_i, 6) the command the muscles received (after execution noise and
        clipping; the 'muscle_command' signal), order `arm_suite.MUSCLES`.
      muscle_activation: (T_i, 6).
      success: (N,) bool.  movement_time: (N,) s = (T_i - 1) * dt (the success time for a
        success, the time limit otherwise).
      target: (N, 3) m, the goal each rollout reached for.  seeds: (N,) environment seeds.
      env_name, dt (s), seed, deterministic: how they were collected.
    """

    env_name: str
    time: List[np.ndarray]
    hand_position: List[np.ndarray]
    hand_velocity: List[np.ndarray]
    speed: List[np.ndarray]
    joint_position: List[np.ndarray]
    muscle_command: List[np.ndarray]
    muscle_activation: List[np.ndarray]
    success: np.ndarray
    movement_time: np.ndarray
    target: np.ndarray
    seeds: np.ndarray
    dt: float = 0.01
    seed: int = 0
    deterministic: bool = True

    def __len__(self):
        return len(self.success)

    @property
    def num_rollouts(self) -> int:
        return len(self.success)

    @property
    def lengths(self) -> np.ndarray:
        """(N,) samples per rollout (episode length + 1)."""
        return np.array([len(t) for t in self.time], dtype=np.int64)

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.success)) if len(self.success) else float("nan")

    def save(self, path, dtype=np.float32):
        """Writes a compressed .npz (ragged signals concatenated, with `lengths`).

        Signals are stored as `dtype` (default float32: ~1e-7 relative precision, half the size of
        float64); `load` returns float64.  No pickled objects.
        """
        arrays = {
            name: np.concatenate(getattr(self, name), axis=0).astype(dtype)
            if len(self)
            else np.zeros((0,) + ((_SIGNAL_WIDTH[name],) if _SIGNAL_WIDTH[name] else ()), dtype)
            for name in SIGNALS
        }
        np.savez_compressed(
            path,
            lengths=self.lengths,
            success=np.asarray(self.success, bool),
            movement_time=np.asarray(self.movement_time, np.float64),
            target=np.asarray(self.target, np.float64).reshape(-1, 3),
            seeds=np.asarray(self.seeds, np.int64),
            env_name=np.array(self.env_name),
            dt=np.float64(self.dt),
            collection_seed=np.int64(self.seed),
            deterministic=np.bool_(self.deterministic),
            **arrays,
        )
        return path

    @classmethod
    def load(cls, path) -> "Rollouts":
        with np.load(path, allow_pickle=False) as data:
            splits = np.cumsum(data["lengths"])[:-1]
            signals = {
                name: [np.asarray(a, np.float64) for a in np.split(data[name], splits)]
                if len(data["lengths"])
                else []
                for name in SIGNALS
            }
            return cls(
                env_name=str(data["env_name"]),
                success=data["success"].astype(bool),
                movement_time=data["movement_time"],
                target=data["target"],
                seeds=data["seeds"],
                dt=float(data["dt"]),
                seed=int(data["collection_seed"]),
                deterministic=bool(data["deterministic"]),
                **signals,
            )


def _max_samples(env) -> int:
    """Samples of a rollout that runs to the time limit (301 for 3 s), plus slack."""
    limit = getattr(env, "_time_limit", float("inf"))  # composer's (slightly shortened) limit
    dt = env.control_timestep()
    if not np.isfinite(limit):
        return 1024
    return int(np.ceil(limit / dt)) + 2


def collect_rollouts(
    env_name: str,
    policy: Callable,
    num_rollouts: int = 1000,
    seed: int = 0,
    deterministic: bool = True,
    batch_size: int = 50,
    progress: bool = False,
    time_limit: Optional[float] = None,
    env_overrides: Optional[Dict] = None,
) -> Rollouts:
    """Runs `num_rollouts` evaluation episodes of `policy` on `env_name`, batched.

    Args:
      env_name: one of `arm_suite.ALL`.
      policy: callable(obs (n, obs_dim) float32, deterministic=bool, rng=Generator or None)
        -> (n, 6) muscle commands in [0, 1] (an `agents.LoadedPolicy`); obs is
        `arm_suite.policy_observation` of the flat signals.  If it has `obs_dim` it must equal
        `arm_suite.POLICY_SIZE`.
      num_rollouts: N >= 1.
      seed: derives every rollout's environment seed (`rollout_seed`) and the sampling rng.
      deterministic: act with the policy mean (see the module docstring for what that implies).
      batch_size: environments stepped in lockstep (the policy sees up to this many rows).
      progress: show a tqdm bar over finished rollouts (on stderr).
      time_limit: episode limit in s (default arm_suite's 3 s).
      env_overrides: extra `arm_suite.load` overrides (e.g. position_tolerance), for tests.

    Returns:
      Rollouts, in rollout-index order (independent of batch_size).
    """
    num_rollouts, batch_size = int(num_rollouts), int(batch_size)
    if num_rollouts < 1:
        raise ValueError(f"num_rollouts must be >= 1, got {num_rollouts}")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    obs_dim = getattr(policy, "obs_dim", None)
    if obs_dim is not None and int(obs_dim) != arm_suite.POLICY_SIZE:
        raise ValueError(
            f"the policy takes {obs_dim} observations, arm_suite gives {arm_suite.POLICY_SIZE}"
        )
    overrides = dict(env_overrides or {})
    overrides.update(evaluation=True, observation_mode="flat")
    if time_limit is not None:
        overrides["time_limit"] = time_limit
    num_envs = min(batch_size, num_rollouts)
    envs = [
        arm_suite.load(env_name, seed=rollout_seed(seed, i), **overrides) for i in range(num_envs)
    ]
    rng = None if deterministic else np.random.default_rng(seed)
    dt = float(envs[0].control_timestep())
    capacity = _max_samples(envs[0])
    policy_size = arm_suite.POLICY_SIZE
    sl = arm_suite.SIGNAL_SLICES
    size = arm_suite.SIGNALS_SIZE

    buffers = np.empty((num_envs, capacity, size))  # the flat signals of each running rollout
    steps = [0] * num_envs  # samples written so far (Python ints: cheaper in the loop)
    current = np.empty((num_envs, size))  # the latest signals of each environment
    rollout_of = [-1] * num_envs
    results: List[Optional[dict]] = [None] * num_rollouts
    seeds = np.array([rollout_seed(seed, i) for i in range(num_rollouts)], np.int64)

    bar = None
    if progress:
        from tqdm import tqdm  # deferred: only interactive runs draw a bar

        bar = tqdm(total=num_rollouts, unit="rollout", dynamic_ncols=True, file=sys.stderr)

    def start(e, index):
        env = envs[e]
        env.random_state.seed(int(seeds[index]))
        signals = env.reset().observation["signals"]
        buffers[e, 0] = signals
        current[e] = signals
        steps[e] = 1
        rollout_of[e] = index

    def finish(e, success):
        n = steps[e]
        record = buffers[e, :n]
        velocity = record[:, sl["hand_velocity"]].copy()
        results[rollout_of[e]] = dict(
            time=np.arange(n) * dt,
            hand_position=record[:, sl["hand_position"]].copy(),
            hand_velocity=velocity,
            speed=np.sqrt(np.einsum("ij,ij->i", velocity, velocity)),
            joint_position=record[:, sl["joint_position"]].copy(),
            muscle_command=record[:, sl["muscle_command"]].copy(),
            muscle_activation=record[:, sl["muscle_activation"]].copy(),
            success=bool(success),
            movement_time=(n - 1) * dt,
            target=record[0, sl["goal_position"]].copy(),
        )
        rollout_of[e] = -1
        if bar is not None:
            bar.update(1)

    def act(active):
        obs = current[active, :policy_size].astype(np.float32)
        commands = np.asarray(policy(obs, deterministic=deterministic, rng=rng), np.float64)
        if commands.shape != (len(active), 6):
            raise ValueError(
                f"the policy returned shape {commands.shape} for {len(active)} "
                "observations; expected (n, 6)"
            )
        return commands

    def on_step(e, time_step):
        nonlocal buffers, capacity
        signals = time_step.observation["signals"]
        n = steps[e]
        if n == capacity:  # a longer time limit than foreseen: grow every buffer
            buffers = np.concatenate([buffers, np.empty_like(buffers)], axis=1)
            capacity = buffers.shape[1]
        buffers[e, n] = signals
        current[e] = signals
        steps[e] = n + 1
        if time_step.last():
            finish(e, time_step.discount == 0.0)

    try:
        episodes.run_lockstep(envs, num_rollouts, start, act, on_step)
    finally:
        if bar is not None:
            bar.close()

    lists = {name: [r[name] for r in results] for name in SIGNALS}
    return Rollouts(
        env_name=env_name,
        success=np.array([r["success"] for r in results], bool),
        movement_time=np.array([r["movement_time"] for r in results]),
        target=np.stack([r["target"] for r in results]),
        seeds=seeds,
        dt=dt,
        seed=int(seed),
        deterministic=bool(deterministic),
        **lists,
    )


def render_rollout_video(
    env_name: str,
    policy: Callable,
    path,
    seed: int = 0,
    deterministic: bool = True,
    width: int = 320,
    height: int = 240,
    max_steps: Optional[int] = None,
    time_limit: Optional[float] = None,
):
    """Renders rollout 0 of `collect_rollouts(env_name, policy, seed=seed)` to a GIF.

    Needs an offscreen GL backend (EGL or OSMesa: arm_suite's import chooses one on a machine
    without a display).  Software rendering costs ~40 ms a 320x240 frame (~13 s for 301 frames).

    Args:
      path: the .gif to write.  max_steps: stop after this many control steps (None: the
        whole episode).  Others as in `collect_rollouts`.
    Returns the path.
    """
    from arm_suite import render  # deferred: only videos need imageio

    overrides = dict(evaluation=True, observation_mode="flat")
    if time_limit is not None:
        overrides["time_limit"] = time_limit
    env = arm_suite.load(env_name, seed=rollout_seed(seed, 0), **overrides)
    env.random_state.seed(rollout_seed(seed, 0))
    rng = None if deterministic else np.random.default_rng(seed)

    def act(time_step):
        obs = arm_suite.policy_observation(time_step.observation)[None]
        return np.asarray(policy(obs, deterministic=deterministic, rng=rng), np.float64)[0]

    frames = render.render_frames(env, act, num_steps=max_steps, width=width, height=height)
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    return render.write_video(frames, path)
