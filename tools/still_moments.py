"""Where exploration holds the hand still enough: the relabelling's successes, by joint region.

  python tools/still_moments.py --cell optimality_principles_pos_vel_acc_id5 --steps 100000

Hindsight relabelling (agents/hindsight.py) can only teach goals where some episode held the
hand still enough for the cell's requirement. This runs `--steps` env steps of one explorer
with no learning, at the `study` preset's settings, and counts such moments (the goal space's
`achievable` test on every stored transition) by where the hand was, in joint angles (inverse
kinematics): inside both joint ranges by at least `--margin_deg` (the training targets' region
at the study preset), and per band of the shoulder angle. Explorers: `dep` (the paper's
DEP-only warm-up; `--set dep.kappa=10` etc. vary it), `uniform` (Tonic's warm-up: uniform
random actions) and `policy` (samples of the untrained Gaussian policy, how the agent acts
right after the warm-up, DEP interventions aside).
"""

import argparse
import dataclasses
import os
import sys

import numpy as np

# Runnable from a checkout without installing it, like the other benchmarks.
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from greedy_gap import SHOULDER_BANDS  # noqa: E402  (benchmarks/ is the script directory)

from agents.config import apply_overrides  # noqa: E402
from agents.loop import Trainer  # noqa: E402
from agents.presets import get_preset  # noqa: E402
from arm_suite import arm as arm_lib  # noqa: E402

EXPLORERS = ("dep", "uniform", "policy")


def explore(cell, explorer, steps, seed, overrides=()):
    """(achievable (N,) bool, achieved hand positions (N, 2) m) of the N = `steps` env steps
    of `explorer` (see EXPLORERS) on `cell`, nothing learned."""
    base = apply_overrides(get_preset("study"), list(overrides))
    # Only `collect` runs (no update): the policy explorer is the trainer past its warm-up
    # with DEP off, so it samples its untrained Gaussian policy.
    warmup = 0 if explorer == "policy" else steps + 1
    config = dataclasses.replace(
        base,
        use_dep=explorer == "dep",
        total_steps=steps,
        mpo=dataclasses.replace(base.mpo, steps_before_batches=warmup, replay_size=steps),
    )
    trainer = Trainer(cell, seed, config)
    while trainer.steps < steps:
        trainer.collect()
    replay = trainer.replay
    stored = replay.state_dict()["next_observation"]
    next_obs = stored.reshape(-1, stored.shape[-1])
    space = replay.goal_space
    return space.achievable(next_obs), next_obs[:, space.achieved][:, :2]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="optimality_principles_pos_vel_acc_id5")
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--explorers", default=",".join(EXPLORERS))
    parser.add_argument("--margin_deg", type=float, default=10.0)
    parser.add_argument("--set", action="append", default=[], help="config override field=value")
    args = parser.parse_args()
    explorers = args.explorers.split(",")
    for explorer in explorers:
        if explorer not in EXPLORERS:
            parser.error(f"--explorers: unknown {explorer!r}; valid: {', '.join(EXPLORERS)}")
    for explorer in explorers:
        still, hands = explore(args.cell, explorer, args.steps, args.seed, args.set)
        shoulder, elbow = arm_lib.inverse_kinematics(hands[:, 0], hands[:, 1])  # rad
        inner = arm_lib.within_joint_limits(shoulder, elbow, np.deg2rad(args.margin_deg))
        angles = np.rad2deg(np.stack([shoulder, elbow], axis=1))
        bands = []
        for b_lo, b_hi in zip(SHOULDER_BANDS, SHOULDER_BANDS[1:]):
            band = inner & (angles[:, 0] >= b_lo) & (angles[:, 0] < b_hi)
            bands.append(f"{b_lo}-{b_hi}: {band.mean():.3f} / {np.sum(band & still)}")
        print(
            f"{args.cell} {explorer} {' '.join(args.set)}: {len(still)} steps, hand still enough "
            f"in {still.mean():.4f} of them; inside the joint ranges by {args.margin_deg:g} deg: "
            f"{inner.mean():.3f} of the time, {np.sum(inner & still)} still moments"
        )
        print(
            "    by shoulder angle (deg), share of time / still moments there: " + ", ".join(bands)
        )
        if still.any():
            print(
                "    still moments' elbow angle percentiles 5/50/95: "
                + " / ".join(f"{v:.0f}" for v in np.nanpercentile(angles[still, 1], [5, 50, 95]))
                + " deg"
            )


if __name__ == "__main__":
    main()
