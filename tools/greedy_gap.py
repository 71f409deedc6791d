"""Deterministic against sampled actions of a trained policy on random training targets.

  python tools/greedy_gap.py --workdir runs/optimality_principles_pos_vel_acc_id5 --episodes 100

Training acts with samples; the convergence criterion and the evaluation act with the run's
deterministic action (`greedy_action`): `mean`, the Gaussian mean (Tonic's test action), or
`executed_mean`, the mean of the executed, clipped sampled action, which differs from the mean
wherever the Gaussian reaches past a bound of the action box. For each mode this prints the
success rate, how its failures end (distance to the goal at the time limit, m, beside the
cell's tolerance; how many at rest, hand speed < 1 mm/s: parked at a fixed point outside the
tolerance rather than still moving), and the success per band of the goal's joint margin (how
far inside the 0-120 degree joint ranges its joint angles lie) and per band of the goal's
shoulder angle, with where that band's failures end (median final shoulder and elbow angles):
a policy that has learned only part of the workspace fails far from the goal in whole bands,
ending folded against the elbow's stop or hanging. All modes see the same targets (episode i
has environment seed `--seed` + i).
"""

import argparse
import os
import sys

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import agents  # noqa: E402
from agents import workdir as workdir_lib  # noqa: E402
import arm_suite  # noqa: E402
from arm_suite import arm as arm_lib  # noqa: E402

AT_REST = 1e-3  # m/s
MARGIN_BANDS = (0, 5, 10, 20, 60)  # degrees: success is printed per band of the goal's margin
SHOULDER_BANDS = (0, 40, 70, 90, 120)  # degrees: and per band of the goal's shoulder angle


def actor(workdir, mode, seed):
    """obs (1, obs_dim) -> env action (1, A) for `mode` in MODES."""
    if mode == "sampled":
        policy, rng = agents.load_policy(workdir), np.random.default_rng(seed)
        return lambda obs: policy(obs, deterministic=False, rng=rng)
    return agents.load_policy(workdir, greedy_action=mode)


MODES = ("mean", "executed_mean", "sampled")


def goal_joint_angles_deg(goal):
    """(shoulder, elbow) angles, degrees, that put the hand at the goal (inverse kinematics)."""
    return np.rad2deg(arm_lib.inverse_kinematics(goal[0], goal[1]))


def joint_margin_deg(goal):
    """Degrees between the goal's joint angles (inverse kinematics) and the nearer end of the
    joint range, the smaller over both joints."""
    angles = goal_joint_angles_deg(goal)
    lo, hi = arm_lib.JOINT_RANGE_DEG
    return float(np.min(np.minimum(angles - lo, hi - angles)))


def run_episodes(cell, act, episodes, seed, targets):
    """-> list of (success, final distance to the goal (m), final hand speed (m/s), the goal's
    joint margin (degrees: how far its nearer joint angle lies inside the joint range), the
    goal's shoulder angle (degrees), the final (shoulder, elbow) angles (degrees)).
    `targets`: arm_suite.load's target_distribution and target_joint_margin_deg."""
    env = arm_suite.load(cell, observation_mode="flat", **targets)
    results = []
    for i in range(episodes):
        env.random_state.seed(seed + i)  # targets and noise as arm_suite.load(seed=seed + i)
        time_step = env.reset()
        goal = arm_suite.signal(time_step.observation, "goal_position")
        margin, goal_shoulder = joint_margin_deg(goal), goal_joint_angles_deg(goal)[0]
        while not time_step.last():
            obs = arm_suite.policy_observation(time_step.observation)[None]
            time_step = env.step(act(obs)[0])
        obs = time_step.observation
        hand = arm_suite.signal(obs, "hand_position")
        distance = float(np.linalg.norm(hand - arm_suite.signal(obs, "goal_position")))
        speed = float(np.linalg.norm(arm_suite.signal(obs, "hand_velocity")))
        # An episode ends before its time limit only at success (the task's termination).
        success = time_step.discount == 0.0
        final = tuple(np.rad2deg(arm_suite.signal(obs, "joint_position")))
        results.append((success, distance, speed, margin, float(goal_shoulder), final))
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
    config = workdir_lib.load_config(args.workdir)["config"]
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
        failed = [(r[1], r[2]) for r in results if not r[0]]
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
            inside = [r[0] for r in results if lo <= r[3] < hi]
            if inside:
                bands.append(f"{lo}-{hi} deg: {np.mean(inside):.2f} of {len(inside)}")
        print("               by the goal's joint margin: " + ", ".join(bands))
        print("               by the goal's shoulder angle: " + shoulder_bands(results))


def shoulder_bands(results):
    """Success per band of the goal's shoulder angle, and the band's failures' median final
    (shoulder, elbow) angles, degrees."""
    bands = []
    for lo, hi in zip(SHOULDER_BANDS, SHOULDER_BANDS[1:]):
        inside = [r for r in results if lo <= r[4] < hi]
        if not inside:
            continue
        text = f"{lo}-{hi} deg: {np.mean([r[0] for r in inside]):.2f} of {len(inside)}"
        failed = np.array([r[5] for r in inside if not r[0]])
        if len(failed):
            shoulder, elbow = np.median(failed, axis=0)
            text += f" (failures end at {shoulder:.0f}/{elbow:.0f} deg)"
        bands.append(text)
    return ", ".join(bands)


if __name__ == "__main__":
    main()
