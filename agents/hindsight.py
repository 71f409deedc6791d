"""Hindsight goal relabelling of replayed n-step windows (Andrychowicz et al. 2017, the
'future' strategy restricted to achievable goals). Not in the paper: off unless
`mpo.hindsight_fraction` > 0.

Why: in a goal-conditioned task with a strict success test (the arm's pos_vel_acc and ID 4-5
cells) exploration almost never meets the test at its own random goal, so the critic sees no
success to learn from. Every moment the state meets the test for *some* goal is a success for
that goal: the window of a sampled transition is re-scored for a goal that its episode
achieves later, at a step where that goal's test holds.

Nothing here knows an environment: a `GoalSpace` says where the goal sits in the flat policy
observation and how success is tested. Contract for an environment with a goal space: episodes
terminate exactly at success, and a step's reward depends on the goal only through success
(it adds `success_reward`).
"""

import dataclasses
from typing import Callable

import numpy as np

__all__ = ["GoalSpace", "choose_future", "rescore_windows"]


@dataclasses.dataclass(frozen=True)
class GoalSpace:
    """Where a goal-conditioned environment's goal sits in its flat policy observation.

    goal: slice of the observation holding the goal (G values).
    achieved: slice holding the goal the state achieves (G values; the arm: hand position, m).
    success: callable(next_observation (N, d), goal (N, G)) -> (N,) bool, the environment's
      success test for the step that ended in next_observation.
    success_reward: what a success adds to a step's reward (the arm: c1 = 0.2).
    """

    goal: slice
    achieved: slice
    success: Callable
    success_reward: float

    def achievable(self, next_observation):
        """(N,) bool: whether the step that ended in next_observation (N, d) succeeds for the
        goal it achieves (the arm: the hand meets the requirement), i.e. whether its achieved
        goal is worth relabelling with."""
        next_observation = np.asarray(next_observation)
        return np.asarray(self.success(next_observation, next_observation[:, self.achieved]))


def choose_future(candidates, rng):
    """One uniformly chosen True column per row of candidates (B, H) bool.

    Returns (index (B,) int, found (B,) bool); index is 0 where a row has no candidate.
    """
    # One draw per row: the r-th candidate, r uniform in [0, count) (a key per column costs
    # 300x the draws for the arm's 3 s episodes).
    cumulative = np.cumsum(candidates, axis=1, dtype=np.int32)
    count = cumulative[:, -1]
    r = (rng.random(count.shape) * count).astype(np.int32)
    return (cumulative > r[:, None]).argmax(axis=1), count > 0


def rescore_windows(goal_space, goal, reward, terminated, done, next_observation, gammas):
    """n-step targets of B windows re-scored for new goals.

    Args:
      goal_space: the environment's `GoalSpace`.
      goal: (B, G) the new goals.
      reward, terminated, done: (B, n) the window's stored steps (done: terminated or
        truncated); reward as stored, for the episode's own goal.
      next_observation: (B, n, d) the observation after each window step.
      gammas: (n + 1,) discount powers gamma^0..gamma^n.
    Returns (reward (B,) float32, discount (B,) float32, last (B,) int: the window's last
    step). A step succeeds for the new goal: the window ends there with discount 0. A stored
    termination (a success for the old goal) that is no success for the new one ends the data,
    not the episode: the window ends there and bootstraps.
    """
    b, n, d = next_observation.shape
    success = np.asarray(
        goal_space.success(next_observation.reshape(b * n, d), np.repeat(goal, n, axis=0))
    ).reshape(b, n)
    reward = reward + goal_space.success_reward * (
        success.astype(np.float64) - terminated.astype(np.float64)
    )
    end = done | success
    included = np.ones((b, n), bool)
    included[:, 1:] = ~np.logical_or.accumulate(end[:, :-1], axis=1)
    total = np.where(included, reward, 0.0) @ gammas[:n]
    m = included.sum(axis=1)
    last = m - 1
    discount = np.where(success[np.arange(b), last], 0.0, gammas[m])
    return total.astype(np.float32), discount.astype(np.float32), last
