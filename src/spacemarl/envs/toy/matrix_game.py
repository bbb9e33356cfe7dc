"""A one-shot cooperative matrix game with a known optimum that independent learners can miss.

Every agent picks one of ``n_actions`` actions at once; the whole team receives the payoff of
the joint action (``payoff[a_1, …, a_N]``, plus optional Gaussian noise) and the episode
terminates. The known answer is :meth:`MatrixGameEnv.optimal_return`, the largest payoff.

Presets (Claus & Boutilier 1998, two agents, three actions):

- ``climbing``: the climbing game ::

        11  -30    0
       -30    7    6
         0    0    5

  (agent 0 picks the row, agent 1 the column). The optimum is 11 at (0, 0), but each of its
  actions risks −30 if the partner is off by one. Against a uniformly random partner agent 0's
  row means are −6.3, −5.7 and 1.7 and agent 1's column means −6.3, −7.7 and 3.7
  (:meth:`MatrixGameEnv.mean_payoff_vs_uniform`), so independent learners are first drawn to
  action 2 and the pair typically settles on (2, 2) = 5 or the equilibrium (1, 1) = 7: the
  optimum needs coordination (a joint value, a centralised critic or optimistic updates).
- ``penalty``: the penalty game with k = −100 ::

        10    0  -100
         0    2     0
      -100    0    10

  Two optimal joint actions, (0, 0) and (2, 2), with a penalty for mixing them; against a
  uniform partner the safe action 1 looks best (2/3 against −30).
"""

from __future__ import annotations

import itertools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int, param
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep
from spacemarl.envs.toy.settings import build_params, split_settings

Array = jax.Array

PRESETS: tuple[str, ...] = ("climbing", "penalty")

CLIMBING = np.array([[11.0, -30.0, 0.0], [-30.0, 7.0, 6.0], [0.0, 0.0, 5.0]], np.float32)
PENALTY = np.array([[10.0, 0.0, -100.0], [0.0, 2.0, 0.0], [-100.0, 0.0, 10.0]], np.float32)


@struct.dataclass
class MatrixGameParams:
    """Numeric parameters of the matrix game (every field vmappable)."""

    payoff: Any = param(
        np.zeros((0, 0), np.float32), "(n_actions,) * num_agents team payoff of every joint action"
    )
    reward_noise: float = param(0.0, "std of Gaussian noise added to the paid payoff", low=0.0)


@struct.dataclass
class MatrixGameState:
    """State of a matrix-game episode: only the step counter (``time: () int32``)."""

    time: Array


@struct.dataclass
class MatrixGameMetrics:
    """Per-step metrics.

    Attributes:
        payoff: ``() float32`` noise-free payoff of the joint action (0 at reset).
        optimal: ``() bool`` the joint action has the largest payoff.
    """

    payoff: Array
    optimal: Array


