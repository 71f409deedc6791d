"""Numpy forward pass of the MPO actor, for acting in the environment loop.

A jitted JAX call pays a fixed dispatch cost: for the actor at one state about one env step
(the measured figures are in agents.loop's docstring), several times a numpy forward pass of
these small MLPs. So the actor runs in numpy, on params copied out of the learner after each
update round. Matches `networks.actor_apply` to float32 rounding.
"""

from typing import Dict, List, Tuple

import numpy as np
import scipy.special


def numpy_actor_params(state_or_params) -> Dict[str, object]:
    """Copy the online actor params to float32 numpy.

    Accepts a LearnerState (uses .actor_params) or an actor params dict. Returns
    {'hidden': [(w (in, out), b (out,)), ...], 'mean': (w, b), 'std': (w, b)}.
    """
    params = getattr(state_or_params, "actor_params", state_or_params)
    as_np = lambda layer: (np.asarray(layer["w"], np.float32), np.asarray(layer["b"], np.float32))
    hidden: List[Tuple[np.ndarray, np.ndarray]] = []
    i = 0
    while f"hidden_{i}" in params:
        hidden.append(as_np(params[f"hidden_{i}"]))
        i += 1
    return {"hidden": hidden, "mean": as_np(params["mean"]), "std": as_np(params["std"])}


def policy_mean_std(
    np_params, obs_mean, obs_std, obs, std_min: float = 1e-4, std_max: float = 1.0
) -> Tuple[np.ndarray, np.ndarray]:
    """Gaussian policy at obs (W, obs_dim) -> (mean (W, A), std (W, A)), float32.

    obs_mean/obs_std (obs_dim,) are the learner's normaliser statistics; std_min/std_max must
    match the learner's config.
    """
    x = (np.asarray(obs, np.float32) - obs_mean) / obs_std
    for w, b in np_params["hidden"]:
        x = np.maximum(x @ w + b, 0.0)
    w, b = np_params["mean"]
    mean = np.tanh(x @ w + b)
    w, b = np_params["std"]
    std = np.clip(np.logaddexp(0.0, x @ w + b), std_min, std_max)  # softplus, overflow-safe
    return mean.astype(np.float32), std.astype(np.float32)


def to_env_action(action):
    """Agent actions in [-1, 1] (Tonic's convention) -> muscle commands (a + 1) / 2 in [0, 1]."""
    return np.clip((np.asarray(action) + 1.0) * 0.5, 0.0, 1.0)


def sample(mean: np.ndarray, std: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One Gaussian sample per row, unsquashed (the env map clips to the box). float32."""
    return (mean + std * rng.standard_normal(mean.shape, dtype=np.float32)).astype(np.float32)


GREEDY_ACTIONS = ("mean", "executed_mean")


def executed_mean(mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """E[clip(a, -1, 1)] for a ~ N(mean, std) per component (agent space, each (N, A)), float32.

    The environment clips unsquashed samples to the action box, so where the Gaussian reaches
    past a bound the average executed action is not the mean: with std 0.5 a component whose
    mean is -1 (a muscle command of 0) is executed at 0.25 E[max(z, 0)] ~ 0.10 of the command
    range on average. The affine map onto the env box commutes with the expectation, so this
    mapped is the mean executed env action. With a = (-1 - m) / s, b = (1 - m) / s:
    E = -Phi(a) + (1 - Phi(b)) + m (Phi(b) - Phi(a)) + s (phi(a) - phi(b)).
    """
    m, s = np.asarray(mean, np.float64), np.asarray(std, np.float64)
    a, b = (-1.0 - m) / s, (1.0 - m) / s
    cdf_a, cdf_b = scipy.special.ndtr(a), scipy.special.ndtr(b)
    pdf = lambda z: np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)
    value = -cdf_a + (1.0 - cdf_b) + m * (cdf_b - cdf_a) + s * (pdf(a) - pdf(b))
    return np.clip(value, -1.0, 1.0).astype(np.float32)


def check_greedy_action(greedy_action: str) -> str:
    """`greedy_action` if it names one of GREEDY_ACTIONS, else a ValueError listing them."""
    if greedy_action not in GREEDY_ACTIONS:
        raise ValueError(f"unknown greedy_action {greedy_action!r}; valid: {GREEDY_ACTIONS}")
    return greedy_action


def greedy(mean: np.ndarray, std: np.ndarray, greedy_action: str) -> np.ndarray:
    """The deterministic action of the Gaussian policy, agent space: its mean ('mean', Tonic's
    test action) or the mean of its executed, clipped action ('executed_mean')."""
    if check_greedy_action(greedy_action) == "mean":
        return mean
    return executed_mean(mean, std)
