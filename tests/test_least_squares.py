"""Levenberg-Marquardt (tuning.least_squares) on problems with known answers.

Oracles: numpy's least squares for a linear problem, the generating parameters of a noise-free
nonlinear curve fit, central finite differences (float64) of the loss for the weighted
Gauss-Newton gradient and for the stationary point of a mean of RMS over groups, and an
uninterrupted run for checkpoint / resume. The fit command's path (simulated trials) is in
tests/test_fit.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _helpers import Killed, die_after_checkpoint

from tuning import least_squares as ls
from tuning.driver import RunConfig
from tuning.runlog import RunDir

T = np.linspace(0.0, 2.0, 40)


def decay(z):
    """Two groups of residuals: ``a exp(-b t) + c`` against its value at (2, 1.5, 0.3), the
    second group on half the time base; z = (log a, log b, c)."""
    z = np.atleast_2d(z)
    a, b, c = np.exp(z[:, :1]), np.exp(z[:, 1:2]), z[:, 2:3]
    model = a * np.exp(-b * T) + c
    truth = 2.0 * np.exp(-1.5 * T) + 0.3
    return np.concatenate([model - truth, (model - truth)[:, ::2]], axis=1)


GROUPS_DECAY = ls.Groups.from_sizes([40, 20])


def fd_grad(f, z, h=1e-6):
    z = np.asarray(z, np.float64)
    e = np.eye(z.size) * h
    return np.array([(f(z + e[j]) - f(z - e[j])) / (2 * h) for j in range(z.size)])


def test_losses_is_the_mean_of_the_groups_smooth_rms():
    rng = np.random.default_rng(0)
    r = rng.normal(size=(3, 60))
    g = ls.Groups.from_sizes([40, 20])
    want = [np.mean([np.sqrt(np.mean(row[:40] ** 2) + 1e-6),
                     np.sqrt(np.mean(row[40:] ** 2) + 1e-6)]) for row in r]
    np.testing.assert_allclose(ls.losses(r, g), want, rtol=1e-14)
    r[1, 5] = np.nan
    assert np.isinf(ls.losses(r, g)[1]) and np.isfinite(ls.losses(r, g)[[0, 2]]).all()


def test_weighted_gauss_newton_gradient_is_the_losss_gradient():
    z = np.array([0.3, 0.1, 0.0])  # away from the optimum
    f = lambda zz: float(ls.losses(decay(zz), GROUPS_DECAY)[0])  # noqa: E731
    r = decay(z)[0]
    J = np.stack([(decay(z + e)[0] - decay(z - e)[0]) / 2e-6 for e in np.eye(3) * 1e-6], 1)
    w = ls.weights(r, GROUPS_DECAY)
    g = (J * w[:, None]).T @ (r * w)
    np.testing.assert_allclose(g, fd_grad(f, z), rtol=1e-6)


def test_marquardt_step_limits():
    rng = np.random.default_rng(1)
    J, r = rng.normal(size=(30, 4)), rng.normal(size=30)
    w = np.ones(30)
    gn = np.linalg.lstsq(J, -r, rcond=None)[0]
    np.testing.assert_allclose(ls.marquardt_steps(J, r, w, [1e-12])[0], gn, rtol=1e-8)
    big = ls.marquardt_steps(J, r, w, [1e8])[0]
    D = np.diag(J.T @ J)
    np.testing.assert_allclose(big, -(J.T @ r) / (1e8 * D), rtol=1e-6)


def test_linear_problem_reaches_numpys_least_squares():
    rng = np.random.default_rng(2)
    A, b = rng.normal(size=(50, 3)), rng.normal(size=50)
    res = ls.lm_fit(lambda zs: np.atleast_2d(zs) @ A.T - b, ls.Groups.from_sizes([50]),
                    np.zeros((1, 3)), ls.LMOptions(h=1e-3, tol=1e-12), steps=30,
                    run=RunConfig(progress=False))
    np.testing.assert_allclose(res.best_z, np.linalg.lstsq(A, b, rcond=None)[0], atol=1e-8)


def test_nonlinear_fit_recovers_the_generating_parameters_from_several_starts():
    z0s = np.array([[0.0, 0.0, 0.0], [1.5, -0.5, 1.0]])
    res = ls.lm_fit(decay, GROUPS_DECAY, z0s, ls.LMOptions(h=1e-5, tol=1e-10), steps=60,
                    run=RunConfig(progress=False))
    truth = [np.log(2.0), np.log(1.5), 0.3]
    np.testing.assert_allclose(res.z, [truth, truth], atol=1e-5)
    assert res.converged and res.iterations < 60
    assert res.best_loss == pytest.approx(1e-3, rel=1e-4)  # the smooth RMS floor: residuals 0
    # the parallel damping line search: two residual calls per iteration at most
    assert res.rollouts <= 2 + res.iterations * 2 * (2 * 2 * 3)


def test_stationary_point_of_the_mean_rms_over_groups():
    """Noisy groups of different noise: the result is where f's finite-difference gradient
    vanishes (IRLS weights), not the pooled least-squares point."""
    rng = np.random.default_rng(3)
    noise = np.concatenate([rng.normal(0, 0.05, 40), rng.normal(0, 0.4, 20)])

    def res_fn(zs):
        return decay(zs) + noise

    out = ls.lm_fit(res_fn, GROUPS_DECAY, np.zeros((1, 3)), ls.LMOptions(h=1e-5, tol=1e-12),
                    steps=80, run=RunConfig(progress=False))
    f = lambda zz: float(ls.losses(res_fn(zz), GROUPS_DECAY)[0])  # noqa: E731
    assert np.max(np.abs(fd_grad(f, out.best_z))) < 1e-6
    pooled = ls.lm_fit(res_fn, ls.Groups.from_sizes([60]), np.zeros((1, 3)),
                       ls.LMOptions(h=1e-5, tol=1e-12), steps=80, run=RunConfig(progress=False))
    assert np.max(np.abs(pooled.best_z - out.best_z)) > 1e-3  # the weighting matters here


def test_failed_rollouts_are_never_accepted():
    """Residuals are NaN where c > 0.5 (a 'diverged' region): the fit from c = 0.45 must stay
    below it, and the failures are counted."""

    def res_fn(zs):
        r = decay(zs) + 0.0
        r[np.atleast_2d(zs)[:, 2] > 0.5] = np.nan
        return r

    out = ls.lm_fit(res_fn, GROUPS_DECAY, np.array([[0.0, 1.0, 0.45]]),
                    ls.LMOptions(h=0.1), steps=40, run=RunConfig(progress=False))
    assert out.z[0, 2] <= 0.5 and np.isfinite(out.best_loss)
    assert out.history[0]["n_failed"] > 0  # the +h secant of c and some candidates failed
    assert out.history[0]["jacobian_columns_failed"] == 1


def test_killed_run_resumes_bit_identically(tmp_path, monkeypatch):
    args = (decay, GROUPS_DECAY, np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]),
            ls.LMOptions(h=1e-5, tol=1e-14))
    full = ls.lm_fit(*args, steps=8, run=RunConfig(RunDir(tmp_path / "full"), progress=False))
    revive = die_after_checkpoint(monkeypatch, 3)
    with pytest.raises(Killed):
        ls.lm_fit(*args, steps=8, run=RunConfig(RunDir(tmp_path / "run"), progress=False))
    revive()
    again = ls.lm_fit(*args, steps=8, run=RunConfig(RunDir(tmp_path / "run"), resume=True,
                                                    progress=False))
    np.testing.assert_array_equal(again.z, full.z)
    assert again.best_loss == full.best_loss and again.rollouts == full.rollouts
    assert json.dumps(again.history) == json.dumps(full.history)
    assert (tmp_path / "run" / "history.csv").read_text().count("\n") == 9  # header + 8 rows


def test_a_given_jacobian_replaces_the_secants():
    """An exact Jacobian function (what --jacobian forward gives from jax.jacfwd): the same
    answer as numpy's least squares, one Jacobian call per start instead of 2 dim secants."""
    rng = np.random.default_rng(4)
    A, b = rng.normal(size=(50, 3)), rng.normal(size=50)
    calls = []

    def res_fn(zs):
        calls.append(np.atleast_2d(zs).shape[0])
        return np.atleast_2d(zs) @ A.T - b

    def jac(zs):
        zs = np.atleast_2d(zs)
        return zs @ A.T - b, np.broadcast_to(A, (zs.shape[0], *A.shape))

    out = ls.lm_fit(res_fn, ls.Groups.from_sizes([50]), np.zeros((2, 3)),
                    ls.LMOptions(tol=1e-12), steps=30, run=RunConfig(progress=False),
                    jacobian=jac)
    np.testing.assert_allclose(out.z, np.tile(np.linalg.lstsq(A, b, rcond=None)[0], (2, 1)),
                               atol=1e-8)
    # residual calls: the start, then only the 2 x 6 damping candidates per iteration
    assert calls[0] == 2 and set(calls[1:]) == {2 * 6}


def test_search_config_refuses_a_jacobian_option_outside_lm():
    from mjx_rider.csvio import InputError
    from tuning.search import SearchConfig

    assert SearchConfig("lm", jacobian="forward").record()["jacobian"] == "forward"
    with pytest.raises(InputError, match="jacobian=forward is an option of method lm"):
        SearchConfig("cmaes", jacobian="forward")
    with pytest.raises(InputError, match="jacobian must be secant or forward"):
        SearchConfig("lm", jacobian="reverse")
