"""Networks shared by the learners.

:class:`FlatMLP` keeps its weights in one flat vector, which is what evolutionary learners
mutate, cross and store by the thousand: a population is simply ``(P, num_params)``.

The gradient learners' flax modules: :class:`MLP` (DQN's Q-network, flax's default
initialisation), :class:`ActorCritic` (A2C), and the orthogonally initialised
:class:`OrthoMLP` (hidden gain √2, a configurable final gain: 0.01 for policy heads, 1 for
value heads) with its one-output :class:`ValueMLP` and the continuous-action
:class:`GaussianActor` — PPO/MAPPO's initialisation (Andrychowicz et al. 2021; Yu et al. 2022).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import flax.linen as nn
import jax
import jax.numpy as jnp

from spacemarl.algos.common.initializers import orthogonal
from spacemarl.core.spaces import Box, Discrete, Space

Array = jax.Array

ACTIVATIONS = {
    "sigmoid": jax.nn.sigmoid,
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
}


@dataclass(frozen=True)
class FlatMLP:
    """A fully connected network ``sizes[0] → … → sizes[-1]`` with a flat weight vector.

    Attributes:
        sizes: layer widths, input first (e.g. ``(8, 10, 2)``).
        hidden_activation: ``sigmoid``, ``tanh`` or ``relu``.
        output_activation: the same choices, or ``linear``.
    """

    sizes: tuple[int, ...]
    hidden_activation: str = "sigmoid"
    output_activation: str = "sigmoid"

    def __post_init__(self) -> None:
        if len(self.sizes) < 2 or any(int(s) < 1 for s in self.sizes):
            raise ValueError(f"FlatMLP.sizes = {self.sizes!r}: need ≥ 2 positive layer widths")
        for name in ("hidden_activation", "output_activation"):
            value = getattr(self, name)
            allowed = (
                (*ACTIVATIONS, "linear") if name == "output_activation" else tuple(ACTIVATIONS)
            )
            if value not in allowed:
                raise ValueError(
                    f"FlatMLP.{name} = {value!r} is not allowed; expected one of {allowed}"
                )

    @property
    def num_params(self) -> int:
        """Length of the flat weight vector."""
        return sum(a * b + b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True))

    def init(self, key: Array, std: float = 1.0) -> Array:
        """``(num_params,)`` weights drawn from N(0, std²)."""
        return std * jax.random.normal(key, (self.num_params,), jnp.float32)

    def apply(self, theta: Array, x: Array) -> Array:
        """Forward pass: ``theta (num_params,)``, ``x (…, sizes[0])`` → ``(…, sizes[-1])``."""
        offset = 0
        h = x
        n_layers = len(self.sizes) - 1
        for layer, (a, b) in enumerate(zip(self.sizes[:-1], self.sizes[1:], strict=True)):
            w = theta[offset : offset + a * b].reshape(a, b)
            offset += a * b
            bias = theta[offset : offset + b]
            offset += b
            h = h @ w + bias
            name = self.hidden_activation if layer < n_layers - 1 else self.output_activation
            if name != "linear":
                h = ACTIVATIONS[name](h)
        return h


def output_to_action(output: Array, spec: Space, activation: str) -> Array:
    """Map network outputs ``(…, out_dim)`` to actions of ``spec``.

    A bounded Box takes a sigmoid output to ``low + (high − low)·σ`` (SPEC: ``2σ − 1`` for
    ``[−1, 1]``), a tanh output to the same interval linearly; a Discrete spec takes the argmax.
    """
    if isinstance(spec, Discrete):
        return jnp.argmax(output, axis=-1).astype(jnp.int32)
    if isinstance(spec, Box):
        # scalar or per-dimension bounds (NumPy arrays broadcast against the outputs)
        if activation == "sigmoid":
            return jnp.asarray(spec.low + (spec.high - spec.low) * output)
        if activation == "tanh":
            return jnp.asarray(spec.low + (spec.high - spec.low) * (output + 1.0) / 2.0)
        return jnp.clip(output, spec.low, spec.high)
    raise TypeError(f"output_to_action: unsupported action spec {spec!r}")


# -- gradient-trained networks (flax linen) ------------------------------------------------


class MLP(nn.Module):
    """Dense layers ``hidden_sizes`` with ``activation``, then a linear ``out_dim`` output.

    Maps ``(…, in_dim)`` to ``(…, out_dim)``; used as the Q-network of DQN.
    """

    hidden_sizes: tuple[int, ...]
    out_dim: int
    activation: str = "relu"

    @nn.compact
    def __call__(self, x: Array) -> Array:
        """``x (…, in_dim)`` → ``(…, out_dim)``."""
        act = ACTIVATIONS[self.activation]
        for width in self.hidden_sizes:
            x = act(nn.Dense(width)(x))
        return nn.Dense(self.out_dim)(x)


class ActorCritic(nn.Module):
    """A shared trunk that branches into a policy head (logits) and a value head.

    The seed's A2C network (seed 001): trunk 1024 ReLU → 512 tanh, a softmax policy head (here
    its logits; the softmax is taken by :class:`MaskedCategorical` after masking) and a linear
    value head. The policy head starts small (orthogonal, gain 0.01) so that the first policy
    is close to uniform over the allowed actions.
    """

    n_actions: int
    trunk_sizes: tuple[int, ...] = (1024, 512)
    trunk_activations: tuple[str, ...] = ("relu", "tanh")

    @nn.compact
    def __call__(self, x: Array) -> tuple[Array, Array]:
        """``x (…, in_dim)`` → ``logits (…, n_actions)``, ``value (…)``."""
        for width, name in zip(self.trunk_sizes, self.trunk_activations, strict=True):
            x = ACTIVATIONS[name](nn.Dense(width)(x))
        # jax's LAPACK-backed initialiser kept here so A2C's numbers stay bit-identical: one QR
        # per program cannot deadlock (see algos/common/initializers.py)
        logits = nn.Dense(self.n_actions, kernel_init=nn.initializers.orthogonal(0.01))(x)
        value = nn.Dense(1)(x)[..., 0]
        return logits, value


SQRT2 = math.sqrt(2.0)


class OrthoMLP(nn.Module):
    """Dense layers with orthogonal initialisation and zero biases (PPO/MAPPO practice).

    Hidden kernels are orthogonal with ``hidden_gain`` (√2 suits ReLU and tanh), the output
    kernel with ``final_gain``: 0.01 for a policy head (the first policy is nearly uniform, or
    for a Gaussian mean nearly 0), 1 for a value or Q head. Maps ``(…, in_dim)`` to
    ``(…, out_dim)``; with ``layer_norm`` each hidden pre-activation is layer-normalised.

    Attributes:
        hidden_sizes: widths of the hidden layers (may be empty: one linear layer).
        out_dim: output width.
        activation: ``relu``, ``tanh`` or ``sigmoid`` for the hidden layers.
        hidden_gain, final_gain: orthogonal-initialiser gains.
        layer_norm: layer-normalise the hidden pre-activations.
    """

    hidden_sizes: tuple[int, ...]
    out_dim: int
    activation: str = "tanh"
    hidden_gain: float = SQRT2
    final_gain: float = 1.0
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: Array) -> Array:
        """``x (…, in_dim)`` → ``(…, out_dim)``."""
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"OrthoMLP.activation = {self.activation!r} is not allowed; expected one of "
                f"{tuple(ACTIVATIONS)}"
            )
        act = ACTIVATIONS[self.activation]
        zeros = nn.initializers.zeros_init()
        for width in self.hidden_sizes:
            x = nn.Dense(width, kernel_init=orthogonal(self.hidden_gain), bias_init=zeros)(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = act(x)
        return nn.Dense(self.out_dim, kernel_init=orthogonal(self.final_gain), bias_init=zeros)(x)


class ValueMLP(nn.Module):
    """An :class:`OrthoMLP` with one output, squeezed: ``(…, in_dim)`` → ``(…)`` (a value)."""

    hidden_sizes: tuple[int, ...]
    activation: str = "tanh"
    final_gain: float = 1.0
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: Array) -> Array:
        """``x (…, in_dim)`` → ``(…)``."""
        mlp = OrthoMLP(
            self.hidden_sizes,
            1,
            self.activation,
            final_gain=self.final_gain,
            layer_norm=self.layer_norm,
        )
        return mlp(x)[..., 0]


class GaussianActor(nn.Module):
    """A policy network for bounded continuous actions: the mean and log-std of a
    :class:`~spacemarl.algos.common.distributions.TanhGaussian`.

    The mean comes from an :class:`OrthoMLP` with ``final_gain`` (0.01: the first policy's mean
    is near the box's centre); ``log_std`` is a state-independent parameter (``state_std``
    False, PPO's habit) or a second head of the same trunk (SAC's), clipped to
    ``[log_std_min, log_std_max]`` so the squashed density stays finite.

    Attributes:
        hidden_sizes, activation: the trunk.
        action_dim: ``d``.
        final_gain: gain of the mean head.
        state_std: a learned head for ``log_std`` instead of one free parameter per dimension.
        init_log_std: the free parameter's initial value.
        log_std_min, log_std_max: the clip.
    """

    hidden_sizes: tuple[int, ...]
    action_dim: int
    activation: str = "tanh"
    final_gain: float = 0.01
    state_std: bool = False
    init_log_std: float = 0.0
    log_std_min: float = -5.0
    log_std_max: float = 2.0

    @nn.compact
    def __call__(self, x: Array) -> tuple[Array, Array]:
        """``x (…, in_dim)`` → ``mean (…, d)``, ``log_std (…, d)``."""
        out = 2 * self.action_dim if self.state_std else self.action_dim
        y = OrthoMLP(self.hidden_sizes, out, self.activation, final_gain=self.final_gain)(x)
        if self.state_std:
            mean, log_std = y[..., : self.action_dim], y[..., self.action_dim :]
        else:
            mean = y
            free = self.param(
                "log_std", nn.initializers.constant(self.init_log_std), (self.action_dim,)
            )
            log_std = jnp.broadcast_to(free, mean.shape)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)
