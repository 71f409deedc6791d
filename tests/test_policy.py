"""The executed-action mean of a Gaussian policy whose samples the environment clips."""

import numpy as np

from agents.environments import ActionMap
from agents.policy import expected_clipped


def test_expected_clipped_matches_monte_carlo_of_the_clipped_samples():
    action_map = ActionMap(np.zeros(4), np.ones(4))  # arm_suite's muscle commands
    mean = np.array([[-1.0, -0.2, 0.6, 1.0]], np.float32)
    std = np.array([[0.5, 0.3, 0.8, 0.05]], np.float32)
    rng = np.random.default_rng(0)
    samples = mean + std * rng.standard_normal((400_000, 4))
    monte_carlo = action_map(samples).mean(axis=0)
    np.testing.assert_allclose(expected_clipped(action_map, mean, std)[0], monte_carlo, atol=2e-3)
    # A muscle whose greedy command is 0 is driven at 0.25 * E[max(z, 0)] ~ 0.0997 by samples.
    assert abs(expected_clipped(action_map, mean, std)[0, 0] - 0.25 / np.sqrt(2 * np.pi)) < 1e-4


def test_expected_clipped_is_the_greedy_action_when_the_spread_vanishes_or_stays_inside():
    action_map = ActionMap(np.array([-2.0, 0.0]), np.array([2.0, 1.0]))
    mean = np.array([[0.3, -0.9], [-0.4, 0.1]], np.float32)
    tiny = np.full_like(mean, 1e-4)
    np.testing.assert_allclose(
        expected_clipped(action_map, mean, tiny), action_map(mean), atol=1e-5
    )
    # Far from both bounds the clip never acts: the mean maps through unchanged.
    inside = np.full_like(mean, 0.05)
    np.testing.assert_allclose(
        expected_clipped(action_map, mean[1:], inside[1:]), action_map(mean[1:]), atol=1e-5
    )
