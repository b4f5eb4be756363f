"""Compile time of one rider step on each tendon route (the compact Jacobian, the default, and
change 6's point forces), without the persistent compilation cache: a 10-step ``lax.scan`` of
the step's stages, jitted and compiled, then its reverse-mode gradient; each route twice,
alternating. Prints one line per compile.

    JAX_ENABLE_COMPILATION_CACHE=false python benchmarks/cpu_route_compile.py
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
from mujoco import mjx

from mjx_rider import kinematics as K
from mjx_rider import model as M


def main() -> None:
    mj = M.load().mj
    mx = mjx.put_model(mj)
    d0 = mjx.make_data(mx)
    args = (jnp.asarray(mj.qpos0, jnp.float32), jnp.zeros(mj.nv, jnp.float32),
            jnp.zeros(mj.nu, jnp.float32), jnp.ones(mj.ntendon, jnp.float32))
    for route, kw in [("points", dict(lean_jacobian=True)), ("compact", {})] * 2:
        pl = K.plan(mj, **kw)

        def step(q, v, u, c, pl=pl):
            d = K.fwd_position(mx, d0.replace(qpos=q, qvel=v, ctrl=u), pl)
            g = K.tendon_route(d, pl)
            d = K.fwd_velocity(mx, d, pl, g)
            d = K.fwd_acceleration(mx, K.fwd_actuation(mx, d, pl, g), pl)
            jt = K.tendon_jacobian_t(d, pl, g, pl.tendon_dofs)
            return d.qacc_smooth, jnp.sum(jt[:, None, :] * (jt * c)[None], -1)

        def scan(q, v, u, c, step=step):
            def body(carry, _):
                a, b = step(carry, v, u, c)
                return carry + 1e-6 * a, b.sum()

            return jax.lax.scan(body, q, None, length=10)

        t0 = time.perf_counter()
        jax.jit(scan).lower(*args).compile()
        t1 = time.perf_counter()
        grad = jax.jit(lambda q, *a, scan=scan: jax.grad(lambda q: scan(q, *a)[1].sum())(q))
        grad.lower(*args).compile()
        t2 = time.perf_counter()
        print(f"{route:8s} forward lower+compile {t1 - t0:.2f} s, gradient {t2 - t1:.2f} s "
              f"({jax.default_backend()})", flush=True)


if __name__ == "__main__":
    main()
