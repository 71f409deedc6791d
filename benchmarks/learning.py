"""Learning benchmark: one cell at a preset (default `study`, baseline_pos_id2), then 100
greedy episodes.

  python benchmarks/learning.py [--workdir runs/learning_study] [--episodes 100] [--seed 0]

Prints the wall-clock of training, the greedy success rate on 100 random training targets
(policy mean, no DEP), and the learning curve from log.csv (eval success against wall time).
For a panel of cells and seeds with the convergence criterion use benchmarks/convergence.py.
"""

import argparse
import os
import sys
import time

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from agents import environments  # noqa: E402
from agents import training  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402
from agents.loop import make_envs, run_greedy_episodes  # noqa: E402
from agents.policy import load_policy  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--workdir", default="runs/learning_study")
    parser.add_argument("--env", default="baseline_pos_id2")
    parser.add_argument("--preset", default="study")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--set", action="append", default=[], help="config overrides")
    args = parser.parse_args()
    start = time.perf_counter()
    summary = training.train(
        args.workdir,
        env=args.env,
        seed=args.seed,
        preset=args.preset,
        overrides=args.set,
        progress=False,
    )
    wall = time.perf_counter() - start
    policy = load_policy(args.workdir)
    envs = make_envs(args.env, seed=args.seed + 999, count=10, time_limit=3.0)
    interface = environments.get(args.env).interface(envs[0])
    # run_greedy_episodes maps agent actions to commands itself: give it the policy mean.
    results = run_greedy_episodes(
        envs, lambda obs: policy.mean_std(obs)[0], args.episodes, interface
    )
    success = sum(r[1] for r in results) / len(results)
    length = sum(r[2] for r in results) / len(results)
    print(
        f"training: {summary['steps']} env steps, {summary['updates'] if 'updates' in summary else '?'} "
        f"updates, wall-clock {summary['wall_s']:.0f} s (this call {wall:.0f} s)"
    )
    print(
        f"greedy success on {len(results)} random targets: {success:.2%} "
        f"(mean episode length {length:.1f} control steps)"
    )
    print("learning curve (step, wall_s, eval_success):")
    for row in workdir_lib.read_log(args.workdir):
        print(f"  {row['step']:>8} {float(row['wall_s']):8.0f} {row['eval_success']}")
    print(
        f"aim: >= 90 % within 600 s -> {'met' if success >= 0.9 and summary['wall_s'] <= 600 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
