"""Deterministic against sampled actions of a trained policy on random training targets.

  python benchmarks/greedy_gap.py --workdir runs/optimality_principles_pos_vel_acc_id5 --episodes 100

Training acts with samples; the convergence criterion and the evaluation act with the run's
deterministic action (`greedy_action`): `mean`, the Gaussian mean (Tonic's test action), or
`executed_mean`, the mean of the executed, clipped sampled action, which differs from the mean
wherever the Gaussian reaches past a bound of the action box. For each mode this prints the
success rate, how its failures end (distance to the goal at the time limit, m, beside the
cell's tolerance; how many at rest, hand speed < 1 mm/s: parked at a fixed point outside the
tolerance rather than still moving), and the success per band of the goal's joint margin (how
far inside the 0-120 degree joint ranges its joint angles lie). All modes see the same targets
(episode i has environment seed `--seed` + i).
"""

import argparse
import json
import os

import numpy as np

import agents
import arm_suite
from arm_suite import arm as arm_lib

AT_REST = 1e-3  # m/s
MARGIN_BANDS = (0, 5, 10, 20, 60)  # degrees: success is printed per band of the goal's margin


def actor(workdir, mode, seed):
    """obs (1, obs_dim) -> env action (1, A) for `mode` in MODES."""
    if mode == "sampled":
        policy, rng = agents.load_policy(workdir), np.random.default_rng(seed)
        return lambda obs: policy(obs, deterministic=False, rng=rng)
    return agents.load_policy(workdir, greedy_action=mode)


MODES = ("mean", "executed_mean", "sampled")


def joint_margin_deg(goal):
    """Degrees between the goal's joint angles (inverse kinematics) and the nearer end of the
    joint range, the smaller over both joints."""
    angles = np.rad2deg(arm_lib.inverse_kinematics(goal[0], goal[1]))
    lo, hi = arm_lib.JOINT_RANGE_DEG
    return float(np.min(np.minimum(angles - lo, hi - angles)))


def run_episodes(cell, act, episodes, seed, targets):
    """-> list of (success, final distance to the goal (m), final hand speed (m/s), the goal's
    joint margin (degrees: how far its nearer joint angle lies inside the joint range)).
    `targets`: arm_suite.load's target_distribution and target_joint_margin_deg."""
    env = arm_suite.load(cell, observation_mode="flat", **targets)
    results = []
    for i in range(episodes):
        env.random_state.seed(seed + i)  # targets and noise as arm_suite.load(seed=seed + i)
        time_step = env.reset()
        margin = joint_margin_deg(arm_suite.signal(time_step.observation, "goal_position"))
        while not time_step.last():
            obs = arm_suite.policy_observation(time_step.observation)[None]
            time_step = env.step(act(obs)[0])
        obs = time_step.observation
        hand = arm_suite.signal(obs, "hand_position")
        distance = float(np.linalg.norm(hand - arm_suite.signal(obs, "goal_position")))
        speed = float(np.linalg.norm(arm_suite.signal(obs, "hand_velocity")))
        # An episode ends before its time limit only at success (the task's termination).
        success = time_step.discount == 0.0
        results.append((success, distance, speed, margin))
    return results, env.task.position_tolerance


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workdir", required=True, help="a training run's workdir")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument(
        "--modes",
        default="mean,executed_mean,sampled",
        help="comma-separated, of: mean (the Gaussian mean, Tonic's test action), executed_mean "
        "(the mean of the executed, clipped action: greedy_action=executed_mean), sampled (as "
        "training acts)",
    )
    parser.add_argument(
        "--target_joint_margin_deg",
        type=float,
        default=None,
        help="targets this far inside the joint ranges (default: the run's own setting)",
    )
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    modes = args.modes.split(",")
    for mode in modes:
        if mode not in MODES:
            parser.error(f"--modes: unknown mode {mode!r}; valid: {', '.join(MODES)}")
    policy = agents.load_policy(args.workdir)
    with open(os.path.join(args.workdir, "config.json")) as f:
        config = json.load(f)["config"]
    targets = dict(
        target_distribution=config["target_distribution"],
        target_joint_margin_deg=config.get("target_joint_margin_deg", 0.0),
    )
    if args.target_joint_margin_deg is not None:
        targets["target_joint_margin_deg"] = args.target_joint_margin_deg
    print(
        f"{policy.env_name} at step {policy.steps}, {targets['target_distribution']} targets, "
        f"joint margin {targets['target_joint_margin_deg']:g} deg"
    )
    for mode in modes:
        results, tolerance = run_episodes(
            policy.env_name, actor(args.workdir, mode, args.seed), args.episodes, args.seed, targets
        )
        failed = [(d, v) for ok, d, v, _ in results if not ok]
        line = f"{mode:13s}: success {1 - len(failed) / len(results):.2f} of {len(results)}"
        if failed:
            distances = np.array([d for d, _ in failed])
            at_rest = sum(v < AT_REST for _, v in failed)
            line += (
                f"; {len(failed)} failed, final distance {np.min(distances):.3f}-"
                f"{np.max(distances):.3f} m (median {np.median(distances):.3f}, tolerance "
                f"{tolerance:.3f}), {at_rest} of them at rest"
            )
        print(line)
        bands = []
        for lo, hi in zip(MARGIN_BANDS, MARGIN_BANDS[1:]):
            inside = [ok for ok, _, _, m in results if lo <= m < hi]
            if inside:
                bands.append(f"{lo}-{hi} deg: {np.mean(inside):.2f} of {len(inside)}")
        print("               by the goal's joint margin: " + ", ".join(bands))


if __name__ == "__main__":
    main()
