"""A task where some agents die early and can only be credited posthumously (MA-POCA's case).

``num_agents`` agents; the first ``n_pioneers`` of them are *pioneers*. On the first step every
agent acts; each pioneer's action is a decision worth ``decision_payoff[action]``, and right
after it the pioneers are removed (``alive`` False for the rest of the episode; the step that
removes them has ``final_alive`` False for them). The survivors go on for ``horizon − 1`` more
steps, whose actions change nothing. When the episode terminates, after ``horizon`` steps, the
team reward — the mean of the pioneers' decisions — is paid to every agent still alive, and to
nobody else: a pioneer's own rewards are always 0.

So the pioneers' actions alone decide the team's return, but a pioneer never sees a reward of its
own. A learner that credits each agent only with its own rewards up to its death has nothing
to learn from, and its pioneers act at random (team return ``mean(decision_payoff)``,
:meth:`PosthumousEnv.uncredited_return`); one that bootstraps a dead agent's last step from its
team-mates' value (MA-POCA's posthumous credit) finds the best decision
(:meth:`PosthumousEnv.optimal_return`).

Observation of every agent: ``[one-hot of the step (horizon + 1), own alive flag, decided,
pending team reward]`` — survivors see the decision once it is made; the global state has the
whole team's alive flags instead of one.
"""

from __future__ import annotations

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

PRESETS: tuple[str, ...] = ("default", "team")


@struct.dataclass
class PosthumousParams:
    """Numeric parameters of the posthumous-credit task (every field vmappable)."""

    decision_payoff: Any = param(
        np.array([0.0, 1.0], np.float32),
        "(n_actions,) team reward of a pioneer's decision, averaged over pioneers",
        low=0.0,
        high=1.0,
    )


@struct.dataclass
class PosthumousState:
    """State of an episode.

    Attributes:
        alive: ``(num_agents,) bool`` pioneers are False after the first step.
        pending: ``() float32`` the team reward the pioneers' decisions will pay (0 before).
        decided: ``() bool`` the decisions were made.
        time: ``() int32`` steps taken.
    """

    alive: Array
    pending: Array
    decided: Array
    time: Array


@struct.dataclass
class PosthumousMetrics:
    """Per-step metrics.

    Attributes:
        pending: ``() float32`` the team reward the decisions will pay (0 before them).
        paid: ``() float32`` the team reward paid on this step (only on the last).
    """

    pending: Array
    paid: Array


