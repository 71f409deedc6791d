"""Learning on a dm_control suite task: cartpole-balance with Tonic's MPO defaults, one core.

  python benchmarks/suite_learning.py [--workdir runs/suite_cartpole] [--steps 100000]

Aim: a greedy evaluation return >= 900 (of 1000) within 100k environment steps. Tonic's MPO
defaults, on top of the `paper` preset: one environment, 1000-step episodes (time_limit 10 s),
no DEP (cartpole has no muscles: uniform random warm-up), 10k warm-up steps, 50 updates of 100
every 50 steps (1 update per step), 5-step returns, 256-256 networks; an evaluation of 5 greedy
episodes every 10k steps (Tonic's test_episodes). Prints the curve (step, wall s, CPU s,
evaluation return) from log.csv and whether the aim was met. A workdir that holds the run
resumes it (see agents.training).
"""

import argparse
import os
import sys
import time

# One core, as the study's jobs run (study/backends.py); must precede the JAX import.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)
os.environ.setdefault("OMP_NUM_THREADS", "1")

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from agents import training  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402

ENV = "dm_control/cartpole-balance"
TONIC_MPO = [
    "num_envs=1",
    "time_limit=10",
    "mpo.batch_size=100",
    "mpo.batch_iterations=50",
    "mpo.steps_before_batches=10000",
    "mpo.steps_between_batches=50",
    "mpo.n_step=5",
    "mpo.replay_size=1000000",
    "eval_episodes=5",
]
AIM_RETURN, AIM_STEPS = 900.0, 100_000


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workdir", default="runs/suite_cartpole")
    parser.add_argument("--steps", type=int, default=AIM_STEPS)
    parser.add_argument("--eval-every", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], help="further config overrides")
    args = parser.parse_args()
    overrides = TONIC_MPO + [
        f"total_steps={args.steps}",
        f"eval_every={args.eval_every}",
        f"checkpoint_every={max(args.eval_every, 10_000)}",
    ]
    start = time.perf_counter()
    summary = training.train(
        args.workdir,
        env=ENV,
        seed=args.seed,
        preset="paper",
        overrides=overrides + args.set,
        progress=False,
    )
    print(
        f"{ENV}: {summary['steps']} env steps, {summary['updates']} updates, "
        f"wall {summary['wall_s']:.0f} s, CPU {summary['cpu_s']:.0f} s "
        f"(this call {time.perf_counter() - start:.0f} s)"
    )
    print("learning curve (step, wall_s, cpu_s, eval_return):")
    reached = None
    for row in workdir_lib.read_log(args.workdir):
        step, ret = int(row["step"]), float(row["eval_return"])
        print(f"  {step:>8} {float(row['wall_s']):8.0f} {float(row['cpu_s']):8.0f} {ret:8.1f}")
        if reached is None and ret >= AIM_RETURN:
            reached = step
    met = reached is not None and reached <= AIM_STEPS
    if met:
        verdict = f"met at step {reached}"
    elif summary["steps"] < AIM_STEPS:
        verdict = f"undecided (this run stopped at {summary['steps']} steps)"
    else:
        verdict = "NOT met"
    print(f"aim: eval return >= {AIM_RETURN:.0f} within {AIM_STEPS} steps -> {verdict}")


if __name__ == "__main__":
    main()
