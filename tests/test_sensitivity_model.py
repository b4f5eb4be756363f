"""Sensitivity studies of the rider model: local elasticities by forward-mode AD against central
finite differences through the batched path (float64), and the ``sensitivity`` command.

Finite differences: central, per parameter, step ``h = 1e-5 |p|``, through ``Problem.batch`` (the
batch layer's compiled program, the one the global studies use), against ``jax.jacfwd`` of
``Problem.point`` (``Batch.reduced`` traced). Truncation error ``O(h^2)`` (~1e-10 relative),
round-off ``~eps y / h`` (~1e-11); the outputs are piecewise smooth (a peak moves to another
sample, saturation, the delay line's whole steps), and a kink inside ``[p - h, p + h]`` would
cost ``O(h)`` relative, ~1e-5: still inside the required 1e-4. The point is the default
parameters (delay 0: no delay-line kink); the spec mixes log (kp, strength) and linear (kd)
entries. Measured agreement 2026-12-15: at most 1.3e-6 relative. The scenario is the 0.4 g
braking onset cut at 1.2 s (1 s lead-in + 0.2 s of braking), recorded every 10 ms.

Cost on 2 shared CPU cores: the JVP program compiles in ~60 s cold (seconds from the suite's
compile cache) and runs the 3 tangents in ~10-80 s depending on the load; the forward program
compiles in ~35 s cold.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjx_rider import model as M
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from tuning import cli
from tuning import sensitivity as S
from tuning.spec import Free, ParamSpec

FD_STEP = 1e-5
RTOL = 1e-4
NEGLIGIBLE = 1e-8  # |elasticity| below this: compared in absolute terms
OUTPUTS = ("peak_pitch_deg", "rms_tilt_deg", "peak_activation.extensor",
           "steady_activation.extensor", "settling_time_smooth_s")
FREE = (Free("extensor.kp", 0.1, 50.0, log=True), Free("flexor.kd", 0.0, 5.0),
        Free("strength.extensor", 0.5, 2.0, log=True))  # per group since issue 9


@pytest.fixture(scope="module")
def model():
    return M.load()


def _base():
    """``default_params()`` with the PID gains pinned to those of 2026-12-15 (extensor kp 0.87,
    flexor kd 0.16), where the test was calibrated: the tuned defaults of issue 10 (extensor kp
    41.9) put the extensor's peak activation at a kink (its elasticity in kp is 0.007, and
    central differences straddle it: 7.6e-4 relative), which says nothing about the AD."""
    d = rp.default_params()
    f = np.asarray
    return d._replace(flexor=rp.PID(f(5.0), f(14.0), f(0.16)),
                      extensor=rp.PID(f(0.87), f(1.4), f(0.065)),
                      roll=rp.PID(f(2.4), f(0.27), f(0.059)))


def _braking(model):
    return sc.get("braking_0.4g", model.dt).truncated(1.2)


# slow: ~178 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_local_elasticities_match_central_differences_in_float64(model):
    spec = ParamSpec(FREE, _base())
    inputs = S.ModelInputs((_braking(model),), OUTPUTS)
    rep = S.sensitivity(model, spec, inputs, S.SensitivityConfig(method="local",
                                                                 fd_step=FD_STEP))
    res = rep.result
    assert res.dy_dp.dtype == np.float64 and np.all(res.status == 0)
    assert res.outputs == tuple(f"braking_0.4g:{o}" for o in OUTPUTS)
    np.testing.assert_allclose(res.at, [0.87, 0.16, rp.CALIBRATED_STRENGTH[1]])
    el_fd = res.dy_dp_fd * res.at[None, :] / res.y[:, None]
    assert np.all(np.isfinite(res.elasticity)) and not any(any(f) for f in res.flags)
    big = np.abs(el_fd) >= NEGLIGIBLE
    rel = np.abs(res.elasticity - el_fd) / np.where(big, np.abs(el_fd), 1.0)
    assert np.all(rel[big] <= RTOL), rel
    assert np.all(np.abs(res.elasticity - el_fd)[~big] <= NEGLIGIBLE)
    # nearly every entry is a real sensitivity, checked relatively: all but the smooth settling
    # time's, which is flat here (the response settles inside the band in this short window)
    assert np.sum(big) >= 12 and np.all(big[:4])
    # a stronger neck lowers the peak flexion; the elasticities are in the table
    row = next(r for r in rep.rows if r["output"].endswith("peak_pitch_deg")
               and r["parameter"] == "strength.extensor")
    assert row["elasticity"] < 0 and row["fd_rel_diff"] <= RTOL
    # dy_du = dy/dp * dp/du (log entries: p (log hi - log lo))
    np.testing.assert_allclose(res.dy_du[:, 0], res.dy_dp[:, 0] * res.at[0] * np.log(500.0))
    np.testing.assert_allclose(res.dy_du[:, 1], res.dy_dp[:, 1] * 5.0)


def _spec_file(tmp_path):
    path = tmp_path / "spec.json"
    ParamSpec(FREE[:2], _base()).save(path)
    return str(path)


@pytest.mark.parametrize("args,where", [
    (["--outputs", "peak_pich_deg"], "'peak_pitch_deg'"),
    (["--outputs", "tracking_rms_deg"], "--trials"),
    (["--method", "sobol", "--samples", "1000"], "power of 2"),
    (["--method", "local", "--samples", "64"], "takes no samples"),
    (["--method", "morris", "--levels", "3"], "even"),
    (["--spec", "nope.txt"], "--spec 'nope.txt'"),
    (["--scenarios", "braking_0.5g"], "braking_0.5g"),
    (["--scenarios", ""], "at least one scenario"),
])
def test_bad_input_is_one_line_naming_the_value(tmp_path, capsys, args, where):
    base = ["sensitivity", "--scenarios", "braking_0.4g", "--out", str(tmp_path / "s")]
    rc = cli.main(base + args)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("mjx-rider: error:") and where in lines[0]
    assert not (tmp_path / "s" / "indices.json").exists()


def test_command_writes_table_plot_manifest_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "morris"
    args = ["sensitivity", "--scenarios", "braking_0.4g", "--duration", "1.2", "--spec",
            _spec_file(tmp_path), "--method", "morris", "--samples", "8", "--resamples", "50",
            "--outputs", ",".join(OUTPUTS), "--no-progress", "--out", str(out)]
    assert cli.main(args) == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "| braking_0.4g:peak_pitch_deg | extensor.kp |" in text
    for f in ("manifest.json", "indices.csv", "indices.json", "report.md", "morris.png",
              "samples.npz", "samples/history.csv"):
        assert (out / f).exists(), f
    man = json.loads((out / "manifest.json").read_text())
    cfg = man["config"]["sensitivity"]
    assert cfg["method"] == "morris" and cfg["samples"] == 8 and "spec" in man["inputs"]
    assert cfg["scenarios"] == ["braking_0.4g"] and "versions" in man
    d = json.loads((out / "indices.json").read_text())
    assert d["rollouts"] == 8 * 3 and len(d["rows"]) == len(OUTPUTS) * 2
    assert all(d["failures"][o]["count"] == 0 for o in d["outputs"])
    assert all(r["mu_star"] is not None for r in d["rows"])
    header = (out / "indices.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["output", "parameter", "mu"] and "mu_star_diff" in header
    # a second run into the same folder: refused, unless resumed (nothing re-run) or forced
    assert cli.main(args) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main(args + ["--resume"]) == 0
    assert json.loads((out / "indices.json").read_text())["rows"] == d["rows"]


def test_local_program_is_the_same_for_every_base(model):
    """The base parameters are an argument of the local study's compiled program, not constants
    in it: a 1.5 kg helmet base lowers to the same program text as the default base (so the
    compilation cache serves both), and each base travels as the program's input."""
    from tuning.sensitivity_local import jacobian_program
    from tuning.sensitivity_problems import ModelInputs, model_problem

    scen = _braking(model).truncated(1.05)
    inputs = ModelInputs((scen,), ("peak_pitch_deg",))
    bases = (rp.default_params(), rp.default_params()._replace(helmet_mass=np.asarray(1.5)))
    texts, args = [], []
    for base in bases:
        prob = model_problem(model, ParamSpec(FREE[:1], base), inputs)
        v0 = np.asarray(prob.at, np.float32)
        texts.append(jacobian_program(prob).lower(v0, prob.point_args).as_text())
        args.append(prob.point_args)
    assert texts[0] == texts[1]
    assert float(args[0].helmet_mass) == 0.0 and float(args[1].helmet_mass) == 1.5
