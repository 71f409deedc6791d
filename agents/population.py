r"""A population: P agents (environments and/or seeds, one TrainConfig) trained in one process.

  python -m agents.population --env baseline_pos_id2 --env hybrid_pos_id2 --seed 0 --seed 1 \
      --workdir_root runs/pop --preset study     # 4 agents in runs/pop/<env>/seed_<seed>
  python -m agents.population --workdir_root runs/pop          # resume every run under it
  python -m agents.population --workdir runs/pop/hybrid_pos_id2/seed_0 --workdir ... \
      --set total_steps=6000000                                # resume or extend these runs

Each lockstep iteration steps every agent's W environments (each agent's own `Trainer`, one
after the other), then runs the update rounds that are due as one jitted call over the agents'
stacked `LearnerState`s (`make_population_round`): `jax.vmap` of the round on an accelerator
(the learner's matmuls batched over agents: one kernel for P agents instead of P small ones),
`jax.lax.map` on a CPU (the agents' rounds one after the other inside the call, which is as
fast as separate processes there and bit-identical to the unbatched round).

Each agent is an `agents.train` run: its workdir gets the same files in the same formats
(agents.workdir: config.json, log.csv, checkpoints/, policy.npz, summary.json) under the same
lock (agents.files.WorkdirLock), written by the same `agents.training.TrainingRun` bookkeeping
and the Trainer's own checkpoint state (exact resume included), so `python -m agents.train
--workdir W` resumes or extends any of them alone, and a population resumes runs that
`agents.train` began.
Per agent, the sequence of random draws and updates is that of its single run: with 'map' the
run is its single run bit for bit, with 'vmap' equal to float32 rounding
(tests/test_population.py). Agents that finish (step budget, or stop_after_converged) drop
out and the rest go on; a SIGTERM/SIGINT stops all of them after a checkpoint of the step
each reached.

On a CPU, run a population single-threaded (XLA_FLAGS="--xla_cpu_multi_thread_eigen=false
intra_op_parallelism_threads=1") and one per core, as the study's `population` backend does:
one multi-threaded population was slower here (docs/measurements.md, "Population learner").

Log columns per agent: wall_s is the population's wall-clock time (the agents train
concurrently); cpu_s is the agent's share of the process CPU time (its own acting,
simulation, evaluation and checkpoints, plus an equal share of each population round it was
part of).
"""

import dataclasses
import json
import os
import sys
import time
from typing import Callable, List, Optional, Sequence

from absl import flags
import jax
import jax.numpy as jnp
import numpy as np

from agents import checkpoint as ckpt
from agents import cli
from agents import environments
from agents import files
from agents import training
from agents import workdir as workdir_lib
from agents.config import TrainConfig, describe_fields, flat_fields
from agents.mpo import acting
from agents.mpo.learning import BATCH_KEYS, make_update_round, set_normalizer
from agents.presets import PRESETS


@dataclasses.dataclass(frozen=True)
class Member:
    """One agent of a population: `agents.training.train`'s arguments for its run."""

    workdir: str
    env: Optional[str] = None  # None: resume the run in workdir (its config.json)
    seed: Optional[int] = None
    preset: Optional[str] = None
    overrides: Sequence[str] = ()
    on_iteration: Optional[Callable] = None  # callable(trainer) after every lockstep iteration


# ------------------------------------------------------------------------------ config check
def config_differences(configs: Sequence[TrainConfig], names: Sequence[str]) -> List[str]:
    """The TrainConfig fields on which `configs` disagree, one line each:
    'mpo.batch_size: 32 (name0), 16 (name1)' (dotted names; values per member)."""
    flat = [flat_fields(c.to_dict()) for c in configs]
    lines = []
    for key in sorted(set().union(*flat)):
        values = [f.get(key) for f in flat]
        if any(v != values[0] for v in values[1:]):
            lines.append(f"{key}: " + ", ".join(f"{v!r} ({n})" for v, n in zip(values, names)))
    return lines


