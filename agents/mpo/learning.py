"""MPO learner state and pure update functions (Tonic's MPO update, Acme-like layout).

One gradient step (`sgd_step`) is Tonic's `_update_actor_critic`: expected-SARSA critic step,
then the MPO actor + duals step, then Polyak averaging of both target networks. An update
round (`make_update_round`) runs `batch_iterations` steps inside `jax.lax.scan`; it is a pure
function of (state, batches), so it can be `jax.vmap`-ed over a population of agents.

Batches are dicts (INTERFACES.md): observation (B, D), action (B, A) in [-1, 1] agent space,
reward (B,), discount (B,) = gamma^k or 0 at termination, next_observation (B, D).
"""

from typing import Any, Dict, NamedTuple, Tuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from agents.mpo import losses, networks
from agents.mpo.config import MPOConfig

BATCH_KEYS = ("observation", "action", "reward", "discount", "next_observation")
DUAL_KEYS = ("log_temperature", "log_alpha_mean", "log_alpha_std", "log_penalty_temperature")


class LearnerState(NamedTuple):
    """Everything an update needs, as one pytree of arrays (vmap/checkpoint friendly)."""

    actor_params: Any
    critic_params: Any
    target_actor_params: Any
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    dual_opt_state: Any
    duals: Dict[str, jnp.ndarray]  # raw duals, see DUAL_KEYS; dual = softplus(raw) + 1e-8
    obs_mean: jnp.ndarray  # (D,) shared by online and target networks
    obs_std: jnp.ndarray  # (D,)
    key: jnp.ndarray  # PRNG key (uint32 (2,)) for action sampling
    steps: jnp.ndarray  # int32 (), gradient steps taken


def _optimizers(config: MPOConfig):
    """Adam per part, PyTorch defaults (betas 0.9/0.999, eps 1e-8), no gradient clipping."""
    return (optax.adam(config.actor_lr), optax.adam(config.critic_lr), optax.adam(config.dual_lr))


def init_learner(key, obs_dim: int, act_dim: int, config: MPOConfig) -> LearnerState:
    """Fresh learner: PyTorch-style init, targets equal to the online nets, stats (0, 1).

    key: a jax PRNG key (uint32 (2,)) or an int seed.
    """
    if isinstance(key, (int, np.integer)):
        key = jax.random.PRNGKey(int(key))
    k_actor, k_critic, k_state = jax.random.split(key, 3)
    actor = networks.init_actor(k_actor, obs_dim, act_dim, config.hidden_sizes)
    critic = networks.init_critic(k_critic, obs_dim, act_dim, config.hidden_sizes)
    dual_dim = act_dim if config.per_dim_constraining else 1
    # The penalty temperature is kept even without action penalisation so that the pytree
    # structure does not depend on the config; it then gets zero gradients.
    duals = {
        "log_temperature": jnp.full((1,), config.init_log_temperature, jnp.float32),
        "log_alpha_mean": jnp.full((dual_dim,), config.init_log_alpha_mean, jnp.float32),
        "log_alpha_std": jnp.full((dual_dim,), config.init_log_alpha_std, jnp.float32),
        "log_penalty_temperature": jnp.full((1,), config.init_log_penalty_temperature, jnp.float32),
    }
    actor_opt, critic_opt, dual_opt = _optimizers(config)
    return LearnerState(
        actor_params=actor,
        critic_params=critic,
        target_actor_params=jax.tree.map(jnp.array, actor),
        target_critic_params=jax.tree.map(jnp.array, critic),
        actor_opt_state=actor_opt.init(actor),
        critic_opt_state=critic_opt.init(critic),
        dual_opt_state=dual_opt.init(duals),
        duals=duals,
        obs_mean=jnp.zeros((obs_dim,), jnp.float32),
        obs_std=jnp.ones((obs_dim,), jnp.float32),
        key=k_state,
        steps=jnp.zeros((), jnp.int32),
    )


def set_normalizer(state: LearnerState, mean, std) -> LearnerState:
    """Inject fresh observation statistics (D,) (or (P, D) for a vmapped population)."""
    return state._replace(
        obs_mean=jnp.asarray(mean, jnp.float32), obs_std=jnp.asarray(std, jnp.float32)
    )


def _sample_target_actions(state: LearnerState, key, obs, config: MPOConfig):
    """N actions per state from the target policy: ((N, B, A), target mean (B, A), std (B, A))."""
    mean, std = networks.actor_apply(
        state.target_actor_params,
        state.obs_mean,
        state.obs_std,
        obs,
        config.std_min,
        config.std_max,
    )
    noise = standard_normal(key, (config.num_samples,) + mean.shape, mean.dtype)
    return mean + std * noise, mean, std


def standard_normal(key, shape, dtype=jnp.float32):
    """N(0, 1) samples of `shape` by the Box-Muller transform of threefry uniforms.

    Same distribution as `jax.random.normal` (whose inverse-erf transform costs more than the
    random bits on a CPU): 2.4x faster for the 61,440 samples of one update, where sampling
    was ~40 % of an update at the study preset's sizes (docs/measurements.md, "Learner speed").
    Uniforms on [2^-126, 1) keep log finite; their 23-bit resolution bounds |z| at 5.6.
    """
    size = int(np.prod(shape))
    pairs = (size + 1) // 2
    u = jax.random.uniform(key, (2, pairs), dtype, minval=jnp.finfo(dtype).tiny)
    radius = jnp.sqrt(-2.0 * jnp.log(u[0]))
    angle = (2.0 * jnp.pi) * u[1]
    z = jnp.concatenate([radius * jnp.cos(angle), radius * jnp.sin(angle)])
    return z[:size].reshape(shape)


