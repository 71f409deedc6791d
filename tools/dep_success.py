"""How often DEP alone meets each cell's requirement, per training-target distribution.

  python tools/dep_success.py --steps 100000 --cells baseline_pos_vel_acc_id3,hybrid_pos_vel_acc_id5

A cell whose requirement DEP never meets gives the learner no success to learn from during the
paper's DEP-only warm-up. Prints, per cell and distribution, the share of finished episodes
that ended in success and the env steps/s of the DEP-only loop.
"""

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from convergence import PANEL  # noqa: E402  (benchmarks/ is the script directory)

from agents.loop import Trainer  # noqa: E402
from agents.presets import get_preset  # noqa: E402

DEFAULT_CELLS = PANEL  # the convergence panel spans the difficulty


def dep_success(cell, distribution, steps, seed):
    """(success share of finished episodes, episodes, env steps/s) of `steps` DEP-only steps."""
    base = get_preset("study")
    config = dataclasses.replace(
        base,
        target_distribution=distribution,
        total_steps=steps,
        mpo=dataclasses.replace(
            base.mpo, steps_before_batches=steps + 1, replay_size=max(steps, base.mpo.batch_size)
        ),
    )
    trainer = Trainer(cell, seed, config)
    start = time.perf_counter()
    while trainer.steps < steps:
        trainer.step()
    rate = trainer.steps / (time.perf_counter() - start)
    episodes = trainer.drain_episodes()
    successes = np.array([s for _, s, _ in episodes], float)
    return successes.mean() if len(successes) else float("nan"), len(successes), rate


def target_distances(distribution, count=2000, seed=0):
    """Distances (m) of `count` training targets from the start hand."""
    import arm_suite

    task = arm_suite.load(DEFAULT_CELLS[0], target_distribution=distribution).task
    rs = np.random.RandomState(seed)
    targets = np.array([task.sample_target(rs)[:2] for _ in range(count)])
    return np.hypot(*(targets - np.array(arm_suite.START_HAND)).T)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", default=",".join(DEFAULT_CELLS))
    parser.add_argument("--distributions", default="box,joint")
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--distances", action="store_true", help="only print target-distance percentiles"
    )
    args = parser.parse_args()
    if args.distances:
        for distribution in args.distributions.split(","):
            p10, p50, p90 = np.percentile(target_distances(distribution), [10, 50, 90])
            print(
                f"{distribution}: distance from the start hand, percentiles 10/50/90 (m): "
                f"{p10:.2f} / {p50:.2f} / {p90:.2f}"
            )
        return
    print(f"{'cell':42s} {'targets':8s} {'success':>8s} {'episodes':>9s} {'steps/s':>8s}")
    for cell in args.cells.split(","):
        for distribution in args.distributions.split(","):
            share, count, rate = dep_success(cell, distribution, args.steps, args.seed)
            print(f"{cell:42s} {distribution:8s} {share:8.3%} {count:9d} {rate:8.0f}", flush=True)


if __name__ == "__main__":
    main()
