"""The typed per-step output of every environment."""

from __future__ import annotations

from typing import Any

import jax
from flax import struct

Array = jax.Array


@struct.dataclass
class TimeStep:
    """What one ``reset`` or ``step`` returns, for the whole team.

    Attributes:
        obs: ``(num_agents, obs_dim) float32`` — after an auto-reset, the new episode's first obs.
        final_obs: ``(num_agents, obs_dim) float32`` — the true last observation of the step
            (equal to ``obs`` unless the episode ended), for bootstrapping at a time-out.
        reward: ``(num_agents,) float32`` reward of the transition.
        terminated: ``() bool`` — the task ended.
        truncated: ``() bool`` — the time limit ended it.
        alive: ``(num_agents,) bool`` — agents able to act on ``obs`` (failed ones are False).
        action_mask: ``(num_agents, n_actions) bool`` for discrete actions; all True otherwise
            (``n_actions`` is 1 for continuous actions) — after an auto-reset, the new episode's.
        final_action_mask: ``(num_agents, n_actions) bool`` — the mask of the state the step
            reached (equal to ``action_mask`` unless the episode ended), for the masked
            bootstrap of a time-out.
        info: typed per-environment metrics; on the step that ends an episode they describe
            the episode that just ended.
        final_alive: ``(num_agents,) bool`` — the alive set of the state the step reached (equal
            to ``alive`` unless the episode ended): who may be bootstrapped or credited
            posthumously at the end of an episode.
        global_state: ``(num_agents, state_dim) float32`` — ``env.global_state`` of the state
            acted on next (after an auto-reset, the new episode's), for centralised critics.
        final_global_state: ``(num_agents, state_dim) float32`` — ``env.global_state`` of the
            state the step reached, computed before the auto-reset (equal to ``global_state``
            unless the episode ended), for bootstrapping a time-out.

    Environments build the first nine fields in ``reset_env``/``step_env`` and leave the last
    three at ``None``; the core's ``reset``, ``step`` and ``step_once`` fill them in, so every
    time step a learner sees carries all twelve.
    """

    obs: Array
    final_obs: Array
    reward: Array
    terminated: Array
    truncated: Array
    alive: Array
    action_mask: Array
    final_action_mask: Array
    info: Any
    final_alive: Any = None
    global_state: Any = None
    final_global_state: Any = None

    @property
    def done(self) -> Array:
        """``() bool``: the episode ended at this step (terminated or truncated)."""
        return self.terminated | self.truncated
