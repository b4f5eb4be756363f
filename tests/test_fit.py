"""Fitting to trials: trial -> scenario and reference, identifiability, resume of a killed fit.

Identifiability (the issue's requirement): a trial synthesised by the simulator with known gains
and delay plus 0.5 deg Gaussian noise is fitted from a start 25-35 % away from the truth, and the
fitted parameters must come back within 10 % with an RMS at the noise level. The case is sized
for a 2-core CPU: a 0.6 g forward sled step (the head extends, the flexors answer) of 0.5 s
after a 0.3 s lead-in, the flexor kp, ki and the neural delay free. Its information matrix
(J^T J / sigma^2, central differences of the rollouts at the truth, 2 ms samples) predicts
standard errors of about 1.3, 2.6 and 1.3 % for the three, so 10 % is > 3.8 sigma. (Until issue 9
the step was 1 g; with the human-strength neck the flexors saturate at 1 g for 41 % of the trial,
where kp has no effect, and the fit stalled 38 % off; at 0.6 g they stay below saturation.)

The delay sits on the 1 ms step grid (truth 30 ms, start 40 ms) on purpose: the delay line
interpolates linearly between steps and the PID differentiates 1-step differences, so the outputs
zigzag in the delay with period dt (the RMS of this trial is 0.52 deg at 29, 30 and 31 ms but 0.61
at 29.5 and 30.5 ms): sub-step delays are a model artefact, not something to identify. A PID
derivative filter (``tau_d``, mjx_rider/control.py) removes the zigzag
(experiments/delay_zigzag.py); this test keeps the paper's unfiltered PID.

Measured on 2 shared CPU cores, float64: one rollout of the 800-step trial 2-3 s, one gradient
step (forward + reverse) ~4 s, compiling the gradient ~2 min (the persistent compilation cache,
tests/conftest.py, skips it on later runs). Gradient test: 20 Adam steps, ~105 s warm, ~3-4 min
cold. CMA-ES needs ~130 rollouts (popsize 6, 22 generations: ~6.5 min), so it is marked slow;
so is the gradient fit since issue 9 (~400 s on 2 loaded cores: over the default suite's
budget). Levenberg-Marquardt (tuning.least_squares, secant Jacobian) took 6 iterations, 73
rollouts, 12 s of search and 25 s in all (2026-12-23, float64, this machine's CPU): it stays in
the default suite. The resume test uses a 0.3 s case (~75 s).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from _helpers import Killed, die_after_checkpoint

from mjx_rider import csvio, measured_scenarios, rollout
from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.batch import make_batch
from tuning import prepare, uncertainty
from tuning.driver import RunConfig
from tuning.fit import FitConfig, fit
from tuning.runlog import ConfigMismatchError, RunDir
from tuning.search import SearchConfig
from tuning.spec import Free, ParamSpec
from tuning.synthetic import synthesize_trial
from tuning.trials import Trial, load_trial

EXAMPLES = M.models_dir().parents[0] / "experiments" / "data"
SETTINGS = rollout.Settings(record_every=2)  # 2 ms samples: 250 residuals in the 0.5 s trial
LEAD_IN = 0.3
NOISE = 0.5
# The truth, spelled out (default_params may be retuned): the flexor PID, a 30 ms neural delay
# and first-order activation dynamics (SCIENCE.md: 25 ms loop delay; tau 10 / 40 ms).
TRUTH = {
    "flexor": {"kp": 5.0, "ki": 14.0, "kd": 0.16},
    "extensor": {"kp": 0.87, "ki": 1.4, "kd": 0.065},
    "roll": {"kp": 2.4, "ki": 0.27, "kd": 0.059},
    "delay": 0.03,
    "tau_act": 0.01,
    "tau_deact": 0.04,
    "cocontraction": [0.017, 0.017, 0.0006, 0.014, 0.049],
    "recruit": [[0, 0, 0, 0, 0], [0, 0, 0, 0.4, 0.91]],
    # the 5 ms derivative filter the fitting docs advise for delay fits: without it the loss has
    # a local minimum at every whole millisecond of delay (experiments/README.md, delay zigzag);
    # with the human-strength neck of issue 9 the unfiltered case stalled 14 % off in kp
    "tau_d": 0.005,
}
# (name, lo, hi, log, start): starts 30 % above / below the truth
FREE = (
    ("flexor.kp", 0.5, 50.0, True, 6.5),
    ("flexor.ki", 0.0, 50.0, False, 10.0),
    ("delay", 0.0, 0.1, False, 0.04),
)


def _spec(truth):
    return ParamSpec(
        tuple(Free(n, lo, hi, init=x0, log=log) for n, lo, hi, log, x0 in FREE), base=truth
    )


@pytest.fixture(scope="module")
def model():
    return M.load("rider")


@pytest.fixture(scope="module")
def synthetic(model, tmp_path_factory):
    truth = rp.from_dict(TRUTH)
    scen = sc.sled(model.dt, lead_in=LEAD_IN, accel_g=0.6, t_acc=0.5, t_cruise=0.0, t_brake=0.0)
    path = tmp_path_factory.mktemp("trials") / "synthetic_sled_0.6g.csv"
    trial = synthesize_trial(
        model, truth, scen, NOISE, seed=3, path=path, settings=SETTINGS, channels=("pitch",)
    )
    return truth, trial


# ------------------------------------------------------------------------------------------------
# trial -> scenario, reference, time base
# ------------------------------------------------------------------------------------------------
def _as_trial(tmp_path, example: str) -> Trial:
    """An example input file plus a (zero) measured pitch, as a trial of the same name."""
    tab = csvio.read_table(
        EXAMPLES / example,
        {
            **{
                k: csvio.ColumnSpec("", required=False)
                for k in (
                    "sled_ax_mps2",
                    "x_m",
                    "y_m",
                    "heading_deg",
                    "t1_ax_mps2",
                    "t1_az_mps2",
                    "t1_pitch_deg",
                )
            },
            "time_s": csvio.ColumnSpec("s"),
        },
    )
    cols = dict(tab.columns)
    cols["head_pitch_deg"] = np.zeros(len(tab))
    return load_trial(csvio.write_table(tmp_path / example, cols, tab.meta))


@pytest.mark.parametrize(
    "example, builder",
    [
        ("sled_pulse_example.csv", measured_scenarios.from_sled_csv),
        ("vehicle_example.csv", measured_scenarios.from_vehicle_csv),
        ("t1_example.csv", measured_scenarios.from_t1_csv),
    ],
)
def test_trial_scenario_equals_the_csv_code_path(tmp_path, example, builder):
    trial = _as_trial(tmp_path, example)
    got = prepare.trial_scenario(trial, 1e-3, lead_in=0.4)
    want = builder(EXAMPLES / example, 1e-3, lead_in=0.4)
    assert got.name == want.name and got.t1_drive == want.t1_drive
    for k in ("t", "veh_pos", "veh_vel", "veh_acc", "t1_pos", "t1_vel"):
        a, b = getattr(got, k), getattr(want, k)
        if b is None:
            assert a is None
        else:
            np.testing.assert_array_equal(a, b, err_msg=k)


def test_reference_on_the_recorded_time_base(model):
    """Non-uniform samples from t0 = 2 s, pitch only: reference at t0 + k * 10 ms, after the
    lead-in (rounded to whole recorded samples), roll masked."""
    rng = np.random.default_rng(0)
    t = 2.0 + np.cumsum(rng.uniform(0.5e-3, 1.5e-3, 700))
    f = np.sin(3.0 * (t - t[0])) + 0.5 * (t - t[0])
    trial = Trial(
        "nonuniform",
        Path("nonuniform.csv"),
        "sled",
        t,
        {"sled_ax_mps2": np.zeros_like(t)},
        {"head_pitch_deg": f},
        {},
        "",
    )
    settings = rollout.Settings(record_every=10)
    pt = prepare.prepare_trial(model, trial, settings, lead_in=0.234)
    assert pt.start == 23  # 0.234 s -> 23 recorded samples of 10 ms
    assert pt.scenario.t[pt.start * 10] == pytest.approx(0.0, abs=1e-12)
    L = len(pt.t)
    assert L == int(np.floor((t[-1] - t[0]) / 0.01 + 1e-9)) + 1
    np.testing.assert_allclose(pt.t, t[0] + 0.01 * np.arange(L), rtol=0, atol=1e-12)
    want = np.sin(3.0 * 0.01 * np.arange(L)) + 0.005 * np.arange(L)
    np.testing.assert_allclose(np.asarray(pt.reference.head)[:, 0], want, atol=1e-5)
    np.testing.assert_array_equal(np.asarray(pt.reference.channels), [1.0, 0.0])
    assert int(pt.reference.start) == pt.start
    # every measured sample is simulated: the scenario covers start + L recorded samples
    assert pt.scenario.steps // 10 == pt.start + L
    assert np.all(pt.scenario.veh_acc[: pt.start * 10] == 0)


def test_delta_method_matches_the_sigmoid_derivatives():
    spec = ParamSpec(
        (Free("flexor.kp", 0.5, 50.0, log=True), Free("delay", 0.0, 0.1)), base=rp.default_params()
    )
    z = np.array([0.3, -0.8])
    z_std = np.array([0.02, 0.05])
    v, cov, std = uncertainty.delta_method(spec, z, np.diag(z_std**2))
    u = 1 / (1 + np.exp(-z))
    kp = np.exp(np.log(0.5) + np.log(100.0) * u[0])
    np.testing.assert_allclose(v, [kp, 0.1 * u[1]], rtol=1e-6)
    dv = np.array([kp * np.log(100.0) * u[0] * (1 - u[0]), 0.1 * u[1] * (1 - u[1])])
    np.testing.assert_allclose(std, dv * z_std, rtol=1e-6)
    assert cov[0, 1] == 0
    _, _, std_inf = uncertainty.delta_method(spec, z, np.diag([np.inf, 0.05**2]))
    assert np.isinf(std_inf[0]) and np.isfinite(std_inf[1])


# ------------------------------------------------------------------------------------------------
# identifiability
# ------------------------------------------------------------------------------------------------
def _check_identified(rep, spec, truth, trial, tmp_path, model):
    true = np.asarray(spec.values(truth))
    start = spec.init_values()
    assert np.all(np.abs(start / true - 1) > 0.25)  # the fit really started away from the truth
    rel = rep.values / true - 1
    print(
        f"\n{rep.method}: fitted {dict(zip(spec.names, np.round(rep.values, 5)))}, true "
        f"{dict(zip(spec.names, true))}, rel. error {np.round(rel, 4)}, std "
        f"{np.round(rep.std, 5)}, RMS {rep.summary['fit']['rms_deg']:.4f} deg, ISO "
        f"{rep.summary['fit']['iso']:.3f}, timings {rep.timings}"
    )
    assert np.all(np.abs(rel) < 0.10), rel
    # at the noise level: the residual RMS of the truth itself, within a few percent
    pt = prepare.prepare_trial(model, trial, SETTINGS, LEAD_IN)
    ((out, _, _),) = make_batch(model, [pt.scenario], SETTINGS).simulate(truth)
    at_truth = prepare.residuals([pt], [out])
    rms_truth = float(np.sqrt(np.mean(at_truth**2)))
    assert abs(rms_truth - NOISE) < 0.05
    assert rep.summary["fit"]["rms_deg"] <= min(0.6, rms_truth + 0.03)
    tr = rep.trial(trial.name)
    assert tr.role == "fit" and tr.status == "ok" and tr.channels == ("pitch",)
    assert 0.8 < tr.iso["pitch"] <= 1.0
    assert np.all(np.isfinite(rep.std)) and np.all(rep.std > 0)
    # the result file: params for `simulate --params` and warm starts, plot, report
    d = json.loads(rep.result_path.read_text())
    assert d["method"] == rep.method and set(d["free"]) == set(spec.names)
    p = rp.load(rep.result_path)
    np.testing.assert_allclose(np.asarray(spec.values(p)), rep.values, rtol=1e-12)
    np.testing.assert_allclose(
        spec.warm_start(rep.result_path).init_values(),
        np.clip(rep.values, spec.lower, spec.upper),
        rtol=1e-12,
    )
    png = (tmp_path / tr.plot).read_bytes()
    assert png[:4] == b"\x89PNG"
    assert (tmp_path / "report.md").read_text().startswith(f"# Fit ({rep.method})")
    # the head's tilt at the trial's first sample, reported per trial: the fitted set's own
    # rollout read at the reference's start
    ((fo, _, _),) = make_batch(model, [pt.scenario], SETTINGS).simulate(p)
    h = np.asarray(fo.head)[int(pt.reference.start)]
    assert tr.onset_tilt_deg == pytest.approx(float(np.hypot(h[0], h[1])), rel=1e-5, abs=1e-4)
    assert "head tilt at the first sample (deg)" in (tmp_path / "report.md").read_text()
    # the flexion peak and its time, simulated and measured, per trial: numpy's argmax of |x| of
    # the same rollout at the reference samples and of the measurement
    sim = prepare.simulated(pt, fo)[:, 0]
    i, j = int(np.abs(sim).argmax()), int(np.abs(pt.measured[:, 0]).argmax())
    pk = tr.peaks["pitch"]
    assert set(tr.peaks) == {"pitch"}
    assert pk["simulated_deg"] == pytest.approx(sim[i], rel=1e-5)
    assert pk["measured_deg"] == pytest.approx(pt.measured[j, 0], rel=1e-12)
    assert (pk["simulated_time_s"], pk["measured_time_s"]) == (pytest.approx(pt.t[i]),
                                                               pytest.approx(pt.t[j]))
    row = next(r for r in (tmp_path / "report.md").read_text().splitlines()
               if r.startswith(f"| {trial.name} |"))
    assert f"| {sim[i]:.1f} / {pt.measured[j, 0]:.1f} | {1e3 * pt.t[i]:.0f} / " in row
    assert d["trials"][0]["peaks"]["pitch"]["measured_time_s"] == pytest.approx(pt.t[j])
    man = json.loads((tmp_path / "manifest.json").read_text())
    assert man["config"]["fit"]["method"] == rep.method
    assert man["inputs"][f"trial:{trial.name}"]["sha256"] == trial.sha256
    return rel


def _fit_synthetic(model, synthetic, tmp_path, search: SearchConfig):
    """Fit the synthetic trial by ``search`` into ``tmp_path`` and run the shared checks:
    ``(report, spec, truth)``."""
    truth, trial = synthetic
    spec = _spec(truth)
    t0 = time.perf_counter()
    rep = fit(model, [trial], spec, search, FitConfig(settings=SETTINGS, lead_in=LEAD_IN),
              RunConfig(tmp_path, progress=False))
    print(f"{search.method} fit: {time.perf_counter() - t0:.1f} s, {len(rep.history)} "
          "history rows")
    _check_identified(rep, spec, truth, trial, tmp_path, model)
    return rep, spec, truth


@pytest.mark.slow
def test_identifiability_gradient(model, synthetic, tmp_path):
    rep, spec, truth = _fit_synthetic(model, synthetic, tmp_path,
                                      SearchConfig("gradient", steps=20, lr=0.1, lr_decay=0.9))
    assert rep.uncertainty["kind"] == "curvature" and rep.uncertainty["positive_definite"]
    # the curvature standard errors are consistent with the actual error (< 4 sigma)
    assert np.all(np.abs(rep.values - np.asarray(spec.values(truth))) < 4 * rep.std)


@pytest.mark.slow
def test_identifiability_cmaes(model, synthetic, tmp_path):
    rep, _, _ = _fit_synthetic(model, synthetic, tmp_path,
                               SearchConfig("cmaes", popsize=6, generations=22, sigma0=0.3,
                                            seed=1))
    assert rep.uncertainty["kind"] == "population"


# not slow: ~55 s on 2 CPU cores, compile included (its loop is ~12 s: 2 x 6 rollouts per
# iteration, no reverse pass)
def test_identifiability_lm(model, synthetic, tmp_path):
    """Levenberg-Marquardt on the secant Jacobian (tuning.least_squares): the same oracle."""
    rep, spec, truth = _fit_synthetic(model, synthetic, tmp_path, SearchConfig("lm", steps=15))
    print(f"lm: {rep.history[-1]['rollouts']} rollouts")
    assert rep.uncertainty["kind"] == "curvature" and rep.uncertainty["positive_definite"]
    assert np.all(np.abs(rep.values - np.asarray(spec.values(truth))) < 4 * rep.std)
    hist = (tmp_path / "search" / "history.csv").read_text().splitlines()
    assert len(hist) == len(rep.history) + 1 and "lam_median" in hist[0]


def test_lm_loss_is_the_fits_objective(model, tiny):
    """The least-squares path's loss (host residuals of batched rollouts) equals the
    evaluator's smooth tracking_rms, which CMA-ES and gradient minimise."""
    from tuning.fit import _jacobian_batch, _least_squares, _losses
    from tuning.least_squares import losses

    truth, trial, settings = tiny
    spec = _spec(truth)
    pt = prepare.prepare_trial(model, trial, settings, 0.1)
    problem = _least_squares(spec, model, [pt], [pt], SearchConfig("lm"),
                             FitConfig(settings=settings, lead_in=0.1),
                             _jacobian_batch(model, [pt], [pt], settings))
    zs = np.stack([spec.init_z(), spec.init_z() + 0.3])
    ours = losses(problem.residuals(zs), problem.groups)
    loss_batch, _ = _losses(spec, model, [pt], settings)
    np.testing.assert_allclose(ours, np.asarray(loss_batch(zs)), rtol=1e-9)
    assert ours[0] != ours[1]


