"""Pure init/apply functions for Tonic's MPO actor and critic.

Params are nested dicts of float32 jnp arrays: {'hidden_0': {'w': (in, out), 'b': (out,)}, ...}
plus 'mean'/'std' heads (actor) or 'value' head (critic). Weights are stored (in, out), i.e.
the transpose of torch.nn.Linear's, and initialised like it (Tonic is PyTorch): weights and
biases uniform in +-1/sqrt(fan_in).

Observations are normalised inside apply as (obs - obs_mean) / obs_std; the same statistics
serve online and target networks, as Tonic's model shares one normaliser.
"""

from typing import Dict, Sequence, Tuple

import jax
import jax.numpy as jnp

Params = Dict[str, Dict[str, jnp.ndarray]]


def _init_linear(key, fan_in: int, fan_out: int) -> Dict[str, jnp.ndarray]:
    """torch.nn.Linear default init (kaiming_uniform a=sqrt(5) == U(+-1/sqrt(fan_in)))."""
    k_w, k_b = jax.random.split(key)
    bound = 1.0 / jnp.sqrt(float(fan_in))
    return {
        "w": jax.random.uniform(k_w, (fan_in, fan_out), jnp.float32, -bound, bound),
        "b": jax.random.uniform(k_b, (fan_out,), jnp.float32, -bound, bound),
    }


def _init_torso(key, in_dim: int, hidden_sizes: Sequence[int]) -> Tuple[Params, jax.Array]:
    params = {}
    for i, size in enumerate(hidden_sizes):
        key, sub = jax.random.split(key)
        params[f"hidden_{i}"] = _init_linear(sub, in_dim, size)
        in_dim = size
    return params, key


def _torso(params: Params, x: jnp.ndarray, start: int = 0) -> jnp.ndarray:
    """Apply ReLU layers hidden_{start}, hidden_{start+1}, ... to x (..., in)."""
    i = start
    while f"hidden_{i}" in params:
        layer = params[f"hidden_{i}"]
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
        i += 1
    return x


def normalize(obs: jnp.ndarray, obs_mean: jnp.ndarray, obs_std: jnp.ndarray) -> jnp.ndarray:
    """(obs - mean) / std, broadcast over leading dims. obs (..., obs_dim)."""
    return (obs - obs_mean) / obs_std


def init_actor(key, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> Params:
    """Actor params: torso hidden_i, Gaussian heads 'mean' and 'std' (each (H, act_dim))."""
    params, key = _init_torso(key, obs_dim, hidden_sizes)
    k_mean, k_std = jax.random.split(key)
    params["mean"] = _init_linear(k_mean, hidden_sizes[-1], act_dim)
    params["std"] = _init_linear(k_std, hidden_sizes[-1], act_dim)
    return params


def actor_apply(
    params: Params, obs_mean, obs_std, obs, std_min: float = 1e-4, std_max: float = 1.0
) -> Tuple[jnp.ndarray, jnp.ndarray]:
    """Gaussian policy (Tonic GaussianPolicyHead) at obs (..., obs_dim).

    Returns (mean, std), each (..., act_dim): mean = tanh(linear), std = clip(softplus(linear),
    std_min, std_max). Samples are not squashed (out-of-box actions are penalised instead).
    """
    x = _torso(params, normalize(obs, obs_mean, obs_std))
    mean = jnp.tanh(x @ params["mean"]["w"] + params["mean"]["b"])
    std = jnp.clip(jax.nn.softplus(x @ params["std"]["w"] + params["std"]["b"]), std_min, std_max)
    return mean, std


def init_critic(key, obs_dim: int, act_dim: int, hidden_sizes: Sequence[int]) -> Params:
    """Critic params: torso on concat(normalised obs, action), scalar 'value' head."""
    params, key = _init_torso(key, obs_dim + act_dim, hidden_sizes)
    params["value"] = _init_linear(key, hidden_sizes[-1], 1)
    return params


def critic_apply(params: Params, obs_mean, obs_std, obs, action) -> jnp.ndarray:
    """Q(s, a) = MLP(concat(normalised obs, action)), squeezed to (...).

    obs (..., obs_dim) and action (..., act_dim) broadcast against each other, so obs (B, D)
    with action (N, B, A) scores N sampled actions per state. The first layer is computed as
    obs @ W_obs + action @ W_act (identical to the concat): the obs term is then computed once
    per state rather than once per sample, saving ~90 % of the first layer's FLOPs when scoring
    the 20 samples (the bulk of an MPO update's cost).
    """
    obs = normalize(obs, obs_mean, obs_std)
    first = params["hidden_0"]
    obs_dim = obs.shape[-1]
    x = obs @ first["w"][:obs_dim] + first["b"]
    x = jax.nn.relu(x + action @ first["w"][obs_dim:])
    x = _torso(params, x, start=1)
    return (x @ params["value"]["w"] + params["value"]["b"])[..., 0]


def critic_apply_samples(params: Params, obs_mean, obs_std, obs, actions, chunked=None):
    """Q of N sampled actions per state: obs (B, obs_dim), actions (N, B, act_dim) -> (N, B).

    Equal to `critic_apply(params, ..., obs, actions)`. On a CPU the samples are scored one
    at a time (`lax.map`): each sample's (B, H) activations then stay in the core's cache,
    where the one-shot (N * B, H) activations stream through memory; measured 1.9x faster for
    N=20, 2B=512, H=128 on one core (docs/measurements.md, "Learner speed"), with identical values.
    Accelerators keep the one-shot form (chunked=None picks by the default backend).
    """
    if chunked is None:
        chunked = jax.default_backend() == "cpu"
    if not chunked:
        return critic_apply(params, obs_mean, obs_std, obs, actions)
    # The obs term of the first layer is shared by every sample: computed once, outside the map.
    obs = normalize(obs, obs_mean, obs_std)
    first = params["hidden_0"]
    obs_dim = obs.shape[-1]
    obs_term = obs @ first["w"][:obs_dim] + first["b"]

    def score(action):
        x = jax.nn.relu(obs_term + action @ first["w"][obs_dim:])
        x = _torso(params, x, start=1)
        return (x @ params["value"]["w"] + params["value"]["b"])[..., 0]

    return jax.lax.map(score, actions)
