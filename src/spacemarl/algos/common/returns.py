"""Bootstrapped returns over rollouts: n-step returns, GAE and λ-returns (pure JAX).

Conventions, for a rollout of ``T`` steps (time first; any trailing batch axes):

- ``rewards[t]``: reward of the transition from ``obs[t]``.
- ``values[t]``: V(obs[t]), the observation acted on.
- ``next_values[t]``: V(final_obs[t]), the value of the observation the transition reached. At
  an auto-reset ``final_obs`` is the ending episode's last observation, not the new episode's
  first, so a time-out bootstraps from the right state; elsewhere it equals V(obs[t + 1]).
- ``terminated[t]``: the task ended — nothing is bootstrapped past this step.
- ``done[t]``: the episode ended (terminated or truncated) — returns never cross into the next
  episode; a truncated step still bootstraps from ``next_values[t]``.

``terminated`` and ``done`` may have fewer trailing axes than ``rewards`` (e.g. ``(T, E)``
against ``(T, E, num_agents)``); they are broadcast from the left.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def _expand(flag: Array, like: Array) -> Array:
    flag = jnp.asarray(flag, jnp.float32)
    while flag.ndim < like.ndim:
        flag = flag[..., None]
    return jnp.broadcast_to(flag, like.shape)


def gae(
    rewards: Array,
    values: Array,
    next_values: Array,
    terminated: Array,
    done: Array,
    gamma: float | Array,
    lam: float | Array,
) -> tuple[Array, Array]:
    """Generalised advantage estimation.

    δ_t = r_t + γ (1 − terminated_t) V(final_obs_t) − V(obs_t);
    A_t = δ_t + γ λ (1 − done_t) A_{t+1}, with A_T = 0.

    Args:
        rewards, values, next_values: ``(T, …) float32``.
        terminated, done: ``(T, …) bool`` (broadcast to ``rewards``).
        gamma: discount; lam: λ (1 gives the rollout-length n-step advantage, 0 one-step TD).

    Returns:
        ``advantages (T, …)`` and λ-returns ``advantages + values (T, …)``.
    """
    term = _expand(terminated, rewards)
    cont = 1.0 - _expand(done, rewards)
    deltas = rewards + gamma * (1.0 - term) * next_values - values

    def body(carry: Array, xs: tuple[Array, Array]) -> tuple[Array, Array]:
        delta, c = xs
        advantage = delta + gamma * lam * c * carry
        return advantage, advantage

    _, advantages = jax.lax.scan(body, jnp.zeros_like(rewards[0]), (deltas, cont), reverse=True)
    return advantages, advantages + values


def lambda_returns(
    rewards: Array,
    values: Array,
    next_values: Array,
    terminated: Array,
    done: Array,
    gamma: float | Array,
    lam: float | Array,
) -> Array:
    """``(T, …)`` λ-returns R_t = r_t + γ[(1 − λ) V_{t+1} + λ R_{t+1}] (via :func:`gae`)."""
    return gae(rewards, values, next_values, terminated, done, gamma, lam)[1]


def nstep_returns(
    rewards: Array,
    next_values: Array,
    terminated: Array,
    done: Array,
    gamma: float | Array,
    n: int,
) -> Array:
    """n-step bootstrapped returns, cut at episode ends and at the rollout's end.

    G_t = Σ_{k<m} γ^k r_{t+k} + γ^m (1 − terminated_{t+m−1}) V(final_obs_{t+m−1}), where m ≤ n is
    the number of steps until the window, the episode or the rollout ends.

    Args:
        rewards, next_values: ``(T, …) float32``.
        terminated, done: ``(T, …) bool`` (broadcast to ``rewards``).
        gamma: discount; n: horizon (static, ≥ 1).

    Returns:
        ``(T, …)`` returns.
    """
    if n < 1:
        raise ValueError(f"nstep_returns: n = {n} must be ≥ 1")
    ended = _expand(done, rewards) > 0
    bootstrap = (1.0 - _expand(terminated, rewards)) * next_values
    returns = rewards + gamma * bootstrap
    for _ in range(n - 1):
        # G^{k+1}_t = r_t + γ · (bootstrap_t if the episode ended at t, else G^k_{t+1});
        # the last step has no G_{t+1} in the rollout and bootstraps instead
        following = jnp.concatenate([returns[1:], bootstrap[-1:]], axis=0)
        returns = rewards + gamma * jnp.where(ended, bootstrap, following)
    return returns
