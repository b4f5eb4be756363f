"""Batching: ``vmap`` over parameter sets x scenarios equals a loop of single-world calls.

Grid: 3 parameter sets (default gains, a different set of PID gains, passive) x 2 scenarios (sled
and circle, each with a 0.1 s lead-in, so both events start inside the 0.3 s horizon), stacked
with ``scenarios.stack``. Every output of every world must equal its own single-world rollout to
1e-9 (vmap only batches the same float64 operations, so the two differ by round-off at most).

The grid is one ``vmap`` over its 6 flattened worlds (parameter set ``k // 2``, scenario
``k % 2``), reshaped to (3, 2): on 2 CPU cores a nested ``vmap(vmap(...))`` of the same grid
takes ~67 s of CPU to compile, the flat one ~27 s (the single world ~13 s).

Per-world status: replacing one parameter set by an absurd one (1000 x passive damping) must flag
that world (status != 0, a fail step) and leave the other worlds of the same batch bit-for-bit
what they were without it: a diverged world is frozen at its last good state and cannot poison
the batch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _helpers import strong

from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import load
from mjx_rider.params import default_params, passive_params

HORIZON = 0.3  # s
LEAD_IN = 0.1  # s
CFG = rollout.Settings(record_every=10)
ATOL = 1e-9


def _param_sets():
    return [
        default_params(),
        default_params(
            flexor={"kp": 8.0, "ki": 4.0, "kd": 0.2},
            extensor={"kp": 2.0, "ki": 20.0, "kd": 0.6},
            roll={"kp": 2.0, "ki": 2.0, "kd": 0.1},
        ),
        passive_params(),
    ]


def _stack(ps):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *[strong(p) for p in ps])


def _index(tree, *idx):
    return jax.tree_util.tree_map(lambda x: x[idx], tree)


@pytest.fixture(scope="module")
def setup():
    model = load()
    mx = rollout.put_model(model)
    scs = [
        sc.sled(model.dt, lead_in=LEAD_IN).truncated(HORIZON),
        sc.circle(model.dt, lead_in=LEAD_IN).truncated(HORIZON),
    ]
    drives = sc.stack(scs)
    ro = rollout.make_rollout(model, CFG)

    def world(p, drive):  # mx closed over: compile-time constants, ~30x faster on CPU
        return ro(mx, p, drive)

    single = jax.jit(world)
    flat = jax.jit(jax.vmap(world))

    def batched(params, drives):
        """params (3, ...) x drives (2, ...) -> Result with leaves (3, 2, ...)."""
        n_p, n_s = jax.tree_util.tree_leaves(params)[0].shape[0], drives.veh_pos.shape[0]
        p = jax.tree_util.tree_map(lambda x: jnp.repeat(x, n_s, axis=0), params)
        d = jax.tree_util.tree_map(lambda x: jnp.concatenate([x] * n_p, axis=0), drives)
        res = flat(p, d)
        return jax.tree_util.tree_map(lambda x: x.reshape((n_p, n_s) + x.shape[1:]), res)

    return scs, drives, single, batched


@pytest.fixture(scope="module")
def grid(setup):
    scs, drives, single, batched = setup
    ps = _param_sets()
    res = batched(_stack(ps), drives)
    jax.block_until_ready(res)
    loop = [[single(strong(p), s.drive()) for s in scs] for p in ps]
    return ps, res, loop


def _assert_same(a: rollout.Result, b: rollout.Result, atol: float):
    for name, x, y in zip(rollout.Outputs._fields, a.out, b.out, strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=0, atol=atol, err_msg=name)
    assert int(a.status) == int(b.status)
    assert int(a.fail_step) == int(b.fail_step)


def test_stack_pads_nothing_here(setup):
    scs, drives, _, _ = setup
    assert drives.veh_pos.shape == (2, scs[0].steps, 4)
    for j, s in enumerate(scs):
        for x, y in zip(_index(drives, j), s.drive(), strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# The grid's two compiles cost ~57 s on 2 cores with a cold cache, so these two run with
# ``-m slow``; the default suite checks the same at the evaluator (tests/test_evaluate.py:
# vmap-ed chunks equal a loop of single rollouts to 1e-9, a failed world is inf only there).
@pytest.mark.slow
def test_vmap_equals_loop(grid):
    ps, res, loop = grid
    assert res.status.shape == (3, 2)
    assert res.out.head.shape[:2] == (3, 2)
    worst = 0.0
    for i in range(len(ps)):
        for j in range(2):
            one = _index(res, i, j)
            _assert_same(one, loop[i][j], ATOL)
            worst = max(worst, float(np.abs(np.asarray(one.out.head) -
                                            np.asarray(loop[i][j].out.head)).max()))
    print(f"\nmax |vmap - loop| head angles: {worst:.3g} deg")
    # the worlds really differ from each other (the comparison is not trivially of one world)
    head = np.asarray(res.out.head)
    assert np.abs(head[0, 0] - head[2, 0]).max() > 0.1  # active vs passive, sled
    assert np.abs(head[0, 0] - head[1, 0]).max() > 1e-3  # two gain sets, sled
    assert np.abs(head[0, 0] - head[0, 1]).max() > 0.1  # sled vs circle
    assert np.all(np.asarray(res.status) == 0)


@pytest.mark.slow
def test_bad_world_does_not_poison_batch(setup, grid):
    scs, drives, _, batched = setup
    ps, res, _ = grid
    bad = [*ps[:2], default_params(passive_damping=1e3)]
    res2 = batched(_stack(bad), drives)
    status = np.asarray(res2.status)
    fail = np.asarray(res2.fail_step)
    print(f"\nstatus with an absurd world: {status.tolist()}, fail steps {fail.tolist()}")
    # the absurd world fails in both scenarios, with a fail step inside the horizon ...
    assert np.all(status[2] != 0)
    assert np.all((fail[2] >= 0) & (fail[2] < scs[0].steps))
    # ... and is frozen at its last good state: its records stay finite
    assert np.all(np.isfinite(np.asarray(res2.out.head[2])))
    # the other worlds are fine, finite and unchanged by their neighbour
    assert np.all(status[:2] == 0) and np.all(fail[:2] == -1)
    for i in range(2):
        for j in range(2):
            one = _index(res2, i, j)
            for x in one.out:
                assert np.all(np.isfinite(np.asarray(x)))
            _assert_same(one, _index(res, i, j), 0.0)


def test_status_names():
    assert rollout.status_names(0) == ["ok"]
    assert rollout.status_names(jnp.asarray(2, jnp.int32)) == ["non-finite"]
    assert rollout.status_names(np.array([0, 1, 2])) == ["ok", "diverged", "non-finite"]
    assert rollout.STATUS == ("ok", "diverged", "non-finite")


def test_status_names_nested_batch():
    assert rollout.status_names(np.array([[0, 1], [2, 0]])) == [
        "ok", "diverged", "non-finite", "ok"
    ]


def test_batch_mode_env_sets_what_auto_means(monkeypatch):
    """``$MJX_RIDER_BATCH_MODE`` decides ``auto`` (the CPU loops by default); an explicit mode
    wins over it; a bad value is refused by name at ``make_batch``, before any compile."""
    from mjx_rider.batch import MODE_ENV, make_batch
    from mjx_rider.errors import InputError

    model = load()
    scen = [sc.sled(model.dt, lead_in=LEAD_IN).truncated(HORIZON)]
    monkeypatch.delenv(MODE_ENV, raising=False)
    assert make_batch(model, scen).loop == (jax.default_backend() == "cpu")
    monkeypatch.setenv(MODE_ENV, "vmap")
    assert not make_batch(model, scen).loop
    assert make_batch(model, scen, mode="loop").loop
    monkeypatch.setenv(MODE_ENV, "loop")
    assert make_batch(model, scen).loop
    assert not make_batch(model, scen, mode="vmap").loop
    monkeypatch.setenv(MODE_ENV, "fast")
    with pytest.raises(InputError, match=r"MJX_RIDER_BATCH_MODE='fast'.*auto, vmap, loop"):
        make_batch(model, scen)


def test_batch_takes_integer_valued_params_as_the_float_ones(setup):
    """A parameter given as an integer array (``p._replace(boost_accel=np.asarray(50))``) runs
    through the batch layer as the same float does, on the program compiled for floats; before,
    it failed deep in JAX against the compiled signature (int32 against float)."""
    from mjx_rider.batch import make_batch

    scs = setup[0][:1]
    b = make_batch(load(), scs, CFG)
    p = default_params()
    (ref, st_ref, _), = b.simulate(p._replace(boost_accel=np.asarray(50.0), yaw_on=np.asarray(1.0)))
    (got, st, _), = b.simulate(p._replace(boost_accel=np.asarray(50), yaw_on=np.asarray(True)))
    assert st == st_ref == 0
    for name, x, y in zip(rollout.Outputs._fields, got, ref, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
