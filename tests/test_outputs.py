"""What users read: every file `mjx-rider simulate` writes comes from one table of named
columns, a name means the same array everywhere, and the numbers mean what their names say.

Oracles: the files themselves (CSV vs NPZ vs summary vs the figure's lines), NumPy
re-computations of the summary metrics from the CSV, and kinematics: in the passive sled the
motion is planar (all pitch hinges parallel, the vehicle does not pitch), so the absolute head
pitch must equal T1 pitch + lumped neck pitch + lumped head pitch (the bug this guards against:
the CSV's head_pitch_deg once held the skull *joint* angle).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjx_rider import plots, series
from mjx_rider.csvio import read_table
from mjx_rider.motion_formats import G0
from tuning import cli

DURATION = "1.6"  # the golden simulate case's length: one compiled shape for both




@pytest.fixture(scope="module")
def sled_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "sled"
    assert cli.main(["simulate", "--scenario", "sled", "--duration", DURATION, "--out",
                     str(out)]) == 0
    return out


def _csv(path):
    """(header, {name: column}) of a simulate CSV, read with csvio's own parser."""
    lines = path.read_text().splitlines()
    header = next(ln for ln in lines if not ln.startswith("#")).split(",")
    from mjx_rider.csvio import ColumnSpec

    tab = read_table(path, {h: ColumnSpec("") for h in header})
    return header, tab


def test_names_unique_and_same_array_in_csv_npz(sled_run):
    for run in ("active", "passive"):
        header, tab = _csv(sled_run / f"{run}.csv")
        assert len(header) == len(set(header)), "duplicate CSV column names"
        with np.load(sled_run / f"{run}.npz") as z:
            npz = {k: np.asarray(z[k]) for k in z.files}
        assert set(header) <= set(npz), set(header) - set(npz)
        for name in header:  # CSV written with 7 significant digits
            np.testing.assert_allclose(tab[name], npz[name], rtol=2e-6, atol=1e-6,
                                       err_msg=f"{run}: {name}")
        assert tab.meta["run"] == run and tab.meta["status"] == "ok"
        assert tab.meta["scenario"] == "sled"


def test_head_pitch_column_is_the_absolute_head_angle(sled_run):
    _, tab = _csv(sled_run / "passive.csv")
    # nearly planar (HYOID's left and right muscles are not exact mirror images: < 1 deg of
    # roll), so the chain sum holds to second order in the small roll and yaw
    assert np.max(np.abs(tab["head_roll_deg"])) < 1.0
    chain = tab["t1_pitch_deg"] + tab["joint_neck_pitch_deg"] + tab["joint_head_pitch_deg"]
    np.testing.assert_allclose(tab["head_pitch_deg"], chain, atol=0.02)
    assert np.max(np.abs(tab["head_pitch_deg"])) > 10  # the sled does move the head
    assert np.max(np.abs(tab["head_pitch_deg"] - tab["joint_head_pitch_deg"])) > 5


def test_summary_metrics_recomputed_from_the_csv(sled_run):
    summary = json.loads((sled_run / "summary.json").read_text())
    for run in ("active", "passive"):
        _, tab = _csv(sled_run / f"{run}.csv")
        s = summary[run]
        ev = tab["time_s"] >= -1e-9
        p, r = tab["head_pitch_deg"][ev], tab["head_roll_deg"][ev]
        t = tab["time_s"][ev]
        tol = {"rel": 1e-5, "abs": 1e-5}
        assert s["peak_pitch_deg"] == pytest.approx(np.max(np.abs(p)), **tol)
        assert s["pitch_max_deg"] == pytest.approx(np.max(p), **tol)
        assert s["pitch_min_deg"] == pytest.approx(np.min(p), **tol)
        assert s["pitch_min_time_s"] == pytest.approx(t[np.argmin(p)], abs=1e-6)
        assert s["peak_tilt_deg"] == pytest.approx(np.max(np.hypot(p, r)), **tol)
        assert s["peak_t1_pitch_deg"] == pytest.approx(np.max(np.abs(tab["t1_pitch_deg"][ev])),
                                                       **tol)
        last = ev & (tab["time_s"] >= tab["time_s"][-1] - 0.5 + 1e-9)
        for c in ("flexor", "extensor", "roll_flex", "roll_ext", "yaw", "roll_left",
                  "roll_right"):
            a = tab[f"act_{c}"]
            assert s["peak_activation"][c] == pytest.approx(np.max(a[ev]), **tol)
            assert s["steady_activation"][c] == pytest.approx(np.mean(a[last]), **tol)
            assert s["ripple_activation"][c] == pytest.approx(np.ptp(a[last]), **tol)
        for name in ("input_ax_mps2", "input_ay_mps2"):
            assert s["input_peak_abs"][name] == pytest.approx(np.max(np.abs(tab[name][ev])),
                                                              **tol)
        assert s["input_peak_abs"]["input_ax_mps2"] == pytest.approx(1.7 * G0, rel=1e-6)
        assert [ph["label"] for ph in s["phases"]] == ["+1.7 g"]


def test_every_plotted_line_is_a_table_column_with_summary_keys(sled_run, tmp_path):
    """The figure draws table columns (by name), and each plotted quantity has summary keys."""
    summary = json.loads((sled_run / "summary.json").read_text())
    tables = {}
    for run in ("active", "passive"):
        header, tab = _csv(sled_run / f"{run}.csv")
        tables[run] = {h: series.Column(tab[h], "", h) for h in header}
    from mjx_rider import scenarios as sc
    from mjx_rider.model import load

    scen = sc.get("sled", load().dt).truncated(float(DURATION))
    drawn = plots.plot_run(tmp_path / "fig.png", tables, scen)
    assert (tmp_path / "fig.png").read_bytes()[:4] == b"\x89PNG"
    assert any(g.startswith("passive:") for g in drawn)
    keys = {"head_pitch_deg": "pitch_max_deg", "head_roll_deg": "roll_max_deg",
            "t1_pitch_deg": "peak_t1_pitch_deg", "t1_roll_deg": "peak_t1_roll_deg"}
    for gid, y in drawn.items():
        run, col = gid.split(":")
        np.testing.assert_array_equal(y, tables[run][col].values)
        s = summary[run]
        if col.startswith("act_"):
            assert col[4:] in s["peak_activation"] and col[4:] in s["steady_activation"]
        elif col.startswith("input_"):
            assert col in s["input_peak_abs"]
        else:
            assert keys[col] in s, col


def test_series_refuses_a_name_defined_twice(monkeypatch):
    monkeypatch.setattr(series, "NECK_DOFS", ("head_pitch",) * 6)  # a clash, on purpose
    from mjx_rider.rollout import Outputs

    n = 3
    out = Outputs(np.arange(n) * 0.02, np.zeros((n, 3)), np.zeros((n, 2)), np.zeros((n, 6)),
                  np.zeros((n, 5)), np.zeros((n, 2)), np.zeros((n, 0)), np.zeros((n, 0)),
                  np.zeros((n, 0)), np.zeros(n))
    with pytest.raises(ValueError, match="defined twice"):
        series.table(out.t, out)
