"""Learner throughput at the paper's sizes: MPO updates/s, and env steps/s of the full loop.

    python benchmarks/learner_speed.py [--rounds 5]

One update = one gradient step (critic + actor + duals + targets) on a batch of 256 with 20
action samples per state and 256-256 networks; a round is 30 updates in one jitted scan.
This machine's stated ceiling is about 98 updates/s (reference.md section 3).
"""

import argparse
import os
import sys
import time

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from agents.mpo import learning  # noqa: E402
from agents.mpo.config import MPOConfig  # noqa: E402

CEILING_UPDATES_PER_S = 98.0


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
    """Achieved GFLOP/s of the dominant matmul shape ((rows, width) @ (width, width), float32).

    Sets the realistic bound on updates/s here: update_flops / (this rate).
    """
    x = jax.random.normal(jax.random.PRNGKey(0), (rows, width), jax.numpy.float32)
    w = jax.random.normal(jax.random.PRNGKey(1), (width, width), jax.numpy.float32)
    matmul = jax.jit(lambda x, w: jax.nn.relu(x @ w))
    jax.block_until_ready(matmul(x, w))
    best = float("inf")
    for _ in range(3):  # best of 3: the cores are shared with other jobs
        start = time.perf_counter()
        for _ in range(repeats):
            out = matmul(x, w)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - start) / repeats)
    return 2.0 * rows * width * width / best / 1e9


def measure_updates_per_second(
    obs_dim: int = 56, act_dim: int = 6, config: MPOConfig = None, rounds: int = 5
) -> float:
    """Gradient steps per second of `make_update_round(config)`, after one warm-up (compile).

    Batches are generated and moved to the device before timing, so this is learner time only.
    """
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
    start = time.perf_counter()
    for i in range(rounds):
        state, metrics = update_round(state, batches[i % 2])
    jax.block_until_ready((state, metrics))
    return rounds * config.batch_iterations / (time.perf_counter() - start)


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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--obs-dim", type=int, default=48)  # arm_suite.POLICY_SIZE
    parser.add_argument(
        "--loop-seconds",
        type=float,
        default=60.0,
        help="duration of the timed training loop (0: skip it)",
    )
    parser.add_argument("--act-dim", type=int, default=6)
    args = parser.parse_args()
    config = MPOConfig()
    rate = measure_updates_per_second(args.obs_dim, args.act_dim, config, args.rounds)
    flops = update_flops(args.obs_dim, args.act_dim, config)
    gemm = measure_gemm_gflops()
    print(
        f"MPO updates/s: {rate:.1f} ({100 * rate / CEILING_UPDATES_PER_S:.0f} % of the "
        f"{CEILING_UPDATES_PER_S:.0f}/s ceiling; target >= 85 %) on {jax.devices()[0]}"
    )
    print(
        f"{flops / 1e9:.2f} GFLOP/update -> {rate * flops / 1e9:.0f} GFLOP/s achieved; the "
        f"256x256 matmul runs at {gemm:.0f} GFLOP/s here now, bounding updates/s at "
        f"{gemm * 1e9 / flops:.0f} ({100 * rate * flops / (gemm * 1e9):.0f} % of that bound)"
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
