"""The two-step cooperative game of the QMIX paper (Rashid et al. 2018, Section 6.1, Fig. 3).

Two agents, two actions each (A = 0, B = 1), two steps:

- in state 1, agent 0's action chooses the next state — A leads to 2A, B to 2B — agent 1's
  action has no effect, and the reward is 0;
- in state 2A every joint action pays 7; in state 2B the payoff is ::

        agent 1:  A  B
      agent 0 A   0  1
              B   1  8

  and the episode terminates.

The optimum is 8 (B, then (B, B)); a value factorisation that cannot represent the 2B matrix
(VDN's sum) prefers the safe 7 of state 2A, which is the paper's point (Table 2: QMIX learns 8).
The optimal joint action values for a discount ``γ`` are :meth:`TwoStepEnv.optimal_q_values`.

Observations, global state and team state are the one-hot of the current state (1, 2A, 2B)
— the game is fully observed. The last step's ``final_obs`` is still the second state's
one-hot (there is nothing to bootstrap from after the termination).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep
from spacemarl.envs.toy.settings import build_params, split_settings

Array = jax.Array

PRESETS: tuple[str, ...] = ("default",)
FIRST, STATE_2A, STATE_2B = 0, 1, 2
ACTION_A, ACTION_B = 0, 1
N_STATES = 3


@struct.dataclass
class TwoStepParams:
    """Numeric parameters of the two-step game (every field vmappable)."""

    payoff_2a: Any = param(
        np.full((2, 2), 7.0, np.float32), "(2, 2) payoff in state 2A [agent 0's, agent 1's]"
    )
    payoff_2b: Any = param(
        np.array([[0.0, 1.0], [1.0, 8.0]], np.float32),
        "(2, 2) payoff in state 2B [agent 0's, agent 1's]",
    )


@struct.dataclass
class TwoStepState:
    """State of a two-step episode.

    Attributes:
        stage: ``() int32`` 0 (state 1), 1 (2A) or 2 (2B).
        time: ``() int32`` steps taken.
    """

    stage: Array
    time: Array


@struct.dataclass
class TwoStepMetrics:
    """Per-step metrics.

    Attributes:
        chose_2b: ``() bool`` the episode is in (or went to) state 2B.
        payoff: ``() float32`` the payoff of this step (0 on the first).
    """

    chose_2b: Array
    payoff: Array


class TwoStepEnv(MultiAgentEnv[TwoStepState, TwoStepParams]):
    """The QMIX paper's two-step game: 2 agents, ``Discrete(2)``, 2 steps, shared reward."""

    name = "two_step"

    def __init__(self) -> None:
        self.num_agents = 2
        self.max_steps = 2

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> TwoStepParams:
        """Validated parameters (both payoffs ``(2, 2)``, finite)."""
        fields = {k: np.asarray(v, np.float32) for k, v in fields.items()}
        params = build_params(TwoStepParams, fields)
        for name in ("payoff_2a", "payoff_2b"):
            value = np.asarray(getattr(params, name))
            if value.shape != (2, 2) or not np.all(np.isfinite(value)):
                raise ValueError(
                    f"TwoStepParams.{name} must be a finite (2, 2) array, got {value.tolist()}"
                )
        return params

    def default_params(self) -> TwoStepParams:
        """The paper's payoffs: 7 everywhere in 2A; 0, 1, 1, 8 in 2B."""
        return self.make_params()

    # -- known answers -----------------------------------------------------------------------
    def optimal_return(self, params: TwoStepParams) -> float:
        """The optimal undiscounted return: the best payoff of either second state (8)."""
        return float(max(np.max(params.payoff_2a), np.max(params.payoff_2b)))

    def optimal_q_values(self, params: TwoStepParams, gamma: float) -> np.ndarray:
        """``(3, 2, 2)`` optimal joint action values ``Q*(s, a_0, a_1)`` for discount ``gamma``.

        ``Q*(2A, ·) = payoff_2a``, ``Q*(2B, ·) = payoff_2b`` and, in state 1, agent 0's action
        picks the state: ``Q*(1, A, ·) = γ max payoff_2a``, ``Q*(1, B, ·) = γ max payoff_2b``.
        """
        a, b = np.asarray(params.payoff_2a, np.float64), np.asarray(params.payoff_2b, np.float64)
        first = np.array([[gamma * a.max()] * 2, [gamma * b.max()] * 2])
        return np.stack([first, a, b]).astype(np.float32)

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: TwoStepParams) -> Box:
        """``(3,)`` one-hot of the state (1, 2A, 2B)."""
        return Box(0.0, 1.0, (N_STATES,))

    def action_spec(self, params: TwoStepParams) -> Discrete:
        """A or B."""
        return Discrete(2)

    def global_state(self, state: TwoStepState, params: TwoStepParams) -> Array:
        """``(2, 3)``: the state's one-hot in every row."""
        row = jax.nn.one_hot(state.stage, N_STATES, dtype=jnp.float32)
        return jnp.broadcast_to(row, (self.num_agents, N_STATES))

    def team_state(self, global_state: Array, params: TwoStepParams) -> Array:
        """``(3,)``: the state's one-hot (the rows are all the same)."""
        return global_state[0]

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(self, stage: Array, reward: Array, done: Array, info: TwoStepMetrics) -> TimeStep:
        row = jax.nn.one_hot(stage, N_STATES, dtype=jnp.float32)
        obs = jnp.broadcast_to(row, (self.num_agents, N_STATES))
        mask = jnp.ones((self.num_agents, 2), bool)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=jnp.full((self.num_agents,), reward, jnp.float32),
            terminated=jnp.asarray(done),
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    def reset_env(self, key: Array, params: TwoStepParams) -> tuple[TwoStepState, TimeStep]:
        """Start in state 1."""
        del key
        stage = jnp.int32(FIRST)
        info = TwoStepMetrics(chose_2b=jnp.asarray(False), payoff=jnp.float32(0.0))
        ts = self._timestep(stage, jnp.float32(0.0), jnp.asarray(False), info)
        return TwoStepState(stage=stage, time=jnp.int32(0)), ts

    def step_env(
        self, key: Array, state: TwoStepState, actions: Array, params: TwoStepParams
    ) -> tuple[TwoStepState, TimeStep]:
        """State 1: agent 0 picks 2A or 2B (reward 0). State 2A/2B: the payoff, terminated."""
        del key
        a = jnp.clip(actions.astype(jnp.int32), 0, 1)
        first = state.stage == FIRST
        payoff = jnp.where(
            state.stage == STATE_2A,
            jnp.asarray(params.payoff_2a, jnp.float32)[a[0], a[1]],
            jnp.asarray(params.payoff_2b, jnp.float32)[a[0], a[1]],
        )
        reward = jnp.where(first, 0.0, payoff)
        stage = jnp.where(first, jnp.where(a[0] == ACTION_A, STATE_2A, STATE_2B), state.stage)
        stage = stage.astype(jnp.int32)
        info = TwoStepMetrics(chose_2b=stage == STATE_2B, payoff=reward.astype(jnp.float32))
        ts = self._timestep(stage, reward, ~first, info)
        return TwoStepState(stage=stage, time=state.time + 1), ts