def check_same_config(configs, names):
    """ValueError listing what differs unless every member has the same TrainConfig."""
    differences = config_differences(configs, names)
    if differences:
        raise ValueError(
            "the agents of a population must have the same TrainConfig apart from env and "
            "seed (one stacked learner, one schedule); these differ:\n  "
            + "\n  ".join(differences)
            + "\ntrain them in separate populations (or with agents.train)"
        )


# ------------------------------------------------------------------------------- the learner
BATCHINGS = ("vmap", "map")


def default_batching():
    """'map' on a CPU backend, 'vmap' on an accelerator (see `make_population_round`)."""
    return "map" if jax.default_backend() == "cpu" else "vmap"


def make_population_round(config, batching=None):
    """Jitted (states, batches, due) -> (states, metrics): one update round
    (`make_update_round`) for every agent of a population where `due` (bool (P,)) is set; the
    others' states come back unchanged (their metrics are meaningless). states: a
    LearnerState with a leading P axis on every leaf; batches: {key: (P, batch_iterations,
    batch_size, ...)} float32; metrics: {name: (P,)}. One function for every `due`, so a
    population compiles once per P (~15 s of CPU here).

    batching: 'vmap' (`jax.vmap` of the round: each matmul batched over the agents, one kernel
    for P on an accelerator; agents not due are computed and discarded) or 'map'
    (`jax.lax.map`: the agents' rounds one after the other inside the one call, agents not due
    skipped by `lax.cond`). On this CPU, single-threaded, 'map' trains as fast as separate
    processes and is bit-identical to the unbatched round, while 'vmap' is slower and differs
    in the last bits (docs/measurements.md, "Population learner"). None: `default_batching()`.
    """
    batching = batching or default_batching()
    if batching not in BATCHINGS:
        raise ValueError(f"batching must be one of {BATCHINGS}, got {batching!r}")
    update_round = make_update_round(config)
    if batching == "vmap":
        batched = jax.vmap(update_round)

        def population_round(states, batches, due):
            new, metrics = batched(states, batches)

            def pick(n, o):
                return jnp.where(due.reshape(due.shape + (1,) * (n.ndim - 1)), n, o)

            return jax.tree.map(pick, new, states), metrics

        return jax.jit(population_round)

    def one(args):
        state, batches, due = args

        def skip():
            _, metrics = jax.eval_shape(update_round, state, batches)
            return state, jax.tree.map(lambda m: jnp.zeros(m.shape, m.dtype), metrics)

        return jax.lax.cond(due, lambda: update_round(state, batches), skip)

    return jax.jit(lambda states, batches, due: jax.lax.map(one, (states, batches, due)))


def _stack(trees):
    """One pytree with a leading axis over `trees` (of one structure), on the default device."""
    return jax.tree.map(lambda *leaves: jnp.stack([jnp.asarray(x) for x in leaves]), *trees)


def _slice(tree, index):
    """Member `index` of a stacked pytree (views, for numpy leaves)."""
    return jax.tree.map(lambda x: x[index], tree)


class _Agent:
    """A population member in training: its run (and Trainer), its lock, and the CPU time
    charged to it (s, see the module docstring)."""

    def __init__(self, index, member, lock):
        self.index, self.member, self.lock = index, member, lock
        self.run = self.trainer = None
        self.cpu = 0.0
        self.before = 0  # the step at which the current lockstep iteration began


