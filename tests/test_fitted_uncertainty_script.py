"""experiments/nbdl_fit/fitted_uncertainty.py: which runs it reads (the fit's fitted ones, never
an NBDL 15 g run), and its table's states against the arrays it is given."""

import json

import numpy as np
import pytest
from _helpers import load_experiment

from mjx_rider import params as rp
from tuning.spec import Free, ParamSpec
from tuning.uncertainty import BoundedCurvature


def test_reads_the_fitted_runs_of_the_shipped_fit_only():
    mod = load_experiment("nbdl_fit/fitted_uncertainty")
    fit = json.loads(mod.FIT.read_text())
    paths = mod._fit_trials(fit, mod.FIT)
    fitted = [t["name"] for t in fit["trials"] if t["role"] == "fit"]
    held = [t["name"] for t in fit["trials"] if t["role"] != "fit"]
    assert [p.stem for p in paths] == fitted and len(fitted) == 14 and len(held) == 6
    assert all(p.is_file() and "15g" not in p.name for p in paths)


def test_an_nbdl_15g_run_stops_it_with_the_file_and_run_named(tmp_path):
    mod = load_experiment("nbdl_fit/fitted_uncertainty")
    path = tmp_path / "result.json"
    fit = {"trials": [{"name": "nbdl_8g_frontal_1587", "role": "fit"},
                      {"name": "nbdl_15g_frontal_1700", "role": "fit"}]}
    with pytest.raises(SystemExit, match=r"result\.json: trial nbdl_15g_frontal_1700 .*15 g"):
        mod._fit_trials(fit, path)


def test_table_states_follow_the_arrays():
    mod = load_experiment("nbdl_fit/fitted_uncertainty")
    spec = ParamSpec((Free("flexor.kp", 0.5, 50.0, log=True), Free("delay", 0.025, 0.11),
                      Free("tau_act", 0.005, 0.05)), base=rp.default_params())
    nan = np.nan
    bc = BoundedCurvature(
        values=np.array([2.0, 0.025, 0.05]), at_bound=np.array([0, -1, 1]),
        std=np.array([0.25, nan, nan]), std_ar1=np.array([2.5, nan, nan]),
        corr=np.full((3, 3), nan), slope=np.array([0.1, 5.0, 3.0]),
        pushes=np.array([False, True, False]), rms=1.0, rho=0.5, n_points=10, n_eff=3.3,
        eigvals=np.array([1.0]), rollouts=5)
    rows = mod._table(spec, bc, list(spec.names)).splitlines()[2:]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    assert [c[3] for c in cells] == ["inside", "on its lower bound", "on its upper bound"]
    assert cells[0][4:6] == ["0.25", "2.5"] and cells[0][7] == "-"
    assert cells[1][4] == "-" and cells[1][7] == "yes" and cells[2][7] == "no"


def test_bound_costs_move_each_pushed_bound_outward_by_a_tenth():
    mod = load_experiment("nbdl_fit/fitted_uncertainty")
    spec = ParamSpec((Free("delay", 0.025, 0.11), Free("tau_act", 0.005, 0.05, log=True),
                      Free("flexor.kp", 0.5, 50.0, log=True)), base=rp.default_params())
    nan = np.nan
    bc = BoundedCurvature(
        values=np.array([0.025, 0.05, 50.0]), at_bound=np.array([-1, 1, 1]),
        std=np.full(3, nan), std_ar1=np.full(3, nan), corr=np.full((3, 3), nan),
        slope=np.array([1000.0, -20.0, 0.5]), pushes=np.array([True, True, False]), rms=3.0,
        rho=0.5, n_points=10, n_eff=3.3, eigvals=np.zeros(0), rollouts=4)
    costs = mod.bound_costs(spec, bc)
    assert [c["name"] for c in costs] == ["delay", "tau_act"]  # kp is not pushed
    assert costs[0]["moved"] == pytest.approx(0.025 - 0.0085)
    assert costs[0]["d_mse"] == pytest.approx(1000.0 * -0.0085)
    assert costs[1]["moved"] == pytest.approx(0.05 * 10 ** 0.1)  # a tenth of a decade up
    assert costs[1]["d_mse"] == pytest.approx(-20.0 * 0.05 * (10 ** 0.1 - 1))
    text = mod._costs_text(costs, 3.0, 0.1)
    tot = costs[0]["d_mse"] + costs[1]["d_mse"]
    assert f"| all together | | | {tot:+.3g} | {np.sqrt(9.0 + tot):.3f} |" in text