def test_forward_mode_jacobian_matches_float64_central_differences(model, tiny):
    """jax.jacfwd through the rollouts (lm --jacobian forward) against central differences of
    the residuals (float64, h = 1e-5 in z: inside one step of the delay line's linear
    interpolation, where the exact derivative and the secant agree)."""
    import jax.numpy as jnp

    truth, trial, settings = tiny
    assert jnp.zeros(()).dtype == jnp.float64
    spec = _spec(truth)
    pt = prepare.prepare_trial(model, trial, settings, 0.1)
    batch = make_batch(model, [pt.scenario], settings)
    # the start's delay, 40 ms, is a whole step: a kink of the delay line's interpolation,
    # where the tangent takes one side's slope and the secant their mean; 0.2 ms off it
    z = np.asarray(spec.init_z(), np.float64) + np.array([0.0, 0.0, 0.01])
    assert abs(float(spec.values(spec.to_params(z))[2]) * 1e3 % 1 - 0.5) < 0.4
    r, J = uncertainty.residual_jacobian_fn(spec, batch, [pt])(z[None])
    np.testing.assert_allclose(r[0], uncertainty.residual_fn(spec, batch, [pt])(z[None])[0],
                               rtol=1e-10, atol=1e-10)
    J_fd = uncertainty.residual_jacobian(spec, z, np.full(spec.dim, 1e-5), batch, [pt])
    scale = np.max(np.abs(J_fd), axis=0)
    assert np.all(scale > 0)
    np.testing.assert_allclose(J[0] / scale, J_fd / scale, atol=2e-4)


