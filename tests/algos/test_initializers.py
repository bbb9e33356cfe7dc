"""The LAPACK-free orthogonal initialiser: the same draw as JAX's, orthonormal, and no QR kernel
in a vmapped network init (jaxlib's batched QR deadlocked XLA's CPU pool on 2 cores)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from spacemarl.algos.common.initializers import orthogonal, orthonormal_columns
from spacemarl.algos.common.networks import OrthoMLP
from spacemarl.algos.common.recurrent import ResetGRU

SHAPES = [((5, 3), -1), ((3, 5), -1), ((4, 4), -1), ((2, 3, 4), -1), ((2, 3, 4), 0), ((6, 2), 0)]


@pytest.mark.parametrize(("shape", "axis"), SHAPES)
def test_same_draw_as_jax_orthogonal(shape: tuple[int, ...], axis: int) -> None:
    key = jax.random.PRNGKey(3)
    ours = orthogonal(1.7, axis)(key, shape, jnp.float32)
    theirs = jax.nn.initializers.orthogonal(1.7, axis)(key, shape, jnp.float32)
    assert ours.shape == theirs.shape == shape
    np.testing.assert_allclose(np.asarray(ours), np.asarray(theirs), atol=2e-6)


def test_orthonormal_columns_against_numpy_qr() -> None:
    a = np.random.default_rng(0).normal(size=(7, 4)).astype(np.float32)
    q = np.asarray(orthonormal_columns(jnp.asarray(a)))
    np.testing.assert_allclose(q.T @ q, np.eye(4), atol=1e-5)
    ref, r = np.linalg.qr(a.astype(np.float64))
    ref = ref * np.sign(np.diag(r))  # the factor whose R has a positive diagonal
    np.testing.assert_allclose(q, ref, atol=1e-5)
    with pytest.raises(ValueError, match="rows ≥ columns"):
        orthonormal_columns(jnp.zeros((2, 3)))


LAPACK_QR = {"qr", "geqrf", "geqp3", "householder_product", "orgqr"}


def _primitives(jaxpr: Any) -> set[str]:
    names: set[str] = set()
    for eqn in jaxpr.eqns:
        names.add(eqn.primitive.name)
        for value in eqn.params.values():
            for sub in value if isinstance(value, list | tuple) else [value]:
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    names |= _primitives(inner)
    return names


def test_vmapped_network_inits_call_no_qr_kernel() -> None:
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    mlp = OrthoMLP(hidden_sizes=(16, 16), out_dim=3)
    gru = ResetGRU(8)
    x, carry, reset = jnp.zeros((2, 5)), jnp.zeros((2, 8)), jnp.zeros((2,), bool)
    for init in (
        jax.vmap(lambda k: mlp.init(k, x)),
        jax.vmap(lambda k: gru.init(k, carry, x, reset)),
    ):
        names = _primitives(jax.make_jaxpr(init)(keys).jaxpr)
        assert "dot_general" in names  # the check sees inside the init
        assert not names & LAPACK_QR
    # the check would see JAX's own initialiser
    jax_init = jax.vmap(lambda k: jax.nn.initializers.orthogonal()(k, (4, 4)))
    assert _primitives(jax.make_jaxpr(jax_init)(keys).jaxpr) & LAPACK_QR
