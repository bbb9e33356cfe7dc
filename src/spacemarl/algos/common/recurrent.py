"""Recurrent (GRU) networks for any learner: one step while acting, a scan over time while
training on sequences, and the hidden state reset where an episode starts.

- :class:`ResetGRU`: flax's ``GRUCell`` whose carry is zeroed first wherever ``reset`` is True
  (the step starts a new episode), so one call serves acting and training alike.
- :class:`RecurrentNetwork`: dense layers → :class:`ResetGRU` → any ``head`` module (logits,
  a Gaussian's mean and log-std, a value, Q-values). ``(carry, x, reset) → (carry, out)``.
- :class:`RecurrentTeamNetwork`: that network applied to every agent of a team, with one set of
  weights (and optionally a one-hot agent id) or one set per agent — the recurrent twin of
  :class:`~spacemarl.algos.common.team.TeamNetwork`.
- :func:`unroll`: ``lax.scan`` of any such step over a time-major sequence ``(T, …)``.

Where a reset comes from: the collector (:class:`~spacemarl.algos.common.collector.Collector`)
restores a team's initial (zero) carry wherever an episode ends, so while acting nothing needs
to be reset by the network. Training recomputes the hidden states over a stored rollout from the
carry it started with, resetting at the steps whose previous step ended an episode:
``resets = concatenate([zeros(1, E), done[:-1]])`` (:func:`episode_starts`), which gives the
same hidden states the actor had.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from spacemarl.algos.common.initializers import orthogonal
from spacemarl.algos.common.networks import ACTIVATIONS, SQRT2
from spacemarl.core.params import check_int

Array = jax.Array

# step(carry, x_t, reset_t) -> (carry, out_t)
RecurrentStep = Callable[[Any, Any, Array], tuple[Any, Any]]


def _reset_carry(carry: Array, reset: Array | None) -> Array:
    """``carry (…, H)`` zeroed on the rows where ``reset (…)`` is True."""
    if reset is None:
        return carry
    return jnp.where(jnp.asarray(reset, bool)[..., None], jnp.zeros_like(carry), carry)


class ResetGRU(nn.Module):
    """A GRU cell with an episode reset: ``(carry (…, H), x (…, D), reset (…) bool)`` →
    ``(carry (…, H), out (…, H))`` (``out`` is the new carry).

    The carry is zeroed where ``reset`` is True *before* the step, so the step behaves as the
    first of an episode. Kernels: flax's GRU defaults (Lecun-normal input, orthogonal
    recurrent), the orthogonal one from :mod:`spacemarl.algos.common.initializers` (no LAPACK).

    Attributes:
        hidden_size: ``H``.
    """

    hidden_size: int

    @nn.compact
    def __call__(self, carry: Array, x: Array, reset: Array | None = None) -> tuple[Array, Array]:
        """One step; see the class docstring for shapes."""
        if carry.shape[-1] != self.hidden_size:
            raise ValueError(
                f"ResetGRU: carry has width {carry.shape[-1]}, hidden_size is {self.hidden_size}"
            )
        carry = _reset_carry(carry, reset)
        carry, out = nn.GRUCell(self.hidden_size, recurrent_kernel_init=orthogonal(), name="cell")(
            carry, x
        )
        return carry, out


class RecurrentNetwork(nn.Module):
    """Dense layers, a :class:`ResetGRU` and a head: ``(carry (…, H), x (…, D), reset (…))`` →
    ``(carry (…, H), head(features))``.

    The dense layers are orthogonally initialised (gain √2, zero biases: the PPO/MAPPO habit);
    the head is any flax module from ``(…, H)`` — e.g. ``OrthoMLP((), n_actions,
    final_gain=0.01)`` for logits, ``GaussianActor((), d)``, ``ValueMLP(())``.

    Attributes:
        hidden_sizes: dense widths before the GRU (may be empty).
        hidden_size: the GRU's width ``H``.
        head: the output module.
        activation: of the dense layers.
    """

    hidden_sizes: tuple[int, ...]
    hidden_size: int
    head: nn.Module
    activation: str = "tanh"

    @nn.compact
    def __call__(self, carry: Array, x: Array, reset: Array | None = None) -> tuple[Array, Any]:
        """One step; see the class docstring for shapes."""
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"RecurrentNetwork.activation = {self.activation!r} is not allowed; expected "
                f"one of {tuple(ACTIVATIONS)}"
            )
        act = ACTIVATIONS[self.activation]
        for width in self.hidden_sizes:
            x = act(
                nn.Dense(
                    width,
                    kernel_init=orthogonal(SQRT2),
                    bias_init=nn.initializers.zeros_init(),
                )(x)
            )
        carry, features = ResetGRU(self.hidden_size, name="gru")(carry, x, reset)
        return carry, self.head(features)


def unroll(step: RecurrentStep, carry: Any, xs: Any, resets: Array) -> tuple[Any, Any]:
    """Scan ``step(carry, x_t, reset_t) -> (carry, out_t)`` over time.

    Args:
        step: one recurrent step (e.g. ``lambda c, x, r: net.apply(params, c, x, r)``).
        carry: the carry before step 0 (leaves ``(…, H)``).
        xs: the inputs, any pytree with time-major leaves ``(T, …)``.
        resets: ``(T, …) bool`` True where step ``t`` starts an episode.

    Returns:
        The carry after step ``T − 1`` and the outputs stacked ``(T, …)``.
    """

    def body(c: Any, inputs: tuple[Any, Array]) -> tuple[Any, Any]:
        x, reset = inputs
        return step(c, x, reset)

    return jax.lax.scan(body, carry, (xs, resets))


def episode_starts(done: Array) -> Array:
    """``(T, …) bool`` resets of a rollout from its ``done (T, …)``: step ``t`` starts an
    episode where step ``t − 1`` ended one; step 0 continues the carry the rollout began with."""
    done = jnp.asarray(done, bool)
    return jnp.concatenate([jnp.zeros_like(done[:1]), done[:-1]], axis=0)


@dataclass(frozen=True)
class RecurrentTeamNetwork:
    """A recurrent module applied to every agent's observation, shared or per agent.

    ``apply(params, carry (…, N, H), obs (…, N, D), reset)`` → ``(carry (…, N, H), out)`` with
    every leaf of ``out`` ``(…, N, *out_shape)``; ``reset`` is ``(…, N)`` or ``(…)`` (a whole
    team's episode starts at once) or ``None``.

    Attributes:
        module: maps ``(carry (…, H), x (…, input_dim), reset (…))`` to ``(carry, out)``
            (e.g. :class:`RecurrentNetwork`).
        num_agents: N.
        obs_dim: one agent's observation width.
        hidden_size: H, the module's carry width.
        share_parameters: one set of weights for all agents (else one per agent, stacked on a
            leading ``N`` axis).
        agent_ids: append a one-hot agent id to each observation.
    """

    module: nn.Module
    num_agents: int
    obs_dim: int
    hidden_size: int
    share_parameters: bool
    agent_ids: bool

    def __post_init__(self) -> None:
        check_int("RecurrentTeamNetwork", "num_agents", self.num_agents, 1, 1_000_000)
        check_int("RecurrentTeamNetwork", "obs_dim", self.obs_dim, 1, 1_000_000_000)
        check_int("RecurrentTeamNetwork", "hidden_size", self.hidden_size, 1, 1_000_000)

    @property
    def input_dim(self) -> int:
        """Width the module sees: the observation plus the id if appended."""
        return self.obs_dim + (self.num_agents if self.agent_ids else 0)

    def initial_carry(self, batch_shape: tuple[int, ...] = ()) -> Array:
        """``(*batch_shape, N, H) float32`` zeros: a team's carry at an episode's start."""
        return jnp.zeros((*batch_shape, self.num_agents, self.hidden_size), jnp.float32)

    def init(self, key: Array) -> Any:
        """Fresh parameters: one set, or ``num_agents`` sets stacked on a leading axis."""
        carry = jnp.zeros((self.hidden_size,), jnp.float32)
        x = jnp.zeros((self.input_dim,), jnp.float32)
        reset = jnp.zeros((), bool)
        if self.share_parameters:
            return self.module.init(key, carry, x, reset)
        keys = jax.random.split(key, self.num_agents)
        return jax.vmap(self.module.init, in_axes=(0, None, None, None))(keys, carry, x, reset)

    def apply(
        self, params: Any, carry: Array, obs: Array, reset: Array | None = None
    ) -> tuple[Array, Any]:
        """One step for every agent (shapes in the class docstring)."""
        if obs.shape[-2:] != (self.num_agents, self.obs_dim):
            raise ValueError(
                f"RecurrentTeamNetwork.apply: obs {obs.shape} must end in (num_agents, obs_dim) "
                f"= ({self.num_agents}, {self.obs_dim})"
            )
        x = obs
        if self.agent_ids:
            ids = jnp.broadcast_to(
                jnp.eye(self.num_agents, dtype=obs.dtype), (*obs.shape[:-1], self.num_agents)
            )
            x = jnp.concatenate([obs, ids], axis=-1)
        batch = obs.shape[:-2]
        if reset is None:
            reset = jnp.zeros((*batch, self.num_agents), bool)
        reset = jnp.asarray(reset, bool)
        if reset.shape == batch:  # one flag per team
            reset = jnp.broadcast_to(reset[..., None], (*batch, self.num_agents))
        if self.share_parameters:
            return self.module.apply(params, carry, x, reset)
        axis = x.ndim - 2

        def one(p: Any, c: Array, xi: Array, r: Array) -> tuple[Array, Any]:
            return self.module.apply(p, c, xi, r)

        new_carry, out = jax.vmap(one)(
            params,
            jnp.moveaxis(carry, axis, 0),
            jnp.moveaxis(x, axis, 0),
            jnp.moveaxis(reset, axis, 0),
        )
        return jax.tree_util.tree_map(lambda o: jnp.moveaxis(o, 0, axis), (new_carry, out))