def test_lm_refuses_an_objective_that_is_not_least_squares(model, tiny, tmp_path):
    from mjx_rider.csvio import InputError
    from tuning.objectives import Objective

    truth, trial, settings = tiny
    obj = Objective({"tracking_rms": 1.0, "activation_ripple": 30.0}, t_from=None)
    with pytest.raises(InputError, match=r"method lm.*activation_ripple=30"):
        fit(model, [trial], _spec(truth), SearchConfig("lm"),
            FitConfig(settings=settings, lead_in=0.1, objective=obj),
            RunConfig(tmp_path, progress=False))


# ------------------------------------------------------------------------------------------------
# resume
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny(model, tmp_path_factory):
    """A 0.2 s trial after a 0.1 s lead-in (one cheap world per evaluation)."""
    truth = rp.from_dict(TRUTH)
    scen = sc.sled(model.dt, lead_in=0.1, accel_g=1.0, t_acc=0.21, t_cruise=0.0, t_brake=0.0)
    path = tmp_path_factory.mktemp("tiny") / "tiny_sled.csv"
    settings = rollout.Settings(record_every=10)
    return (
        truth,
        synthesize_trial(
            model, truth, scen, NOISE, seed=5, path=path, settings=settings, channels=("pitch",)
        ),
        settings,
    )