class StackedLearners:
    """The learners of a population's Trainers as one LearnerState with a leading agent axis
    (on JAX's default device), updated by one jitted population round
    (`make_population_round`; batching: its 'vmap' or 'map', None for the device's default).

    While stacked, each Trainer's `learner` is None: `sync(trainer)` writes its current state
    back (numpy), for a checkpoint.
    """

    def __init__(self, trainers, mpo_config, batching=None):
        self.trainers = list(trainers)
        self._round = make_population_round(mpo_config, batching)
        self._host = None  # the stacked state copied to numpy, for checkpoints (see sync)
        self.state = _stack([t.learner for t in self.trainers])
        self._slots = {t: i for i, t in enumerate(self.trainers)}
        for trainer in self.trainers:
            trainer.learner = None  # held here

    def drop(self, gone):
        """Removes the Trainers in `gone` (finished or failed) and re-stacks the others."""
        keep = [t for t in self.trainers if t not in gone]
        if len(keep) == len(self.trainers):
            return
        if keep:
            slots = np.array([self._slots[t] for t in keep])
            self.state = jax.tree.map(lambda x: x[slots], self.state)
        else:
            self.state = None
        self.trainers, self._host = keep, None
        self._slots = {t: i for i, t in enumerate(keep)}

    def sync(self, trainer):
        """Writes the trainer's current learner state (numpy) into it: one device-to-host copy
        of the stacked state per round, however many agents checkpoint after it."""
        if self._host is None:
            self._host = jax.device_get(self.state)
        trainer.learner = _slice(self._host, self._slots[trainer])

    def update(self, due):
        """One population round for the Trainers in `due`: their `Trainer.update`, together.
        Returns {trainer: CPU s charged to it} (its own sampling and normaliser refresh, plus
        an equal share of the rest); each one's learner timer gets the same split of wall
        time."""
        start, cpu_start = time.perf_counter(), time.process_time()
        p, slots = len(self.trainers), self._slots
        own, samples = {}, {}  # sampling and normaliser refresh are each trainer's own
        for trainer in due:
            t, c = time.perf_counter(), time.process_time()
            samples[slots[trainer]] = trainer.sample_round()
            own[trainer] = [time.perf_counter() - t, time.process_time() - c]
        if len(samples) == p:
            batches = {k: np.stack([samples[s][k] for s in range(p)]) for k in BATCH_KEYS}
        else:
            batches = {}
            for key in BATCH_KEYS:
                like = next(iter(samples.values()))[key]
                batches[key] = np.zeros((p,) + like.shape, np.float32)  # not due: unused
                for slot, sample in samples.items():
                    batches[key][slot] = sample[key]
        mask = np.zeros(p, bool)
        mask[list(samples)] = True
        self.state, metrics = self._round(self.state, batches, mask)
        for trainer in due:
            t, c = time.perf_counter(), time.process_time()
            trainer.refresh_normalizer()
            own[trainer][0] += time.perf_counter() - t
            own[trainer][1] += time.process_time() - c
        # Trainers not due keep their statistics: their exported ones are those the state holds.
        means = np.stack([t.normalizer.mean for t in self.trainers])
        stds = np.stack([t.normalizer.std for t in self.trainers])
        self.state = set_normalizer(self.state, means, stds)
        self._host = None
        actors, metrics = jax.device_get((self.state.actor_params, metrics))  # waits for it
        for trainer in due:
            slot = slots[trainer]
            actor = acting.numpy_actor_params(_slice(actors, slot))
            trainer.round_done(actor, {k: v[slot] for k, v in metrics.items()})
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
        shared_wall = (wall - sum(w for w, _ in own.values())) / len(due)
        shared_cpu = (cpu - sum(c for _, c in own.values())) / len(due)
        charged = {}
        for trainer in due:
            w, c = own[trainer]
            trainer.timers["learner"] += w + shared_wall
            charged[trainer] = c + shared_cpu
        return charged


