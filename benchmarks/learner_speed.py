"""Learner speed: updates/s against the CPU's matmul bound, and what a learner lever costs.

Throughput at the paper's and the study's sizes against this CPU's matmul bound; or (the
sweeps) the cost of one learner lever per update round, against a baseline timed in the same
process.

    python benchmarks/learner_speed.py [--rounds 5] [--loop-seconds 60]
    python benchmarks/learner_speed.py --num_samples 20,10 [--preset study] [--repeats 3]
    python benchmarks/learner_speed.py --hindsight_fraction 0,0.8 [--env baseline_pos_vel_acc_id3]
        [--replay_steps 100000] [--calls 30]

One update = one gradient step (critic + actor + duals + targets) on a batch of 256 with 20
action samples per state; a round is `batch_iterations` updates in one jitted scan (paper:
256-256 networks, 30 per round; study preset: 128-128, 5 per round). The bound is the update's
matmul FLOPs at the GFLOP/s of its dominant matmul, measured in the same run at both the shape
the learner uses ((2B, H) @ (H, H), one action sample at a time) and the one-shot (20 * 2B, H)
shape; the faster of the two is the bound. Rates are given per wall second and per CPU second
of the process (the second is robust to other jobs time-slicing the core). Run it on a quiet
machine, single-threaded:
XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" taskset -c 0 ...

The lever sweeps replace the default measurement. Each compares its values as ratios against
the first one given (the baseline), all timed in this one process, so that the ratios hold on
a noisy machine:

- `--num_samples N1,N2,...`: `mpo.num_samples` (action samples per state; scoring them with
  the target critic is about half of a study-size update). Updates per CPU second of the
  preset's learner at each count, on replay-shaped random batches, the counts alternated
  `--repeats` times (median). Whether the learner still learns as fast is a training
  experiment, not this question.
- `--hindsight_fraction F1,F2,...`: `mpo.hindsight_fraction` (the relabelled share of each
  batch, 0 = none; agents.hindsight). A replay is filled with `--replay_steps` DEP-driven
  steps of `--env`, then sampling a round's batches (`batch_iterations` x `batch_size`) at
  each share, and one jitted update round, are timed (median of `--calls` calls each) on the
  same replay contents.
"""

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from agents.mpo import learning  # noqa: E402
from agents.mpo.config import MPOConfig  # noqa: E402


def random_batches(
    rng: np.random.Generator, iterations: int, batch_size: int, obs_dim: int, act_dim: int
):
    """Replay-shaped random batches with a leading axis of length `iterations` (float32)."""
    f32 = np.float32
    return {
        "observation": rng.standard_normal((iterations, batch_size, obs_dim)).astype(f32),
        "action": rng.uniform(-1, 1, (iterations, batch_size, act_dim)).astype(f32),
        "reward": rng.standard_normal((iterations, batch_size)).astype(f32),
        "discount": np.full((iterations, batch_size), 0.99, f32),
        "next_observation": rng.standard_normal((iterations, batch_size, obs_dim)).astype(f32),
    }


def update_flops(obs_dim: int, act_dim: int, config: MPOConfig) -> float:
    """Matmul FLOPs (2 per multiply-add) of one `sgd_step`; backward counted as 2x forward.

    Scoring 2B states x N target-policy samples with the target critic dominates (~80 %);
    the critic's obs term of the first layer is computed once per state (see networks.py).
    """
    h = config.hidden_sizes
    torso = sum(a * b for a, b in zip(h[:-1], h[1:]))
    critic_sample = act_dim * h[0] + torso + h[-1]
    actor = obs_dim * h[0] + torso + 2 * h[-1] * act_dim
    b, n = config.batch_size, config.num_samples
    macs = (
        2 * b * (n * critic_sample + obs_dim * h[0])  # target critic on s' and s samples
        + 2 * b * actor  # target actor at s' and s
        + 3 * b * ((obs_dim + act_dim) * h[0] + torso + h[-1])  # critic fwd + bwd
        + 3 * b * actor
    )  # online actor fwd + bwd
    return 2.0 * macs