class MatrixGameEnv(MultiAgentEnv[MatrixGameState, MatrixGameParams]):
    """A one-step cooperative game of ``num_agents`` agents with ``n_actions`` actions each.

    Observation: ``(1,)`` constant 1. Action: ``Discrete(n_actions)``. Reward: the team payoff,
    the same for every agent. ``max_steps`` is 1 and the step terminates the episode.
    """

    name = "matrix_game"

    def __init__(self, num_agents: int = 2, n_actions: int = 3) -> None:
        check_int("MatrixGameEnv", "num_agents", num_agents, 1, 8)
        check_int("MatrixGameEnv", "n_actions", n_actions, 2, 64)
        self.num_agents = num_agents
        self.num_choices = n_actions  # per agent (``n_actions(params)`` is the base's method)
        self.max_steps = 1

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> MatrixGameParams:
        """Validated parameters; ``payoff`` must have shape ``(n_actions,) * num_agents``."""
        shape = (self.num_choices,) * self.num_agents
        if "payoff" not in fields:
            raise ValueError(f"MatrixGameParams.payoff is required, shape {shape}")
        fields = {**fields, "payoff": np.asarray(fields["payoff"], np.float32)}
        params = build_params(MatrixGameParams, fields)
        got = np.shape(params.payoff)
        if got != shape:
            raise ValueError(f"MatrixGameParams.payoff has shape {got}; expected {shape}")
        if not np.all(np.isfinite(np.asarray(params.payoff))):
            raise ValueError("MatrixGameParams.payoff holds NaN or inf")
        return params

    def default_params(self) -> MatrixGameParams:
        """The climbing game for two agents with three actions; otherwise a payoff of 1 on
        the joint action where every agent picks its last action and 0 elsewhere."""
        if (self.num_agents, self.num_choices) == (2, 3):
            return self.make_params(payoff=CLIMBING)
        payoff = np.zeros((self.num_choices,) * self.num_agents, np.float32)
        payoff[(self.num_choices - 1,) * self.num_agents] = 1.0
        return self.make_params(payoff=payoff)

    # -- known answers (concrete params) -----------------------------------------------------
    def optimal_return(self, params: MatrixGameParams) -> float:
        """The team's optimal (expected) return: the largest payoff."""
        return float(np.max(np.asarray(params.payoff)))

    def optimal_actions(self, params: MatrixGameParams) -> list[tuple[int, ...]]:
        """Every joint action with the largest payoff, in index order."""
        payoff = np.asarray(params.payoff)
        return [tuple(int(i) for i in a) for a in np.argwhere(payoff == payoff.max())]

    def mean_payoff_vs_uniform(self, params: MatrixGameParams) -> np.ndarray:
        """``(num_agents, n_actions)``: each agent's expected payoff of each of its actions when
        its team-mates act uniformly at random — what an independent learner first sees."""
        payoff = np.asarray(params.payoff, np.float64)
        axes = range(self.num_agents)
        return np.stack([payoff.mean(axis=tuple(j for j in axes if j != i)) for i in axes]).astype(
            np.float32
        )

    def pure_equilibria(self, params: MatrixGameParams) -> list[tuple[int, ...]]:
        """Joint actions no single agent can improve by deviating alone (Nash equilibria in
        pure strategies), where independent learners may settle."""
        payoff = np.asarray(params.payoff)
        out = []
        for joint in itertools.product(range(self.num_choices), repeat=self.num_agents):
            best = True
            for i in range(self.num_agents):
                index: list[Any] = list(joint)
                index[i] = slice(None)
                if payoff[tuple(index)].max() > payoff[joint]:
                    best = False
            if best:
                out.append(joint)
        return out

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: MatrixGameParams) -> Box:
        """``(1,)`` constant 1."""
        return Box(0.0, 1.0, (1,))

    def action_spec(self, params: MatrixGameParams) -> Discrete:
        """One of ``n_actions``."""
        return Discrete(self.num_choices)

    def global_state(self, state: MatrixGameState, params: MatrixGameParams) -> Array:
        """``(num_agents, 1)``: the constant observation (the game has one state)."""
        return jnp.ones((self.num_agents, 1), jnp.float32)

    def team_state(self, global_state: Array, params: MatrixGameParams) -> Array:
        """``(1,)``: the one state."""
        return global_state[0]

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(self, reward: Array, done: bool, info: MatrixGameMetrics) -> TimeStep:
        obs = jnp.ones((self.num_agents, 1), jnp.float32)
        mask = jnp.ones((self.num_agents, self.num_choices), bool)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(done),
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=mask,
            final_action_mask=mask,
            info=info,
        )

    def reset_env(self, key: Array, params: MatrixGameParams) -> tuple[MatrixGameState, TimeStep]:
        """Nothing to draw: the game is the same every episode."""
        del key
        info = MatrixGameMetrics(payoff=jnp.float32(0.0), optimal=jnp.asarray(False))
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        return MatrixGameState(time=jnp.int32(0)), self._timestep(zeros, False, info)

    def step_env(
        self, key: Array, state: MatrixGameState, actions: Array, params: MatrixGameParams
    ) -> tuple[MatrixGameState, TimeStep]:
        """Pay the team the payoff of ``actions (num_agents,) int32``; the episode terminates."""
        payoff = jnp.asarray(params.payoff, jnp.float32)
        joint = jnp.clip(actions.astype(jnp.int32), 0, self.num_choices - 1)
        value = payoff[tuple(joint[i] for i in range(self.num_agents))]
        noise = params.reward_noise * jax.random.normal(key, (), jnp.float32)
        reward = jnp.full((self.num_agents,), value + noise, jnp.float32)
        info = MatrixGameMetrics(payoff=value, optimal=value >= jnp.max(payoff))
        return MatrixGameState(time=state.time + 1), self._timestep(reward, True, info)


def optimal_policy(env: MatrixGameEnv, state: MatrixGameState, params: MatrixGameParams) -> Array:
    """The first optimal joint action ``(num_agents,) int32`` (the registry's heuristic)."""
    del state
    payoff = jnp.asarray(params.payoff)
    flat = jnp.argmax(jnp.reshape(payoff, (-1,)))
    return jnp.stack(jnp.unravel_index(flat, payoff.shape)).astype(jnp.int32)


def make_matrix_game(
    preset: str = "climbing", **overrides: Any
) -> tuple[MatrixGameEnv, MatrixGameParams]:
    """Build a matrix-game preset (``climbing`` or ``penalty``: two agents, three actions).

    ``overrides`` set ``num_agents``/``n_actions`` (then ``payoff`` must be given, of the new
    shape) or parameter fields (``payoff``, ``reward_noise``).
    """
    if preset not in PRESETS:
        raise ValueError(f"matrix_game: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs, param_kwargs = split_settings(
        "matrix_game", overrides, ("num_agents", "n_actions"), MatrixGameParams
    )
    env = MatrixGameEnv(**env_kwargs)
    if "payoff" not in param_kwargs:
        if (env.num_agents, env.num_choices) != (2, 3):
            raise ValueError(
                f"matrix_game: the {preset!r} payoff is for 2 agents with 3 actions; with "
                f"{env_kwargs} pass a payoff of shape {(env.num_choices,) * env.num_agents}"
            )
        param_kwargs["payoff"] = CLIMBING if preset == "climbing" else PENALTY
    return env, env.make_params(**param_kwargs)