# slow: ~108 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_killed_cmaes_fit_resumes_to_the_same_result(model, tiny, tmp_path, monkeypatch):
    truth, trial, settings = tiny
    spec = _spec(truth)
    search = SearchConfig("cmaes", popsize=4, generations=4, sigma0=0.3, seed=7)
    cfg = FitConfig(settings=settings, lead_in=0.1, uncertainty=False, plots=False)

    def run(folder, resume=False, search=search):
        return fit(
            model, [trial], spec, search, cfg, RunConfig(tmp_path / folder, resume, progress=False)
        )

    full = run("full")

    revive = die_after_checkpoint(monkeypatch, 2)  # the process dies right after checkpoint 2
    with pytest.raises(Killed):
        run("run")
    revive()
    assert not (tmp_path / "run" / "result.json").exists()
    assert RunDir(tmp_path / "run" / "search").checkpoint_steps()[-1] == 2

    # not resuming into it, or resuming with another config, is refused
    with pytest.raises(FileExistsError):
        run("run")
    with pytest.raises(ConfigMismatchError, match="popsize"):
        run("run", True, dataclasses.replace(search, popsize=6))

    resumed = run("run", True)
    np.testing.assert_array_equal(resumed.z, full.z)
    assert resumed.loss == full.loss
    assert json.dumps(resumed.history) == json.dumps(full.history)
    assert len(resumed.history) == 4
    a = json.loads((tmp_path / "full" / "result.json").read_text())
    b = json.loads((tmp_path / "run" / "result.json").read_text())
    assert a["params"] == b["params"] and a["trials"] == b["trials"]
    man = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert len(man["resumes"]) == 1
    # a finished run resumed again just reloads its last checkpoint
    again = run("run", True)
    np.testing.assert_array_equal(again.z, full.z)
    shutil.rmtree(tmp_path / "full")


