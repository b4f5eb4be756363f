"""experiments/identifiability.py's bookkeeping: the bounds around the truth (``--bounds truth``)
and the wall time to a target loss read from a search's history.csv. No rollouts."""

import csv

import numpy as np
import pytest
from _helpers import load_experiment

from tuning.spec import ParamSpec


@pytest.fixture(scope="module")
def ident():
    return load_experiment("identifiability")


def test_bounds_around_put_the_truth_mid_range(ident):
    from mjx_rider import params as rp

    truth = ident.truth_params(0.005, "one")
    base = ParamSpec(ident.free_entries("one"), base=truth)
    true = np.asarray(base.values(truth), np.float64)
    moved = ParamSpec(ident.bounds_around(base.free, true), base=truth)
    # the fit's coordinate: u = sigmoid(z) is the truth's place in the mapped range
    u = 1.0 / (1.0 + np.exp(-np.asarray(moved.from_params(truth), np.float64)))
    for e, ui, t in zip(moved.free, u, true, strict=True):
        if e.name == "delay":
            assert (e.lo, e.hi) == (0.0, 0.12)  # physiological range kept
        elif e.log:
            assert e.lo == pytest.approx(t / ident.AROUND_LOG)
            assert ui == pytest.approx(0.5, abs=1e-6)
        else:
            assert e.hi == pytest.approx(t * ident.AROUND_LIN)
            assert ui == pytest.approx(1.0 / ident.AROUND_LIN, abs=1e-6)
    assert rp.to_dict(truth)  # the truth is a plain parameter set


def test_time_to_loss_reads_the_first_row_below_target(ident, tmp_path):
    path = tmp_path / "history.csv"
    rows = [(0, 1.0, 1.0, 2.5), (1, 0.9, 0.7, 3.5), (2, 0.95, 0.7, 4.5), (3, 0.4, 0.4, 5.0)]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "best", "best_so_far", "elapsed_s"])
        w.writerows(rows)
    assert ident.time_to_loss(path, 0.7, offset=2.0) == pytest.approx(5.5)
    assert ident.time_to_loss(path, 0.4, offset=0.0) == pytest.approx(5.0)
    assert ident.time_to_loss(path, 0.1, offset=0.0) is None
