"""The vectorised environment loop: W dm_env environments, one actor, replay, learner.

`Trainer` owns every piece of a run's state and advances it one lockstep iteration (W env
steps) at a time; `agents.train` decides when to evaluate, log and checkpoint. Acting runs in
numpy (measured: a jitted single-state actor call costs 56-61 us, about one env step of
60-62 us); learning is one jitted
`lax.scan` round per update. Environments come from `agents.environments` (arm_suite cells,
dm_control suite tasks); this module reads only their specs through its `Interface`.
"""

import time

import jax
import numpy as np

from agents import checkpoint as ckpt
from agents import environments
from agents.config import TrainConfig
from agents.dep import DEP, DEPSchedule
from agents.mpo import acting
from agents.mpo.learning import init_learner, make_update_round, set_normalizer
from agents.mpo.normalizer import MeanStd
from agents.replay import Replay

METRIC_KEYS = (
    "critic_loss",
    "actor_loss",
    "temperature",
    "alpha_mean",
    "alpha_std",
    "policy_std",
    "q_mean",
)


def env_seed(seed, index, for_evaluation=False):
    """Distinct, reproducible seeds for training and evaluation environments."""
    return int(seed) * 10007 + (5003 if for_evaluation else 0) + index


def make_envs(env_name, seed, count, time_limit, for_evaluation=False, **overrides):
    """`count` environments of `env_name` (see `agents.environments.get`); `overrides` go to
    its factory (`arm_suite.load`, or the dm_control suite task's task_kwargs)."""
    make = environments.get(env_name).make
    return [make(env_seed(seed, i, for_evaluation), time_limit, **overrides) for i in range(count)]


