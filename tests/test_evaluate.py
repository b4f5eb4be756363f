"""tuning.evaluate: the batched evaluator equals a loop of single rollouts + the objective.

CPU budget: 3 parameter sets x 2 short scenarios (0.3 s and 0.25 s, 0.1 s lead-in), three
compiled functions shared through module fixtures (evaluator with one chunk, evaluator with
chunk 2, the single-world rollout of the reference loop).
"""

import contextlib
import io
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _helpers import jit_rollout, swing_numpy

from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from tuning.evaluate import (
    BatchOptions,
    EvalResult,
    batch_size,
    broadcast_params,
    estimate_world_bytes,
    loss_fn_batch,
    loss_fn_single,
    make_evaluator,
    stack_params,
)
from tuning.objectives import Objective
from tuning.spec import Free, ParamSpec

SETTINGS = rollout.Settings(record_every=20)


@pytest.fixture(scope="module")
def model():
    return M.load()


@pytest.fixture(scope="module")
def scenarios(model):
    # different lengths, so the stacked drive is padded; event (t = 0) after a 0.1 s lead-in
    return [
        sc.sled(model.dt, lead_in=0.1).truncated(0.3),
        sc.circle(model.dt, lead_in=0.1).truncated(0.25),
    ]


@pytest.fixture(scope="module")
def objective():
    return Objective(
        {"upright_rms": 1.0, "upright_peak": 0.5, "effort": 2.0, "settling_time": 1.0},
        t_from=0.0,
        band=0.5,
    )


@pytest.fixture(scope="module")
def params_list():
    return [
        rp.default_params(),
        # absurd: must fail. The neck's passive damping x 1000 (applied explicitly, it diverges
        # in a few steps; a strength of 1e6 no longer does since the muscles' force-velocity
        # term is implicit: rollout.Settings.implicit_muscles)
        rp.default_params(passive_damping=1e3, cocontraction=[0.2] * 5),
        rp.default_params(extensor=rp.PID(8.0, 5.0, 0.1), cocontraction=[0.05] * 5, delay=0.01),
    ]


W = np.array([3.0, 1.0])  # scenario weights


@pytest.fixture(scope="module")
def evaluator(model, scenarios, objective):
    # chunk 2: N = 2 is one chunk, N = 3 two chunks (the last padded), ONE compiled shape; the
    # accelerator path (vmap-ed chunks) forced on the CPU, where "auto" would loop over sets
    return make_evaluator(
        model,
        scenarios,
        objective,
        SETTINGS,
        weights=W,
        traces=True,
        options=BatchOptions(mode="vmap", chunk_size=2, progress=True),
    )


class Run(NamedTuple):
    loss: np.ndarray
    per_scenario: np.ndarray
    status: np.ndarray
    metrics: dict
    err: str  # what the call wrote to stderr


def _run(evaluator, params):
    with contextlib.redirect_stderr(io.StringIO()) as err:
        r = evaluator(stack_params(params))
    return Run(*r, err.getvalue())


@pytest.fixture(scope="module")
def one_chunk(evaluator, params_list):
    return _run(evaluator, params_list[:2])


@pytest.fixture(scope="module")
def chunked(evaluator, params_list):
    return _run(evaluator, params_list)


@pytest.fixture(scope="module")
def loop_reference(model, scenarios, objective, params_list):
    """Single rollouts one by one. The shorter scenario is run on its padded drive (one compiled
    shape); by causality its first steps are the unpadded scenario's."""
    # the model closed over: its six 0.3 s runs take ~2 s on 2 CPU cores instead of ~55 s
    # with the model as an argument
    f = jit_rollout(model, SETTINGS)
    steps = max(s.steps for s in scenarios)
    per = np.zeros((len(params_list), len(scenarios)))
    status = np.zeros_like(per, dtype=int)
    metrics = {}
    heads = {}
    swings = np.zeros_like(per)  # numpy's, from the recorded series (_helpers.swing_numpy)
    for i, p in enumerate(params_list):
        for m, s in enumerate(scenarios):
            r = f(p, s.padded(steps).drive())
            n_rec = s.steps // SETTINGS.record_every
            out = jax.tree_util.tree_map(lambda x, n=n_rec: x[:n], r.out)
            st = int(r.status) if int(r.fail_step) < s.steps else 0
            per[i, m] = float(objective(out, st, t_offset=s.t[0], smooth=False))
            status[i, m] = st
            win = [(a, b) for a, b, _ in sc.steady_windows(s)]
            for k, v in objective.report(out, st, t_offset=s.t[0], windows=win).items():
                metrics.setdefault(k, np.zeros_like(per))[i, m] = float(v)
            t = np.asarray(out.t) + s.t[0]
            acts = np.concatenate([out.activation, out.activation_side], axis=1)
            swings[i, m] = max(swing_numpy(t, acts[:, c], a, b, 0.5)
                               for a, b in win for c in range(acts.shape[1]))
            heads[i, m] = np.asarray(out.head)
    metrics["numpy_swing"] = swings
    return per, status, metrics, heads