def measure_gemm_gflops(rows: int = 10240, width: int = 256, repeats: int = 20) -> float:
    """Achieved GFLOP/s (per CPU second, best of 3) of relu((rows, width) @ (width, width)),
    float32: the realistic bound on updates/s is update_flops / (this rate)."""
    x = jax.random.normal(jax.random.PRNGKey(0), (rows, width), jax.numpy.float32)
    w = jax.random.normal(jax.random.PRNGKey(1), (width, width), jax.numpy.float32)
    matmul = jax.jit(lambda x, w: jax.nn.relu(x @ w))
    jax.block_until_ready(matmul(x, w))
    best = float("inf")
    for _ in range(3):  # best of 3: the cores are shared with other jobs
        start = time.process_time()
        for _ in range(repeats):
            out = matmul(x, w)
        jax.block_until_ready(out)
        best = min(best, (time.process_time() - start) / repeats)
    return 2.0 * rows * width * width / best / 1e9


def measure_updates_per_second(
    obs_dim: int = 56, act_dim: int = 6, config: MPOConfig = None, rounds: int = 5
):
    """(updates per wall second, updates per CPU second) of `make_update_round(config)`, best
    of 3 timings after one warm-up (compile). Batches are generated and moved to the device
    before timing, so this is learner time only."""
    config = config or MPOConfig()
    update_round = learning.make_update_round(config)
    state = learning.init_learner(0, obs_dim, act_dim, config)
    rng = np.random.default_rng(0)
    batches = [
        jax.device_put(
            random_batches(rng, config.batch_iterations, config.batch_size, obs_dim, act_dim)
        )
        for _ in range(2)
    ]
    state, metrics = update_round(state, batches[0])  # compile
    jax.block_until_ready(metrics)
    best_wall = best_cpu = float("inf")
    for _ in range(3):
        start, cpu = time.perf_counter(), time.process_time()
        for i in range(rounds):
            state, metrics = update_round(state, batches[i % 2])
        jax.block_until_ready((state, metrics))
        best_wall = min(best_wall, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    updates = rounds * config.batch_iterations
    return updates / best_wall, updates / best_cpu


def report_learner(name, config, obs_dim, act_dim, rounds):
    """Prints one size's updates/s and its fraction of the one-core matmul bound."""
    wall_rate, cpu_rate = measure_updates_per_second(obs_dim, act_dim, config, rounds)
    flops = update_flops(obs_dim, act_dim, config)
    width, rows = config.hidden_sizes[-1], 2 * config.batch_size
    gemm = {
        f"({rows} x {width})": measure_gemm_gflops(rows, width, repeats=200),
        f"({config.num_samples * rows} x {width})": measure_gemm_gflops(
            config.num_samples * rows, width
        ),
    }
    shape, best = max(gemm.items(), key=lambda kv: kv[1])
    bound = best * 1e9 / flops
    print(
        f"{name} ({'-'.join(map(str, config.hidden_sizes))}, {config.batch_iterations} per "
        f"round): {wall_rate:.1f} updates/s wall, {cpu_rate:.1f} per CPU-s; "
        f"{flops / 1e9:.3f} GFLOP/update -> {cpu_rate * flops / 1e9:.0f} GFLOP/s. Matmul "
        + ", ".join(f"{k} @ ({width} x {width}) {v:.0f}" for k, v in gemm.items())
        + f" GFLOP/s: bound {bound:.0f} updates/s ({shape}); "
        f"**{100 * cpu_rate / bound:.0f} % of the bound** on one core (target >= 85 %)"
    )
    return cpu_rate, bound


def measure_training_loop(
    env_name="baseline_pos_id2", num_envs=10, seconds=60.0, warmup_steps=5000
):
    """Env steps/s of the full training loop at the paper's update ratio (30 updates of 256
    every 50 env steps, 256-256 nets), with the time shares of learner, acting, simulation.

    Only `steps_before_batches` is shortened (to `warmup_steps`) so the timed part is the
    steady state; the first update round (compilation) is excluded. Also returns the env
    steps/s of the DEP-only warm-up (the paper's first 1e6 steps).
    """
    from agents.config import TrainConfig
    from agents.loop import Trainer

    config = TrainConfig(
        num_envs=num_envs, mpo=MPOConfig(steps_before_batches=warmup_steps, replay_size=100_000)
    )
    trainer = Trainer(env_name, 0, config)
    start = time.perf_counter()
    while trainer.steps + num_envs < warmup_steps:  # DEP alone, no update yet
        trainer.step()
    dep_only_rate = trainer.steps / (time.perf_counter() - start)
    while trainer.updates == 0:  # the first round compiles
        trainer.step()
    trainer.timers = dict(learner=0.0, acting=0.0, simulation=0.0)
    steps0, start = trainer.steps, time.perf_counter()
    while time.perf_counter() - start < seconds:
        trainer.step()
    wall = time.perf_counter() - start
    steps = trainer.steps - steps0
    shares = {k: v / wall for k, v in trainer.timers.items()}
    return (
        steps / wall,
        shares,
        trainer.updates / max(trainer.steps - warmup_steps, 1),
        dep_only_rate,
    )


SINGLE_THREADED = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def _rounds(config, rounds):
    """Update rounds per timing: `rounds` at the paper's 30 updates per round, proportionally
    more for shorter rounds (the study preset's 5 updates: 6x)."""
    return max(1, rounds * 30 // config.batch_iterations)


def _values(text, kind, what, parser):
    """The comma-separated values of a sweep flag as `kind`s; parser.error naming `what` if
    one does not parse."""
    try:
        return [kind(v) for v in text.split(",") if v.strip()]
    except ValueError:
        parser.error(f"{what} separated by commas, got {text!r}")


def sweep_num_samples(preset, counts, repeats, rounds, obs_dim, act_dim):
    """Prints updates per CPU second of `preset`'s learner at each of `counts` action samples
    per state (median of `repeats` timings, the counts alternated) and each one's ratio to the
    first count's."""
    from agents.presets import get_preset

    base = get_preset(preset).mpo
    # MPOConfig checks each count (a positive integer) and says so.
    configs = [dataclasses.replace(base, num_samples=n) for n in counts]
    rates = [[] for _ in configs]
    for _ in range(repeats):
        for i, config in enumerate(configs):
            _, per_cpu_s = measure_updates_per_second(
                obs_dim, act_dim, config, _rounds(config, rounds)
            )
            rates[i].append(per_cpu_s)
    print(
        f"preset {preset} ({'-'.join(map(str, base.hidden_sizes))}, batch {base.batch_size}, "
        f"{base.batch_iterations} updates per round), updates per CPU-second, "
        f"median of {repeats}:"
    )
    reference = float(np.median(rates[0]))
    for n, readings in zip(counts, rates):
        median = float(np.median(readings))
        print(
            f"  num_samples {n:3d}: {median:7.1f}  ({median / reference:.2f}x of {counts[0]}; "
            f"readings {', '.join(f'{r:.1f}' for r in readings)})"
        )


def _median_seconds(fn, calls):
    """Median wall seconds of `calls` calls of fn() (its result waited for)."""
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def sweep_hindsight_fraction(env, preset, fractions, replay_steps, calls):
    """Prints what sampling a round costs at each relabelled share in `fractions` (0: none),
    against one jitted update round, on one replay of `replay_steps` DEP steps of `env`: each
    share's sample + update time, its increase over no relabelling, and its ratio to the first
    share's."""
    from agents.config import apply_overrides
    from agents.loop import Trainer
    from agents.presets import get_preset
    from agents.replay import Replay

    # The trainer's replay relabels (a share > 0 gives it the goal space); no update runs.
    config = apply_overrides(
        get_preset(preset),
        [f"mpo.hindsight_fraction={max(fractions)}", f"mpo.steps_before_batches={10**9}"],
    )
    trainer = Trainer(env, 0, config)
    start = time.perf_counter()
    while trainer.steps < replay_steps:
        trainer.collect()
    fill_s = time.perf_counter() - start
    relabelling = trainer.replay
    plain = Replay(
        **{
            k: getattr(relabelling, k)
            for k in ("capacity", "n_step", "obs_dim", "act_dim", "num_envs")
        },
        discount=relabelling.gamma,
        seed=0,
    )
    plain.load_state_dict(relabelling.state_dict())
    share = (relabelling._data["lookahead"][: relabelling.total_rows] >= 2).mean()
    mpo = config.mpo

    def sample_seconds(fraction):
        if fraction == 0:  # a replay without relabelling, not one relabelling a share of 0
            return _median_seconds(
                lambda: plain.sample_many(mpo.batch_iterations, mpo.batch_size), calls
            )
        # The share is read at each draw (Replay._relabel), so one replay serves every share.
        relabelling.hindsight_fraction = fraction
        return _median_seconds(
            lambda: relabelling.sample_many(mpo.batch_iterations, mpo.batch_size), calls
        )

    none_s = sample_seconds(0)
    sampled = [none_s if f == 0 else sample_seconds(f) for f in fractions]
    batch = relabelling.sample_many(mpo.batch_iterations, mpo.batch_size)
    learner = trainer.learner
    trainer._round(learner, batch)  # compile
    update_s = _median_seconds(lambda: trainer._round(learner, batch)[0], calls)
    print(
        f"{env}, preset {preset} ({mpo.batch_iterations} x {mpo.batch_size} per round, "
        f"n = {mpo.n_step}, horizon {relabelling.horizon} steps): {trainer.steps} DEP steps "
        f"in {fill_s:.0f} s, {100 * share:.1f} % of them relabelling candidates"
    )
    print(f"update round (jitted):               {1e3 * update_s:7.2f} ms")
    print(f"sample a round, no relabelling:      {1e3 * none_s:7.2f} ms")
    baseline = sampled[0] + update_s
    for fraction, seconds in zip(fractions, sampled):
        extra = seconds - none_s
        print(
            f"hindsight_fraction {fraction:.2f}: sample a round {1e3 * seconds:7.2f} ms "
            f"({1e3 * extra:+.2f} ms: {100 * extra / (none_s + update_s):+.1f} % on sample + "
            f"update); sample + update {(seconds + update_s) / baseline:.3f}x of "
            f"{fractions[0]:.2f}"
        )
    print("(a round every steps_between_batches env steps; acting and physics come on top)")


def _worker(spec):
    """Child process: prints updates per wall second of one size (spec 'H,iterations,rounds')."""
    hidden, iterations, rounds = (int(x) for x in spec.split(","))
    config = MPOConfig(hidden_sizes=(hidden, hidden), batch_iterations=iterations)
    print(json.dumps(measure_updates_per_second(48, 6, config, rounds)[0]))


def measure_core_layouts(config, rounds, cores, available):
    """Aggregate updates/s of `cores` single-threaded processes (one pinned per core, all timed
    at once) and of one process whose XLA uses `cores` threads: the study's local backend runs
    the first layout (study/backends.py); this says what it gains over the second."""
    spec = f"{config.hidden_sizes[-1]},{config.batch_iterations},{rounds}"
    command = [sys.executable, os.path.abspath(__file__), "--worker", spec]

    def run(flags, pinned):
        env = dict(os.environ, XLA_FLAGS=flags)
        pin = ["--pin", ",".join(str(core) for core in pinned)]
        return subprocess.Popen(command + pin, env=env, stdout=subprocess.PIPE)

    singles = [run(SINGLE_THREADED, [core]) for core in available[:cores]]
    aggregate = sum(float(p.communicate()[0]) for p in singles)
    flags = f"--xla_cpu_multi_thread_eigen=true intra_op_parallelism_threads={cores}"
    multi = run(flags, available[:cores])
    threaded = float(multi.communicate()[0])
    return aggregate, threaded


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--rounds",
        type=int,
        default=5,
        help="update rounds per timing at the paper's 30 updates per round (shorter rounds: "
        "proportionally more)",
    )
    parser.add_argument("--obs-dim", type=int, default=48)  # arm_suite.POLICY_SIZE
    parser.add_argument(
        "--loop-seconds",
        type=float,
        default=60.0,
        help="duration of the timed training loop (0: skip it)",
    )
    parser.add_argument("--act-dim", type=int, default=6)
    parser.add_argument(
        "--cores",
        type=int,
        default=len(os.sched_getaffinity(0)),  # read before this process pins itself
        help="cores for the all-cores layouts (0: skip them)",
    )
    parser.add_argument(
        "--num_samples",
        default="",
        help="sweep: comma-separated mpo.num_samples values, the first the baseline, e.g. 20,10",
    )
    parser.add_argument(
        "--hindsight_fraction",
        default="",
        help="sweep: comma-separated mpo.hindsight_fraction values in [0, 1] (0: none), the "
        "first the baseline, e.g. 0,0.8",
    )
    parser.add_argument("--preset", default="study", help="the sweeps' learner")
    parser.add_argument(
        "--repeats", type=int, default=3, help="--num_samples: timings per count, alternated"
    )
    parser.add_argument(
        "--env",
        default="baseline_pos_vel_acc_id3",
        help="--hindsight_fraction: the arm_suite cell whose DEP steps fill the replay",
    )
    parser.add_argument(
        "--replay_steps",
        type=int,
        default=100_000,
        help="--hindsight_fraction: DEP steps into the replay",
    )
    parser.add_argument(
        "--calls",
        type=int,
        default=30,
        help="--hindsight_fraction: timed calls per measurement (median)",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    parser.add_argument("--pin", help=argparse.SUPPRESS)  # comma-separated cores
    args = parser.parse_args()
    counts = _values(args.num_samples, int, "--num_samples must be integers >= 1", parser)
    fractions = _values(
        args.hindsight_fraction, float, "--hindsight_fraction must be numbers in [0, 1]", parser
    )
    if any(n < 1 for n in counts):
        parser.error(f"--num_samples must be integers >= 1, got {args.num_samples!r}")
    if not all(0 <= f <= 1 for f in fractions):
        parser.error(
            f"--hindsight_fraction must each be in [0, 1], got {args.hindsight_fraction!r}"
        )
    if fractions and max(fractions) == 0:
        parser.error("--hindsight_fraction needs a value > 0 to compare against none")
    available = sorted(os.sched_getaffinity(0))
    if args.pin is not None:  # before any JAX computation starts its threads
        os.sched_setaffinity(0, {int(core) for core in args.pin.split(",")})
    else:  # the one-core figures: this process on one core, whatever else the machine runs
        os.sched_setaffinity(0, {available[0]})
    if args.worker:
        return _worker(args.worker)
    if counts or fractions:
        print(f"device: {jax.devices()[0]}; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
        if counts:
            sweep_num_samples(
                args.preset, counts, args.repeats, args.rounds, args.obs_dim, args.act_dim
            )
        if fractions:
            sweep_hindsight_fraction(
                args.env, args.preset, fractions, args.replay_steps, args.calls
            )
        return
    from agents.presets import get_preset

    print(f"device: {jax.devices()[0]}; XLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    study = get_preset("study").mpo
    for name, config in (("paper sizes", MPOConfig()), ("study sizes", study)):
        rounds = _rounds(config, args.rounds)
        cpu_rate, bound = report_learner(name, config, args.obs_dim, args.act_dim, rounds)
        if args.cores > 1:
            aggregate, threaded = measure_core_layouts(config, rounds, args.cores, available)
            print(
                f"  all {args.cores} cores: {args.cores} single-threaded processes "
                f"{aggregate:.1f} updates/s in aggregate ({100 * aggregate / (args.cores * bound):.0f} "
                f"% of {args.cores} x the one-core bound); one {args.cores}-threaded process "
                f"{threaded:.1f} updates/s: ratio {aggregate / threaded:.2f}"
            )
    if args.loop_seconds > 0:
        steps_per_s, shares, ratio, dep_rate = measure_training_loop(seconds=args.loop_seconds)
        print(
            f"full training loop (10 envs, paper update ratio {ratio:.2f} updates/step): "
            f"{steps_per_s:.1f} env steps/s; time shares: "
            + ", ".join(f"{k} {100 * v:.1f} %" for k, v in shares.items())
        )
        print(f"DEP-only warm-up: {dep_rate:.0f} env steps/s")
        hours = (1e6 / dep_rate + 4e6 / steps_per_s) / 3600
        print(
            f"extrapolated paper preset (1e6 DEP-only + 4e6 learning steps): {hours:.1f} h "
            "per cell on this machine"
        )


if __name__ == "__main__":
    main()
