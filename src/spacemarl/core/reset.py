"""Reset strategies: how a batch of environments starts new episodes, behind ``step``'s contract.

``jax.vmap(env.step)`` computes the auto-reset of every environment on every step and keeps it
only where an episode ended (``jnp.where``): under ``vmap`` a branch cannot be skipped per
environment. For an environment whose reset costs as much as its step (EOS draws a whole target
map) that doubles the cost of a step. :class:`BatchedEnv` steps ``num_envs`` copies of one
environment with one of three strategies, chosen by the caller (a static setting):

``"every-step"`` (the default)
    ``jax.vmap(env.step)`` itself: the reset of every environment on every step, from the
    second half of each environment's step key. Every trajectory is the one ``env.step``
    plays.

``"per-episode"``
    ``step_once`` for the whole batch, then the resets of the whole batch (from the same keys
    as ``"every-step"``) under a ``lax.cond`` that runs only on a step where *some*
    environment of the batch ended its episode. The result is bit-identical to
    ``"every-step"`` on every step. It saves the reset where episodes end together: fixed-
    length episodes started together (the rover, the toy tasks with a fixed horizon) reset
    once per episode. Where episodes end at different times (EOS), nearly every step of a large
    batch has an ending episode and nothing is saved. Under an outer ``vmap`` (over seeds) the
    condition is batched and ``lax.cond`` becomes a select: correct, but both branches run.

``"optimistic"``
    A pool of ``pool_size ≥ num_envs`` reset states (with their first time steps) is drawn
    ahead, by one vmapped ``env.reset``; on each step the environments that ended their
    episode take the next unused entries of the pool, in batch order (the ``r``-th ending
    environment of the step, counting from 0, takes entry ``cursor + r``). The pool is drawn
    again (under a ``lax.cond``, so only then) when the step's endings would run past its
    end: about once per ``pool_size / (endings per step)`` steps instead of ``num_envs``
    resets on every step. Every entry is used once: no two environments share a start.

Random numbers. The transitions of all three use the same keys: ``env.step``'s first half
of each environment's key goes to ``step_once``. ``"every-step"`` and ``"per-episode"`` reset
from the second half of the key of the step that ended the episode; ``"optimistic"`` ignores
that half and resets from the pool, whose keys come from :attr:`ResetPool.key`: the initial
pool key is ``jax.random.fold_in(key, POOL_SALT)`` of :meth:`BatchedEnv.reset`'s key, and
each draw splits it into the next pool key and the draw key, whose
``jax.random.split(draw_key, pool_size)`` are the entries' reset keys. So ``"optimistic"``
plays the same transitions as the other two until an episode ends; after that, the
environments that started again start from other states (drawn from the same distribution).
Within a strategy, the same key gives the same trajectory.

The strategies need the environment's own ``step`` to be the base class's (``step_once``,
``reset``, :meth:`~spacemarl.core.env.MultiAgentEnv.merge_reset`): a wrapper that overrides
``step`` with state carried across episodes (episode statistics) is refused, except for
``"every-step"``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Literal

import jax
import jax.numpy as jnp
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.types import TimeStep

Array = jax.Array

ResetStrategy = Literal["every-step", "optimistic", "per-episode"]
RESET_STRATEGIES: tuple[str, ...] = ("every-step", "optimistic", "per-episode")
POOL_SALT = 0x706F6F6C  # "pool": folds the pool's key out of the batch's reset key


def check_strategy(strategy: str) -> None:
    """Raise ``ValueError`` unless ``strategy`` is one of :data:`RESET_STRATEGIES`."""
    if strategy not in RESET_STRATEGIES:
        raise ValueError(f"reset = {strategy!r} is not allowed; expected one of {RESET_STRATEGIES}")


@struct.dataclass
class ResetPool:
    """Reset states drawn ahead for the ``"optimistic"`` strategy.

    Attributes:
        states: the environment's states, every leaf ``(pool_size, …)``, each at ``time`` 0.
        timesteps: their first time steps (``env.reset``'s), leaves ``(pool_size, …)``.
        cursor: ``() int32`` the first unused entry.
        key: the PRNG key of the next draw.
        draws: ``() int32`` draws made so far (the first included).
    """

    states: Any
    timesteps: TimeStep
    cursor: Array
    key: Array
    draws: Array


@struct.dataclass
class BatchState:
    """The state of a :class:`BatchedEnv`: the environments' states and the reset pool.

    Attributes:
        envs: the environments' states, every leaf ``(num_envs, …)``.
        pool: the :class:`ResetPool` of ``"optimistic"``, ``None`` for the other strategies.
    """

    envs: Any
    pool: ResetPool | None = None

    @property
    def time(self) -> Array:
        """``(num_envs,) int32`` steps taken in each environment's episode."""
        return self.envs.time


class BatchedEnv:
    """``num_envs`` copies of ``env`` stepped together with a chosen reset strategy.

    Each row of what :meth:`step` returns honours ``env.step``'s contract: the state and
    ``obs``, ``alive``, ``action_mask`` and ``global_state`` belong to the new episode where one
    ended, the ``final_*`` fields, ``reward``, ``terminated``, ``truncated`` and ``info`` to the
    transition that ended the old one. See the module docstring for the strategies and the
    random numbers each uses.

    Args:
        env: the environment.
        num_envs: batch size B.
        reset: ``"every-step"``, ``"optimistic"`` or ``"per-episode"``.
        pool_size: entries of the optimistic pool (default and minimum ``num_envs``: a step
            may end every episode at once); only with ``"optimistic"``.

    Raises:
        ValueError: an unknown strategy, ``num_envs < 1``, a pool smaller than the batch, a
            pool size without ``"optimistic"``, or an environment that overrides ``step``
            under a strategy other than ``"every-step"``.
    """

    def __init__(
        self,
        env: MultiAgentEnv[Any, Any],
        num_envs: int,
        reset: str = "every-step",
        pool_size: int | None = None,
    ) -> None:
        check_strategy(reset)
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"BatchedEnv.num_envs = {num_envs!r}; expected an integer ≥ 1")
        if pool_size is not None and reset != "optimistic":
            raise ValueError(
                f"BatchedEnv.pool_size = {pool_size} is only used by reset = 'optimistic' "
                f"(got reset = {reset!r})"
            )
        size = num_envs if pool_size is None else pool_size
        if reset == "optimistic" and (
            isinstance(size, bool) or not isinstance(size, int) or size < num_envs
        ):
            raise ValueError(
                f"BatchedEnv.pool_size = {pool_size!r}; expected an integer ≥ num_envs = "
                f"{num_envs} (one step may end every episode of the batch)"
            )
        if reset != "every-step" and type(env).step is not MultiAgentEnv.step:
            raise ValueError(
                f"reset = {reset!r} needs an environment whose step is MultiAgentEnv.step "
                f"(step_once, reset, merge_reset); {type(env).__name__} overrides step"
            )
        self.env = env
        self.num_envs = num_envs
        self.strategy = reset
        self.pool_size = size if reset == "optimistic" else 0

    # -- the pool --------------------------------------------------------------------------
    def draw_pool(self, key: Array, params: Any, draws: Array | int = 0) -> ResetPool:
        """A fresh pool: ``pool_size`` resets from ``split(split(key)[1], pool_size)``.

        Args:
            key: the pool key (:attr:`ResetPool.key`).
            params: the environment's parameters.
            draws: draws made before this one.
        """
        next_key, draw_key = jax.random.split(key)
        keys = jax.random.split(draw_key, self.pool_size)
        states, timesteps = jax.vmap(self.env.reset, in_axes=(0, None))(keys, params)
        return ResetPool(
            states=states,
            timesteps=timesteps,
            cursor=jnp.int32(0),
            key=next_key,
            draws=jnp.asarray(draws, jnp.int32) + 1,
        )

    # -- the contract ----------------------------------------------------------------------
    def reset(self, key: Array, params: Any) -> tuple[BatchState, TimeStep]:
        """Reset every environment from ``jax.random.split(key, num_envs)`` (and, for
        ``"optimistic"``, draw the pool from ``fold_in(key, POOL_SALT)``).

        Returns:
            The :class:`BatchState` and the first time steps, leaves ``(num_envs, …)``.
        """
        keys = jax.random.split(key, self.num_envs)
        states, ts = jax.vmap(self.env.reset, in_axes=(0, None))(keys, params)
        pool = None
        if self.strategy == "optimistic":
            pool = self.draw_pool(jax.random.fold_in(key, POOL_SALT), params)
        return BatchState(envs=states, pool=pool), ts

    def step(
        self, keys: Array, state: BatchState, actions: Array, params: Any
    ) -> tuple[BatchState, TimeStep]:
        """Advance every environment one step; start new episodes by the strategy.

        Args:
            keys: ``(num_envs,)`` PRNG keys, one per environment (as ``vmap(env.step)`` takes).
            state: the :class:`BatchState`.
            actions: ``(num_envs, num_agents, *action_shape)``.
            params: the environment's parameters, shared by the batch.

        Returns:
            The next :class:`BatchState` and the time steps, leaves ``(num_envs, …)``.
        """
        env = self.env
        if self.strategy == "every-step":
            states, ts = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                keys, state.envs, actions, params
            )
            return BatchState(envs=states, pool=state.pool), ts
        halves = jax.vmap(jax.random.split)(keys)  # (B, 2): what env.step splits its key into
        key_step, key_reset = halves[:, 0], halves[:, 1]
        reached, ts = jax.vmap(env.step_once, in_axes=(0, 0, 0, None))(
            key_step, state.envs, actions, params
        )
        done = ts.done
        merge = jax.vmap(env.merge_reset)
        if self.strategy == "per-episode":

            def with_resets() -> tuple[Any, TimeStep]:
                fresh = jax.vmap(env.reset, in_axes=(0, None))(key_reset, params)
                return merge(done, *fresh, reached, ts)

            def without() -> tuple[Any, TimeStep]:
                return reached, no_reset(ts)

            states, merged = jax.lax.cond(jnp.any(done), with_resets, without)
            return BatchState(envs=states, pool=None), merged

        pool = state.pool
        if pool is None:
            raise ValueError("BatchedEnv.step: reset = 'optimistic' needs the state's pool")
        ending = jnp.sum(done, dtype=jnp.int32)
        pool = jax.lax.cond(
            pool.cursor + ending > self.pool_size,
            lambda p: self.draw_pool(p.key, params, p.draws),
            lambda p: p,
            pool,
        )
        rank = jnp.cumsum(done, dtype=jnp.int32) - 1
        index = jnp.clip(pool.cursor + rank, 0, self.pool_size - 1)
        fresh_state, fresh_ts = jax.tree_util.tree_map(
            lambda x: x[index], (pool.states, pool.timesteps)
        )
        states, merged = merge(done, fresh_state, fresh_ts, reached, ts)
        pool = dataclasses.replace(pool, cursor=pool.cursor + ending)
        return BatchState(envs=states, pool=pool), merged


def no_reset(ts: TimeStep) -> TimeStep:
    """``ts`` as :meth:`~spacemarl.core.env.MultiAgentEnv.merge_reset` returns it where no
    episode ended: each ``final_*`` field is its current twin."""
    return dataclasses.replace(
        ts,
        final_obs=ts.obs,
        final_alive=ts.alive,
        final_action_mask=ts.action_mask,
        final_global_state=ts.global_state,
    )
