"""gradient_fit and curvature_uncertainty on analytic problems."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_rider.csvio import InputError
from tuning.driver import RunConfig
from tuning.gradient import (
    GradientOptions,
    curvature_uncertainty,
    descent,
    gradient_fit,
    value_and_grad,
)
from tuning.runlog import ConfigMismatchError, RunDir
from tuning.search import SearchConfig

C3 = jnp.array([0.5, -1.0, 2.0])
W3 = jnp.array([1.0, 3.0, 0.5])


@jax.jit
def quad(z):
    return jnp.sum(W3 * (z - C3) ** 2)


@jax.jit
def nan_region(z):
    """Quadratic with minimum (2, 0) but NaN (loss and gradient) wherever z0 > 1."""
    bad = z[0] > 1.0
    zs = jnp.where(bad, 0.0, z)  # keep the gradient of the good branch finite
    return jnp.where(bad, jnp.nan, jnp.sum((zs - jnp.array([2.0, 0.0])) ** 2))


def same(a, b):
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def logged(rd):
    """``history.csv`` rows without their wall-time column (checked: present, non-decreasing)."""
    rows = rd.read_history()
    t = [r["elapsed_s"] for r in rows]
    assert all(isinstance(x, float) and x > 0 for x in t) and t == sorted(t)
    return [{k: v for k, v in r.items() if k != "elapsed_s"} for r in rows]


Z0S = np.array([[0.0, 0.0, 0.0], [3.0, 1.0, -2.0], [-2.0, -3.0, 4.0], [1.0, 1.0, 1.0]])


def test_converges_from_four_starts_at_once():
    r = gradient_fit(quad, Z0S, GradientOptions(lr=0.05), steps=300, run=RunConfig(progress=False))
    assert r.z.shape == (4, 3) and r.loss.shape == (4,)
    assert np.max(np.abs(r.z - np.asarray(C3))) < 1e-4
    assert np.all(r.loss < 1e-8) and r.best_loss < 1e-8
    assert np.all(r.n_failed == 0) and np.all(r.lr_mult == 1.0)
    assert len(r.history) == 300 and r.history[0]["step"] == 0
    assert r.history[-1]["best_so_far"] <= r.history[0]["best"]


def test_forward_autodiff_gives_the_closed_form_gradient_and_the_same_descent():
    """autodiff="forward" (jax.jacfwd): the quadratic's closed-form gradient 2 W (z - C), with and
    without an auxiliary output, and a descent whose every step equals reverse mode's."""
    z = jnp.array([0.3, 0.7, -1.2])
    want = 2 * W3 * (z - C3)
    v, g = value_and_grad(quad, "forward")(z)
    assert float(v) == pytest.approx(float(quad(z)), rel=1e-12)
    np.testing.assert_allclose(np.asarray(g), np.asarray(want), rtol=1e-12)
    (v, aux), g = value_and_grad(lambda x, k: (k * quad(x), x[0]), "forward", has_aux=True)(z, 2.0)
    assert float(v) == pytest.approx(2 * float(quad(z)), rel=1e-12) and float(aux) == 0.3
    np.testing.assert_allclose(np.asarray(g), 2 * np.asarray(want), rtol=1e-12)
    fwd = gradient_fit(quad, Z0S, GradientOptions(lr=0.05, autodiff="forward"), steps=40,
                       run=RunConfig(progress=False))
    rev = gradient_fit(quad, Z0S, GradientOptions(lr=0.05), steps=40, run=RunConfig(progress=False))
    np.testing.assert_allclose(fwd.z, rev.z, rtol=1e-12, atol=1e-14)
    assert [h["best"] for h in fwd.history] == pytest.approx([h["best"] for h in rev.history],
                                                             rel=1e-12)
    assert GradientOptions(autodiff="forward").config()["autodiff"] == "forward"
    assert "autodiff" not in GradientOptions().config()  # older run folders still resume
    with pytest.raises(InputError, match="autodiff must be one of"):
        value_and_grad(quad, "sideways")
    with pytest.raises(InputError, match="autodiff=forward is an option of method gradient"):
        SearchConfig("cmaes", autodiff="forward")