def train_population(members, progress=True, on_finished=None, on_failed=None, batching=None):
    """Trains (or resumes) every member's run to its budget in one process; returns their
    summaries (summary.json's content), None for a member that failed.

    Validates every member (arguments, distinct workdirs, one TrainConfig: ValueError listing
    what differs) before anything is written. Holds each member's workdir lock from its start
    to its end (through `on_finished`).

    on_finished: optional callable(index, summary) as each member finishes, including
      members whose training had already finished. It runs under the member's lock (the study
      evaluates the agent there); a callable it returns runs once the lock is released (the
      study reports the job there, so that a retry never finds the workdir locked).
    on_failed: optional callable(index, exception) for a member that failed alone (its
      workdir busy or unusable, an error in its environment or bookkeeping): it is dropped
      and the others go on. Without it, such a failure raises. A failure of the shared
      population round, or a stop request (TrainingStopped, after a checkpoint of every member),
      always raises.
    batching: how the round runs over the agents, 'vmap' or 'map' (`make_population_round`);
      None: 'map' on a CPU, 'vmap' on an accelerator.
    """
    members = [m if isinstance(m, Member) else Member(**m) for m in members]
    if not members:
        raise ValueError("a population needs at least one member")
    seen = {}
    for m in members:
        key = os.path.realpath(os.fspath(m.workdir))
        if key in seen:
            raise ValueError(f"two members share the workdir {m.workdir} ({seen[key]})")
        seen[key] = m.workdir
    results = [None] * len(members)

    def fail(index, error):
        if on_failed is None:
            raise error
        on_failed(index, error)

    # Every member's arguments, and one config, before any write.
    resolved = []
    for i, m in enumerate(members):
        try:
            run, _ = workdir_lib.resolve(os.fspath(m.workdir), m.env, m.seed, m.preset, m.overrides)
            resolved.append((i, run))
        except (ValueError, ckpt.CheckpointError) as e:
            fail(i, e)
    if not resolved:
        return results
    names = [os.fspath(members[i].workdir) for i, _ in resolved]
    check_same_config([run[4] for _, run in resolved], names)
    config = resolved[0][1][4]
    check_same_spaces([run[0] for _, run in resolved], config)

    agents = []
    try:
        with training.listening_for_stop():
            for i, _ in resolved:
                agent = _open(i, members[i], fail)
                if agent is None:
                    continue
                if agent.run.finished_summary is not None:
                    _finish(agent, agent.run.finished_summary, results, on_finished)
                    continue
                agents.append(agent)
            if not agents:
                return results
            _check_same_config_under_lock(agents, config)
            _train(agents, config, results, progress, on_finished, fail, batching)
    finally:
        for agent in agents:
            agent.run.close()
            agent.lock.release()
    return results


def _open(index, member, fail):
    """Locks the member's workdir and builds its TrainingRun; None if that failed."""
    workdir = os.fspath(member.workdir)
    agent = _Agent(index, member, files.WorkdirLock(workdir))
    try:
        agent.lock.acquire()
    except files.WorkdirBusy as e:
        fail(index, e)
        return None
    try:
        agent.run = run = training.TrainingRun(
            workdir,
            member.env,
            member.seed,
            member.preset,
            member.overrides,
            progress=False,
            on_iteration=member.on_iteration,
            cpu_clock=lambda: agent.cpu,
        )
        agent.trainer = None if run.finished_summary is not None else run.trainer
    except Exception as e:  # noqa: BLE001 -- this member's alone, reported by `fail`
        agent.lock.release()
        fail(index, e)
        return None
    except BaseException:
        agent.lock.release()
        raise
    return agent


def _finish(agent, summary, results, on_finished):
    results[agent.index] = summary
    then = None
    try:
        if on_finished is not None:
            then = on_finished(agent.index, summary)
    finally:
        agent.lock.release()
    if callable(then):
        then()


def check_same_spaces(env_names, config):
    """ValueError unless every environment has the same (obs_dim, action_dim): the agents
    share one stacked learner. Builds one environment per distinct name to read its specs."""
    spaces = {}
    for name in dict.fromkeys(env_names):
        environment = environments.get(name)
        env = environment.make(0, config.time_limit, **environment.overrides("train", config))
        interface = environment.interface(env)
        spaces[name] = (interface.obs_dim, interface.action_dim)
        env.close()
    if len(set(spaces.values())) > 1:
        listed = ", ".join(f"{name}: {shape}" for name, shape in spaces.items())
        raise ValueError(
            "the agents of a population must have the same observation and action sizes (one "
            f"stacked learner); (obs_dim, action_dim) per environment: {listed}"
        )


def _check_same_config_under_lock(agents, config):
    # A run's config.json can change between the first check and its lock (another process
    # extending it): the population still needs one config.
    check_same_config(
        [config] + [a.run.config for a in agents],
        ["as checked"] + [a.run.workdir for a in agents],
    )


