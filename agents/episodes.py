"""Episodes of a batched policy over several dm_env environments stepped in lockstep.

`run_lockstep` is the loop that greedy evaluation and the analysis's evaluation rollouts
(analysis.rollouts) share: one policy call per control step on the environments whose episodes
still run, and an environment whose episode ends starts the next pending episode at once. What
an episode records, and how an environment is reset (reseeded, for instance), is the caller's.
"""

from typing import Callable, Sequence


def run_lockstep(
    envs: Sequence,
    num_episodes: int,
    begin: Callable[[int, int], None],
    act: Callable[[list], Sequence],
    on_step: Callable[[int, object], None],
) -> None:
    """Runs `num_episodes` episodes over `envs` (at most one at a time on each).

    Args:
      envs: dm_env environments; the first min(len(envs), num_episodes) are used.
      num_episodes: episodes to run, numbered 0.. in the order they start.
      begin: begin(env_index, episode) resets `envs[env_index]` for that episode (the caller
        keeps the first observation).
      act: act(active) -> actions, one row per index in `active` (the environments whose
        episodes run, in that order), from the observations the caller kept.
      on_step: on_step(env_index, time_step) after every step; `time_step.last()` ends that
        episode, and the environment begins the next pending one right after.
    """
    num_envs = min(len(envs), int(num_episodes))
    for e in range(num_envs):
        begin(e, e)
    started = num_envs
    active = list(range(num_envs))
    while active:
        actions = act(active)
        still = []
        for row, e in enumerate(active):
            time_step = envs[e].step(actions[row])
            on_step(e, time_step)
            if not time_step.last():
                still.append(e)
            elif started < num_episodes:
                begin(e, started)
                started += 1
                still.append(e)
        active = still
