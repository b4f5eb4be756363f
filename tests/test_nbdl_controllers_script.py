"""experiments/nbdl_fit/controllers.py, the tuning bases of issue 10, read back from the files it
writes: each variant keeps the fitted neck and changes only its controller (the paper's: no
delay, no boost, the paper's groups; recruit: the fitted recruitment kept; physio: all kept),
and ``--roll`` replaces the roll PID alone, ``--activation`` the activation time constants alone."""

import numpy as np
import pytest
from _helpers import load_experiment

from mjx_rider import params as rp


def _fitted():
    return rp.default_params(
        delay=0.03, reflex_boost=4.0, tau_act=0.012,
        roll=rp.PID(np.float32(2.4), np.float32(0.27), np.float32(0.059)),
        recruit=np.array([[0, 0, 0.3, 0, 0], [0, 0, 0, 0.25, 0.9]], np.float32))


@pytest.mark.parametrize("variant", ["paper", "recruit", "physio"])
def test_each_variant_changes_only_its_controller_and_roll_replaces_the_roll_pid(tmp_path,
                                                                                 variant):
    mod = load_experiment("nbdl_fit/controllers")
    fit = tmp_path / "fit.json"
    rp.save(fit, _fitted())
    for roll in (None, "default"):
        out = tmp_path / f"{variant}_{roll}.json"
        argv = [str(fit), variant, str(out)] + (["--roll", roll] if roll else [])
        assert mod.main(argv) == 0
        got, want = rp.load(out), _fitted()
        changed = {"paper": {"delay", "reflex_boost", "recruit"},
                   "recruit": {"delay", "reflex_boost"}, "physio": set()}[variant]
        if roll:
            changed = changed | {"roll"}
            np.testing.assert_allclose(np.asarray(got.roll), np.asarray(rp.default_params().roll))
        for k in want._fields:
            a, b = np.asarray(getattr(got, k)), np.asarray(getattr(want, k))
            if k in changed:
                assert not np.allclose(a, b), k
            else:
                np.testing.assert_allclose(a, b, err_msg=k)
        if variant != "physio":
            assert float(got.delay) == 0 and float(got.reflex_boost) == 0
        if variant == "paper":
            assert not np.asarray(got.recruit).any()


def test_activation_option_replaces_only_the_time_constants_and_names_a_bad_value(tmp_path,
                                                                                 capsys):
    mod = load_experiment("nbdl_fit/controllers")
    fit = tmp_path / "fit.json"
    rp.save(fit, _fitted())
    out = tmp_path / "paper.json"
    assert mod.main([str(fit), "paper", str(out), "--activation", "0.01,0.04"]) == 0
    got, ref = rp.load(out), mod.controller(_fitted(), "paper")
    assert float(got.tau_act) == pytest.approx(0.01) and float(got.tau_deact) == pytest.approx(0.04)
    for k in ref._fields:
        if k not in ("tau_act", "tau_deact"):
            np.testing.assert_allclose(np.asarray(getattr(got, k)), np.asarray(getattr(ref, k)),
                                       err_msg=k)
    for bad in ("0.01", "0.01,x", "0.01,-0.04"):
        with pytest.raises(SystemExit):
            mod.main([str(fit), "paper", str(tmp_path / "bad.json"), "--activation", bad])
        assert repr(bad) in capsys.readouterr().err