def test_shapes(chunked, one_chunk):
    assert chunked.loss.shape == (3,) and one_chunk.loss.shape == (2,)
    assert chunked.per_scenario.shape == chunked.status.shape == (3, 2)
    assert chunked.metrics["peak_tilt_deg"].shape == (3, 2)
    assert chunked.status.dtype == np.int32


def test_equals_loop_of_single_rollouts(chunked, loop_reference):
    per, status, metrics, heads = loop_reference
    np.testing.assert_array_equal(chunked.status, status)
    ok = np.isfinite(per)
    assert ok[[0, 2]].all()
    np.testing.assert_allclose(chunked.per_scenario[ok], per[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(chunked.loss[[0, 2]], (per[[0, 2]] * W).sum(1) / W.sum(), rtol=1e-9)
    for k in (
        "peak_tilt_deg",
        "rms_tilt_deg",
        "settling_time_s",
        "effort",
        "peak_activation.flexor",
        "steady_activation.roll_left",
        "steady_swing",
    ):
        np.testing.assert_allclose(
            chunked.metrics[k][[0, 2]], metrics[k][[0, 2]], rtol=1e-9, atol=1e-12, err_msg=k
        )
    # the steady swing (validate's oscillation measure, the activation_swing term) against
    # numpy's detrended peak to peak of the same samples; two windows: rest before, the phase
    np.testing.assert_allclose(chunked.metrics["steady_swing"][[0, 2]],
                               metrics["numpy_swing"][[0, 2]], rtol=1e-7, atol=1e-10)
    assert np.all(metrics["numpy_swing"][[0, 2]] > 0)
    # traces=True: each world's recorded series, its own samples first (then the padded tail)
    for (i, m), h in heads.items():
        if i != 1:
            np.testing.assert_allclose(
                chunked.metrics["trace.head"][i, m, : len(h)], h, rtol=1e-9, atol=1e-12
            )


def test_worst_and_beat_combine_the_loop_losses(evaluator, params_list, loop_reference):
    """``combine`` (``tune --zn-relative worst|beat``) on the loop's own per-scenario
    objectives J: ``worst`` = max_m W_m J_m, ``beat`` = mean_m W_m J_m + 10 sum_m
    max(W_m J_m - 1, 0); a failed world still gives +inf."""
    import dataclasses

    per = loop_reference[0]
    r = per[[0, 2]] * W
    worst = _run(dataclasses.replace(evaluator, combine="worst"), params_list)
    np.testing.assert_allclose(worst.loss[[0, 2]], r.max(1), rtol=1e-9)
    beat = _run(dataclasses.replace(evaluator, combine="beat"), params_list)
    np.testing.assert_allclose(beat.loss[[0, 2]],
                               r.mean(1) + 10 * np.maximum(r - 1, 0).sum(1), rtol=1e-9)
    assert worst.loss[1] == beat.loss[1] == np.inf
    assert not np.allclose(worst.loss[[0, 2]], (per[[0, 2]] * W).sum(1) / W.sum())
    assert (r > 1).any()  # the penalty is exercised


def test_cpu_loop_mode_equals_the_vmap_chunks(model, scenarios, objective, params_list, chunked):
    """The CPU default (one parameter set per call, the model closed over) gives the same
    losses, statuses and metrics as the accelerator path."""
    ev = make_evaluator(
        model, scenarios, objective, SETTINGS, weights=W, options=BatchOptions(mode="loop")
    )
    r = ev(stack_params(params_list))
    np.testing.assert_array_equal(r.status, chunked.status)
    np.testing.assert_allclose(r.per_scenario, chunked.per_scenario, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.loss, chunked.loss, rtol=1e-9)
    for k, v in r.metrics.items():
        np.testing.assert_allclose(
            v[[0, 2]], chunked.metrics[k][[0, 2]], rtol=1e-9, atol=1e-12, err_msg=k
        )


def test_comparison_plot_from_traces(evaluator, chunked, tmp_path):
    from tuning.comparison import plot_comparison

    metrics = {k: v[[0, 2]] for k, v in chunked.metrics.items()}
    path = tmp_path / "comparison.png"
    plot_comparison(
        path, [s.name for s in evaluator.scenarios], evaluator.infos, metrics, ("default", "other")
    )
    assert path.stat().st_size > 20_000 and path.read_bytes()[:4] == b"\x89PNG"


def test_failed_world_is_inf_only_there(chunked):
    assert np.all(chunked.status[1] != 0)
    assert np.all(chunked.status[[0, 2]] == 0)
    assert np.all(np.isinf(chunked.per_scenario[1])) and np.isinf(chunked.loss[1])
    assert np.all(np.isfinite(chunked.per_scenario[[0, 2]]))
    assert np.all(np.isfinite(chunked.loss[[0, 2]]))
    assert not np.any(np.isnan(chunked.loss))


def test_chunks_give_the_same_result_as_one_chunk(evaluator, one_chunk, chunked, capsys):
    assert evaluator.resolve_chunk(2) == evaluator.resolve_chunk(3) == 2
    np.testing.assert_array_equal(chunked.status[:2], one_chunk.status)
    np.testing.assert_array_equal(chunked.per_scenario[:2], one_chunk.per_scenario)
    np.testing.assert_array_equal(chunked.loss[:2], one_chunk.loss)
    for k, v in one_chunk.metrics.items():
        np.testing.assert_array_equal(chunked.metrics[k][:2], v, err_msg=k)


def test_progress_bar_only_for_several_chunks(evaluator, one_chunk, chunked):
    assert "rollouts 3x2" in chunked.err  # tqdm bar (stderr) for 2 chunks
    assert one_chunk.err == ""


def test_loss_fn_batch_maps_z_to_params_and_returns_loss():
    spec = ParamSpec(
        (Free("extensor.kp", 0.1, 50.0, log=True), Free("delay", 0.0, 0.1)), rp.default_params()
    )
    seen = {}

    def fake(params_batch):  # stands in for an Evaluator (same call signature)
        seen["p"] = params_batch
        n = batch_size(params_batch)
        loss = np.asarray(params_batch.extensor.kp) + np.where(np.arange(n) == 1, np.inf, 0)
        return EvalResult(loss, loss[:, None], np.zeros((n, 1), np.int32), {})

    z = jnp.array([[0.0, 0.0], [1.0, -1.0], [-2.0, 3.0]])
    loss = loss_fn_batch(spec, fake)(z)
    np.testing.assert_allclose(
        np.asarray(seen["p"].extensor.kp), np.asarray(spec.to_params(z).extensor.kp), rtol=1e-12
    )
    assert np.isinf(loss[1]) and loss[0] == pytest.approx(np.sqrt(0.1 * 50.0))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        loss_fn_batch(spec, fake)(jnp.zeros(2))


def test_batch_helpers_and_checks(model, scenarios, objective):
    p = broadcast_params(rp.default_params(), 4)
    assert all(np.shape(x)[0] == 4 for x in jax.tree_util.tree_leaves(p))
    assert p.cocontraction.shape == (4, 5)
    assert batch_size(p) == 4
    with pytest.raises(InputError, match="disagree on N"):
        batch_size(p._replace(delay=jnp.zeros(3)))
    with pytest.raises(InputError, match=r"\.flexor\.kp has shape \(\), expected \(N, \)"):
        batch_size(rp.default_params())
    with pytest.raises(InputError, match="dt="):
        make_evaluator(
            model, [sc.sled(2 * model.dt, lead_in=0.1).truncated(0.3)], objective, SETTINGS
        )
    with pytest.raises(InputError, match="weights"):
        make_evaluator(model, scenarios, objective, SETTINGS, weights=[1.0, -1.0])


def test_memory_estimate(model):
    b = estimate_world_bytes(model, 2000, SETTINGS)
    b_grad = estimate_world_bytes(model, 2000, SETTINGS, differentiate=True)
    b_ckpt = estimate_world_bytes(
        model, 2000, SETTINGS._replace(checkpoint=True), differentiate=True
    )
    assert 0 < b < b_ckpt < b_grad
    assert math.isclose(b_grad / b, 2000, rel_tol=0.9)  # residuals of every step dominate


@pytest.mark.slow
def test_loss_fn_single_value_and_gradient(model, scenarios, objective, params_list):
    """Differentiable path (reverse mode through two short rollouts; minutes on CPU)."""
    short = [s.truncated(0.15) for s in scenarios]
    spec = ParamSpec(
        (Free("flexor.kp", 0.1, 50.0, log=True), Free("passive_damping", 0.5, 2e3, log=True)),
        rp.default_params(cocontraction=[0.2] * 5),
    )
    f = loss_fn_single(spec, model, short, objective, SETTINGS, with_aux=True)
    z_ok = spec.from_params(spec.base)
    (v, aux), g = jax.value_and_grad(f, has_aux=True)(z_ok)
    assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
    assert np.all(np.asarray(aux.status) == 0)
    z_bad = spec.from_params(spec.base._replace(passive_damping=jnp.asarray(1e3)))
    (v, aux), g = jax.value_and_grad(f, has_aux=True)(z_bad)
    assert np.isinf(float(v)) and np.isinf(float(aux.value))
    assert np.all(np.isfinite(np.asarray(g)))


@pytest.mark.slow
def test_value_and_grad_batch_equals_one_set_at_a_time(model, scenarios, objective):
    """The batched gradient (vmap of value_and_grad over parameter sets, one compiled call)
    gives each set's value and gradient of the single-set path; a failed set stays inf with a
    finite gradient and does not disturb its batch-mate."""
    short = [s.truncated(0.15) for s in scenarios]
    spec = ParamSpec(
        (Free("flexor.kp", 0.1, 50.0, log=True), Free("passive_damping", 0.5, 2e3, log=True)),
        rp.default_params(cocontraction=[0.2] * 5),
    )
    ev = make_evaluator(model, short, objective, SETTINGS)
    zs = np.stack([np.asarray(spec.from_params(spec.base)),
                   np.asarray(spec.from_params(spec.base._replace(passive_damping=jnp.asarray(1e3))))])
    values, grads, aux = ev.value_and_grad_batch(spec)(zs)
    assert np.asarray(aux.status).tolist() == [[0, 0], [1, 1]] or np.asarray(aux.status)[1].any()
    single = jax.value_and_grad(ev.loss_fn_single(spec))
    for k in range(2):
        v, g = single(jnp.asarray(zs[k]))
        assert float(values[k]) == pytest.approx(float(v), rel=1e-9) or (
            np.isinf(float(values[k])) and np.isinf(float(v)))
        np.testing.assert_allclose(np.asarray(grads[k]), np.asarray(g), rtol=1e-8, atol=1e-12)
    assert np.isfinite(float(values[0])) and np.isinf(float(values[1]))
    assert np.all(np.isfinite(np.asarray(grads)))


def test_forward_mode_batch_gradient_matches_central_differences(model, scenarios, objective):
    """``value_and_grad_batch(autodiff="forward")`` (jax.jacfwd, vmapped over sets) gives the loss's
    derivative: against central finite differences (float64) of the single-set loss, per
    parameter; its values equal the single-set loss; a failed set stays inf with a finite
    gradient beside a healthy one."""
    short = [s.truncated(0.15) for s in scenarios]
    spec = ParamSpec(
        (Free("flexor.kp", 0.1, 50.0, log=True), Free("passive_damping", 0.5, 2e3, log=True)),
        rp.default_params(cocontraction=[0.2] * 5),
    )
    ev = make_evaluator(model, short, objective, SETTINGS)
    z0 = np.asarray(spec.from_params(spec.base))
    z_bad = np.asarray(spec.from_params(spec.base._replace(passive_damping=jnp.asarray(1e3))))
    values, grads, aux = ev.value_and_grad_batch(spec, autodiff="forward")(np.stack([z0, z_bad]))
    single = jax.jit(ev.loss_fn_single(spec))
    assert float(values[0]) == pytest.approx(float(single(jnp.asarray(z0))), rel=1e-12)
    fd = np.empty(spec.dim)
    for i in range(spec.dim):
        h = 1e-6 * max(1.0, abs(z0[i]))
        e = np.zeros(spec.dim)
        e[i] = h
        fd[i] = (float(single(jnp.asarray(z0 + e))) - float(single(jnp.asarray(z0 - e)))) / (2 * h)
    assert np.all(np.abs(fd) > 0)
    np.testing.assert_allclose(np.asarray(grads[0]), fd, rtol=1e-4)
    assert np.isinf(float(values[1])) and np.asarray(aux.status)[1].any()
    assert np.all(np.isfinite(np.asarray(grads)))
    with pytest.raises(InputError, match="autodiff must be one of"):
        ev.value_and_grad_batch(spec, autodiff="sideways")
