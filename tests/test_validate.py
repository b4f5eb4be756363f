"""``mjx-rider validate --quick`` end to end: it writes its table (Markdown + JSON) and figures
atomically, every row names its target and source, and the parameter-free calibration rows
(strength, passive range of motion, passive yaw response) and the stability rows pass for the
shipped model. The NBDL rows appear when the data are there (``shared/data/nbdl``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjx_rider.validation import default_nbdl_dir
from tuning import cli


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate") / "v"
    assert cli.main(["validate", "--quick", "--out", str(out)]) == 0
    return out


def _outputs(t, head=None, activation=None, activation_side=None):
    """A synthetic run's Outputs over scenario times ``t``: the given series, zeros elsewhere."""
    from mjx_rider.model import GROUPS
    from mjx_rider.rollout import Outputs

    n, z = len(t), np.zeros
    return Outputs(t=t - t[0], head=z((n, 3)) if head is None else head, t1=z((n, 2)),
                   neck_angles=z((n, 6)),
                   activation=z((n, len(GROUPS))) if activation is None else activation,
                   activation_side=z((n, 2)) if activation_side is None else activation_side,
                   forces=z((n, 0)), qpos=z((n, 0)), muscle_activation=z((n, 0)),
                   vehicle_error=z(n))


def test_writes_table_json_and_figures(result):
    names = {p.name for p in result.iterdir()}
    assert {"validation.md", "validation.json", "strength.png", "passive_rom.png",
            "passive_yaw_response.png", "pulses.png", "paper_scenarios.png"} <= names
    assert not [p for p in result.parent.iterdir() if p.name.startswith(".v.partial")]
    md = (result / "validation.md").read_text()
    assert "| case | quantity | params | model | target | rating | pass | source |" in md
    doc = json.loads((result / "validation.json").read_text())
    assert doc["meta"]["quick"] is True and doc["meta"]["environment"]["devices"]["x64"]
    rows = doc["rows"]
    assert all(r["target"] and r["source"] for r in rows)
    assert {r["passed"] for r in rows} <= {True, False, None}
    # every row of the main table has its 8 cells (a "|" inside a cell would split it)
    table = md[md.index("| case |"):].split("\n\n")[0].splitlines()
    assert all(line.count("|") == 9 for line in table), [x for x in table if x.count("|") != 9]
    # the table's pass marks are the JSON's
    assert md.count("| PASS |") == sum(r["passed"] is True for r in rows)
    assert md.count("| FAIL |") == sum(r["passed"] is False for r in rows)


def test_calibration_and_stability_rows_pass(result):
    rows = json.loads((result / "validation.json").read_text())["rows"]
    by_case = {}
    for r in rows:
        by_case.setdefault(r["case"], []).append(r)
    for case in ("strength", "passive ROM", "passive dynamics", "stability"):
        rated = [r for r in by_case[case] if r["passed"] is not None]
        assert rated and all(r["passed"] for r in rated), [r for r in rated if not r["passed"]]
    assert len([r for r in by_case["strength"] if r["passed"] is not None]) == 4
    assert len(by_case["passive ROM"]) == 3


@pytest.mark.skipif(default_nbdl_dir() is None, reason="NBDL data not available")
def test_nbdl_rows_and_figure(result):
    doc = json.loads((result / "validation.json").read_text())
    cases = {r["case"] for r in doc["rows"]}
    assert {"NBDL 8g frontal (1 runs)", "NBDL 12g frontal (1 runs)"} <= cases
    assert (result / "nbdl_head_pitch.png").exists()
    for run in doc["details"]["nbdl"].values():
        assert 0.0 <= run["iso18571"] <= 1.0 and run["peak_deg"] > 20.0
        assert abs(run["onset_pitch_deg"]) < 45.0  # the head sits upright-ish before onset


