"""Value-decomposition mixers: per-agent utilities ``Q_a`` into a team value ``Q_tot``.

- :func:`vdn_mix` — VDN (Sunehag et al. 2018): ``Q_tot = Σ_a Q_a``.
- :class:`QMixer` — QMIX (Rashid et al. 2018): a two-layer mixing network whose weights and
  biases are produced by hyper-networks of the team state ``s``::

      Q_tot = ELU(Q · |W1(s)| + b1(s)) · |W2(s)| + V(s)

  with ``W1: s → hypernet_hidden → N·embed_dim`` (ReLU between), ``W2: s → hypernet_hidden →
  embed_dim``, ``b1: s → embed_dim`` and the state bias ``V: s → embed_dim → 1``. The absolute
  values keep every mixing weight non-negative and ELU is increasing, so ``∂Q_tot/∂Q_a ≥ 0``:
  the greedy joint action of ``Q_tot`` is every agent's own greedy action (monotonicity), which
  is what lets each agent act on its own ``Q_a`` alone.

Both take ``q (…, N)`` and ``state (…, S)`` and return ``(…)``; VDN ignores the state.

Initialisation: the reference's (PyTorch ``nn.Linear``: weights and biases uniform in
``±1/√fan_in``). Flax's default (Lecun-normal kernels) is about √3 times wider per layer, and
the mixer multiplies three layers (hyper-network, ``|W1|``, ``|W2|``): its first ``Q_tot`` then
reaches 3–7 on the two-agent corridor whose returns are at most 1, an optimism that bootstrapped
time-outs shed only by a factor ``γ`` per target copy.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from spacemarl.core.params import check_int

Array = jax.Array


def linear(features: int, fan_in: int, name: str) -> nn.Dense:
    """A dense layer initialised as PyTorch's ``nn.Linear``: weights and biases uniform in
    ``±1/√fan_in``."""
    bound = 1.0 / float(fan_in) ** 0.5

    def bias_init(key: Array, shape: tuple[int, ...], dtype: Any = jnp.float32) -> Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return nn.Dense(
        features,
        kernel_init=nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform"),
        bias_init=bias_init,
        name=name,
    )


def vdn_mix(q: Array, state: Array | None = None) -> Array:
    """VDN's team value: ``q (…, N)`` summed over the agents → ``(…)`` (``state`` unused)."""
    del state
    return jnp.sum(q, axis=-1)


class QMixer(nn.Module):
    """QMIX's monotonic mixing network (see the module docstring).

    Attributes:
        num_agents: N.
        embed_dim: width of the mixing layer (reference: 32).
        hypernet_hidden: hidden width of the weight hyper-networks (reference: 64).
    """

    num_agents: int
    embed_dim: int = 32
    hypernet_hidden: int = 64

    @nn.compact
    def __call__(self, q: Array, state: Array) -> Array:
        """``q (…, N)``, ``state (…, S)`` → ``Q_tot (…)``."""
        check_int("QMixer", "num_agents", self.num_agents, 1, 1_000_000)
        if q.shape[-1] != self.num_agents or q.shape[:-1] != state.shape[:-1]:
            raise ValueError(
                f"QMixer: q {q.shape} must be (…, {self.num_agents}) with the leading axes of "
                f"state {state.shape}"
            )
        n, e, h, s = self.num_agents, self.embed_dim, self.hypernet_hidden, state.shape[-1]
        w1 = linear(n * e, h, "hyper_w1_out")(nn.relu(linear(h, s, "hyper_w1")(state)))
        w1 = jnp.abs(w1).reshape(*state.shape[:-1], n, e)
        b1 = linear(e, s, "hyper_b1")(state)
        hidden = nn.elu(jnp.einsum("...n,...ne->...e", q, w1) + b1)
        w2 = jnp.abs(linear(e, h, "hyper_w2_out")(nn.relu(linear(h, s, "hyper_w2")(state))))
        value = linear(1, e, "state_value_out")(nn.relu(linear(e, s, "state_value")(state)))
        return jnp.sum(hidden * w2, axis=-1) + value[..., 0]
