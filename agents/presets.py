"""Named training budgets. `paper` is the paper's settings; `study` the cheaper learner chosen by
measurement (BUILD_NOTES.md); `protocol` the full study's (`study` trained longer past
convergence, with policy snapshots); `tiny` is for tests and smoke runs (it does not learn)."""

import dataclasses

from agents.config import TrainConfig
from agents.mpo.config import MPOConfig
from agents.dep import DEPConfig

PRESETS = {
    # Tonic MPO defaults + the paper's four overrides; DEP-RL's reaching schedule. The paper does
    # not state the training length: 5e6 steps is our choice (BUILD_NOTES.md).
    "paper": TrainConfig(),
    # The study's budget (BUILD_NOTES.md, "Choosing the study preset"): the paper's DEP-only
    # warm-up of 1e6 steps into a 1e6 replay, then 5 updates of 256 every 50 steps (0.1
    # updates/step) with 128-128 networks (2.7x the updates/s of 256-256 on this CPU) and
    # 3-step returns (faster propagation of the -0.2/step time cost), to 5e6 steps or 3e5
    # steps past convergence. Training targets uniform in joint space (the whole reachable
    # workspace): the box leaves DEP no success to learn from in pos_vel_acc cells. Half of
    # each batch relabelled with goals the episode achieved with the hand still enough
    # (agents.hindsight; not the paper's learner): without it no pos_vel_acc or ID 4 cell
    # converged in 4e6 steps, with it they did in about 1e6 steps after the warm-up.
    # Since session 7: targets 10 degrees inside the joint ranges, and evaluations (the
    # convergence criterion, analysis) act with the mean of the executed, clipped action. At
    # a 1-cm tolerance the Gaussian mean parks the hand 1-2 cm off (it drops the ~0.1
    # activation that clipped samples give a muscle at command 0), worst at the flexed end of
    # the joint ranges; the executed mean, less often (BUILD_NOTES.md, session 7). The budget
    # is 1e7 steps: optimality_principles ID-5 agents converged at 4.1e6 and 4.4e6 steps, one
    # at 4.6e6 had not, and a hybrid ID-5 agent converged at 7.4e6 (session 8); converged runs
    # stop 3e5 steps after convergence, so only unconverged ones pay for the budget.
    # Since session 10: 0.8 of each batch relabelled (was 0.5), on paired seeds: the
    # optimality-principles ID-5 cell's seeds 2 and 1 converged at 3.3e6 and 4.1e6 steps
    # (at 0.5: 4.1e6, and not within 1e7), hybrid ID-5 seed 1 at 2.8e6 (4.8e6); +3.5 % per
    # update round (benchmarks/hindsight_cost.py).
    # Since session 11: 100 episodes per evaluation (was 20). At 20, two evaluations in a
    # row >= 0.95 pass agents whose greedy success is far below it: 200 episodes of three
    # optimality-principles ID-5 agents "converged" at 20 gave 0.83, 0.89 and 0.96. At 100 a
    # 0.90 agent passes two in a row with p ~ 0.003; evaluations do not touch the training's
    # random streams, so training is unchanged (~2.3 CPU-s per 100 greedy episodes).
    # Since session 12: actor and critic learning rates 1e-3 (Tonic's 3e-4 before), on paired
    # seeds of the two ID-5 cells (same seed, same warm-up): optimality-principles seeds 0
    # and 1 converged at 3.1e6 and 3.9e6 steps (at 3e-4: 3.3e6 and 4.1e6 at 20 episodes),
    # hybrid seed 0 at 2.9e6 at 100 episodes (at 3e-4: not by 3.7e6); the same CPU per step.
    # The README cells: 1.4e6 and 1.8e6 steps (at 3e-4: 1.4e6 and 1.6e6), one seed each.
    # Session 13: optimality-principles seed 2 at 3.0e6 (at 3e-4: 3.3e6), hybrid seed 2 at
    # 2.8e6 (at 3e-4: not by then); against it, hybrid seed 1 at 4.3e6 (at 3e-4: 2.8e6).
    # Five of six ID-5 pairs favour 1e-3 (BUILD_NOTES.md, sessions 12-13).
    # Since session 14: 10 action samples per state (Tonic's 20 before) and a stop 8e5 steps
    # after convergence (3e5 before). Ten samples cost 0.65-0.69x the CPU per learning step
    # and the ID-5 cells converged at 2.8-3.6e6 steps on three seeds each (medians 26.4 and
    # 36.1 CPU-min, against 50.4 and 56.1 at 20). At 3e5 past convergence their hand speed
    # was less bell-shaped (v_bell 0.87-0.95 against 0.94-0.97 at 20 samples); 5e5 steps
    # more closed most of it, at 10 samples as at 20 (hybrid seed 1: 0.913 -> 0.959 and
    # 0.959; OP seed 2: 0.922 -> 0.953 and 0.968), hence the longer margin.
    "study": TrainConfig(
        mpo=MPOConfig(
            hidden_sizes=(128, 128),
            actor_lr=1e-3,
            critic_lr=1e-3,
            n_step=3,
            hindsight_fraction=0.8,
            num_samples=10,
            batch_iterations=5,
            steps_before_batches=1_000_000,
            replay_size=1_000_000,
        ),
        total_steps=10_000_000,
        eval_every=100_000,
        eval_episodes=100,
        checkpoint_every=100_000,
        target_distribution="joint",
        target_joint_margin_deg=10.0,
        greedy_action="executed_mean",
        stop_after_converged=800_000,
    ),
    # Seconds, for tests: tiny networks, tiny budget.
    "tiny": TrainConfig(
        mpo=MPOConfig(
            hidden_sizes=(16, 16),
            batch_size=32,
            batch_iterations=2,
            num_samples=4,
            steps_before_batches=200,
            steps_between_batches=50,
            replay_size=10_000,
        ),
        dep=DEPConfig(),
        num_envs=2,
        total_steps=1_000,
        eval_every=500,
        eval_episodes=2,
        checkpoint_every=500,
        time_limit=0.5,
    ),
}


# The full study's protocol (BUILD_NOTES.md, "Protocol"): the study learner, trained 1.6e6
# steps past convergence (twice the study preset's margin, so that every job carries its
# own check that the movement has stopped drifting: its snapshots at +0.8e6 and at the
# stop, `python -m study --drift`), with a policy snapshot every 1e5 steps (~100 KB each:
# any shorter budget re-evaluates without retraining).
PRESETS["protocol"] = dataclasses.replace(
    PRESETS["study"], stop_after_converged=1_600_000, snapshot_every=100_000
)


def get_preset(name):
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid: {sorted(PRESETS)}")
    return PRESETS[name]