def test_ripple_reads_rest_and_each_phase_end():
    """The smoothness row's number on a synthetic run: a 10 Hz swing of 0.08 p-p in the last
    0.5 s of one phase, 0.03 at rest before the event, the rest still -> 0.08 there; a swing
    early in a phase (not its steady end) does not count."""
    from dataclasses import replace

    import numpy as np

    from mjx_rider import scenarios as sc
    from mjx_rider.model import GROUPS
    from mjx_rider.validation import cases
    from mjx_rider.validation.dynamics import Run

    dt = 0.01
    t = np.arange(-1.0, 4.0, dt)  # scenario time; lead-in 1 s
    scen = replace(sc.braking(0.001, 0.2), t=t,
                   phases=((0.0, 2.0, "braking"), (2.0, 4.0, "at rest")))
    n = len(t)
    act = np.full((n, len(GROUPS)), 0.2)
    side = np.full((n, 2), 0.1)
    swing = lambda amp: amp / 2 * np.sin(2 * np.pi * 10 * t + 0.3)  # noqa: E731
    act[(t >= -0.5) & (t < 0), 1] += swing(0.03)[(t >= -0.5) & (t < 0)]
    act[(t >= 0.2) & (t < 1.0), 0] += swing(0.5)[(t >= 0.2) & (t < 1.0)]  # not steady: ignored
    sel = (t >= 3.5) & (t < 4.0)
    side[sel, 0] += swing(0.08)[sel]
    out = _outputs(t, activation=act, activation_side=side)
    v, where = cases.ripple(Run(scen, out, 0, -1))
    assert v == pytest.approx(0.08, rel=0.03) and where == "at rest, roll_left"
    still = side.copy()
    still[sel, 0] = 0.1
    v, where = cases.ripple(Run(scen, out._replace(activation_side=still), 0, -1))
    assert v == pytest.approx(0.03, rel=0.05) and where == "at rest before, extensor"
    raw, swing_row = cases.smoothness_rows([Run(scen, out, 0, -1)], "default")
    assert raw.passed is False and raw.target == "<= 0.05"
    assert swing_row.passed is False and "straight line" in swing_row.quantity
    # a drift in the steady end of a phase: the ripple counts it, the oscillation does not
    drifting = side.copy()
    drifting[sel, 0] = 0.34 - 0.18 * (t[sel] - 3.5)  # 0.34 -> 0.25, no swing
    run = Run(scen, out._replace(activation_side=drifting), 0, -1)
    v, where = cases.ripple(run)
    assert v == pytest.approx(0.09, rel=0.03) and where == "at rest, roll_left"
    v, where = cases.oscillation(run)
    assert 0.03 <= v <= 0.036 and where == "at rest before, extensor"  # the 0.03 swing
    raw, swing_row = cases.smoothness_rows([run], "default")
    assert raw.passed is False and swing_row.passed is True


def test_nbdl_metrics_compare_changes_from_onset():
    """The volunteers' curves are zeroed at sled onset: a model head that sits at 12 deg and
    then moves exactly like the volunteer rates ISO 1, RMS 0, with the volunteer's peak."""
    from dataclasses import replace
    from pathlib import Path

    import numpy as np

    from mjx_rider import scenarios as sc
    from mjx_rider.validation.dynamics import NBDLRun, Run, nbdl_metrics

    dt = 0.001
    t = np.arange(-0.5, 0.3, dt)  # scenario time, 0.5 s lead-in
    tm = np.arange(0.0, 0.3, dt)
    meas = 70.0 * np.sin(np.pi * np.clip(tm / 0.42, 0, 1)) ** 2  # peak 70 deg at 0.21 s
    pitch = np.full(len(t), 12.0)
    pitch[t >= -1e-9] += meas
    n = len(t)
    out = _outputs(t, head=np.stack([pitch, np.zeros(n), np.zeros(n)], 1))
    scen = replace(sc.braking(dt, 0.2), t=t, phases=())
    r = nbdl_metrics(Run(scen, out, 0, -1), NBDLRun("x", "8g", Path("x.csv"), tm, meas))
    assert r["onset_pitch_deg"] == pytest.approx(12.0)
    assert r["peak_deg"] == pytest.approx(70.0, abs=1e-3)
    assert r["peak_time_s"] == pytest.approx(0.21, abs=1.5e-3)
    assert r["iso18571"] == pytest.approx(1.0, abs=1e-6) and r["rms_deg"] < 1e-9


