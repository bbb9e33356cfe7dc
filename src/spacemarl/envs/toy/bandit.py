"""A one-step multi-armed bandit with a known best arm (a known-answer task for learners).

Each agent faces its own bandit: it pulls one arm and the episode ends (terminated: nothing to
bootstrap). Arm ``a`` of agent ``i`` pays ``arm_means[i, a]`` plus Gaussian noise; an arm that
``arm_mask`` forbids pays 0. The known answer is :meth:`BanditEnv.best_arms`, the best allowed
arm of every agent.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.params import check_int, param, validate_fields
from spacemarl.core.spaces import Box, Discrete
from spacemarl.core.types import TimeStep

Array = jax.Array

PRESETS: tuple[str, ...] = ("single", "team", "masked")


@struct.dataclass
class BanditParams:
    """Numeric parameters of the bandit (every field vmappable)."""

    arm_means: Any = param(
        np.zeros((0, 0), np.float32), "(num_agents, n_arms) mean reward of every arm"
    )
    arm_mask: Any = param(
        np.ones((0, 0), bool), "(num_agents, n_arms) True where an arm is allowed"
    )
    reward_noise: float = param(0.1, "std of the Gaussian noise on a pulled arm's reward", low=0.0)


@struct.dataclass
class BanditState:
    """State of a bandit episode: only the step counter (``time: () int32``)."""

    time: Array


@struct.dataclass
class BanditMetrics:
    """Per-step metrics.

    Attributes:
        best_arm_pulled: ``(num_agents,) bool`` each agent pulled its best allowed arm.
        forbidden_pulled: ``(num_agents,) bool`` each agent pulled a forbidden arm.
    """

    best_arm_pulled: Array
    forbidden_pulled: Array


class BanditEnv(MultiAgentEnv[BanditState, BanditParams]):
    """One-step bandit for ``num_agents`` independent agents with ``n_arms`` arms each.

    Observation: ``(1,)`` constant 1. Action: ``Discrete(n_arms)``. ``max_steps`` is 1 and the
    one step terminates the episode.
    """

    name = "bandit"

    def __init__(self, num_agents: int = 1, n_arms: int = 4) -> None:
        check_int("BanditEnv", "num_agents", num_agents, 1, 1024)
        check_int("BanditEnv", "n_arms", n_arms, 2, 1024)
        self.num_agents = num_agents
        self.n_arms = n_arms
        self.max_steps = 1

    # -- parameters ------------------------------------------------------------------------
    def default_means(self) -> np.ndarray:
        """``(num_agents, n_arms)``: means ``(1, …, n_arms) / n_arms``, rolled by the agent index,
        so agent ``i``'s best arm is ``(n_arms − 1 + i) mod n_arms``."""
        base = np.arange(1, self.n_arms + 1, dtype=np.float32) / self.n_arms
        return np.stack([np.roll(base, i) for i in range(self.num_agents)]).astype(np.float32)

    def make_params(self, **fields: Any) -> BanditParams:
        """Validated parameters; missing arrays take this environment's defaults."""
        names = {f.name for f in dataclasses.fields(BanditParams)}
        unknown = set(fields) - names
        if unknown:
            raise ValueError(f"BanditParams has no field(s) {sorted(unknown)}; fields: {names}")
        shape = (self.num_agents, self.n_arms)
        fields["arm_means"] = np.asarray(fields.get("arm_means", self.default_means()), np.float32)
        fields["arm_mask"] = np.asarray(fields.get("arm_mask", np.ones(shape, bool)), bool)
        params = BanditParams(**fields)
        validate_fields(params)
        for name in ("arm_means", "arm_mask"):
            got = np.shape(getattr(params, name))
            if got != shape:
                raise ValueError(f"BanditParams.{name} has shape {got}; expected {shape}")
        if not np.all(np.asarray(params.arm_mask).any(axis=1)):
            raise ValueError("BanditParams.arm_mask forbids every arm of some agent")
        return params

    def default_params(self) -> BanditParams:
        """Default means, every arm allowed, noise 0.1."""
        return self.make_params()

    def best_arms(self, params: BanditParams) -> np.ndarray:
        """``(num_agents,) int``: each agent's best allowed arm (the known answer)."""
        means = np.where(np.asarray(params.arm_mask), np.asarray(params.arm_means), -np.inf)
        return np.argmax(means, axis=1)

    def optimal_return(self, params: BanditParams) -> np.ndarray:
        """``(num_agents,)`` expected return of pulling the best allowed arm."""
        means = np.where(np.asarray(params.arm_mask), np.asarray(params.arm_means), -np.inf)
        return np.max(means, axis=1)

    # -- specs -----------------------------------------------------------------------------
    def observation_spec(self, params: BanditParams) -> Box:
        """``(1,)`` constant 1."""
        return Box(0.0, 1.0, (1,))

    def action_spec(self, params: BanditParams) -> Discrete:
        """Which arm to pull."""
        return Discrete(self.n_arms)

    def global_state(self, state: BanditState, params: BanditParams) -> Array:
        """``(num_agents, 1)``: the constant observation."""
        return jnp.ones((self.num_agents, 1), jnp.float32)

    # -- dynamics --------------------------------------------------------------------------
    def _timestep(
        self, params: BanditParams, reward: Array, done: bool, info: BanditMetrics
    ) -> TimeStep:
        obs = jnp.ones((self.num_agents, 1), jnp.float32)
        return TimeStep(
            obs=obs,
            final_obs=obs,
            reward=reward,
            terminated=jnp.asarray(done),
            truncated=jnp.asarray(False),
            alive=jnp.ones((self.num_agents,), bool),
            action_mask=jnp.asarray(params.arm_mask, bool),
            final_action_mask=jnp.asarray(params.arm_mask, bool),
            info=info,
        )

    def reset_env(self, key: Array, params: BanditParams) -> tuple[BanditState, TimeStep]:
        """Nothing to draw: the bandit is the same every episode."""
        del key
        none = jnp.zeros((self.num_agents,), bool)
        info = BanditMetrics(best_arm_pulled=none, forbidden_pulled=none)
        zeros = jnp.zeros((self.num_agents,), jnp.float32)
        return BanditState(time=jnp.int32(0)), self._timestep(params, zeros, False, info)

    def step_env(
        self, key: Array, state: BanditState, actions: Array, params: BanditParams
    ) -> tuple[BanditState, TimeStep]:
        """Pull ``actions (num_agents,) int32``; the episode terminates."""
        agents = jnp.arange(self.num_agents)
        means = jnp.asarray(params.arm_means, jnp.float32)
        mask = jnp.asarray(params.arm_mask, bool)
        allowed = mask[agents, actions]
        noise = params.reward_noise * jax.random.normal(key, (self.num_agents,), jnp.float32)
        reward = jnp.where(allowed, means[agents, actions] + noise, 0.0).astype(jnp.float32)
        best = jnp.argmax(jnp.where(mask, means, -jnp.inf), axis=1)
        info = BanditMetrics(best_arm_pulled=actions == best, forbidden_pulled=~allowed)
        return BanditState(time=state.time + 1), self._timestep(params, reward, True, info)