def _train(agents, config, results, progress, on_finished, fail, batching):
    """The population's lockstep loop: every agent's W env steps, one population round for the
    agents due, every agent's bookkeeping (evaluation, log, checkpoint), then the finished
    agents' end (final row, checkpoint, summary.json) and their drop-out."""
    learners = StackedLearners([a.trainer for a in agents], config.mpo, batching)
    for agent in agents:
        agent.run.before_save = lambda trainer=agent.trainer: learners.sync(trainer)
    agent_of = {a.trainer: a for a in agents}
    bar = None
    if progress:
        from tqdm import tqdm  # deferred: only interactive runs draw a bar

        bar = tqdm(
            total=sum(a.run.config.total_steps for a in agents),
            initial=sum(a.trainer.steps for a in agents),
            unit="step",
            dynamic_ncols=True,
            file=sys.stderr,
            smoothing=0.05,
        )
    try:
        while agents:
            # Finished agents end first, as `train` checks before each iteration: a run that
            # reached its budget before a kill (no summary.json yet) only finishes.
            failed, finished, summaries = [], [a for a in agents if a.run.done()], {}

            def finish(agent, summaries=summaries):
                summaries[agent] = agent.run.finish()

            _each(finished, failed, fail, finish)
            if finished or failed:
                # One re-stack for all of them (a new P recompiles the round).
                learners.drop([a.trainer for a in finished + failed])
                agents = [a for a in agents if a not in finished and a not in failed]
                for agent in finished:
                    if agent in summaries:
                        _finish(agent, summaries[agent], results, on_finished)
                failed = []
            if not agents:
                break
            _each(agents, failed, fail, _collect)
            due = [a.trainer for a in agents if a not in failed and a.trainer.update_due()]
            if due:
                for trainer, cpu in learners.update(due).items():
                    agent_of[trainer].cpu += cpu
            _each(agents, failed, fail, lambda agent: agent.run.after_step(agent.before))
            if failed:
                learners.drop([a.trainer for a in failed])
                agents = [a for a in agents if a not in failed]
            if bar is not None:
                bar.update(sum(a.trainer.steps - a.before for a in agents))
                bar.set_postfix(agents=len(agents))
            signum = training.stop_requested()
            if signum is not None:
                for agent in agents:
                    agent.run.stop()  # a checkpoint of the step reached, once
                where = ", ".join(f"{a.run.workdir} at step {a.trainer.steps}" for a in agents)
                raise training.TrainingStopped(
                    f"stopped by signal {signum} after a checkpoint of every agent ({where}); "
                    "rerun the same command to resume",
                    signum,
                )
    finally:
        if bar is not None:
            bar.close()


def _collect(agent):
    agent.before = agent.trainer.steps
    agent.trainer.collect()


def _each(agents, failed, fail, method):
    """method(agent) for each agent not in `failed`, its CPU time charged to the agent; an
    agent whose call raises is added to `failed`, its lock released, its failure reported."""
    for agent in agents:
        if agent in failed:
            continue
        c = time.process_time()
        try:
            method(agent)
        except Exception as e:  # noqa: BLE001 -- this agent's alone: it drops out
            failed.append(agent)
            agent.run.close()
            agent.lock.release()
            fail(agent.index, e)
        agent.cpu += time.process_time() - c


