"""Centralised critics: over the global state (MAPPO, MADDPG/MATD3) and over a set of agents
with attention (MA-POCA).

:class:`CentralCritic` values every agent's row of ``TimeStep.global_state``
(``(…, N, state_dim)``: the environment's agent-specific global state), optionally with the joint
action of the whole team appended to each row — MADDPG's ``Q_i(x, a_1, …, a_N)``. One network
for the team (with a one-hot agent id) or one per agent (MADDPG's per-agent critics), through
:class:`~spacemarl.algos.common.team.TeamNetwork`. MAPPO's death masking is
:func:`death_mask`: a dead agent's state row is zeroed (its agent id stays).

:class:`AttentionCritic` is MA-POCA's critic (Cohen et al. 2021): entity encoders, the residual
self-attention block over the alive agents (:mod:`~spacemarl.algos.common.attention`), a masked
mean and a value MLP. The same network serves both of its uses:

- the value ``V = critic(obs of every alive agent)``;
- agent ``j``'s counterfactual baseline ``b_j = critic(obs_j, obs + actions of the others)``,

with one encoder for observation-only entities and one for observation + action entities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.algos.common.attention import ResidualSelfAttention, masked_mean
from spacemarl.algos.common.networks import ACTIVATIONS, ValueMLP
from spacemarl.algos.common.team import TeamNetwork
from spacemarl.core.params import check_int

Array = jax.Array


def death_mask(global_state: Array, alive: Array) -> Array:
    """``global_state (…, N, S)`` with the rows of dead agents (``alive (…, N)`` False) zeroed."""
    return jnp.where(alive[..., None], global_state, 0.0)


def action_features(actions: Array, n_actions: int | None = None) -> Array:
    """``(…, N, A)`` float features of team actions: one-hot of discrete ``actions (…, N) int``
    over ``n_actions``, or continuous ``actions (…, N, A)`` as they are (``n_actions`` None)."""
    if n_actions is not None:
        if jnp.issubdtype(actions.dtype, jnp.floating):
            raise ValueError(
                f"action_features: n_actions = {n_actions} is for integer actions; got "
                f"{actions.dtype} (pass n_actions=None for continuous actions)"
            )
        return jax.nn.one_hot(actions, n_actions, dtype=jnp.float32)
    if actions.ndim < 2 or not jnp.issubdtype(actions.dtype, jnp.floating):
        raise ValueError(
            f"action_features: continuous actions must be (…, N, A) floats, got shape "
            f"{actions.shape} dtype {actions.dtype} (pass n_actions for discrete actions)"
        )
    return actions.astype(jnp.float32)


def critic_inputs(global_state: Array, joint_actions: Array | None = None) -> Array:
    """Each agent's critic input: its global-state row and, if given, the whole team's actions.

    Args:
        global_state: ``(…, N, S)``.
        joint_actions: ``(…, N, A)`` action features (:func:`action_features`) or None.

    Returns:
        ``(…, N, S + N · A)``: row ``i`` is ``[global_state_i, a_1, …, a_N]``.
    """
    if joint_actions is None:
        return global_state
    n = global_state.shape[-2]
    if joint_actions.shape[:-1] != global_state.shape[:-1]:
        raise ValueError(
            f"critic_inputs: joint_actions {joint_actions.shape} and global_state "
            f"{global_state.shape} must agree up to the last axis (…, N)"
        )
    flat = jnp.reshape(joint_actions, (*joint_actions.shape[:-2], 1, -1))
    flat = jnp.broadcast_to(flat, (*joint_actions.shape[:-2], n, flat.shape[-1]))
    return jnp.concatenate([global_state, flat], axis=-1)


@dataclass(frozen=True)
class CentralCritic:
    """A value (or Q) network over every agent's global-state row, optionally with the joint
    action: ``apply(params, global_state, joint_actions) → (…, N)``.

    Attributes:
        num_agents: N.
        state_dim: width of one global-state row.
        action_dim: width of one agent's action features (0: a state-value critic).
        hidden_sizes, activation: the MLP (orthogonal initialisation, final gain 1).
        share_parameters: one network for the team (else one per agent).
        agent_ids: append a one-hot agent id to every row (with shared parameters only).
        layer_norm: layer-normalise the hidden pre-activations.
    """

    num_agents: int
    state_dim: int
    action_dim: int = 0
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "relu"
    share_parameters: bool = True
    agent_ids: bool = True
    layer_norm: bool = False

    def __post_init__(self) -> None:
        check_int("CentralCritic", "num_agents", self.num_agents, 1, 1_000_000)
        check_int("CentralCritic", "state_dim", self.state_dim, 1, 1_000_000_000)
        check_int("CentralCritic", "action_dim", self.action_dim, 0, 1_000_000_000)
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"CentralCritic.activation = {self.activation!r} is not allowed; expected one "
                f"of {tuple(ACTIVATIONS)}"
            )

    @property
    def network(self) -> TeamNetwork:
        """The team network over :func:`critic_inputs` rows."""
        module = ValueMLP(tuple(self.hidden_sizes), self.activation, layer_norm=self.layer_norm)
        width = self.state_dim + self.num_agents * self.action_dim
        ids = self.agent_ids and self.share_parameters  # per-agent weights need no id
        return TeamNetwork(module, self.num_agents, width, self.share_parameters, ids)

    def init(self, key: Array) -> Any:
        """Fresh parameters (one set, or ``num_agents`` stacked on a leading axis)."""
        return self.network.init(key)

    def apply(self, params: Any, global_state: Array, joint_actions: Array | None = None) -> Array:
        """``(…, N)`` values of ``global_state (…, N, S)`` (and ``joint_actions (…, N, A)``)."""
        if (joint_actions is None) != (self.action_dim == 0):
            raise ValueError(
                f"CentralCritic.apply: action_dim = {self.action_dim}, so joint_actions must "
                f"be {'None' if self.action_dim == 0 else f'(…, N, {self.action_dim})'}"
            )
        return self.network.apply(params, critic_inputs(global_state, joint_actions))


class AttentionCritic(nn.Module):
    """MA-POCA's critic: a value of a set of entities, observation-only and observation+action.

    ``obs (…, N_o, D_o)`` with ``obs_mask (…, N_o)`` and optionally ``obs_actions (…, N_a,
    D_a)`` with ``obs_actions_mask (…, N_a)`` are each encoded by their own dense layer to
    ``embed_dim``, joined along the entity axis, passed through
    :class:`~spacemarl.algos.common.attention.ResidualSelfAttention`, averaged over the alive
    entities and mapped by an MLP to one value ``(…)``. Initialise with both groups so that both
    encoders exist, then call with one (the value) or both (a baseline).

    With ``max_agents`` > 0 the number of alive entities ``n`` enters the value MLP too, as
    ``2 n / max_agents − 1`` (−1 with nobody alive, +1 for a full team), beside
    the pooled embedding: a mean over the alive entities cannot tell two agents from four,
    and the team's future reward depends on how many remain (ML-Agents' ``MultiAgentNetworkBody``
    appends the same scaled count, against the largest team seen so far; here the team's
    fixed maximum).

    Attributes:
        embed_dim: entity embedding width (divisible by ``num_heads``).
        num_heads: attention heads.
        hidden_sizes, activation: the encoders' activation and the value MLP.
        max_agents: the team's maximum size for the agent-count input (0: no count input).
    """

    embed_dim: int = 64
    num_heads: int = 4
    hidden_sizes: tuple[int, ...] = (64,)
    activation: str = "relu"
    max_agents: int = 0

    @nn.compact
    def __call__(
        self,
        obs: Array,
        obs_mask: Array,
        obs_actions: Array | None = None,
        obs_actions_mask: Array | None = None,
    ) -> Array:
        """The value ``(…)`` of the alive entities."""
        act = ACTIVATIONS[self.activation]

        def encode(name: str, x: Array, mask: Array) -> Array:
            x = jnp.where(mask[..., None], x, 0.0)  # padding never reaches the encoder
            return act(nn.Dense(self.embed_dim, name=name)(x))

        entities = [encode("obs_encoder", obs, obs_mask)]
        masks = [obs_mask]
        if obs_actions is not None:
            if obs_actions_mask is None:
                raise ValueError("AttentionCritic: obs_actions needs obs_actions_mask")
            entities.append(encode("obs_action_encoder", obs_actions, obs_actions_mask))
            masks.append(obs_actions_mask)
        x = jnp.concatenate(entities, axis=-2)
        mask = jnp.concatenate(masks, axis=-1)
        h = ResidualSelfAttention(self.num_heads, name="attention")(x, mask)
        pooled = masked_mean(h, mask)
        if self.max_agents > 0:
            count = jnp.sum(mask.astype(jnp.float32), axis=-1, keepdims=True)
            pooled = jnp.concatenate([pooled, 2.0 * count / self.max_agents - 1.0], axis=-1)
        return ValueMLP(tuple(self.hidden_sizes), self.activation, name="value")(pooled)

    def baselines(self, params: Any, obs: Array, obs_actions: Array, alive: Array) -> Array:
        """``(…, N)`` every agent's counterfactual baseline ``b_j``.

        Agent ``j``'s entities are its own observation (``obs (…, N, D_o)`` row ``j``, an
        observation-only entity) and every other agent's observation + action
        (``obs_actions (…, N, D_a)``, the rows ``k ≠ j``), each kept by ``alive (…, N)``.
        """
        n = obs.shape[-2]
        if obs_actions.shape[:-1] != obs.shape[:-1] or alive.shape != obs.shape[:-1]:
            raise ValueError(
                f"AttentionCritic.baselines: obs {obs.shape}, obs_actions {obs_actions.shape} "
                f"and alive {alive.shape} must agree up to the last axis (…, N)"
            )
        others = other_agents(n)  # (N, N − 1): row j lists every k ≠ j
        own = obs[..., :, None, :]  # (…, N, 1, D_o)
        own_alive = alive[..., :, None]
        out = self.apply(params, own, own_alive, obs_actions[..., others, :], alive[..., others])
        return cast(Array, out)

    def value_and_baselines(
        self, params: Any, obs: Array, obs_actions: Array, alive: Array
    ) -> tuple[Array, Array]:
        """``(…)`` the value and ``(…, N)`` every baseline in one pass of the network.

        The ``N + 1`` entity sets differ only in their masks: set 0 keeps every alive agent's
        observation and no observation + action entity (the value); set ``1 + j`` keeps agent
        ``j``'s observation and the other alive agents' observations + actions (``b_j``). A
        masked entity contributes nothing, so each set's value equals its own call of the
        network (:meth:`baselines`, ``apply(params, obs, alive)``) up to float rounding, and
        one traced network serves both uses (half the work to compile and differentiate).
        """
        n = obs.shape[-2]
        if obs_actions.shape[:-1] != obs.shape[:-1] or alive.shape != obs.shape[:-1]:
            raise ValueError(
                f"AttentionCritic.value_and_baselines: obs {obs.shape}, obs_actions "
                f"{obs_actions.shape} and alive {alive.shape} must agree up to the last axis"
            )
        lead = obs.shape[:-2]
        others = other_agents(n)
        obs_sets = jnp.broadcast_to(obs[..., None, :, :], (*lead, n + 1, n, obs.shape[-1]))
        own = alive[..., None, :] & jnp.eye(n, dtype=bool)  # (…, N, N): set j keeps j only
        obs_mask = jnp.concatenate([alive[..., None, :], own], axis=-2)
        pairs = obs_actions[..., others, :]  # (…, N, N − 1, D_a)
        act_sets = jnp.concatenate([pairs[..., :1, :, :], pairs], axis=-3)
        pair_mask = alive[..., others]
        act_mask = jnp.concatenate([jnp.zeros_like(pair_mask[..., :1, :]), pair_mask], axis=-2)
        out = cast(Array, self.apply(params, obs_sets, obs_mask, act_sets, act_mask))  # (…, N + 1)
        return out[..., 0], out[..., 1:]


def other_agents(num_agents: int) -> np.ndarray:
    """``(N, N − 1) int``: row ``j`` lists the agents other than ``j`` in increasing order."""
    ids = np.arange(num_agents)
    return np.stack([np.delete(ids, j) for j in range(num_agents)]).reshape(num_agents, -1)
