"""What the number of action samples per state (`mpo.num_samples`) costs per update.

Scoring the target policy's samples with the target critic is about half of a study-size
update (BUILD_NOTES.md, "Session 8: the fractions on an AMD machine"), so fewer samples make
an update cheaper; whether the learner still learns as fast is a training experiment
(BUILD_NOTES.md, session 13), not this script's question.

  python benchmarks/sample_count_cost.py [--preset study] [--samples 20,10] [--repeats 3]

Each count's learner is timed `--repeats` times, the counts alternated, in this one process:
their rates compare as ratios on a noisy machine. Run it pinned and single-threaded:
  XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1" \\
    taskset -c 0 python benchmarks/sample_count_cost.py
"""

import argparse
import dataclasses
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402

from agents.presets import get_preset  # noqa: E402
from learner_speed import measure_updates_per_second  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="study")
    parser.add_argument(
        "--samples", default="20,10", help="comma-separated sample counts, the first the baseline"
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=30, help="update rounds per timing")
    parser.add_argument("--obs-dim", type=int, default=48)  # arm_suite.POLICY_SIZE
    parser.add_argument("--act-dim", type=int, default=6)
    args = parser.parse_args()
    base = get_preset(args.preset).mpo
    try:  # MPOConfig checks each count (a positive integer) and says so
        configs = {
            int(n): dataclasses.replace(base, num_samples=int(n)) for n in args.samples.split(",")
        }
    except ValueError as error:
        parser.error(f"--samples must be integers >= 1 separated by commas ({error})")
    counts = list(configs)
    rates = {n: [] for n in counts}
    for _ in range(args.repeats):
        for n, config in configs.items():
            _, per_cpu_s = measure_updates_per_second(
                args.obs_dim, args.act_dim, config, args.rounds
            )
            rates[n].append(per_cpu_s)
    print(
        f"preset {args.preset} ({'-'.join(map(str, base.hidden_sizes))}, batch {base.batch_size}, "
        f"{base.batch_iterations} updates per round), updates per CPU-second, "
        f"median of {args.repeats}:"
    )
    reference = float(np.median(rates[counts[0]]))
    for n in counts:
        median = float(np.median(rates[n]))
        print(
            f"  num_samples {n:3d}: {median:7.1f}  ({median / reference:.2f}x of {counts[0]}; "
            f"readings {', '.join(f'{r:.1f}' for r in rates[n])})"
        )


if __name__ == "__main__":
    main()
