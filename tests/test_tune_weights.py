"""``tune --zn-relative`` / ``--zn-worst``: scenario weights 1 / (ZN's objective), checked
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
    md = comparison.comparison_markdown({**comp, "worst": True})
    assert "the worst over scenarios of objective / ZN's objective, weights a 1.5, b 0.5" in md


def test_worst_reduction_skips_zero_weights():
    """``scenario_loss(worst=True)``: max_m w_m J_m over the weighted scenarios; a weight-0
    scenario is left out even where its objective is +inf (no 0 * inf), as in the mean."""
    per = np.array([[2.0, 3.0, np.inf], [4.0, 1.0, 5.0]])
    w = np.array([0.5, 1.0, 0.0])
    got = np.asarray(scenario_loss(jnp.asarray(per), w, worst=True))
    np.testing.assert_allclose(got, [3.0, 2.0])
    np.testing.assert_allclose(np.asarray(scenario_loss(jnp.asarray(per), w)),
                               [(1.0 + 3.0) / 1.5, (2.0 + 1.0) / 1.5])