def sgd_step(
    state: LearnerState, batch: Dict[str, jnp.ndarray], config: MPOConfig
) -> Tuple[LearnerState, Dict[str, jnp.ndarray]]:
    """One MPO gradient step on a batch; pure (jit/scan/vmap friendly).

    Returns (new state, metrics of scalars computed before the step, as Tonic logs them).
    """
    actor_opt, critic_opt, dual_opt = _optimizers(config)
    key, k_samples = jax.random.split(state.key)
    obs, next_obs = batch["observation"], batch["next_observation"]
    batch_size = obs.shape[0]

    # Target-policy samples at s' (critic target) and at s (E-step). Both are scored by the
    # same target critic: the targets only move after both steps, so stacking s and s' into
    # one (N, 2B) evaluation is exactly Tonic's two separate evaluations, in one matmul chain.
    both_obs = jnp.concatenate([next_obs, obs], axis=0)
    actions, target_mean, target_std = _sample_target_actions(state, k_samples, both_obs, config)
    target_q = networks.critic_apply_samples(
        state.target_critic_params, state.obs_mean, state.obs_std, both_obs, actions
    )  # (N, 2B)
    next_q, q_samples = target_q[:, :batch_size], target_q[:, batch_size:]
    actions = actions[:, batch_size:]
    target_mean, target_std = target_mean[batch_size:], target_std[batch_size:]

    # Critic: expected SARSA, MSE.
    returns = losses.expected_sarsa_target(batch["reward"], batch["discount"], next_q)

    def critic_loss_fn(params):
        q = networks.critic_apply(params, state.obs_mean, state.obs_std, obs, batch["action"])
        return losses.critic_loss(q, returns), q

    (critic_loss, q), critic_grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(
        state.critic_params
    )
    updates, critic_opt_state = critic_opt.update(critic_grads, state.critic_opt_state)
    critic_params = optax.apply_updates(state.critic_params, updates)

    # Actor + duals: one loss, differentiated w.r.t. both (Tonic calls backward once).
    def actor_loss_fn(actor_params, duals):
        online_mean, online_std = networks.actor_apply(
            actor_params, state.obs_mean, state.obs_std, obs, config.std_min, config.std_max
        )
        loss, aux = losses.mpo_loss(
            online_mean,
            online_std,
            target_mean,
            target_std,
            actions,
            q_samples,
            duals,
            config.epsilon,
            config.epsilon_penalty,
            config.epsilon_mean,
            config.epsilon_std,
            config.per_dim_constraining,
            config.action_penalization,
        )
        return loss, (aux, online_std)

    (_, (aux, online_std)), (actor_grads, dual_grads) = jax.value_and_grad(
        actor_loss_fn, argnums=(0, 1), has_aux=True
    )(state.actor_params, state.duals)
    updates, actor_opt_state = actor_opt.update(actor_grads, state.actor_opt_state)
    actor_params = optax.apply_updates(state.actor_params, updates)
    updates, dual_opt_state = dual_opt.update(dual_grads, state.dual_opt_state)
    duals = optax.apply_updates(state.duals, updates)
    # Keep softplus(raw) away from 0 so the duals can recover (Tonic clamps at -18).
    duals = jax.tree.map(lambda d: jnp.maximum(d, config.min_log_dual), duals)

    # Polyak targets after every gradient step: target <- (1 - tau) target + tau online.
    tau = config.target_tau
    polyak = lambda t, o: (1.0 - tau) * t + tau * o
    new_state = LearnerState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_actor_params=jax.tree.map(polyak, state.target_actor_params, actor_params),
        target_critic_params=jax.tree.map(polyak, state.target_critic_params, critic_params),
        actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state,
        dual_opt_state=dual_opt_state,
        duals=duals,
        obs_mean=state.obs_mean,
        obs_std=state.obs_std,
        key=key,
        steps=state.steps + 1,
    )

    metrics = {
        "critic_loss": critic_loss,
        "actor_loss": aux.mean_loss + aux.std_loss,
        "temperature": aux.temperature,
        "penalty_temperature": aux.penalty_temperature,
        "alpha_mean": jnp.mean(aux.alpha_mean),
        "alpha_std": jnp.mean(aux.alpha_std),
        "kl_mean": jnp.mean(aux.kl_mean),
        "kl_std": jnp.mean(aux.kl_std),
        "policy_std": jnp.mean(online_std),
        "q_mean": jnp.mean(q),
    }
    return new_state, metrics


def make_sgd_step(config: MPOConfig):
    """`sgd_step` with the config closed over: (state, batch) -> (state, metrics), unjitted."""
    return lambda state, batch: sgd_step(state, batch, config)


def make_update_round(config: MPOConfig):
    """Jitted (state, batches) -> (state, metrics averaged over the round).

    batches: dict of arrays with a leading axis of length config.batch_iterations, e.g.
    observation (I, B, D). The steps run in `jax.lax.scan`, so `jax.vmap(round_fn)` over a
    leading population axis of both arguments trains P independent agents in one call.
    """
    step = make_sgd_step(config)

    def update_round(state: LearnerState, batches: Dict[str, jnp.ndarray]):
        missing = set(BATCH_KEYS) - set(batches)
        if missing:
            raise ValueError(f"batches lack keys {sorted(missing)}; need {BATCH_KEYS}")
        batches = {k: jnp.asarray(batches[k], jnp.float32) for k in BATCH_KEYS}
        length = batches["observation"].shape[0]
        if length != config.batch_iterations:
            raise ValueError(
                f"batches have leading length {length}, expected "
                f"batch_iterations={config.batch_iterations}"
            )
        state, metrics = jax.lax.scan(step, state, batches)
        return state, jax.tree.map(jnp.mean, metrics)

    return jax.jit(update_round)