def test_nbdl_onset_row_flags_a_head_that_starts_bent():
    """The peak and ISO rows compare changes from onset; the onset row rates the model head's
    absolute pitch there against the volunteers' upright start (+-5 deg): a run that starts
    8.3 deg flexed (the 2026-12-15 fit's head, caught mid-oscillation) fails it."""
    from mjx_rider.validation import cases

    def run(onset):
        return {"severity": "8g", "peak_deg": 80.0, "peak_time_s": 0.21, "iso18571": 0.8,
                "onset_pitch_deg": onset}

    def onset_row(per_run):
        (row,) = [r for r in cases.nbdl_rows(per_run, "default") if "onset" in r.quantity]
        return row

    bent = onset_row({"a": run(0.2), "b": run(8.3)})
    assert bent.passed is False and bent.rating == "every run in range (1/2)"
    assert bent.value == "4.2 (0.2..8.3)" and bent.target == "-5 .. 5"
    assert onset_row({"a": run(0.2), "b": run(-4.9)}).passed is True


@pytest.mark.parametrize("name", ["sled", "circle", "braking_0.2g", "braking_0.4g"])
def test_steady_windows_hold_a_constant_input(name):
    """The smoothness rows rate the last 0.5 s of each phase as steady: the prescribed
    acceleration (its magnitude: the circle's vector turns) must not change there. The braking
    sleds' release ramp (the last 50 ms of the braking) once sat inside the braking phase, so its
    transient was rated as a 0.058 ripple."""
    from mjx_rider import scenarios as sc
    from mjx_rider.validation import cases

    s = sc.get(name, 0.001)
    windows = cases.steady_windows(s)
    assert len(windows) >= 2
    for a, b, label in windows:
        sel = (s.t >= max(a, b - 0.5) - 1e-9) & (s.t < b - 1e-9)  # what ripple() rates
        acc = np.linalg.norm(s.veh_acc[sel, :3], axis=1)
        assert np.ptp(acc) < 1e-9, (name, label, a, b, np.ptp(acc))


def test_step_convergence_rows(result):
    """Every parameter set gets the step-convergence case, and both are converged at the
    model's step (period-2 content <= 0.05 deg, head pitch within 0.5 deg RMS of the dt / 4
    rollout): the passive neck has no muscle damping to chatter, and the active one takes its
    muscles' force-velocity term implicitly (with it explicit, the full case read 0.935 deg
    of atlas-yaw chatter and 34.7 deg RMS, 2026-12-24); the details carry every joint's value."""
    doc = json.loads((result / "validation.json").read_text())
    conv = [r for r in doc["rows"] if r["case"] == "step convergence: 1 g sled step"]
    assert sorted(r["params"] for r in conv) == ["default", "default", "passive", "passive"]
    assert all(r["passed"] for r in conv), [r for r in conv if not r["passed"]]
    det = doc["details"]["step_convergence"]
    assert set(det) == {"default", "passive"}
    assert len(det["passive"]["period_two_deg"]) == 6
    assert det["passive"]["fine_dt"] == pytest.approx(0.00025)
    worst = max(det["default"]["period_two_deg"].values())
    row = next(r for r in conv if r["params"] == "default" and "period-2" in r["quantity"])
    assert row["value"] == pytest.approx(worst) and row["passed"] == (worst <= 0.05)


@pytest.mark.skipif(default_nbdl_dir() is None, reason="NBDL data not available")
def test_fitted_rows_rate_the_nbdl_fit_on_the_impacts_only(result):
    """A plain ``validate`` also rates ``fitted_params()`` (the NBDL fit's own reflex) on the
    NBDL runs and the T1 pulses, not on the paper's scenarios; the JSON records the set, and its
    NBDL peaks are its own, not the default's."""
    from mjx_rider import params as rp

    doc = json.loads((result / "validation.json").read_text())
    fitted = [r for r in doc["rows"] if r["params"] == "fitted"]
    assert {r["case"] for r in fitted} == {"NBDL 8g frontal (1 runs)",
                                          "NBDL 12g frontal (1 runs)", "stability"}
    stab = {r["quantity"].split(":")[0] for r in fitted if r["case"] == "stability"}
    assert stab == {"NBDL runs", "T1 half-sine pulses"}
    assert doc["meta"]["fitted"] == json.loads(json.dumps(rp.to_dict(rp.fitted_params())))
    nb = doc["details"]["nbdl"]
    for name in {k.rsplit(" ", 1)[0] for k in nb}:
        assert nb[f"{name} fitted"]["peak_deg"] != pytest.approx(nb[f"{name} default"]["peak_deg"])
    assert "`fitted` (the NBDL runs and the T1 pulses only)" in (
        result / "validation.md").read_text()


