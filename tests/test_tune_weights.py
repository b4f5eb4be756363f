"""``tune --zn-relative [mean|worst|beat]``: scenario weights 1 / (ZN's objective), checked
against plain single rollouts of the same parameters (``rollout.make_rollout`` + ``Objective``,
not the evaluator); the worst-ratio reduction; and the comparison's Markdown says how the
scenarios were weighted."""

import jax.numpy as jnp
import numpy as np
import pytest
from _helpers import jit_rollout

from mjx_rider import params as rp
from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import load
from tuning import comparison
from tuning.evaluate import scenario_loss
from tuning.objectives import Objective
from tuning.tune import zn_weights


@pytest.mark.slow  # two compiles of the full model, ~63 s on 2 cores with a cold cache
def test_zn_weights_are_inverse_objectives():
    m = load()
    scens = [sc.get("braking_0.4g", m.dt).truncated(1.1), sc.get("circle", m.dt).truncated(1.1)]
    obj = Objective({"upright_rms": 1.0, "effort": 0.1}, t_from=0.0)
    settings = rollout.Settings(record_every=10)
    p = rp.default_params(extensor=rp.PID(0.5, 0.8, 0.03))
    w = zn_weights(m, scens, obj, settings, p)
    f = jit_rollout(m, settings)
    j = []
    for s in scens:
        r = f(p, s.drive())
        j.append(float(obj(r.out, r.status, t_offset=s.t[0], smooth=False)))
    j = np.asarray(j)
    assert np.all(j > 0) and j[0] != pytest.approx(j[1], rel=0.05)  # distinct: a real check
    assert w.mean() == pytest.approx(1.0)
    assert w * j == pytest.approx(np.full(2, np.mean(w * j)), rel=1e-5)  # w_m J_m the same


def test_markdown_names_the_weights():
    row = {"objective": 1.0, "peak_tilt_deg": 2.0, "peak_activation": 0.3,
           "peak_activation_group": "flexor", "status": "ok"}
    comp = {"method": "cmaes", "objective_text": "upright_rms=1", "overall": {"zn": 1.0,
            "ours": 0.8}, "scenario_weights": [1.5, 0.5],
            "scenarios": {"a": {"zn": row, "ours": row, "paper": "-"},
                          "b": {"zn": row, "ours": row, "paper": "-"}}}
    md = comparison.comparison_markdown(comp)
    assert "weighted by 1 / ZN's objective, mean weight 1: a 1.5, b 0.5" in md
    md = comparison.comparison_markdown({**comp, "scenario_weights": None})
    assert "mean over scenarios" in md
    md = comparison.comparison_markdown({**comp, "combine": "worst"})
    assert "the worst over scenarios of objective / ZN's objective, weights a 1.5, b 0.5" in md
    md = comparison.comparison_markdown({**comp, "combine": "beat"})
    assert "plus 10 x each ratio's excess over 1, weights a 1.5, b 0.5" in md


def test_combine_skips_zero_weights():
    """``scenario_loss``: a weight-0 scenario is left out even where its objective is +inf (no
    0 * inf), in the mean, the worst ratio and ``beat``; an unknown mode is an InputError."""
    from mjx_rider.csvio import InputError

    per = np.array([[2.0, 3.0, np.inf], [4.0, 1.0, 5.0]])
    w = np.array([0.5, 1.0, 0.0])
    r = per[:, :2] * w[:2]  # [[1, 3], [2, 1]]

    def f(mode):
        return np.asarray(scenario_loss(jnp.asarray(per), w, mode))

    np.testing.assert_allclose(f("worst"), [3.0, 2.0])
    np.testing.assert_allclose(f("mean"), [(1.0 + 3.0) / 1.5, (2.0 + 1.0) / 1.5])
    np.testing.assert_allclose(f("beat"), r.mean(1) + 10 * np.maximum(r - 1, 0).sum(1))
    with pytest.raises(InputError, match="combine must be one of mean, worst, beat"):
        f("max")


@pytest.mark.parametrize(("argv", "relative"),
                         [([], None), (["--zn-relative"], "mean"),
                          (["--zn-relative", "worst"], "worst"),
                          (["--zn-relative", "beat", "--start-from-zn"], "beat")])
def test_zn_relative_option_parses(argv, relative):
    """``--zn-relative`` alone is the mean (as before the modes); a mode word selects it; the
    option does not swallow the next flag."""
    from tuning.cli import build_parser

    a = build_parser().parse_args(["tune", "--scenarios", "sled", "--out", "x", *argv])
    assert a.zn_relative == relative
    if "--start-from-zn" in argv:
        assert a.start_from_zn


def test_zn_relative_rejects_an_unknown_mode(capsys):
    from tuning.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["tune", "--scenarios", "sled", "--out", "x", "--zn-relative",
                                   "max"])
    assert "invalid choice: 'max'" in capsys.readouterr().err


def test_tune_rejects_a_combine_mode_without_the_zn_ratios():
    """``TuneConfig(zn_combine=...)`` other than the mean needs ``zn_relative`` (the modes
    compare ratios to ZN with 1), and an unknown mode is named; both before any rollout."""
    from mjx_rider.csvio import InputError
    from tuning.tune import TuneConfig, tune

    obj = Objective({"upright_rms": 1.0})
    with pytest.raises(InputError, match="needs zn_relative"):
        tune(None, [], None, obj, TuneConfig(zn_combine="beat"))
    with pytest.raises(InputError, match="combine must be one of mean, worst, beat, got 'max'"):
        tune(None, [], None, obj, TuneConfig(zn_relative=True, zn_combine="max"))