def test_lag1_autocorrelation_pools_segments_and_matches_an_ar1_process():
    # two segments: the product across their boundary (1 x -1) must not count
    segs = [np.ones(3), -np.ones(3)]
    assert uncertainty.lag1_autocorrelation(segs) == pytest.approx(4 / 6, abs=1e-15)
    # (L, 2) channels are lagged in time, not across channels
    two = np.stack([np.ones(4), -np.ones(4)], axis=1)
    assert uncertainty.lag1_autocorrelation([two]) == pytest.approx(6 / 8, abs=1e-15)
    rng = np.random.default_rng(1)
    e = rng.standard_normal(200_000)
    x = np.empty_like(e)
    x[0] = e[0]
    for t in range(1, len(e)):
        x[t] = 0.8 * x[t - 1] + e[t]
    assert uncertainty.lag1_autocorrelation([x[:100_000], x[100_000:]]) == pytest.approx(
        0.8, abs=0.01
    )


def test_bounded_curvature_inside_matches_z_curvature_and_holds_a_bound(model, tiny):
    """Gauss-Newton standard errors with parameters on bounds (uncertainty.bounded_curvature):
    - inside the bounds they agree with the search-space curvature mapped by the delta method
      (another coordinate, other secant steps: within 5 %; 1.2 % measured);
    - a parameter on a bound is held: the others' errors equal those of a spec without it;
    - ``pushes`` follows the data: ki held at 7 below the truth's 14 pushes at an upper bound
      there, not at a lower one."""
    truth, trial, settings = tiny
    pt = prepare.prepare_trial(model, trial, settings, 0.1)
    batch = make_batch(model, [pt.scenario], settings)
    spec = _spec(truth)
    v = np.asarray(spec.values(truth), np.float64)
    bc = uncertainty.bounded_curvature(spec, v, batch, [pt], chunk_size=8)
    assert np.all(bc.at_bound == 0) and np.all(np.isfinite(bc.std)) and bc.rollouts == 7
    assert 0.0 < bc.rms < 2 * NOISE and 0.0 <= bc.n_eff <= bc.n_points
    z = np.asarray(spec.z_of_values(v), np.float64)
    r0 = uncertainty.residual_fn(spec, batch, [pt], chunk_size=8)(z[None])[0]
    cu = uncertainty.curvature(spec, z, r0, batch, [pt], chunk_size=8)
    _, _, std_z = uncertainty.delta_method(spec, z, np.asarray(cu.cov))
    np.testing.assert_allclose(bc.std, std_z, rtol=0.05)
    np.testing.assert_allclose(np.diag(bc.corr), 1.0, rtol=1e-9)

    held = truth._replace(flexor=truth.flexor._replace(ki=7.0))
    two = ParamSpec((Free("flexor.kp", 0.5, 50.0, log=True), Free("delay", 0.0, 0.1)), base=held)
    ref = uncertainty.bounded_curvature(two, [v[0], v[2]], batch, [pt], chunk_size=8)
    for lo, hi, side, pushes in ((0.0, 7.0, 1, True), (7.0, 50.0, -1, False)):
        three = ParamSpec(
            (
                Free("flexor.kp", 0.5, 50.0, log=True),
                Free("flexor.ki", lo, hi),
                Free("delay", 0.0, 0.1),
            ),
            base=held,
        )
        got = uncertainty.bounded_curvature(three, [v[0], 7.0, v[2]], batch, [pt], chunk_size=8)
        assert list(got.at_bound) == [0, side, 0]
        assert np.isnan(got.std[1]) and np.all(np.isnan(got.corr[1]))
        # s^2 divides by N - 2 in both: the same inside block, the same secants
        np.testing.assert_allclose(got.std[[0, 2]], ref.std, rtol=1e-9)
        assert bool(got.pushes[1]) is pushes, (lo, hi, got.slope[1])
        assert not got.pushes[0] and not got.pushes[2]


