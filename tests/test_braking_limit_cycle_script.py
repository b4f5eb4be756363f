"""experiments/braking_limit_cycle.py: its variants change what their labels say and nothing
else; its table has one row per set. No rollouts."""

import numpy as np
import pytest
from _helpers import load_experiment

from mjx_rider import model as M
from mjx_rider import params as rp


@pytest.fixture(scope="module")
def blc():
    return load_experiment("braking_limit_cycle")


def _changed(a: rp.RiderParams, b: rp.RiderParams) -> set:
    return {f for f in rp.RiderParams._fields
            if not all(np.array_equal(np.asarray(x), np.asarray(y))
                       for x, y in zip(np.atleast_1d(getattr(a, f)), np.atleast_1d(getattr(b, f)),
                                       strict=True))}


def test_each_variant_changes_only_what_its_label_names(blc):
    base = rp.default_params()
    sets = blc.variants(base, "base")
    assert sets["base"] is base
    want = {"roll kp x 0.5": {"roll"}, "roll PID off": {"roll"}, "extensor ki x 0.5": {"extensor"},
            "tau_deact = tau_act": {"tau_deact"}, "tau_act = tau_deact": {"tau_act"},
            "tau_d 0": {"tau_d"}, "tau_d x 2": {"tau_d"}, "roller tone +0.05": {"cocontraction"}}
    for suffix, fields in want.items():
        assert _changed(base, sets[f"base, {suffix}"]) == fields, suffix
    assert float(sets["base, tau_deact = tau_act"].tau_deact) == float(base.tau_act)
    assert float(sets["base, tau_d 0"].tau_d) == 0.0
    toned = sets["base, roller tone +0.05"]
    tone = np.asarray(toned.cocontraction) - np.asarray(base.cocontraction)
    rollers = [M.GROUPS.index("roll_flex"), M.GROUPS.index("roll_ext")]
    np.testing.assert_allclose(tone[rollers], 0.05, rtol=1e-6)
    assert np.count_nonzero(tone) == 2
    assert float(sets["base, roll kp x 0.5"].roll.kp) == pytest.approx(0.5 * float(base.roll.kp))


def test_markdown_has_a_row_per_set(blc):
    rows = [{"set": "a", "roll p-p (deg)": 0.2}, {"set": "b", "roll p-p (deg)": 0.0}]
    lines = blc.markdown(rows).splitlines()
    assert lines[0] == "| set | roll p-p (deg) |" and len(lines) == 4
    assert lines[2] == "| a | 0.200 |" and lines[3] == "| b | 0.000 |"