class PosthumousEnv(MultiAgentEnv[PosthumousState, PosthumousParams]):
    """Pioneers decide, die, and the team is paid for their decision later.

    Args:
        num_agents: team size (pioneers included).
        n_pioneers: how many of the first agents decide and die after the first step.
        horizon: steps per episode (≥ 2: the reward is paid after the pioneers' death).
        n_actions: decisions per pioneer (the length of ``decision_payoff``).
    """

    name = "posthumous"

    def __init__(
        self, num_agents: int = 2, n_pioneers: int = 1, horizon: int = 3, n_actions: int = 2
    ) -> None:
        check_int("PosthumousEnv", "num_agents", num_agents, 2, 1024)
        check_int("PosthumousEnv", "n_pioneers", n_pioneers, 1, num_agents - 1)
        check_int("PosthumousEnv", "horizon", horizon, 2, 10_000)
        check_int("PosthumousEnv", "n_actions", n_actions, 2, 1024)
        self.num_agents = num_agents
        self.n_pioneers = n_pioneers
        self.horizon = horizon
        self.num_choices = n_actions  # per agent (``n_actions(params)`` is the base's method)
        self.max_steps = horizon

    @property
    def pioneers(self) -> np.ndarray:
        """``(num_agents,) bool`` the agents that decide and die."""
        return np.arange(self.num_agents) < self.n_pioneers

    # -- parameters ------------------------------------------------------------------------
    def make_params(self, **fields: Any) -> PosthumousParams:
        """Validated parameters (``decision_payoff`` of length ``n_actions``, in [0, 1])."""
        if "decision_payoff" in fields:
            fields = {**fields, "decision_payoff": np.asarray(fields["decision_payoff"])}
        else:
            payoff = np.linspace(0.0, 1.0, self.num_choices, dtype=np.float32)
            fields = {**fields, "decision_payoff": payoff}
        params = build_params(PosthumousParams, fields)
        got = np.shape(params.decision_payoff)
        if got != (self.num_choices,):
            raise ValueError(
                f"PosthumousParams.decision_payoff has shape {got}; expected ({self.num_choices},)"
            )
        return params

    def default_params(self) -> PosthumousParams:
        """Decisions worth ``0, …, 1`` evenly (``(0, 1)`` for two actions)."""
        return self.make_params()

    # -- known answers -----------------------------------------------------------------------
    def optimal_return(self, params: PosthumousParams) -> np.ndarray:
        """``(num_agents,)`` optimal returns: the best decision's payoff for survivors, 0 for
        pioneers (their rewards are always 0)."""
        best = float(np.max(np.asarray(params.decision_payoff)))
        return np.where(self.pioneers, 0.0, best).astype(np.float32)

    def uncredited_return(self, params: PosthumousParams) -> np.ndarray:
        """``(num_agents,)`` expected returns when the pioneers decide uniformly at random (as
        learners that never credit them do): ``mean(decision_payoff)`` for survivors."""
        mean = float(np.mean(np.asarray(params.decision_payoff, np.float64)))
        return np.where(self.pioneers, 0.0, mean).astype(np.float32)

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: PosthumousParams) -> Box:
        """``(horizon + 4,)``: step one-hot, own alive flag, decided, pending reward."""
        return Box(0.0, 1.0, (self.horizon + 4,))

    def action_spec(self, params: PosthumousParams) -> Discrete:
        """A pioneer's decision (ignored for survivors)."""
        return Discrete(self.num_choices)

    def global_state(self, state: PosthumousState, params: PosthumousParams) -> Array:
        """``(num_agents, horizon + 3 + num_agents)``: step one-hot, every agent's alive flag,
        decided, pending reward — the same in every row."""
        row = jnp.concatenate(
            [
                jax.nn.one_hot(state.time, self.horizon + 1, dtype=jnp.float32),
                state.alive.astype(jnp.float32),
                state.decided.astype(jnp.float32)[None],
                state.pending[None],
            ]
        )
        return jnp.broadcast_to(row, (self.num_agents, row.shape[0]))

    def team_state(self, global_state: Array, params: PosthumousParams) -> Array:
        """``(horizon + 3 + num_agents,)``: one row (they are all the same)."""
        return global_state[0]

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(self, state: PosthumousState, reward: Array, done: Array) -> TimeStep:
        n = self.num_agents
        step = jax.nn.one_hot(state.time, self.horizon + 1, dtype=jnp.float32)
        flags = jnp.stack([state.decided.astype(jnp.float32), state.pending])
        obs = jnp.concatenate(
            [
                jnp.broadcast_to(step, (n, self.horizon + 1)),
                state.alive.astype(jnp.float32)[:, None],
                jnp.broadcast_to(flags, (n, 2)),
            ],
            axis=-1,
        )
        mask = jnp.ones((n, self.num_choices), bool)  # dead agents' actions are ignored
        paid = jnp.where(done, state.pending, 0.0).astype(jnp.float32)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(done),
            truncated=jnp.asarray(False),
            alive=state.alive,
            action_mask=mask,
            final_action_mask=mask,
            info=PosthumousMetrics(pending=state.pending, paid=paid),
        )

    def reset_env(self, key: Array, params: PosthumousParams) -> tuple[PosthumousState, TimeStep]:
        """Everyone alive, nothing decided."""
        del key
        state = PosthumousState(
            alive=jnp.ones((self.num_agents,), bool),
            pending=jnp.float32(0.0),
            decided=jnp.asarray(False),
            time=jnp.int32(0),
        )
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        return state, self._timestep(state, zeros, jnp.asarray(False))

    def step_env(
        self, key: Array, state: PosthumousState, actions: Array, params: PosthumousParams
    ) -> tuple[PosthumousState, TimeStep]:
        """First step: the pioneers decide and are removed. Last step: survivors are paid."""
        del key
        pioneers = jnp.asarray(self.pioneers)
        first = state.time == 0
        choice = jnp.clip(actions.astype(jnp.int32), 0, self.num_choices - 1)
        values = jnp.asarray(params.decision_payoff, jnp.float32)[choice]
        decision = jnp.sum(jnp.where(pioneers, values, 0.0)) / self.n_pioneers
        nxt = PosthumousState(
            alive=jnp.where(first, state.alive & ~pioneers, state.alive),
            pending=jnp.where(first, decision, state.pending).astype(jnp.float32),
            decided=state.decided | first,
            time=state.time + 1,
        )
        done = nxt.time >= self.horizon
        reward = jnp.where(done & nxt.alive, nxt.pending, 0.0).astype(jnp.float32)
        return nxt, self._timestep(nxt, reward, done)


def optimal_policy(env: PosthumousEnv, state: PosthumousState, params: PosthumousParams) -> Array:
    """``(num_agents,) int32``: every agent plays the best decision (only the pioneers' first
    action counts; the registry's heuristic)."""
    del state
    best = jnp.argmax(jnp.asarray(params.decision_payoff)).astype(jnp.int32)
    return jnp.full((env.num_agents,), best, jnp.int32)


def make_posthumous(
    preset: str = "default", **overrides: Any
) -> tuple[PosthumousEnv, PosthumousParams]:
    """Build a preset: ``default`` (2 agents, 1 pioneer, horizon 3) or ``team`` (4 agents,
    2 pioneers, horizon 4); ``overrides`` set constructor arguments or ``decision_payoff``."""
    if preset not in PRESETS:
        raise ValueError(f"posthumous: unknown preset {preset!r}; expected one of {PRESETS}")
    env_kwargs, param_kwargs = split_settings(
        "posthumous",
        overrides,
        ("num_agents", "n_pioneers", "horizon", "n_actions"),
        PosthumousParams,
    )
    base = (
        {"num_agents": 2, "n_pioneers": 1, "horizon": 3}
        if preset == "default"
        else {"num_agents": 4, "n_pioneers": 2, "horizon": 4}
    )
    env = PosthumousEnv(**{**base, **env_kwargs})
    return env, env.make_params(**param_kwargs)