def optimal_policy(env: TwoStepEnv, state: TwoStepState, params: TwoStepParams) -> Array:
    """``(2,) int32`` optimal actions: in state 1 agent 0 picks the state with the better best
    payoff (2B by default); in a second state both play its best joint action (the
    registry's heuristic)."""
    del env
    a, b = jnp.asarray(params.payoff_2a), jnp.asarray(params.payoff_2b)
    best_a = jnp.stack(jnp.unravel_index(jnp.argmax(a), (2, 2)))
    best_b = jnp.stack(jnp.unravel_index(jnp.argmax(b), (2, 2)))
    go_b = jnp.max(b) > jnp.max(a)
    first = jnp.stack([jnp.where(go_b, ACTION_B, ACTION_A), jnp.int32(ACTION_A)])
    second = jnp.where(state.stage == STATE_2A, best_a, best_b)
    return jnp.where(state.stage == FIRST, first, second).astype(jnp.int32)


def make_two_step(preset: str = "default", **overrides: Any) -> tuple[TwoStepEnv, TwoStepParams]:
    """Build the two-step game; ``overrides`` set ``payoff_2a`` / ``payoff_2b``."""
    if preset not in PRESETS:
        raise ValueError(f"two_step: unknown preset {preset!r}; expected one of {PRESETS}")
    _, param_kwargs = split_settings("two_step", overrides, (), TwoStepParams)
    env = TwoStepEnv()
    return env, env.make_params(**param_kwargs)