def preset_settings(preset: str) -> dict[str, Any]:
    """Constructor settings of a bandit preset (``masked`` also forbids each agent's best arm)."""
    if preset == "single":
        return {"num_agents": 1, "n_arms": 4}
    if preset == "team":
        return {"num_agents": 3, "n_arms": 4}
    if preset == "masked":
        return {"num_agents": 2, "n_arms": 4}
    raise ValueError(f"bandit: unknown preset {preset!r}; expected one of {PRESETS}")


def make_bandit(preset: str = "single", **overrides: Any) -> tuple[BanditEnv, BanditParams]:
    """Build a bandit preset; ``overrides`` set ``num_agents``/``n_arms`` or parameter fields.

    Presets: ``single`` (1 agent, 4 arms), ``team`` (3 agents whose best arms differ) and
    ``masked`` (2 agents whose best arm is forbidden, so the answer is the second-best arm).
    """
    env_kwargs = preset_settings(preset)
    fields = {f.name for f in dataclasses.fields(BanditParams)}
    param_kwargs: dict[str, Any] = {}
    for name, value in overrides.items():
        if name in ("num_agents", "n_arms"):
            env_kwargs[name] = value
        elif name in fields:
            param_kwargs[name] = value
        else:
            raise ValueError(
                f"bandit: unknown setting {name!r}; constructor arguments ('num_agents', "
                f"'n_arms'), parameters {tuple(sorted(fields))}"
            )
    env = BanditEnv(**env_kwargs)
    if preset == "masked" and "arm_mask" not in param_kwargs:
        means = np.asarray(param_kwargs.get("arm_means", env.default_means()))
        param_kwargs["arm_mask"] = means < means.max(axis=1, keepdims=True)
    return env, env.make_params(**param_kwargs)
