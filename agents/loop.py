"""The vectorised environment loop: W dm_env environments, one actor, replay, learner.

`Trainer` owns every piece of a run's state and advances it one lockstep iteration (W env
steps) at a time; `agents.training.TrainingRun` decides when to evaluate, log and checkpoint.
Its checkpoint state (`state_arrays`, `state_meta`) resumes the same run exactly on the same
machine: in-flight episodes are rebuilt by replaying their commands from the episode's start
(see `load_state`). Acting runs in numpy (agents.mpo.acting; measured: a jitted single-state
actor call costs 56-61 us, about one env step of 60-62 us); learning is one jitted `lax.scan`
round per update. Environments come from `agents.environments` (arm_suite cells, dm_control
suite tasks); this module reads only their specs through its `Interface`.
"""

import dataclasses
import math
import time

import jax
import numpy as np

from agents import checkpoint as ckpt
from agents import environments, episodes
from agents.config import TrainConfig
from agents.dep import DEP, DEPSchedule
from agents.mpo import acting
from agents.mpo.learning import init_learner, make_update_round, set_normalizer
from agents.mpo.normalizer import MeanStd
from agents.replay import Replay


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

    Attributes: steps (env steps over all W envs), updates (gradient steps), episodes;
    resumes (checkpoint resumes this state went through) and resumes_exact (whether each was
    exact); after `load_state`, resume_exact and resume_problem (None, or why not exact).
    """

    def __init__(self, env_name, seed, config: TrainConfig):
        self.environment = environments.get(env_name)
        if config.time_limit is None:  # the environment's own (agents.workdir records it)
            config = dataclasses.replace(config, time_limit=self.environment.default_time_limit())
        self.env_name, self.seed, self.config = env_name, int(seed), config
        mpo, w = config.mpo, config.num_envs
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
            **self._hindsight(mpo),
        )
        self.rng = np.random.default_rng(self.seed)
        # Built even when unused, so that every run's checkpoint holds the same parts.
        self.dep = DEP(config.dep, num_envs=w, num_inputs=self.action_dim)
        self.schedule = DEPSchedule(config.dep, mpo.steps_before_batches, rng=self.rng, num_envs=w)
        self.steps = self.updates = self.episodes = self.last_update_step = 0
        self.metrics = {}
        self.timers = dict(learner=0.0, acting=0.0, simulation=0.0)
        self._actor = acting.numpy_actor_params(self.learner)
        # Per training env, what replays its current episode (`load_state`): the env's random
        # state just before the reset that began it (RandomState.get_state() tuple) and the env
        # commands applied since, each (A,) float64 (exact for float32 and float64 commands).
        self._episode_start = [None] * w
        self._episode_commands = [[] for _ in range(w)]
        self._reset_all()
        self._finished = []  # (return, success, length) of training episodes since the last drain
        # Evaluation environments by kind ('eval', 'fixed_target'), made at first use.
        self._evaluation_envs = {}
        # Resumes this run's state went through (the checkpoint lineage, not every process
        # start: a resume whose progress was lost to a kill before its next checkpoint is not
        # counted), and whether each rebuilt the interrupted state exactly.
        self.resumes, self.resumes_exact = 0, True

    def _hindsight(self, mpo):
        """The replay's relabelling arguments (none unless mpo.hindsight_fraction > 0)."""
        if mpo.hindsight_fraction == 0:
            return {}
        if self.environment.goal_space is None:
            raise ValueError(
                f"mpo.hindsight_fraction > 0 relabels goals, and {self.env_name} declares no "
                "goal space (arm_suite cells do); set mpo.hindsight_fraction=0"
            )
        env = self.envs[0]
        # Control steps an episode lasts at most; rounded first so 3.0 s / 0.01 s is 300.
        horizon = math.ceil(round(self.config.time_limit / env.control_timestep(), 6))
        return dict(
            goal_space=self.environment.goal_space(env),
            hindsight_fraction=mpo.hindsight_fraction,
            horizon=horizon,
        )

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
            self._observe(self._begin_episode(i).observation, i, self._obs, self._sensor)
        self._ep_return = np.zeros(len(self.envs))
        self._ep_length = np.zeros(len(self.envs), int)

    def _begin_episode(self, i):
        """Resets training env i, recording what replays the episode it begins; its TimeStep."""
        env = self.envs[i]
        self._episode_start[i] = environments.random_state(env).get_state()
        self._episode_commands[i] = []
        return env.reset()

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
        if deterministic:
            return acting.greedy(mean, std, self.config.greedy_action)
        return acting.sample(mean, std, self.rng)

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
        self.collect()
        if self.update_due():
            self.update()

    def collect(self):
        """The acting half of `step`: W env steps and their replay insertion, no learning (a
        population, agents.population, runs its agents' update rounds together)."""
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
            self._episode_commands[i].append(np.array(commands[i], np.float64))
            self._observe(ts.observation, i, next_obs, next_sensor)
            rewards[i] = ts.reward
            if ts.last():
                last[i], terminated[i] = True, ts.discount == 0.0
                reset_obs[i] = self._begin_episode(i).observation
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

    def update_due(self):
        """Whether an update round is due after the steps collected so far (Tonic's schedule:
        past the warm-up, every steps_between_batches steps, once a batch can be sampled)."""
        mpo = self.config.mpo
        return (
            self.steps >= mpo.steps_before_batches
            and self.steps - self.last_update_step >= mpo.steps_between_batches
            and self.replay.num_sampleable() >= mpo.batch_size
        )

    # ---------------------------------------------------------------------------- learning
    def update(self):
        """One round of `batch_iterations` gradient steps, then a fresh numpy actor."""
        t0 = time.perf_counter()
        learner, metrics = self._round(self.learner, self.sample_round())
        self.learner = set_normalizer(learner, *self.refresh_normalizer())
        # numpy_actor_params waits for the round to finish
        self.round_done(acting.numpy_actor_params(self.learner), metrics)
        self.timers["learner"] += time.perf_counter() - t0

    # The pieces of `update` that a population (agents.population) calls around its one
    # round for all agents, in the same order.
    def sample_round(self):
        """The next round's batches from the replay: {key: (batch_iterations, batch_size,
        ...)} float32 (see agents.mpo.learning.BATCH_KEYS)."""
        mpo = self.config.mpo
        return self.replay.sample_many(mpo.batch_iterations, mpo.batch_size)

    def refresh_normalizer(self):
        """Folds the observations recorded since the last round into the statistics and returns
        the new (mean, std), each (obs_dim,) float32. Tonic refreshes them after each round:
        the round just run used the previous ones, the next round and the actor see these."""
        self.normalizer.update()
        return self.normalizer.mean, self.normalizer.std

    def round_done(self, actor, metrics):
        """Records a finished round: the new numpy actor (`acting.numpy_actor_params`), the
        round's metrics ({name: scalar}, averaged over the round), the counters."""
        self._actor = actor
        self.metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
        self.updates += self.config.mpo.batch_iterations
        self.last_update_step = self.steps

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
            kind = "fixed_target" if fixed_target else "eval"
            if kind not in self._evaluation_envs:
                self._make_evaluation_envs(kind, min(num_episodes, 10))
            envs = self._evaluation_envs[kind]
        results = run_greedy_episodes(
            envs, lambda obs: self.policy(obs, deterministic=True), num_episodes, self.interface
        )
        returns, successes, lengths = (np.array(x, float) for x in zip(*results))
        success = successes.mean() if self.environment.has_fixed_target else None
        return {"return": returns.mean(), "success": success, "length": lengths.mean()}

    def _make_evaluation_envs(self, kind, count):
        """Creates the `count` evaluation environments of `kind` ('eval' or 'fixed_target')."""
        self._evaluation_envs[kind] = make_envs(
            self.env_name,
            self.seed + (7919 if kind == "fixed_target" else 0),
            count,
            self.config.time_limit,
            for_evaluation=True,
            **self.environment.overrides(kind, self.config),
        )

    # ------------------------------------------------------------------------ checkpoints
    def state_arrays(self):
        """The array part of the checkpoint, {name: ndarray}: learner, normaliser, replay, DEP,
        schedule, and the in-flight episodes (`episodes/*`, see `_episode_arrays`)."""
        arrays = ckpt.tree_to_arrays("learner", self.learner)
        for name, part in self._parts():
            arrays.update({f"{name}/{k}": np.asarray(v) for k, v in part.state_dict().items()})
        arrays.update(self._episode_arrays())
        return arrays

    def _parts(self):
        return (
            ("normalizer", self.normalizer),
            ("replay", self.replay),
            ("dep", self.dep),
            ("schedule", self.schedule),
        )

    def _episode_arrays(self):
        """In-flight episodes: `commands` (sum of lengths, A) float64, env after env, with
        `command_counts` (W,); and, to check the replay on load, the loop's view of them:
        `observation` (W, obs_dim) float32, `sensor` (W, dep_dim) float64 (with DEP),
        `return` (W,) float64, `length` (W,) control steps."""
        rows = [c for commands in self._episode_commands for c in commands]
        arrays = {
            "episodes/commands": (
                np.stack(rows) if rows else np.zeros((0, self.action_dim), np.float64)
            ),
            "episodes/command_counts": np.array([len(c) for c in self._episode_commands], np.int64),
            "episodes/observation": self._obs.copy(),
            "episodes/return": self._ep_return.copy(),
            "episodes/length": self._ep_length.copy(),
        }
        if self._sensor is not None:
            arrays["episodes/sensor"] = self._sensor.copy()
        return arrays

    def state_meta(self):
        """The JSON part of the checkpoint: counters, metrics, RNG states (the trainer's, the
        replay's, every environment's, and each training env's at its episode start), the
        finished training episodes not yet logged, and the resume record."""
        evaluation = {
            kind: [_random_state_to_json(environments.random_state(e)) for e in envs]
            for kind, envs in self._evaluation_envs.items()
        }
        return dict(
            steps=self.steps,
            updates=self.updates,
            episodes=self.episodes,
            last_update_step=self.last_update_step,
            timers=self.timers,
            metrics=self.metrics,
            rng=self.rng.bit_generator.state,
            replay_rng=self.replay.rng.bit_generator.state,
            env_random_states=[
                _random_state_to_json(environments.random_state(e)) for e in self.envs
            ],
            episode_start_random_states=[
                _random_state_tuple_to_json(s) for s in self._episode_start
            ],
            evaluation_env_random_states=evaluation,
            finished_episodes=[[float(r), bool(s), int(n)] for r, s, n in self._finished],
            resumes=self.resumes,
            resumes_exact=self.resumes_exact,
        )

    def load_state(self, arrays, meta):
        """Restores a checkpoint written by `state_arrays`/`state_meta` of the same config.

        Sets `resume_exact`: True when the run goes on as if never interrupted, i.e.
        replaying the checkpoint's in-flight episodes reproduced the saved observations, DEP
        sensor readings and environment random states bit for bit; otherwise
        `resume_problem` says what differed (the run goes on from the replayed state).
        """
        self.learner = ckpt.arrays_to_tree("learner", arrays, self.learner)
        for name, part in self._parts():
            prefix = f"{name}/"
            part.load_state_dict(
                {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
            )
        for key in ("steps", "updates", "episodes", "last_update_step"):
            setattr(self, key, int(meta[key]))
        self.timers = dict(meta["timers"])
        self.rng.bit_generator.state = meta["rng"]
        self._actor = acting.numpy_actor_params(self.learner)
        env_states = [_random_state_from_json(s) for s in meta["env_random_states"]]
        self.resume_problem = self._load_episodes(arrays, meta, env_states)
        self.resume_exact = self.resume_problem is None
        self.resumes = int(meta["resumes"]) + 1
        self.resumes_exact = bool(meta["resumes_exact"]) and self.resume_exact

    def _load_episodes(self, arrays, meta, env_states):
        """The in-flight part of `load_state`: metrics, replay sampling state, finished
        episodes not yet logged, evaluation environments, and the training environments'
        episodes replayed; returns None if the replay was exact, else what differed."""
        self.metrics = {k: float(v) for k, v in meta["metrics"].items()}
        self.replay.rng.bit_generator.state = meta["replay_rng"]
        self._finished = [(float(r), bool(s), int(n)) for r, s, n in meta["finished_episodes"]]
        self._load_evaluation_envs(meta["evaluation_env_random_states"])
        problems = self._replay_in_flight(arrays, meta["episode_start_random_states"], env_states)
        if problems:
            return "replaying the in-flight episodes did not reproduce the saved " + ", ".join(
                problems
            )
        return None

    def _load_evaluation_envs(self, random_states):
        """Recreates the evaluation environments that existed, {kind: [JSON random state]}."""
        self._evaluation_envs = {}
        for kind, states in random_states.items():
            self._make_evaluation_envs(kind, len(states))
            for env, state in zip(self._evaluation_envs[kind], states):
                environments.random_state(env).set_state(_random_state_from_json(state))

    def _replay_in_flight(self, arrays, start_states, env_states):
        """Rebuilds every training env's in-flight episode (`_replay_episode`) and the loop's
        view of it; returns what the replay did not reproduce (empty: exact)."""
        counts = np.asarray(arrays["episodes/command_counts"], np.int64)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        commands = np.asarray(arrays["episodes/commands"], np.float64)
        problems = []
        obs = np.zeros((len(self.envs), self.obs_dim), np.float32)
        sensor = None if self._sensor is None else np.zeros_like(self._sensor)
        for i, env in enumerate(self.envs):
            start = _random_state_from_json(start_states[i])
            ts, episode_return = self._replay_episode(i, start, commands[bounds[i] : bounds[i + 1]])
            self._observe(ts.observation, i, obs, sensor)
            if episode_return != arrays["episodes/return"][i]:
                problems.append(f"env {i}: return")
            if not _same_random_state(environments.random_state(env).get_state(), env_states[i]):
                problems.append(f"env {i}: random state")
                environments.random_state(env).set_state(env_states[i])
        if not np.array_equal(obs, arrays["episodes/observation"]):
            problems.append("observations")
        if sensor is not None and not np.array_equal(sensor, arrays["episodes/sensor"]):
            problems.append("DEP sensor readings")
        # Observations from the replay, consistent with the environments' physics even where
        # the replay differed; return and length as the interrupted loop had them.
        self._obs, self._sensor = obs, sensor
        self._ep_return = np.array(arrays["episodes/return"], np.float64)
        self._ep_length = np.array(arrays["episodes/length"], int)
        if not np.array_equal(self._ep_length, counts):
            problems.append("episode lengths")
        return problems

    def _replay_episode(self, i, start_state, commands):
        """Rebuilds training env i's in-flight episode: its start random state, a reset, then
        `commands` (T, A) stepped in order. Returns (the last TimeStep, the episode's return).

        MuJoCo is deterministic on one machine and an episode's randomness (targets, execution
        noise, initial states) comes from the env's random state, so this reproduces physics,
        task state and observation, and leaves the random state where the interrupted run had
        it.
        """
        self._episode_start[i] = start_state
        self._episode_commands[i] = list(commands)
        env = self.envs[i]
        environments.random_state(env).set_state(start_state)
        ts = env.reset()
        episode_return = 0.0
        for command in commands:
            if ts.last():  # ended early: the saved episode did not; stepping on would reset
                break
            ts = env.step(command)
            # The loop's order of float64 additions (rewards[i], then += into _ep_return).
            episode_return += float(ts.reward)
        return ts, episode_return


def run_greedy_episodes(envs, policy, num_episodes, interface):
    """Runs `num_episodes` episodes over `envs` in lockstep with a batched policy.

    Args:
      envs: environments of one kind (`make_envs`).
      policy: callable(obs (N, obs_dim) float32) -> actions (N, A) in [-1, 1].
      interface: their `agents.environments.Interface` (observation and action maps).
    Returns a list of (return, terminated (arm_suite: success), length in control steps).
    """
    results = []
    obs, ret, length = {}, {}, {}

    def begin(e, _episode):
        obs[e] = interface.observation(envs[e].reset().observation)
        ret[e], length[e] = 0.0, 0

    def act(active):
        return interface.action_map(policy(np.stack([obs[e] for e in active])))

    def on_step(e, ts):
        ret[e] += ts.reward
        length[e] += 1
        obs[e] = interface.observation(ts.observation)
        if ts.last():
            results.append((ret[e], ts.discount == 0.0, length[e]))

    episodes.run_lockstep(envs, num_episodes, begin, act, on_step)
    return results


def _random_state_to_json(random_state):
    return _random_state_tuple_to_json(random_state.get_state())


def _random_state_tuple_to_json(state):
    """A `RandomState.get_state()` tuple as a JSON list (floats round-trip exactly)."""
    name, keys, pos, has_gauss, cached = state
    return [name, keys.tolist(), int(pos), int(has_gauss), float(cached)]


def _same_random_state(a, b):
    """Whether two `RandomState.get_state()` tuples are equal."""
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and tuple(a[2:]) == tuple(b[2:])


def _random_state_from_json(state):
    name, keys, pos, has_gauss, cached = state
    return (name, np.array(keys, np.uint32), pos, has_gauss, cached)
