"""Named training budgets. `paper` is the paper's settings; `study` a cheaper learner of ours,
chosen by measurement, to 1e7 steps or 8e5 steps past convergence; `protocol` the full study's
(`study` trained 1.6e6 steps past convergence, with a policy snapshot every 1e5 steps); `tiny`
is for tests and smoke runs (it does not learn). The measurements behind `study` and
`protocol` are in docs/decisions.md (one entry per value, and "Protocol")."""

import dataclasses

from agents.config import TrainConfig
from agents.mpo.config import MPOConfig
from agents.dep import DEPConfig

PRESETS = {
    # Tonic MPO defaults + the paper's four overrides; DEP-RL's reaching schedule. The paper does
    # not state the training length: 5e6 steps is our choice (docs/decisions.md, "Training budget").
    "paper": TrainConfig(),
    # The study's learner: ours, for a CPU budget (only `paper` is the paper's learner), each
    # value chosen by measurement, mostly on paired seeds (docs/decisions.md):
    # - The paper's DEP-only warm-up of 1e6 steps into a 1e6 replay, then 5 updates of 256
    #   every 50 steps (0.1 updates/step) with 128-128 networks (2.7x the updates/s of
    #   256-256 on this CPU) and 3-step returns (faster propagation of the -0.2/step time
    #   cost).
    # - 10 action samples per state (Tonic's 20 in `paper`): 0.65-0.69x the CPU per learning
    #   step, and the ID-5 cells converged at 2.8-3.6e6 steps on three seeds each (medians
    #   26.4 and 36.1 CPU-min, against 50.4 and 56.1 at 20).
    # - Actor and critic learning rates 1e-3 (Tonic's 3e-4): five of six paired ID-5 seeds
    #   converged sooner, at the same CPU per step.
    # - 0.8 of each batch relabelled with goals the episode achieved with the hand still
    #   enough (agents.hindsight; not the paper's learner): without relabelling no
    #   pos_vel_acc or ID 4 cell converged in 4e6 steps. Against 0.5, on paired seeds, the
    #   optimality-principles ID-5 cell's seeds 2 and 1 converged at 3.3e6 and 4.1e6 steps
    #   (at 0.5: 4.1e6, and not within 1e7), hybrid ID-5 seed 1 at 2.8e6 (4.8e6); 0.8 costs
    #   ~3.5 % more per update round than 0.5 (`benchmarks/learner_speed.py
    #   --hindsight_fraction 0.5,0.8`).
    # - Training targets uniform in joint space (the whole reachable workspace: the box
    #   leaves DEP no success to learn from in pos_vel_acc cells), 10 degrees inside the joint
    #   ranges, and evaluations (the convergence criterion, analysis) that act with the mean
    #   of the executed, clipped action. At a 1-cm tolerance the Gaussian mean parks the hand
    #   1-2 cm off (it drops the ~0.1 activation that clipped samples give a muscle at command
    #   0), worst at the flexed end of the joint ranges; the executed mean, less often.
    # - 100 episodes per evaluation: at 20, two evaluations in a row >= 0.95 passed agents
    #   whose greedy success was far below it (200 episodes of three such agents gave 0.83,
    #   0.89 and 0.96); at 100 a 0.90 agent passes two in a row with p ~ 0.003. Evaluations do
    #   not touch the training's random streams (~2.3 CPU-s per 100 greedy episodes).
    # - A budget of 1e7 steps (an ID-5 agent converged as late as 7.4e6 steps under earlier
    #   values of this preset) and a stop 8e5 steps after convergence, so that only
    #   unconverged runs pay for the budget. At 3e5 steps past convergence the ID-5 agents'
    #   hand speed was less bell-shaped (v_bell 0.87-0.95 against 0.94-0.97 at 20 samples);
    #   5e5 steps more closed most of it, at 10 samples as at 20 (hybrid seed 1: 0.913 ->
    #   0.959 and 0.959; OP seed 2: 0.922 -> 0.953 and 0.968).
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


# The full study's protocol (docs/decisions.md, "Protocol"): the study learner, trained 1.6e6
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
