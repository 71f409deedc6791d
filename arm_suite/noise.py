"""Execution noise on muscle commands (paper, Methods): u_f = (1 + eta1) u + eta2."""

import numpy as np

SIGNAL_DEPENDENT_STD = 0.103  # std of eta1 (multiplies the command)
CONSTANT_STD = 0.185  # std of eta2 (added to the command)


def apply_execution_noise(
    command, random_state, signal_dependent_std=SIGNAL_DEPENDENT_STD, constant_std=CONSTANT_STD
):
    """Returns clip((1 + eta1) * u + eta2, 0, 1) with fresh per-muscle Gaussian eta1, eta2.

    Args:
      command: (6,) muscle commands u in [0, 1].
      random_state: a `np.random.RandomState` (the task's, so a seed fixes the noise too).
    """
    u = np.asarray(command, dtype=float)
    eta1 = random_state.normal(0.0, signal_dependent_std, size=u.shape)
    eta2 = random_state.normal(0.0, constant_std, size=u.shape)
    return np.clip((1.0 + eta1) * u + eta2, 0.0, 1.0)