def test_cmaes_fit_reports_gauss_newton_errors_beside_its_spread(model, tiny, tmp_path):
    """A CMA-ES fit's report (report.md, result.json) carries the Gauss-Newton errors at its
    result with the parameters on a bound held: the numbers bounded_curvature gives at the
    reported values, in the files the user reads."""
    truth, trial, settings = tiny
    spec = _spec(truth)
    cfg = FitConfig(settings=settings, lead_in=0.1, plots=False)
    search = SearchConfig("cmaes", popsize=4, generations=2, sigma0=0.3, seed=3)
    rep = fit(model, [trial], spec, search, cfg, RunConfig(tmp_path, progress=False))
    res = json.loads((tmp_path / "result.json").read_text())
    gn = res["uncertainty"]["bounded"]
    assert res["uncertainty"]["kind"] == "population" and "error" not in gn
    pt = prepare.prepare_trial(model, trial, settings, 0.1)
    want = uncertainty.bounded_curvature(
        spec, rep.values, make_batch(model, [pt.scenario], settings), [pt]
    )
    np.testing.assert_allclose(gn["std"], want.std, rtol=1e-8)
    np.testing.assert_allclose(gn["std_ar1"], want.std_ar1, rtol=1e-8)
    assert gn["at_bound"] == [0, 0, 0] and gn["rollouts"] == 7
    lines = (tmp_path / "report.md").read_text().splitlines()
    assert "std (Gauss-Newton, parameters on a bound held)" in lines[2]
    row = next(r for r in lines if r.startswith("| delay |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[4] == f"{want.std[2]:.3g}" and cells[5] == f"{want.std_ar1[2]:.3g}"
    assert cells[6] == "-"
    assert any(r.startswith("Gauss-Newton errors at the result:") for r in lines)


def test_bounded_curvature_names_a_value_outside_its_bounds():
    spec = ParamSpec((Free("flexor.kp", 0.5, 50.0, log=True), Free("delay", 0.0, 0.1)),
                     base=rp.default_params())
    with pytest.raises(ValueError, match=r"outside their bounds: delay=0\.2$"):
        uncertainty.bounded_curvature(spec, [5.0, 0.2], None, [])


def test_bounded_curvature_takes_a_float32_value_one_ulp_past_its_bound(model, tiny):
    """A CMA-ES result on a log bound comes back from float32 as exp(log lo), which may round
    under lo: that is on the bound (held there), not outside it."""
    truth, trial, settings = tiny
    pt = prepare.prepare_trial(model, trial, settings, 0.1)
    batch = make_batch(model, [pt.scenario], settings)
    spec = ParamSpec((Free("tau_act", 0.005, 0.05, log=True),), base=truth)
    v = float(np.float32(0.005) * np.float32(1 - 2**-23))
    assert v < 0.005
    bc = uncertainty.bounded_curvature(spec, [v], batch, [pt], chunk_size=8)
    assert list(bc.at_bound) == [-1] and np.isnan(bc.std[0]) and bc.rollouts == 2
