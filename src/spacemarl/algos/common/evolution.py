"""Building blocks of the evolutionary learners: mutation and tournament selection."""

from __future__ import annotations

import jax
import jax.numpy as jnp

Array = jax.Array


def gaussian_mutation(key: Array, theta: Array, prob: float | Array, std: float | Array) -> Array:
    """Add N(0, std²) to each weight of ``theta (…, D)`` independently with probability ``prob``."""
    k_mask, k_noise = jax.random.split(key)
    mask = jax.random.uniform(k_mask, theta.shape) < prob
    return theta + jnp.where(mask, std * jax.random.normal(k_noise, theta.shape), 0.0)


def tournament_with_elite(
    key: Array, population: Array, fitness: Array, prob: float | Array, std: float | Array
) -> Array:
    """Next generation of one population: the elite, then mutated binary-tournament winners.

    Args:
        key: PRNG key.
        population: ``(P, D)`` weight vectors.
        fitness: ``(P,)`` their fitness.
        prob, std: Gaussian mutation probability per weight and standard deviation.

    Returns:
        ``(P, D)``: row 0 is the fittest member unchanged; every other row is a mutated copy of
        the winner of a tournament between two random members (ties decided by a coin flip).
    """
    size = population.shape[0]
    k_pairs, k_coin, k_mut = jax.random.split(key, 3)
    pairs = jax.random.randint(k_pairs, (size - 1, 2), 0, size)
    fa, fb = fitness[pairs[:, 0]], fitness[pairs[:, 1]]
    coin = jax.random.bernoulli(k_coin, 0.5, (size - 1,))
    first_wins = (fa > fb) | ((fa == fb) & coin)
    winners = jnp.where(first_wins, pairs[:, 0], pairs[:, 1])
    children = gaussian_mutation(k_mut, population[winners], prob, std)
    elite = population[jnp.argmax(fitness)]
    return jnp.concatenate([elite[None], children], axis=0)
