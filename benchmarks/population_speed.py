"""Population learner throughput (agents.population): agent-updates/s of one population round
over P agents, against P separate single-threaded processes, and env steps/s of the loop.

    python benchmarks/population_speed.py                          # the full measurement
    python benchmarks/population_speed.py --sizes study --populations 1,2,4 --rounds 2 \
        --loop_seconds 10 --loop_populations 1,2                   # a short check

One agent-update = one gradient step of one agent (critic + actor + duals + targets). Sizes:
`study` = agents/presets.py's study learner (128-128, batch 256, 20 samples, 5 iterations per
round), `paper` = the paper's (256-256, 30 iterations). Each measurement runs in a worker
process of its own, so that its XLA thread settings are set before JAX starts:

- `1 thread`: pinned to one core, single-threaded XLA (the study's local-backend job). It
  times the unbatched round of one agent (u1: one separate single-threaded process) and the
  population round in both batchings (`vmap`: batched matmuls; `map`: the agents one after
  the other inside the one call; agents.population.make_population_round), alternately in
  the same process, best of --rounds each. On C cores, P separate processes give
  min(P, C) * u1; one single-threaded population per core gives min(P, C) * rate(ceil(P / C)
  agents).
- `C-thread`: one population with XLA's default threads (all C cores), not pinned.

On a GPU (JAX's default device) the population runs there, and the separate processes are the
CPU baseline (JAX_PLATFORMS=cpu, one pinned single-threaded process, times the CPU count).
The GPU target: the 48-cell paper-preset study in <= 6 h on one H100, ~7k
agent-updates/s and ~11k env steps/s across the population.

The loop part (--loop_seconds > 0) steps P arm_suite agents (10 envs each, different cells)
with the `study` update ratio (5 updates of 256 every 50 env steps) in one single-threaded
pinned process, after a short warm-up and the first (compiling) round: env steps/s across the
population and its agent-updates/s, against one agent alone.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

SINGLE_THREAD_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
OBS_DIM, ACT_DIM = 48, 6  # arm_suite.POLICY_SIZE, its six muscles
GPU_TARGET_UPDATES, GPU_TARGET_STEPS = 7000, 11000


def sizes(name):
    """The learner settings of `name` ('study' or 'paper'), as an MPOConfig."""
    from agents.presets import PRESETS

    mpo = PRESETS[name].mpo
    return mpo.replace(replay_size=10_000)  # the replay plays no part in a round


# ----------------------------------------------------------------------------- the workers
def random_batches(rng, leading, config):
    """Replay-shaped float32 batches with leading axes `leading` + (iterations, batch)."""
    import numpy as np

    shape = tuple(leading) + (config.batch_iterations, config.batch_size)
    return {
        "observation": rng.standard_normal(shape + (OBS_DIM,)).astype(np.float32),
        "action": rng.uniform(-1, 1, shape + (ACT_DIM,)).astype(np.float32),
        "reward": rng.standard_normal(shape).astype(np.float32),
        "discount": np.full(shape, 0.99, np.float32),
        "next_observation": rng.standard_normal(shape + (OBS_DIM,)).astype(np.float32),
    }


def _timed(call, rounds):
    """Best seconds of `rounds` timed calls of call() (which blocks until done)."""
    best = math.inf
    for _ in range(rounds):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best


def learner_worker(size, populations, rounds, baseline, batchings):
    """Prints one JSON line per P: agent-updates/s of the population round for each batching
    ('vmap', 'map'; and of the unbatched round of one agent, timed alternately with them, if
    `baseline`)."""
    import jax
    import numpy as np

    from agents.mpo import learning
    from agents.population import make_population_round

    config = sizes(size)
    rng = np.random.default_rng(0)
    single = learning.make_update_round(config)
    one = [learning.init_learner(0, OBS_DIM, ACT_DIM, config)]
    one_batches = jax.device_put(random_batches(rng, (), config))

    def run_single():
        one[0], metrics = single(one[0], one_batches)
        jax.block_until_ready(metrics)

    if baseline:
        run_single()  # compile
    rounds_of = {b: make_population_round(config, b) for b in batchings}
    for p in populations:
        line = _population_rates(
            p, config, rng, rounds_of, run_single if baseline else None, rounds
        )
        print(json.dumps(dict(line, size=size, device=str(jax.devices()[0]))), flush=True)


def _population_rates(p, config, rng, rounds_of, run_single, rounds):
    """{p, compile_s: {batching: s}, <batching>: agent-updates/s, single: updates/s (if
    run_single)}, the calls timed alternately (the load of a shared machine hits all alike)."""
    import jax
    import numpy as np

    from agents.mpo import learning
    from agents.population import _stack

    state = [_stack([learning.init_learner(i, OBS_DIM, ACT_DIM, config) for i in range(p)])]
    batches = jax.device_put(random_batches(rng, (p,), config))
    due = jax.device_put(np.ones(p, bool))
    calls = {}
    for batching, population_round in rounds_of.items():

        def call(population_round=population_round):
            state[0], metrics = population_round(state[0], batches, due)
            jax.block_until_ready(metrics)

        calls[batching] = call
    if run_single is not None:
        calls["single"] = run_single
    line = {"p": p, "compile_s": {}}
    for batching in rounds_of:
        start = time.perf_counter()
        calls[batching]()  # compile
        line["compile_s"][batching] = time.perf_counter() - start
    best = {name: math.inf for name in calls}
    for _ in range(rounds):
        for name, call in calls.items():
            best[name] = min(best[name], _timed(call, 1))
    for name, seconds in best.items():
        line[name] = (1 if name == "single" else p) * config.batch_iterations / seconds
    return line


def loop_worker(size, populations, seconds, warmup_steps, windows=6):
    """Prints one JSON line per P: env steps/s and agent-updates/s across a population of P
    arm_suite agents in the training loop (collect, population round), after the first round.
    Every population is built and warmed first, then timed in `windows` turns of seconds /
    windows each, the populations taking turns (the load of a shared machine hits all alike).
    """
    from agents.config import TrainConfig

    mpo = sizes(size).replace(steps_before_batches=warmup_steps, replay_size=20_000)
    config = TrainConfig(mpo=mpo, num_envs=10, target_distribution="joint")
    loops = [_Loop(p, config) for p in populations]
    for _ in range(windows):
        for loop in loops:
            loop.run(seconds / windows)
    for loop in loops:
        print(json.dumps(dict(loop.rates(), size=size)), flush=True)


class _Loop:
    """P arm_suite agents (different cells, 10 envs each) stepped as agents.population does."""

    def __init__(self, p, config):
        import arm_suite
        from agents.loop import Trainer
        from agents.population import StackedLearners

        self.p = p
        self.trainers = [
            Trainer(arm_suite.ALL[i % len(arm_suite.ALL)], i, config) for i in range(p)
        ]
        self.learners = StackedLearners(self.trainers, config.mpo)
        while min(t.updates for t in self.trainers) == 0:  # DEP warm-up, the compiling round
            self.iteration()
        for trainer in self.trainers:
            trainer.timers = {"learner": 0.0, "acting": 0.0, "simulation": 0.0}
        self.wall = self.steps = self.updates = 0.0

    def iteration(self):
        for trainer in self.trainers:
            trainer.collect()
        due = [t for t in self.trainers if t.update_due()]
        if due:
            self.learners.update(due)

    def run(self, seconds):
        steps = sum(t.steps for t in self.trainers)
        updates = sum(t.updates for t in self.trainers)
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.iteration()
        self.wall += time.perf_counter() - start
        self.steps += sum(t.steps for t in self.trainers) - steps
        self.updates += sum(t.updates for t in self.trainers) - updates

    def rates(self):
        """{p, steps_per_s, updates_per_s (across the population), shares (of wall time)}."""
        timers = self.trainers[0].timers
        return {
            "p": self.p,
            "steps_per_s": self.steps / self.wall,
            "updates_per_s": self.updates / self.wall,
            "shares": {k: sum(t.timers[k] for t in self.trainers) / self.wall for k in timers},
        }


# ------------------------------------------------------------------------------ the driver
def _worker(args, env_changes, pin=None):
    """Runs this script as a worker with `args`; returns its JSON lines."""
    env = dict(os.environ)
    for key, value in env_changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    cmd = [sys.executable, os.path.abspath(__file__)] + args
    if pin is not None:
        cmd += [f"--pin={pin}"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"worker {args} failed:\n{out.stderr[-3000:]}")
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def _probe_backend():
    code = "import jax; print(jax.default_backend())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    return out.stdout.strip().splitlines()[-1] if out.returncode == 0 else "cpu"


def _keep_best(table, rows):
    """Merges worker rows into table[(size, p)], keeping the best rate of each measurement."""
    for row in rows:
        entry = table.setdefault((row["size"], row["p"]), {})
        for key, value in row.items():
            if isinstance(value, float) and key in BATCHINGS + ("single",):
                entry[key] = max(entry.get(key, 0.0), value)
            else:
                entry.setdefault(key, value)


BATCHINGS = ("map", "vmap")
SIZES = ("study", "paper")


def main():
    parser = argparse.ArgumentParser(
        description=" ".join(__doc__.split("\n\n")[0].split()),
    )
    parser.add_argument(
        "--sizes", default="study,paper", help="learner sizes, comma-separated: study, paper"
    )
    parser.add_argument(
        "--populations", default="1,2,4,8,16,48", help="population sizes P, comma-separated"
    )
    parser.add_argument(
        "--batchings",
        default="map,vmap",
        help="population rounds to time, comma-separated: " + ", ".join(BATCHINGS),
    )
    parser.add_argument("--rounds", type=int, default=3, help="timed rounds per P (best of)")
    parser.add_argument("--repeats", type=int, default=1, help="whole measurements (best of)")
    parser.add_argument("--no_all_threads", action="store_true", help="skip the all-threads run")
    parser.add_argument(
        "--no_pin",
        action="store_true",
        help="do not pin the 1-thread workers to one core (on a loaded machine a pinned worker "
        "cannot move off a busy core; the in-process ratios stay comparable)",
    )
    parser.add_argument("--loop_seconds", type=float, default=30.0, help="0: skip the loop")
    parser.add_argument(
        "--loop_populations", default="1,2,4,8", help="P for the loop part (1 always added)"
    )
    parser.add_argument("--loop_warmup", type=int, default=1000, help="DEP-only steps per agent")
    parser.add_argument("--worker", choices=("learner", "loop"), help=argparse.SUPPRESS)
    parser.add_argument("--size", help=argparse.SUPPRESS)
    parser.add_argument("--baseline", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--pin", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.pin is not None:
        os.sched_setaffinity(0, {args.pin})
    populations = [int(p) for p in args.populations.split(",") if p]
    batchings = [b for b in args.batchings.split(",") if b]
    size_names = [name for name in args.sizes.split(",") if name]
    for what, given, valid in (
        ("--batchings", batchings, BATCHINGS),
        ("--sizes", size_names, SIZES),
    ):
        unknown = [name for name in given if name not in valid]
        if unknown:
            parser.error(f"{what}: unknown {', '.join(unknown)}; valid: {', '.join(valid)}")
    if args.worker == "learner":
        return learner_worker(args.size, populations, args.rounds, args.baseline, batchings)
    if args.worker == "loop":
        return loop_worker(args.size, populations, args.loop_seconds, args.loop_warmup)

    cores = len(os.sched_getaffinity(0))
    backend = _probe_backend()
    pin = None if args.no_pin else min(os.sched_getaffinity(0))
    all_threads = {k: None for k in SINGLE_THREAD_ENV}  # XLA's defaults: every core
    print(
        f"population_speed: backend {backend}, {cores} CPU cores, load average "
        f"{os.getloadavg()[0]:.1f} at the start; agent-updates/s, (xN) = against P separate "
        "single-threaded processes"
    )
    for size in size_names:
        common = [
            "--worker=learner",
            f"--size={size}",
            f"--rounds={args.rounds}",
            f"--batchings={','.join(batchings)}",
        ]
        per_core = sorted(set(populations) | {math.ceil(p / cores) for p in populations})
        single, threaded, device = {}, {}, {}
        for _ in range(args.repeats):
            if backend == "cpu":
                populations_arg = "--populations=" + ",".join(map(str, per_core))
                rows = _worker(common + ["--baseline", populations_arg], SINGLE_THREAD_ENV, pin)
                _keep_best(single, rows)
                if not args.no_all_threads:
                    populations_arg = "--populations=" + ",".join(map(str, populations))
                    _keep_best(threaded, _worker(common + [populations_arg], all_threads))
            else:  # the baseline on this machine's CPU; the population on the device
                cpu_env = dict(SINGLE_THREAD_ENV, JAX_PLATFORMS="cpu")
                rows = _worker(common + ["--baseline", "--populations=1"], cpu_env, pin)
                _keep_best(single, rows)
                populations_arg = "--populations=" + ",".join(map(str, populations))
                _keep_best(device, _worker(common + [populations_arg], {}))
        # Each P's rates against the u1 timed alternately with them, in the same process.
        u1_best = max(row["single"] for row in single.values())
        print(
            f"\n[{size}] u1 (one agent, unbatched round, 1 thread"
            + (", pinned to one core" if pin is not None else "")
            + f"): up to {u1_best:.1f} updates/s; P separate single-threaded processes on "
            f"{cores} cores: min(P, {cores}) * u1, u1 timed alternately with each population"
        )
        for p in populations:
            row = single[(size, math.ceil(p / cores))] if backend == "cpu" else None
            u1 = row["single"] if row is not None else u1_best
            apart = min(p, cores) * u1
            cells = [f"P={p:3d}: separate {apart:8.1f}"]
            for batching in batchings:
                if backend == "cpu":
                    rate = min(p, cores) * row[batching]
                    cells.append(f"1-thread {batching} per core {rate:8.1f} (x{rate / apart:.2f})")
                    if (size, p) in threaded:  # another process: against the best u1
                        rate = threaded[(size, p)][batching]
                        apart_best = min(p, cores) * u1_best
                        cells.append(
                            f"{cores}-thread {batching} {rate:8.1f} (x{rate / apart_best:.2f})"
                        )
                else:
                    row = device[(size, p)]
                    rate = row[batching]
                    cells.append(
                        f"{row['device']} {batching} {rate:9.1f} (x{rate / apart:.1f}; compile "
                        f"{row['compile_s'][batching]:.0f} s)"
                    )
            print("  " + " | ".join(cells))
        if backend != "cpu" and size == "paper":
            best = max(max(row.get(b, 0.0) for b in batchings) for row in device.values())
            print(f"  GPU target: ~{GPU_TARGET_UPDATES} agent-updates/s; best here {best:.0f}")
    if args.loop_seconds > 0:
        loop_p = sorted({1} | {int(p) for p in args.loop_populations.split(",") if p})
        rows = _worker(
            [
                "--worker=loop",
                "--size=study",
                f"--loop_seconds={args.loop_seconds}",
                f"--loop_warmup={args.loop_warmup}",
                "--populations=" + ",".join(map(str, loop_p)),
            ],
            SINGLE_THREAD_ENV if backend == "cpu" else {},
            pin,
        )
        alone = rows[0]["steps_per_s"]
        where = f"learner on {backend}"
        if backend == "cpu":
            where = "1 thread" + (", pinned to one core" if pin is not None else "")
        print(
            f"\n[loop: study learner and update ratio, 10 envs per agent, {where}, the device's "
            "default batching] env steps/s across the population (x: against one agent alone)"
        )
        for row in rows:
            shares = ", ".join(f"{k} {100 * v:.0f} %" for k, v in row["shares"].items())
            print(
                f"  P={row['p']:3d}: {row['steps_per_s']:8.1f} env steps/s "
                f"(x{row['steps_per_s'] / alone:.2f}), {row['updates_per_s']:7.1f} "
                f"agent-updates/s; time: {shares}"
            )
        if backend != "cpu":
            print(f"  GPU target: ~{GPU_TARGET_STEPS} env steps/s across the population")
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
