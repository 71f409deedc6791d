"""The paper's metrics of trained agents under each deterministic action, side by side.

  python tools/greedy_action_metrics.py --rollouts 200 WORKDIR [WORKDIR ...]

For each run: `--rollouts` evaluation rollouts on the paper's fixed target (as
`analysis.evaluate` collects them) acting with the Gaussian mean and with the mean of the
executed, clipped action (`greedy_action` mean / executed_mean), then the success rate,
p_line, v_bell, u_triphasic and the movement time (s) of each. Nothing is written into the
workdirs.
"""

import argparse
import os
import sys
import warnings

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import agents  # noqa: E402
import arm_suite  # noqa: E402
from agents.mpo.acting import GREEDY_ACTIONS  # noqa: E402
from analysis import evaluate  # noqa: E402
from analysis import rollouts as rollouts_lib  # noqa: E402

KEYS = ("success_rate", "p_line", "v_bell", "u_triphasic", "movement_time")


def metrics(workdir, greedy_action, num_rollouts, seed):
    """-> {key: value} for KEYS (NaN where a metric is undefined)."""
    policy = agents.load_policy(workdir, greedy_action=greedy_action)
    cell = arm_suite.parse_name(policy.env_name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # degenerate readings give NaN, printed as such
        rollouts = rollouts_lib.collect_rollouts(
            policy.env_name, policy, num_rollouts=num_rollouts, seed=seed, progress=False
        )
        results, _ = evaluate.evaluate_rollouts(
            rollouts, target_radius=arm_suite.tolerance_for_index(cell["index_of_difficulty"])
        )
    return policy, {k: float(results[k]) for k in KEYS}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdirs", nargs="+", help="training run workdirs")
    parser.add_argument("--rollouts", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.rollouts < 1:
        parser.error(f"--rollouts must be >= 1, got {args.rollouts}")
    print(f"{'run':44s} {'cell':40s} {'action':13s} " + " ".join(f"{k:>13s}" for k in KEYS))
    for workdir in args.workdirs:
        for greedy_action in GREEDY_ACTIONS:
            policy, values = metrics(workdir, greedy_action, args.rollouts, args.seed)
            row = " ".join(
                f"{'-' if np.isnan(values[k]) else format(values[k], '.2f'):>13s}" for k in KEYS
            )
            print(f"{workdir[-44:]:44s} {policy.env_name:40s} {greedy_action:13s} {row}")


if __name__ == "__main__":
    main()