class Trainer:
    """One agent's training state and its lockstep step.

    Attributes: steps (env steps over all W envs), updates (gradient steps), episodes.
    """

    def __init__(self, env_name, seed, config: TrainConfig):
        self.env_name, self.seed, self.config = env_name, int(seed), config
        mpo, w = config.mpo, config.num_envs
        self.environment = environments.get(env_name)
        if config.use_dep and not self.environment.has_dep_sensor:
            raise ValueError(
                f"use_dep=true needs a DEP sensor, and {env_name} declares none (DEP drives "
                "arm_suite's muscles from their lengths); set use_dep=false"
            )
        self.envs = make_envs(
            env_name, seed, w, config.time_limit, **self.environment.overrides("train", config)
        )
        self.interface = self.environment.interface(self.envs[0])
        self.obs_dim, self.action_dim = self.interface.obs_dim, self.interface.action_dim
        if config.use_dep and self.interface.dep_dim != self.action_dim:
            raise ValueError(
                f"DEP emits one action per sensor: {env_name}'s DEP sensor has "
                f"{self.interface.dep_dim} values for {self.action_dim} actions"
            )
        self.learner = init_learner(
            jax.random.PRNGKey(self.seed), self.obs_dim, self.action_dim, mpo
        )
        self._round = make_update_round(mpo)
        self.normalizer = MeanStd(self.obs_dim, mpo.obs_std_floor)
        self.replay = Replay(
            capacity=mpo.replay_size,
            n_step=mpo.n_step,
            discount=mpo.discount,
            obs_dim=self.obs_dim,
            act_dim=self.action_dim,
            num_envs=w,
            seed=self.seed,
        )
        self.rng = np.random.default_rng(self.seed)
        # Built even when unused, so that every run's checkpoint holds the same parts.
        self.dep = DEP(config.dep, num_envs=w, num_inputs=self.action_dim)
        self.schedule = DEPSchedule(config.dep, mpo.steps_before_batches, rng=self.rng, num_envs=w)
        self.steps = self.updates = self.episodes = self.last_update_step = 0
        self.metrics = {}
        self.timers = dict(learner=0.0, acting=0.0, simulation=0.0)
        self._actor = acting.numpy_actor_params(self.learner)
        self._reset_all()
        self._finished = []  # (return, success, length) of training episodes since the last drain

    # ----------------------------------------------------------------------------- acting
    def _observe(self, observation, i, obs, sensor):
        """Writes env i's policy observation (and DEP sensor) into rows i of obs (and sensor)."""
        obs[i] = self.interface.observation(observation)
        if sensor is not None:
            sensor[i] = self.interface.dep_sensor(observation)

    def _reset_all(self):
        w = len(self.envs)
        self._obs = np.zeros((w, self.obs_dim), np.float32)
        self._sensor = np.zeros((w, self.interface.dep_dim)) if self.config.use_dep else None
        for i, env in enumerate(self.envs):
            self._observe(env.reset().observation, i, self._obs, self._sensor)
        self._ep_return = np.zeros(len(self.envs))
        self._ep_length = np.zeros(len(self.envs), int)

    def policy(self, obs, deterministic):
        """Actions in [-1, 1] for obs (N, obs_dim) from the current actor (numpy)."""
        mean, std = acting.policy_mean_std(
            self._actor,
            self.normalizer.mean,
            self.normalizer.std,
            obs,
            self.config.mpo.std_min,
            self.config.mpo.std_max,
        )
        return mean if deterministic else acting.sample(mean, std, self.rng)

    def _act(self, obs, lengths):
        w = len(self.envs)
        if self.config.use_dep:
            dep_actions = self.dep.step(lengths)  # stepped every step so its buffers see the path
            use_dep = self.schedule.step(self.steps)
        else:
            dep_actions = None
            use_dep = np.zeros(w, bool)
        warmup = self.steps < self.config.mpo.steps_before_batches
        if use_dep.all():
            return dep_actions
        if warmup and not self.config.use_dep:
            # Tonic's warm-up
            return self.rng.uniform(-1, 1, (w, self.action_dim)).astype(np.float32)
        actions = self.policy(obs, deterministic=False)
        if use_dep.any():
            actions = np.where(use_dep[:, None], dep_actions, actions)
        return actions

    def step(self):
        """One lockstep iteration: W env steps, replay insertion, and an update round if due."""
        t0 = time.perf_counter()
        obs = self._obs
        actions = self._act(obs, self._sensor)
        commands = self.interface.action_map(actions)
        t1 = time.perf_counter()
        w = len(self.envs)
        next_obs = np.empty_like(obs)
        next_sensor = None if self._sensor is None else np.empty_like(self._sensor)
        rewards, terminated, last = np.zeros(w), np.zeros(w, bool), np.zeros(w, bool)
        reset_obs = {}
        for i, env in enumerate(self.envs):
            ts = env.step(commands[i])
            self._observe(ts.observation, i, next_obs, next_sensor)
            rewards[i] = ts.reward
            if ts.last():
                last[i], terminated[i] = True, ts.discount == 0.0
                reset_obs[i] = env.reset().observation
        t2 = time.perf_counter()
        self.replay.add(obs, actions, rewards, next_obs, terminated, last & ~terminated)
        self.normalizer.record(obs)
        self._ep_return += rewards
        self._ep_length += 1
        for i, observation in reset_obs.items():
            self._finished.append(
                (self._ep_return[i], bool(terminated[i]), int(self._ep_length[i]))
            )
            self._ep_return[i], self._ep_length[i] = 0.0, 0
            self._observe(observation, i, next_obs, next_sensor)
        self.episodes += len(reset_obs)
        self._obs, self._sensor = next_obs, next_sensor
        self.steps += w
        self.timers["acting"] += (t1 - t0) + (time.perf_counter() - t2)
        self.timers["simulation"] += t2 - t1
        mpo = self.config.mpo
        if (
            self.steps >= mpo.steps_before_batches
            and self.steps - self.last_update_step >= mpo.steps_between_batches
            and self.replay.num_sampleable() >= mpo.batch_size
        ):
            self.update()

    # ---------------------------------------------------------------------------- learning
    def update(self):
        """One round of `batch_iterations` gradient steps, then a fresh numpy actor."""
        t0 = time.perf_counter()
        mpo = self.config.mpo
        batches = self.replay.sample_many(mpo.batch_iterations, mpo.batch_size)
        self.learner, metrics = self._round(self.learner, batches)
        # Tonic refreshes the observation statistics after each round: the round just run used
        # the previous ones, and the next round and the actor see the new ones.
        self.normalizer.update()
        self.learner = set_normalizer(self.learner, self.normalizer.mean, self.normalizer.std)
        self._actor = acting.numpy_actor_params(self.learner)  # waits for the round to finish
        self.metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
        self.updates += mpo.batch_iterations
        self.last_update_step = self.steps
        self.timers["learner"] += time.perf_counter() - t0

    def drain_episodes(self):
        """Training episodes (return, success, length) finished since the last call."""
        out, self._finished = self._finished, []
        return out

    # ------------------------------------------------------------------------ evaluation
    def evaluate(self, num_episodes, envs=None, fixed_target=False):
        """Greedy (policy mean, no DEP) episodes on random training targets, or on the paper's
        fixed evaluation target if `fixed_target`.

        Returns dict(return, success (fraction, None for environments without a success
        notion), length (control steps)), means over episodes; None if `fixed_target` and the
        environment has no fixed target (only arm_suite cells have one).
        """
        if fixed_target and envs is None and not self.environment.has_fixed_target:
            return None
        if envs is None:
            attribute = "_fixed_target_envs" if fixed_target else "_eval_envs"
            if not hasattr(self, attribute):
                overrides = self.environment.overrides(
                    "fixed_target" if fixed_target else "eval", self.config
                )
                setattr(
                    self,
                    attribute,
                    make_envs(
                        self.env_name,
                        self.seed + (7919 if fixed_target else 0),
                        min(num_episodes, 10),
                        self.config.time_limit,
                        for_evaluation=True,
                        **overrides,
                    ),
                )
            envs = getattr(self, attribute)
        results = run_greedy_episodes(
            envs, lambda obs: self.policy(obs, deterministic=True), num_episodes, self.interface
        )
        returns, successes, lengths = (np.array(x, float) for x in zip(*results))
        success = successes.mean() if self.environment.has_fixed_target else None
        return {"return": returns.mean(), "success": success, "length": lengths.mean()}

    # ------------------------------------------------------------------------ checkpoints
    def state_arrays(self):
        """Everything needed to resume, as {name: ndarray} (environments restart episodes)."""
        arrays = ckpt.tree_to_arrays("learner", self.learner)
        for name, part in (
            ("normalizer", self.normalizer),
            ("replay", self.replay),
            ("dep", self.dep),
            ("schedule", self.schedule),
        ):
            arrays.update({f"{name}/{k}": np.asarray(v) for k, v in part.state_dict().items()})
        return arrays

    def state_meta(self):
        return dict(
            steps=self.steps,
            updates=self.updates,
            episodes=self.episodes,
            last_update_step=self.last_update_step,
            timers=self.timers,
            rng=self.rng.bit_generator.state,
            env_random_states=[
                _random_state_to_json(environments.random_state(e)) for e in self.envs
            ],
        )

    def load_state(self, arrays, meta):
        """Restores a checkpoint written by `state_arrays`/`state_meta` of the same config."""
        self.learner = ckpt.arrays_to_tree("learner", arrays, self.learner)
        for name, part in (
            ("normalizer", self.normalizer),
            ("replay", self.replay),
            ("dep", self.dep),
            ("schedule", self.schedule),
        ):
            prefix = f"{name}/"
            part.load_state_dict(
                {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
            )
        for key in ("steps", "updates", "episodes", "last_update_step"):
            setattr(self, key, int(meta[key]))
        self.timers = dict(meta["timers"])
        self.rng.bit_generator.state = meta["rng"]
        for env, state in zip(self.envs, meta["env_random_states"]):
            environments.random_state(env).set_state(_random_state_from_json(state))
        self._actor = acting.numpy_actor_params(self.learner)
        self._reset_all()


def run_greedy_episodes(envs, policy, num_episodes, interface):
    """Runs `num_episodes` episodes over `envs` in lockstep with a batched policy.

    Args:
      envs: environments of one kind (`make_envs`).
      policy: callable(obs (N, obs_dim) float32) -> actions (N, A) in [-1, 1].
      interface: their `agents.environments.Interface` (observation and action maps).
    Returns a list of (return, terminated (arm_suite: success), length in control steps).
    """
    results = []
    active = list(range(min(len(envs), num_episodes)))
    started = len(active)
    obs = {i: interface.observation(envs[i].reset().observation) for i in active}
    ret = {i: 0.0 for i in active}
    length = {i: 0 for i in active}
    while active:
        commands = interface.action_map(policy(np.stack([obs[i] for i in active])))
        still = []
        for row, i in enumerate(active):
            ts = envs[i].step(commands[row])
            ret[i] += ts.reward
            length[i] += 1
            obs[i] = interface.observation(ts.observation)
            if ts.last():
                results.append((ret[i], ts.discount == 0.0, length[i]))
                if started < num_episodes:
                    started += 1
                    obs[i] = interface.observation(envs[i].reset().observation)
                    ret[i], length[i] = 0.0, 0
                    still.append(i)
            else:
                still.append(i)
        active = still
    return results


def _random_state_to_json(random_state):
    name, keys, pos, has_gauss, cached = random_state.get_state()
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _random_state_from_json(state):
    name, keys, pos, has_gauss, cached = state
    return (name, np.array(keys, np.uint32), pos, has_gauss, cached)
