"""The sensitivity pipeline (problem -> batched evaluation under the checkpointed driver -> SALib
analysis) on the Ishigami function, whose indices are known in closed form, and its failure,
convergence, resume and elasticity rules. No rollouts: seconds on a CPU.

Oracles:

* Sobol': the analytic first-order and total indices of Ishigami (a = 7, b = 0.1; Ishigami &
  Homma 1990, Sobol' & Levitan 1999): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437).
  Each SALib estimate must lie within its bootstrap interval (95 %) of the analytic value, with
  a margin of 1.5x for the 2 x 3 x 2 intervals checked at once (at 95 % each, one in ~5 would
  miss by chance; the seed is fixed, so the test is deterministic either way).
* Morris: the exact mean |elementary effect| of the design itself, by enumerating every grid
  point of the p-level grid with step Delta = p / (2 (p - 1)) (each coordinate's levels are
  equally likely in Morris' trajectories). With p = 8 it ranks x1 > x3 > x2 (7.96, 5.72, 3.23
  per unit range): x1 first, as the total indices rank it; x2's sin^2 has period pi, and a step
  of 2 pi Delta = 8 pi / 7 moves it by only pi / 7 (mod pi), so Morris' finite steps see little
  of x2's variance (a property of the design, not an estimation error: with p = 4 x1 and x2 tie
  at 7.70 / 7.88). The test asserts SALib's mu* ranking equals the exact one and each mu* lies
  within its bootstrap interval (x 1.5) of the exact value.
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from mjx_rider.csvio import InputError
from tuning import sensitivity as S
from tuning import sensitivity_global as sg
from tuning.driver import RunConfig
from tuning.sensitivity_problems import Problem, ishigami, ishigami_indices, ishigami_problem

CI_MARGIN = 1.5  # x the bootstrap half-width (module docstring)


def _exact_morris_mu_star(levels: int) -> np.ndarray:
    """Mean |EE| (per unit range) of Ishigami over every valid grid step of the design."""
    lv = np.arange(levels) / (levels - 1)
    delta = levels / (2 * (levels - 1))
    k = round(delta * (levels - 1))
    mu = []
    for i in range(3):
        ee = []
        for pt in itertools.product(range(levels), repeat=3):
            if pt[i] + k > levels - 1:
                continue
            u = lv[list(pt)]
            v = u.copy()
            v[i] += delta
            x, y = -np.pi + 2 * np.pi * u, -np.pi + 2 * np.pi * v
            ee.append(abs(float(ishigami(y) - ishigami(x))) / delta)
        mu.append(np.mean(ee))
    return np.array(mu)


def test_sobol_reproduces_the_analytic_ishigami_indices(tmp_path):
    cfg = S.SensitivityConfig(method="sobol", samples=4096, resamples=500, seed=3)
    rep = S.study(ishigami_problem(), cfg, RunConfig(tmp_path / "sobol", False, False))
    exact = ishigami_indices()
    full = rep.result.indices["y"]["full"]
    for key in ("S1", "ST"):
        err = np.abs(full[key] - exact[key])
        assert np.all(err <= CI_MARGIN * full[f"{key}_conf"]), (key, full[key], exact[key])
        assert np.all(err < 0.03), (key, err)  # and close in absolute terms
    assert rep.rollouts == 4096 * (3 + 2)
    assert rep.convergence["y"]["converged"] is True
    assert rep.failures["y"]["count"] == 0
    # what the folder holds
    for f in ("manifest.json", "indices.csv", "indices.json", "report.md", "sobol.png",
              "samples.npz"):
        assert (tmp_path / "sobol" / f).exists(), f
    d = json.loads((tmp_path / "sobol" / "indices.json").read_text())
    row = next(r for r in d["rows"] if r["parameter"] == "x2")
    assert math.isclose(row["ST"], full["ST"][1])
    assert {"S1_half", "ST_half", "S1_diff", "ST_diff", "n_failed"} <= set(row)
    npz = np.load(tmp_path / "sobol" / "samples.npz")
    assert npz["y"].shape == (4096 * 5, 1) and npz["unit"].min() >= 0 and npz["unit"].max() <= 1


def test_convergence_halves_are_the_n_over_2_study():
    """The first half of an N study's blocks is exactly the N/2 study (extensible Sobol')."""
    cfg = S.SensitivityConfig(method="sobol", samples=256, resamples=100, seed=5)
    big = S.study(ishigami_problem(), cfg)
    small = S.study(ishigami_problem(), S.SensitivityConfig(method="sobol", samples=128,
                                                            resamples=100, seed=5))
    half = big.result.indices["y"]["half"]
    for key in ("S1", "ST"):
        np.testing.assert_allclose(half[key], small.result.indices["y"]["full"][key],
                                   rtol=0, atol=1e-12)
    np.testing.assert_allclose(big.result.indices["y"]["diff"]["ST"],
                               big.result.indices["y"]["full"]["ST"] - half["ST"])


def test_morris_ranks_ishigami_as_the_exact_design_expectation(tmp_path):
    levels = 8
    exact = _exact_morris_mu_star(levels)
    assert list(np.argsort(-exact)) == [0, 2, 1]  # x1 > x3 > x2 for this design
    cfg = S.SensitivityConfig(method="morris", samples=400, levels=levels, resamples=500,
                              seed=1)
    rep = S.study(ishigami_problem(), cfg, RunConfig(tmp_path / "morris", False, False))
    full = rep.result.indices["y"]["full"]
    assert list(np.argsort(-full["mu_star"])) == [0, 2, 1]
    assert np.all(np.abs(full["mu_star"] - exact) <= CI_MARGIN * full["mu_star_conf"])
    # the top input is the top of the analytic total indices too
    assert int(np.argmax(full["mu_star"])) == int(np.argmax(ishigami_indices()["ST"]))
    assert rep.rollouts == 400 * 4
    assert (tmp_path / "morris" / "morris.png").exists()


def _failing_ishigami(threshold: float = 2.8):
    """Ishigami whose worlds 'diverge' (status 1) where x1 > threshold: ~2 % of samples."""
    base = ishigami_problem()

    def batch(values):
        y, st = base.batch(values)
        return y, np.where(np.asarray(values)[:, :1] > threshold, 1, st).astype(np.int32)

    return Problem(base.space, base.outputs, batch, base.point, {"function": "failing"}, 512)


@pytest.mark.parametrize("method,samples", [("sobol", 256), ("morris", 40)])
def test_failures_are_reported_and_refused_or_dropped_never_averaged_in(method, samples):
    pb = _failing_ishigami()
    refused = S.study(pb, S.SensitivityConfig(method=method, samples=samples, resamples=50))
    f = refused.failures["y"]
    x = refused.result.values
    expected = np.flatnonzero(x[:, 0] > 2.8)
    assert f["count"] == expected.size > 0
    assert f["rows"] == expected.tolist()
    assert f["flag"].startswith("refused")
    main = sg.MAIN[method][0]
    assert np.all(np.isnan(refused.result.indices["y"]["full"][main]))
    assert all(r["flag"].startswith("refused") and math.isnan(r[main]) for r in refused.rows)
    assert "failed sample(s)" in refused.markdown()

    dropped = S.study(pb, S.SensitivityConfig(method=method, samples=samples, resamples=50,
                                              failures="drop"))
    rec = dropped.result.indices["y"]
    assert rec["flag"].startswith("conditional on success")
    assert rec["dropped_blocks"] == np.unique(expected // sg.block_size(pb.space,
                                              dropped.result.config)).size
    assert np.all(np.isfinite(rec["full"][main]))
    # the indices equal SALib's on the surviving blocks alone
    block = sg.block_size(pb.space, dropped.result.config)
    use = sg.usable_rows(dropped.result.status[:, 0], block, rec["blocks"], "drop")
    assert not np.any(dropped.result.status[use.rows, 0])
    idx, _ = sg._salib(pb.space, dropped.result.unit[use.rows], dropped.result.y[use.rows, 0],
                       dropped.result.config)
    np.testing.assert_array_equal(idx[main], rec["full"][main])


def test_a_killed_study_resumes_to_the_same_result(tmp_path):
    base = ishigami_problem(chunk=64)
    calls = {"n": 0}

    def flaky(values):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # a Ctrl-C after 3 chunks
        return base.batch(values)

    pb = Problem(base.space, base.outputs, flaky, base.point, base.config, 64)
    cfg = S.SensitivityConfig(method="sobol", samples=128, resamples=50)
    run = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        S.study(pb, cfg, RunConfig(run, False, False))
    with pytest.raises(FileExistsError):
        S.study(pb, cfg, RunConfig(run, False, False))
    resumed = S.study(pb, cfg, RunConfig(run, True, False))
    assert resumed.result.resumed_from == 3
    assert calls["n"] == 4 + (128 * 5 // 64 - 3)  # only the chunks not done yet
    fresh = S.study(base, cfg)
    np.testing.assert_array_equal(resumed.result.y, fresh.result.y)
    np.testing.assert_array_equal(resumed.result.indices["y"]["full"]["ST"],
                                  fresh.result.indices["y"]["full"]["ST"])
    other = S.SensitivityConfig(method="sobol", samples=128, resamples=50, seed=9)
    with pytest.raises(Exception, match="seed"):
        S.study(pb, other, RunConfig(run, True, False))


def test_local_elasticities_of_ishigami_match_its_derivatives_and_flag_zeros():
    a, b = 7.0, 0.1
    at = np.array([0.0, 0.5, 2.0])  # x1 = 0: elasticity undefined
    rep = S.study(ishigami_problem(a, b), S.SensitivityConfig(method="local", at=tuple(at),
                                                              fd_step=1e-6))
    res = rep.result
    x1, x2, x3 = at
    grad = np.array([math.cos(x1) * (1 + b * x3**4), a * math.sin(2 * x2),
                     4 * b * x3**3 * math.sin(x1)])
    np.testing.assert_allclose(res.dy_dp[0], grad, rtol=1e-12, atol=1e-12)
    y = float(ishigami(at, a, b))
    assert math.isnan(res.elasticity[0, 0]) and res.flags[0][0].startswith("p = 0")
    np.testing.assert_allclose(res.elasticity[0, 1:], grad[1:] * at[1:] / y, rtol=1e-12)
    np.testing.assert_allclose(res.dy_du[0], grad * 2 * np.pi, rtol=1e-12)  # range 2 pi
    np.testing.assert_allclose(res.dy_dp_fd[0], grad, rtol=1e-6, atol=1e-8)
    assert rep.rows[0]["flag"] and not rep.rows[1]["flag"]


def test_log_scaled_entries_sample_uniformly_in_log_p():
    sp = S.Space(("k", "c"), (0.1, 0.0), (50.0, 5.0), (True, False))
    u = np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 1.0]])
    v = sp.from_unit(u)
    np.testing.assert_allclose(v[:, 0], [0.1, math.sqrt(0.1 * 50.0), 50.0])
    np.testing.assert_allclose(v[:, 1], [0.0, 2.5, 5.0])
    np.testing.assert_allclose(sp.to_unit(v), u, atol=1e-12)
    np.testing.assert_allclose(sp.unit_scale(v[1]), [v[1, 0] * math.log(500.0), 5.0])


@pytest.mark.parametrize("kw,match", [
    ({"method": "sobol", "samples": 1000}, "power of 2"),
    ({"method": "morris", "samples": 4}, "trajectories"),
    ({"method": "morris", "levels": 5}, "even"),
    ({"method": "local", "samples": 64}, "takes no samples"),
    ({"method": "sobol", "failures": "ignore"}, "refuse, drop"),
    ({"method": "anova"}, "local, sobol, morris"),
])
def test_bad_study_settings_are_one_line_input_errors(kw, match):
    with pytest.raises(InputError, match=match):
        S.SensitivityConfig(**kw).check()