# ------------------------------------------------------------------------------------ CLI
def members_from_flags(envs, seeds, workdir_root, workdirs, preset, overrides):
    """The members the CLI's flags name (see the module docstring):

    - envs with workdir_root: one member per (env, seed) at `<root>/<env>/seed_<seed>` (seeds
      default to [0]), new or resumed;
    - workdir_root alone: every run under it (a directory `seed_<n>` holding config.json);
    - workdirs: those runs (resumed or extended; with envs, one env per workdir, new runs).
    """
    seeds = list(seeds)
    if workdirs and workdir_root:
        raise ValueError("give --workdir (each run's directory) or --workdir_root, not both")
    if workdirs:
        if envs and len(envs) != len(workdirs):
            raise ValueError(
                f"--env given {len(envs)} times for {len(workdirs)} --workdir: give one env per "
                "workdir (new runs) or none (resume the runs in them)"
            )
        if len(seeds) not in (0, 1, len(workdirs)):
            raise ValueError(
                f"--seed given {len(seeds)} times for {len(workdirs)} --workdir: give one seed "
                "for all, one per workdir, or none"
            )
        per_run = seeds * len(workdirs) if len(seeds) == 1 else seeds or [None] * len(workdirs)
        return [
            Member(w, envs[i] if envs else None, per_run[i], preset, tuple(overrides))
            for i, w in enumerate(workdirs)
        ]
    if not workdir_root:
        raise ValueError("give --workdir_root (with --env for new runs) or --workdir")
    if envs:
        return [
            Member(os.path.join(workdir_root, env, f"seed_{s}"), env, s, preset, tuple(overrides))
            for env in envs
            for s in seeds or [0]
        ]
    found = sorted(
        base
        for base, _, names in os.walk(workdir_root)
        if workdir_lib.CONFIG_FILE in names and os.path.basename(base).startswith("seed_")
    )
    if not found:
        raise ValueError(
            f"{workdir_root} holds no run (<root>/<env>/seed_<n>/config.json): give --env to "
            "start new runs"
        )
    return [Member(w, None, None, preset, tuple(overrides)) for w in found]


FLAGS = flags.FLAGS


def _define_flags():
    """Defined by main() only (see `agents.cli.run`)."""
    if "workdir_root" in FLAGS:
        return
    flags.DEFINE_multi_string(
        "env",
        [],
        "an agent's environment (repeat the flag): an arm_suite cell or dm_control/<domain>-"
        "<task>; with --workdir_root, every --env is trained with every --seed",
    )
    flags.DEFINE_multi_integer("seed", [], "random seeds (repeat the flag; default 0)")
    flags.DEFINE_string(
        "workdir_root",
        None,
        "directory of the agents' runs, <root>/<env>/seed_<seed> (agents.train workdirs); "
        "alone, resumes every run under it",
    )
    flags.DEFINE_multi_string(
        "workdir", [], "an agent's run directory (repeat the flag), instead of --workdir_root"
    )
    flags.DEFINE_enum("preset", None, sorted(PRESETS), "training budget (default study)")
    flags.DEFINE_multi_string(
        "set",
        [],
        "config override field=value for every agent, e.g. total_steps=6000000;"
        " fields: " + ", ".join(describe_fields(PRESETS["paper"])),
    )
    flags.DEFINE_enum(
        "batching",
        None,
        list(BATCHINGS),
        "how one update round runs over the agents: vmap (batched matmuls: accelerators) or "
        "map (one agent after the other in one call: CPUs); default by JAX's device",
    )
    flags.DEFINE_bool("progress", True, "show a progress bar (all agents' steps)")


def main(argv=None):
    """Console entry point (`python -m agents.population`)."""

    def body():
        members = members_from_flags(
            FLAGS.env, FLAGS.seed, FLAGS.workdir_root, FLAGS.workdir, FLAGS.preset, FLAGS.set
        )
        training.install_stop_handlers()
        try:
            summaries = train_population(members, progress=FLAGS.progress, batching=FLAGS.batching)
        except training.TrainingStopped as e:
            print(f"agents.population: {e}", file=sys.stderr)
            sys.exit(128 + e.signum)  # the shell's convention for "ended by this signal"
        for member, summary in zip(members, summaries):
            keys = ("env", "seed", "steps", "wall_s", "final_eval_success")
            keys += ("final_target_success", "converged", "converged_step")
            print(json.dumps(dict(workdir=member.workdir, **{k: summary.get(k) for k in keys})))

    cli.run(
        __name__, _define_flags, body, (ValueError, ckpt.CheckpointError, files.WorkdirBusy), argv
    )


if __name__ == "__main__":
    main()
