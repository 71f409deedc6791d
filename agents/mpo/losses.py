"""Pure MPO and expected-SARSA losses (Tonic's torch updaters, in JAX).

References: [MPO] Abdolmaleki et al. 2018, "Maximum a Posteriori Policy Optimisation"
(arXiv:1806.06920): E-step q(a|s) ∝ pi_target(a|s) exp(Q(s,a)/eta) under KL(q || pi_target) < eps,
with eta minimising the dual g(eta) = eta*eps + eta * E_s log E_{a~pi_target} exp(Q/eta); M-step
weighted maximum likelihood under a KL trust region to pi_target. [RE-PI] Abdolmaleki et al.
2018, "Relative Entropy Regularized Policy Iteration" (arXiv:1812.02256): the decoupled
mean/std M-step. [MO-MPO] Abdolmaleki et al. 2020 (arXiv:2005.07513): action penalisation as a
second objective. Tonic and Acme implement exactly these. Shapes: N action samples per state,
B states, A action dimensions.
"""

import math
from typing import Dict, NamedTuple, Tuple

import jax
import jax.numpy as jnp

MPO_FLOAT_EPSILON = 1e-8  # added after softplus so duals stay strictly positive
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def dual_from_raw(raw: jnp.ndarray) -> jnp.ndarray:
    """Dual variable from its raw (unconstrained) value: softplus(raw) + 1e-8."""
    return jax.nn.softplus(raw) + MPO_FLOAT_EPSILON


def weights_and_temperature_loss(
    q: jnp.ndarray, epsilon: float, temperature: jnp.ndarray
) -> Tuple[jnp.ndarray, jnp.ndarray]:
    """Non-parametric E-step [MPO].

    q: (N, B) values of N sampled actions per state (treated as constants).
    Returns
      weights (N, B): softmax_N(q / temperature), the improved policy q(a|s) / pi_target(a|s)
        per sample; stop-gradient (they only weight the M-step log-likelihoods).
      loss (): the dual g(eta) = temperature * (epsilon + mean_B(logsumexp_N(q/temperature)
        - log N)), i.e. log E_{a~pi_target} exp(Q/eta) estimated by the N samples. Its
        gradient in temperature vanishes when KL(q || pi_target) equals epsilon.
    """
    tempered = jax.lax.stop_gradient(q) / temperature
    weights = jax.lax.stop_gradient(jax.nn.softmax(tempered, axis=0))
    log_num = math.log(q.shape[0])
    loss = temperature * (epsilon + jnp.mean(jax.nn.logsumexp(tempered, axis=0)) - log_num)
    return weights, loss


def action_penalty_cost(actions: jnp.ndarray) -> jnp.ndarray:
    """Action-penalisation objective [MO-MPO]: -||a - clip(a,-1,1)||.

    actions (N, B, A) -> cost (N, B): 0 inside the [-1, 1] box, the negated Euclidean distance
    to the box outside. Scored like a second Q with its own temperature, so the E-step weights
    favour in-box samples.
    """
    diff = actions - jnp.clip(actions, -1.0, 1.0)
    # sqrt(sum(diff^2)) written out; actions are constants, so sqrt's gradient at 0 never arises.
    return -jnp.sqrt(jnp.sum(jnp.square(diff), axis=-1))


def gaussian_log_prob(x, mean, std) -> jnp.ndarray:
    """Elementwise log N(x; mean, std), broadcast."""
    return -0.5 * jnp.square((x - mean) / std) - jnp.log(std) - _HALF_LOG_2PI


def gaussian_kl(mean_p, std_p, mean_q, std_q) -> jnp.ndarray:
    """Elementwise KL(N(mean_p, std_p) || N(mean_q, std_q)), closed form."""
    return (
        jnp.log(std_q / std_p)
        + (jnp.square(std_p) + jnp.square(mean_p - mean_q)) / (2.0 * jnp.square(std_q))
        - 0.5
    )


def decoupled_policy_losses(
    online_mean, online_std, target_mean, target_std, actions, weights
) -> Tuple[jnp.ndarray, jnp.ndarray]:
    """Decoupled Gaussian M-step [MPO] with the mean/std split of [RE-PI].

    online_* / target_*: (B, A); actions (N, B, A) sampled from the target policy;
    weights (N, B) from the E-step. The policy is split into a fixed-std distribution
    N(online_mean, target_std) and a fixed-mean one N(target_mean, online_std), so each part is
    trained and constrained separately. Each loss is
      -mean_B sum_N weights * sum_A log N(a; .)     (weighted maximum likelihood)
    Returns (mean_loss, std_loss), scalars.
    """
    logp_mean = gaussian_log_prob(actions, online_mean, target_std).sum(axis=-1)
    logp_std = gaussian_log_prob(actions, target_mean, online_std).sum(axis=-1)
    mean_loss = -jnp.mean(jnp.sum(weights * logp_mean, axis=0))
    std_loss = -jnp.mean(jnp.sum(weights * logp_std, axis=0))
    return mean_loss, std_loss