def test_without_final_eval_reports_only_evaluated_points():
    """final_eval=False: z / loss are the last evaluated points, best_* the best evaluated one."""
    calls = []

    def counted(z):
        calls.append(1)  # traced once per compile: counts compiled programs, not evaluations
        return quad(z)

    r = gradient_fit(
        counted,
        Z0S,
        GradientOptions(lr=0.05),
        steps=5,
        final_eval=False,
        run=RunConfig(progress=False),
    )
    assert len(calls) == 1  # only the value_and_grad step was traced
    for k in range(4):
        np.testing.assert_allclose(r.loss[k], float(quad(jnp.asarray(r.z[k]))), rtol=1e-6)
    assert r.best_loss == pytest.approx(min(h["best"] for h in r.history), rel=1e-12)
    full = gradient_fit(quad, Z0S, GradientOptions(lr=0.05), steps=5, run=RunConfig(progress=False))
    assert full.best_loss < r.best_loss  # the unevaluated last update was the best one here


def test_nan_region_never_gives_nan_params():
    z0s = np.array([[0.0, 1.0], [0.5, -1.0], [-1.0, 0.5]])
    r = gradient_fit(
        nan_region, z0s, GradientOptions(lr=0.1), steps=150, run=RunConfig(progress=False)
    )
    assert np.isfinite(r.z).all() and np.isfinite(r.best_z_per_start).all()
    assert np.isfinite(r.loss).all() and np.isfinite(r.best_loss)
    assert r.n_failed.sum() > 0 and np.all(r.z[:, 0] <= 1.0)
    assert sum(h["n_failed"] for h in r.history) == int(r.n_failed.sum())
    np.testing.assert_array_equal(r.lr_mult, 0.5 ** r.n_failed.astype(float))
    # the best point found hugs the boundary of the valid region
    assert r.best_z[0] == pytest.approx(1.0, abs=0.05)
    # with learning-rate recovery the other coordinate keeps converging along the edge
    r2 = gradient_fit(
        nan_region,
        z0s,
        GradientOptions(lr=0.1, lr_recovery=1.1),
        steps=150,
        run=RunConfig(progress=False),
    )
    assert np.isfinite(r2.z).all() and np.max(np.abs(r2.best_z - [1.0, 0.0])) < 0.05


