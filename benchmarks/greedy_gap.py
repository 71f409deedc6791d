"""Greedy against sampled actions of a trained policy on random training targets.

  python benchmarks/greedy_gap.py --workdir runs/optimality_principles_pos_vel_acc_id5 --episodes 100

The convergence criterion and the paper's evaluation act with the policy mean; training acts
with samples. Where the sampled policy succeeds and the greedy one does not, this prints how
the greedy failures end: their distance to the goal at the time limit (m, beside the cell's
tolerance) and how many end at rest (hand speed < 1 mm/s), i.e. parked at a fixed point
outside the tolerance rather than still moving. Both modes see the same targets (episode i
has environment seed `--seed` + i).
"""

import argparse
import json
import os

import numpy as np

import agents
import arm_suite

AT_REST = 1e-3  # m/s


def run_episodes(cell, policy, episodes, seed, deterministic, target_distribution):
    """-> list of (success, final distance to the goal (m), final hand speed (m/s))."""
    rng = np.random.default_rng(seed)
    env = arm_suite.load(cell, observation_mode="flat", target_distribution=target_distribution)
    results = []
    for i in range(episodes):
        env.random_state.seed(seed + i)  # targets and noise as arm_suite.load(seed=seed + i)
        time_step = env.reset()
        while not time_step.last():
            obs = arm_suite.policy_observation(time_step.observation)[None]
            time_step = env.step(policy(obs, deterministic=deterministic, rng=rng)[0])
        obs = time_step.observation
        hand = arm_suite.signal(obs, "hand_position")
        distance = float(np.linalg.norm(hand - arm_suite.signal(obs, "goal_position")))
        speed = float(np.linalg.norm(arm_suite.signal(obs, "hand_velocity")))
        # An episode ends before its time limit only at success (the task's termination).
        success = time_step.discount == 0.0
        results.append((success, distance, speed))
    return results, env.task.position_tolerance


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", required=True, help="a training run's workdir")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    policy = agents.load_policy(args.workdir)
    with open(os.path.join(args.workdir, "config.json")) as f:
        distribution = json.load(f)["config"]["target_distribution"]
    print(f"{policy.env_name} at step {policy.steps}, {distribution} targets")
    for deterministic in (True, False):
        results, tolerance = run_episodes(
            policy.env_name, policy, args.episodes, args.seed, deterministic, distribution
        )
        failed = [(d, v) for ok, d, v in results if not ok]
        line = (
            f"{'greedy ' if deterministic else 'sampled'}: success "
            f"{1 - len(failed) / len(results):.2f} of {len(results)}"
        )
        if failed:
            distances = np.array([d for d, _ in failed])
            at_rest = sum(v < AT_REST for _, v in failed)
            line += (
                f"; {len(failed)} failed, final distance {np.min(distances):.3f}-"
                f"{np.max(distances):.3f} m (median {np.median(distances):.3f}, tolerance "
                f"{tolerance:.3f}), {at_rest} of them at rest"
            )
        print(line)


if __name__ == "__main__":
    main()
