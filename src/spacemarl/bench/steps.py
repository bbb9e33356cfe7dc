"""Counting the team env-steps a learner takes, without knowing the learner.

A learner's update may step ``num_envs`` environments ``rollout_length`` times (A2C), once per
gradient step (DQN), or play whole episodes for every team of a population plus the champion's
evaluation episodes (CCEA). Rather than a formula per learner, the benchmarks build the learner
on :class:`StepCounter`, an environment wrapper that marks every step, and count the marks in
the traced program of exactly the work that is timed (:func:`count_steps`). The timed runs use
the bare environment.

The mark is a ``jax.pure_callback`` with ``vmap_method="expand_dims"``: under any number of
``vmap`` levels it stays one operation whose result has the batch shape, so in the program
(the jaxpr) each mark stands for ``prod(batch shape)`` team env-steps, times the lengths of the
``lax.scan`` loops around it. Counting the program needs tracing only, no compilation. A
``while_loop`` around a step (an unknown number of iterations) or a ``cond`` whose branches
step differently cannot be counted this way and is refused. A step that ``vmap`` did not batch
(every copy identical) counts once: it is computed once.

Run instead of traced, the same mark reports each step to the host (:attr:`StepCounter.count`),
so the two counts can be checked against each other. Its zeros are added to the step's
observation, reward and ``state.time``, so that a run cannot drop the step as dead code while
any of them is used (the values are unchanged).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from spacemarl.core.env import MultiAgentEnv
from spacemarl.core.types import TimeStep
from spacemarl.core.wrappers import Wrapper

Array = jax.Array


class StepCounter(Wrapper):
    """Wraps ``env`` and counts every team env-step taken through ``step`` or ``step_env``.

    Attributes not defined here (an environment's own settings and credit hooks, such as the
    rover's ``reward``) are read from the wrapped environment, so a learner built on the
    counter is built exactly as on ``env``.

    Args:
        env: the environment to count steps of.
    """

    def __init__(self, env: MultiAgentEnv[Any, Any]) -> None:
        super().__init__(env)
        self.early_truncation = env.early_truncation
        self._lock = threading.Lock()
        self._count = 0

    def __getattr__(self, name: str) -> Any:
        # only called for attributes this wrapper lacks; ``env`` itself is set in __init__
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)

    @property
    def count(self) -> int:
        """Team env-steps taken since construction or the last :meth:`reset_count`."""
        return self._count

    def reset_count(self) -> None:
        """Set :attr:`count` to 0."""
        with self._lock:
            self._count = 0

    def _record(self, *operands: np.ndarray) -> np.ndarray:
        shape = np.broadcast_shapes(*(np.shape(x) for x in operands))
        with self._lock:
            self._count += int(np.prod(shape, dtype=np.int64))
        return np.zeros(shape, np.int32)

    def team_state(self, global_state: Array, params: Any) -> Array:
        """The wrapped environment's team state."""
        return self.env.team_state(global_state, params)

    def wrap_step(
        self, state: Any, inner: tuple[Any, TimeStep], params: Any
    ) -> tuple[Any, TimeStep]:
        """Report one step to the host; the state and time step pass through unchanged."""
        del state, params
        next_state, ts = inner
        zero = jax.pure_callback(
            self._record,
            jax.ShapeDtypeStruct((), jnp.int32),
            jnp.sum(ts.obs),
            jnp.sum(ts.reward),
            next_state.time,
            vmap_method="expand_dims",
        )
        ts = dataclasses.replace(
            ts,
            obs=ts.obs + zero.astype(ts.obs.dtype),
            reward=ts.reward + zero.astype(ts.reward.dtype),
        )
        next_state = dataclasses.replace(
            next_state, time=next_state.time + zero.astype(next_state.time.dtype)
        )
        return next_state, ts

    def steps_in(self, jaxpr: Any) -> int:
        """Team env-steps this counter's marks stand for in a traced program.

        Args:
            jaxpr: a ``ClosedJaxpr`` (``jax.make_jaxpr(fn)(*args)``) or ``Jaxpr``.

        Returns:
            The sum over marks of ``prod(batch shape)`` times the lengths of the scans around
            them.

        Raises:
            ValueError: a mark inside a ``while_loop`` or in only some branches of a ``cond``.
        """
        return _steps_in(getattr(jaxpr, "jaxpr", jaxpr), self._record)


def _steps_in(jaxpr: Any, record: Callable[..., Any]) -> int:
    from jax.extend.core import jaxprs_in_params

    total = 0
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        if name == "pure_callback":
            if getattr(eqn.params["callback"], "callback_func", None) == record:
                total += int(np.prod(eqn.params["result_avals"][0].shape, dtype=np.int64))
            continue
        inner = [_steps_in(getattr(j, "jaxpr", j), record) for j in jaxprs_in_params(eqn.params)]
        if not any(inner):
            continue
        if name == "scan":
            total += eqn.params["length"] * sum(inner)
        elif name == "cond":
            if len(set(inner)) != 1:
                raise ValueError(
                    f"count_steps: the branches of a cond take {inner} env-steps; a count "
                    "known before running needs the same in every branch"
                )
            total += inner[0]
        elif name == "while":
            raise ValueError(
                "count_steps: an environment step inside a while_loop runs an unknown number "
                "of times; count it by running instead (StepCounter.count)"
            )
        else:  # jit, custom derivatives, remat, …: their body runs once
            total += sum(inner)
    return total


def count_steps(
    env: MultiAgentEnv[Any, Any], make_fn: Callable[[StepCounter], Callable[..., Any]], *args: Any
) -> int:
    """Team env-steps that ``make_fn(counter)(*args)`` takes on ``env``, counted by tracing.

    Args:
        env: the environment.
        make_fn: builds the work to count on the counting wrapper it receives (a learner's
            vmapped ``run``, a batch of episodes) and returns it as a function of ``args``.
        *args: its arguments (arrays or their ``jax.ShapeDtypeStruct``); nothing is run.

    Returns:
        The team env-steps (``step`` or ``step_env`` calls, each vmapped copy counted).
    """
    counter = StepCounter(env)
    return counter.steps_in(jax.make_jaxpr(make_fn(counter))(*args))