def test_fitted_option_resolves_the_set(tmp_path):
    """``validate --fitted``: unset, the shipped fit only for the shipped rider with its own
    defaults; ``none``: no rows; a file: that file's parameters; a bad file: an InputError
    that names it."""
    from mjx_rider import params as rp
    from mjx_rider.cli import fitted_set
    from mjx_rider.csvio import InputError

    p, src = fitted_set(None, None, "rider")
    assert src == "fitted_params()"
    assert float(p.reflex_boost) == float(rp.fitted_params().reflex_boost) > 0
    assert fitted_set(None, "x.json", "rider") == (None, None)
    assert fitted_set(None, None, "rider_helmet") == (None, None)
    assert fitted_set("none", None, "rider") == (None, None)
    f = tmp_path / "fit.json"
    rp.save(f, rp.default_params(delay=0.031))
    p, src = fitted_set(str(f), "x.json", "rider")
    assert src == str(f) and float(p.delay) == pytest.approx(0.031)
    with pytest.raises(InputError, match=r"missing\.json"):
        fitted_set(str(tmp_path / "missing.json"), None, "rider")


def test_passive_set_keeps_the_given_plant():
    """The passive rows of ``validate --params X`` run X's own plant: ``passive_params()`` with
    X's plant fields, the chin-chest contact and helmet included (until 2026-12-24 only the
    passive scales and strength were carried over, so a file's passive rows ran with the code's
    default chin contact)."""
    import jax

    from mjx_rider import params as rp
    from mjx_rider.validation import _parameter_sets

    plant = dict(chin_gap=0.03, chin_stiffness=1e5, helmet_mass=1.2, muscle_vmax=4.0,
                 passive_stiffness=np.array([1.2, 1.0, 0.9, 1.0]), passive_damping=1.5,
                 strength=np.array([0.9, 1.0, 1.0, 1.1, 0.8]))
    given = rp.default_params(delay=0.03, **plant)
    sets = _parameter_sets(given)
    want = rp.passive_params(delay=0.03, **plant)
    got = sets["passive"]
    for name, a, b in zip(got._fields, got, want, strict=True):
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, err_msg=name)
    assert sets["default"] is given
    with pytest.raises(AssertionError):  # the default's chin would fail it
        np.testing.assert_allclose(np.asarray(got.chin_gap),
                                   np.asarray(rp.passive_params().chin_gap))


def test_rest_row_reports_the_held_activation():
    """The rest row on a synthetic run: each group's mean over the last 0.5 s of the lead-in,
    the largest as the value, rated against 0.08 (resting EMG); a run without a lead-in gives
    no row."""
    from dataclasses import replace

    import numpy as np

    from mjx_rider import scenarios as sc
    from mjx_rider.model import GROUPS
    from mjx_rider.validation import cases
    from mjx_rider.validation.dynamics import Run

    dt = 0.01
    t = np.arange(-1.0, 2.0, dt)
    scen = replace(sc.braking(0.001, 0.2), t=t, phases=((0.0, 2.0, "braking"),))
    n = len(t)
    act = np.zeros((n, len(GROUPS)))
    act[:, 0] = np.where(t < -0.5, 0.9, 0.3)  # settles to 0.3 over the rated window
    act[:, 1] = 0.1
    act[t >= 0, 0] = 1.0  # the event: not rated
    out = _outputs(t, activation=act)
    (row,) = cases.rest_rows([Run(scen, out, 0, -1)], "default")
    assert row.passed is False and row.value == pytest.approx(0.3, abs=0.02)
    assert "flexor 0.30" in row.quantity and "extensor 0.100" in row.quantity
    act[:, 0] = np.where(t < 0, 0.06, 1.0)  # within seated volunteers' resting EMG (<= 0.08)
    (row,) = cases.rest_rows([Run(scen, _outputs(t, activation=act), 0, -1)], "default")
    assert row.passed is False and row.value == pytest.approx(0.1)  # the extensor: above
    act[:, 1] = 0.05
    (row,) = cases.rest_rows([Run(scen, _outputs(t, activation=act), 0, -1)], "default")
    assert row.passed is True and row.value == pytest.approx(0.06)
    no_lead = replace(scen, t=t[t >= 0])
    assert cases.rest_rows([Run(no_lead, out, 0, -1)], "default") == []
