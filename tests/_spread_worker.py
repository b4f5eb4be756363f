"""Worker of ``tests/test_grad_sharding.py::test_gradient_fit_starts_spread_over_two_devices``:
2 CPU devices (the parent's ``XLA_FLAGS``), float64. Runs ``tuning.gradient.descent`` on a
quadratic with 4 starts for 6 steps, spread over the devices and, with ``spread`` switched
off, on one; writes both to the ``.npz`` named by ``argv[1]``."""

from __future__ import annotations

import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from tuning import gradient as G  # noqa: E402


def loss(z):
    target = jnp.array([1.0, -2.0, 0.5])
    return jnp.sum((z - target) ** 2 * jnp.array([1.0, 3.0, 0.2])) + jnp.sin(z[0])


def run(spread_on: bool):
    saved = G.spread
    if not spread_on:
        G.spread = lambda starts: starts
    try:
        alg = G.descent(loss, G.GradientOptions(lr=0.1))
        z0 = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [-1.0, 2.0, 0.3], [3.0, -1.0, -2.0]])
        state = alg.init(z0)
        for _ in range(6):
            state, _ = alg.step(state)
        p = state.starts["params"]
        return np.asarray(p), len(p.sharding.device_set)
    finally:
        G.spread = saved


if __name__ == "__main__":
    assert len(jax.local_devices()) == 2
    (a, na), (b, nb) = run(True), run(False)
    np.savez(sys.argv[1], spread=a, spread_devices=na, one=b, one_devices=nb)