def decoupled_kl(
    online_mean, online_std, target_mean, target_std, per_dim: bool = True
) -> Tuple[jnp.ndarray, jnp.ndarray]:
    """KL(target || fixed-std) and KL(target || fixed-mean), averaged over the batch.

    Inputs (B, A). With per_dim each result is (A,) (one trust region per action dimension,
    as Tonic's per_dim_constraining); otherwise the KL of the factorised Gaussian (summed over
    A), shape (1,).
    """
    kl_mean = gaussian_kl(target_mean, target_std, online_mean, target_std)
    kl_std = gaussian_kl(target_mean, target_std, target_mean, online_std)
    if not per_dim:
        kl_mean = kl_mean.sum(axis=-1, keepdims=True)
        kl_std = kl_std.sum(axis=-1, keepdims=True)
    return kl_mean.mean(axis=0), kl_std.mean(axis=0)


def kl_and_dual_losses(
    kl: jnp.ndarray, alpha: jnp.ndarray, epsilon: float
) -> Tuple[jnp.ndarray, jnp.ndarray]:
    """Lagrangian of the M-step trust region [MPO, RE-PI]: max_pi min_alpha L = J - alpha (KL - eps).

    kl (A,) batch-averaged KL, alpha (A,) its multipliers.
      kl_loss   = sum(stop_grad(alpha) * kl)            -> trains the policy
      dual_loss = sum(alpha * (epsilon - stop_grad(kl)))  -> trains alpha
    Descending dual_loss grows alpha when kl > epsilon and shrinks it when kl < epsilon.
    """
    kl_loss = jnp.sum(jax.lax.stop_gradient(alpha) * kl)
    dual_loss = jnp.sum(alpha * (epsilon - jax.lax.stop_gradient(kl)))
    return kl_loss, dual_loss


class MPOLossAux(NamedTuple):
    mean_loss: jnp.ndarray
    std_loss: jnp.ndarray
    kl_mean: jnp.ndarray  # (A,) or (1,)
    kl_std: jnp.ndarray
    temperature: jnp.ndarray
    penalty_temperature: jnp.ndarray
    alpha_mean: jnp.ndarray
    alpha_std: jnp.ndarray


def mpo_loss(
    online_mean,
    online_std,
    target_mean,
    target_std,
    actions,
    q,
    duals: Dict,
    epsilon: float,
    epsilon_penalty: float,
    epsilon_mean: float,
    epsilon_std: float,
    per_dim_constraining: bool = True,
    action_penalization: bool = True,
) -> Tuple[jnp.ndarray, MPOLossAux]:
    """Total actor + dual loss of one MPO step (Tonic's MaximumAPosterioriPolicyOptimization).

    online_*/target_* (B, A); actions (N, B, A) from the target policy; q (N, B) target-critic
    values of those actions; duals: raw 'log_temperature' (1,), 'log_alpha_mean' (A,) or (1,),
    'log_alpha_std', 'log_penalty_temperature' (1,). Differentiate w.r.t. (actor params, duals):
    the actor gets policy + KL terms, the duals only their dual terms. With action
    penalisation the penalty weights are added to the Q weights (sum 2 per state), as Tonic.
    """
    temperature = dual_from_raw(duals["log_temperature"])
    alpha_mean = dual_from_raw(duals["log_alpha_mean"])
    alpha_std = dual_from_raw(duals["log_alpha_std"])
    penalty_temperature = dual_from_raw(duals["log_penalty_temperature"])

    # Temperatures are (1,); use their scalar so losses are ().
    weights, temperature_loss = weights_and_temperature_loss(q, epsilon, temperature[0])
    if action_penalization:
        penalty_weights, penalty_loss = weights_and_temperature_loss(
            action_penalty_cost(actions), epsilon_penalty, penalty_temperature[0]
        )
        weights = weights + penalty_weights
        temperature_loss = temperature_loss + penalty_loss

    mean_loss, std_loss = decoupled_policy_losses(
        online_mean, online_std, target_mean, target_std, actions, weights
    )
    kl_mean, kl_std = decoupled_kl(
        online_mean, online_std, target_mean, target_std, per_dim_constraining
    )
    kl_mean_loss, alpha_mean_loss = kl_and_dual_losses(kl_mean, alpha_mean, epsilon_mean)
    kl_std_loss, alpha_std_loss = kl_and_dual_losses(kl_std, alpha_std, epsilon_std)

    loss = (
        mean_loss
        + std_loss
        + kl_mean_loss
        + kl_std_loss
        + alpha_mean_loss
        + alpha_std_loss
        + temperature_loss
    )
    aux = MPOLossAux(
        mean_loss,
        std_loss,
        kl_mean,
        kl_std,
        temperature[0],
        penalty_temperature[0],
        alpha_mean,
        alpha_std,
    )
    return loss, aux


def expected_sarsa_target(
    reward: jnp.ndarray, discount: jnp.ndarray, next_q: jnp.ndarray
) -> jnp.ndarray:
    """Expected-SARSA target r + discount * mean_N Q_target(s', a'_n), a'_n ~ pi_target(.|s').

    reward (B,) n-step discounted reward sum, discount (B,) gamma^k (0 at termination),
    next_q (N, B). Returns (B,), stop-gradient.
    """
    return jax.lax.stop_gradient(reward + discount * jnp.mean(next_q, axis=0))


def critic_loss(q: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    """Mean squared error (torch.nn.MSELoss) between q (B,) and target (B,)."""
    return jnp.mean(jnp.square(q - target))