@pytest.mark.parametrize("fn", ["quad", "nan_region"])
def test_resume_is_bit_identical(tmp_path, fn):
    f = {"quad": quad, "nan_region": nan_region}[fn]
    z0s = Z0S if fn == "quad" else np.array([[0.0, 1.0], [0.5, -1.0]])
    opts, quiet = GradientOptions(lr=0.1), RunConfig(progress=False)
    ref = gradient_fit(f, z0s, opts, steps=60, seed=3, run=quiet)
    rd = RunDir(tmp_path / "run", fsync=False)
    parts = [  # killed after k steps (not all multiples of checkpoint_every)
        gradient_fit(
            f,
            z0s,
            opts,
            steps=k,
            seed=3,
            checkpoint_every=10,
            run=RunConfig(run_dir=rd, resume=True, progress=False),
        )
        for k in (7, 25, 40)
    ]
    res = gradient_fit(
        f,
        z0s,
        opts,
        steps=60,
        seed=3,
        checkpoint_every=10,
        run=RunConfig(run_dir=rd, resume=True, progress=False),
    )
    # wall time adds up over the sessions (each resume continues the stored total)
    assert res.elapsed_s > parts[-1].elapsed_s > parts[0].elapsed_s > 0
    for name in ("best_z", "z", "loss", "best_z_per_start", "best_loss_per_start", "n_failed"):
        a, b = getattr(res, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert res.best_loss == ref.best_loss
    assert same(res.history, ref.history)
    assert same(logged(rd), ref.history)
    assert rd.checkpoint_steps()[-1] == 60


def test_descent_is_a_pure_init_step_pair():
    """The user owns the loop: init / step by hand give gradient_fit's history and points."""
    alg = descent(nan_region, GradientOptions(lr=0.1))
    z0s = np.array([[0.0, 1.0], [0.5, -1.0]])
    s0 = s = alg.init(z0s)
    rows = []
    for _ in range(30):
        s, row = alg.step(s)
        rows.append(row)
    ref = gradient_fit(
        nan_region,
        z0s,
        GradientOptions(lr=0.1),
        steps=30,
        final_eval=False,
        run=RunConfig(progress=False),
    )
    assert same(rows, ref.history) and not alg.done(s) and int(s.step) == 30
    assert np.asarray(s.starts["best_z"]).tobytes() == ref.best_z_per_start.tobytes()
    assert np.asarray(s.starts["n_failed"]).tolist() == ref.n_failed.tolist()
    # pure: the same state stepped twice gives the same result and stays as it was
    (a, ra), (b, rb) = alg.step(s0), alg.step(s0)
    assert same(ra, rb) and int(s0.step) == 0 and np.array_equal(s0.starts["params"], z0s)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        assert np.asarray(x).tobytes() == np.asarray(y).tobytes()


def test_resume_with_different_config_raises(tmp_path):
    rd = RunDir(tmp_path / "run", fsync=False)
    gradient_fit(
        quad, Z0S, GradientOptions(lr=0.1), steps=5, run=RunConfig(run_dir=rd, progress=False)
    )
    with pytest.raises(ConfigMismatchError, match=r"\blr\b"):
        gradient_fit(
            quad,
            Z0S,
            GradientOptions(lr=0.2),
            steps=10,
            run=RunConfig(run_dir=rd, resume=True, progress=False),
        )
    with pytest.raises(ConfigMismatchError, match="z0s_sha256"):
        gradient_fit(
            quad,
            Z0S + 1,
            GradientOptions(lr=0.1),
            steps=10,
            run=RunConfig(run_dir=rd, resume=True, progress=False),
        )


def _linear_regression(n=40, p=3, seed=0):
    rng = np.random.default_rng(seed)
    X = np.column_stack([np.ones(n), rng.normal(size=(n, p - 1))])
    y = X @ np.array([1.0, -2.0, 0.5]) + 0.3 * rng.normal(size=n)
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    s2 = resid @ resid / (n - p)
    se = np.sqrt(np.diag(s2 * np.linalg.inv(X.T @ X)))
    return jnp.asarray(X), jnp.asarray(y), beta, se


def test_curvature_uncertainty_matches_least_squares_standard_errors():
    X, y, beta, se = _linear_regression()
    n = X.shape[0]

    def mse(z):
        return jnp.mean((y - X @ z) ** 2)

    def sse(z):
        return jnp.sum((y - X @ z) ** 2)

    for loss in (mse, sse):  # the loss scale cancels out
        u = curvature_uncertainty(jax.jit(loss), beta, n_points=n)
        np.testing.assert_allclose(u.std, se, rtol=1e-8)
        assert u.positive_definite and u.cov.shape == (3, 3)
    # known noise variance: cov = sigma2 (X^T X)^-1, and s = 2 sigma2 for a plain sum of squares
    u = curvature_uncertainty(sse, beta, scale_sigma2=2 * 0.09)
    np.testing.assert_allclose(u.cov, 0.09 * np.linalg.inv(np.asarray(X.T @ X)), rtol=1e-8)
    with pytest.raises(ValueError, match="n_points"):
        curvature_uncertainty(sse, beta)


def test_curvature_uncertainty_flags_flat_directions():
    # z2 does not enter the loss: its error is unbounded, the others stay finite
    def loss(z):
        return (z[0] - 1.0) ** 2 + 2.0 * z[1] ** 2 + 0.1

    u = curvature_uncertainty(loss, jnp.array([1.0, 0.0, 0.0]), n_points=10)
    assert not u.positive_definite
    assert np.isinf(u.std[2]) and np.all(np.isfinite(u.std[:2]))
