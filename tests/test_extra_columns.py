"""Columns a file carries beyond its format: kept (trials) or ignored (scenarios) with a note
naming the file and the columns; a near miss of a known name stays an error that names it.

Host side (no rollout is compiled), except the last test, which runs ``mjx-rider`` in a
subprocess up to a bad-input exit (it stops before compiling).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_rider import measured_scenarios, motion_formats
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError, write_table
from tuning import prepare
from tuning.trials import Trial, load_trial, write_trial

DT = 1e-3
N = 301  # rows, 1 kHz: 0.3 s


def _file(tmp_path: Path, header: str, meta: str = "", name: str = "run.csv", value="0") -> Path:
    cols = header.split(",")
    rows = "".join(
        ",".join([f"{k * 1e-3:.3f}"] + [value] * (len(cols) - 1)) + "\n" for k in range(N)
    )
    p = tmp_path / name
    p.write_text(meta + header + "\n" + rows, encoding="utf-8")
    return p


def _error(fn, *args) -> InputError:
    with pytest.raises(InputError) as info:
        fn(*args)
    assert type(info.value) is InputError and "\n" not in str(info.value)
    return info.value


T1 = "time_s,t1_ax_mps2,t1_az_mps2,t1_pitch_deg"


# ---- motion (scenario) files ----------------------------------------------------------------


def test_a_trial_file_simulates_as_its_input(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    p = _file(tmp_path, "time_s,sled_ax_mps2,head_pitch_deg,head_roll_deg", name="trial.csv")
    s = sc.get(str(p), DT)
    assert (
        s.description == "sled pulse from trial.csv (columns not used: head_pitch_deg, "
        "head_roll_deg)"
    )
    assert [r.getMessage() for r in caplog.records] == [
        f"{p}: note: column(s) head_pitch_deg, head_roll_deg ignored for the scenario (not "
        "sled pulse input)"
    ]
    table = motion_formats.load_sled_pulse(p)
    assert list(table.columns) == ["time_s", "sled_ax_mps2", "head_pitch_deg", "head_roll_deg"]
    assert table.units["head_roll_deg"] == "deg"


def test_unrelated_column_is_ignored_with_a_note(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    p = _file(tmp_path, T1 + ",neck_force_n")
    s = sc.get(str(p), DT)
    assert s.description.endswith("(columns not used: neck_force_n)")
    assert "run.csv: note: column(s) neck_force_n ignored" in caplog.text
    assert motion_formats.load_t1_motion(p).units["neck_force_n"] == motion_formats.EXTRA_UNIT
    # no extra column: no note, the description as before
    caplog.clear()
    assert sc.get(str(_file(tmp_path, T1, name="plain.csv")), DT).description == (
        "T1 motion from plain.csv"
    )
    assert caplog.records == []


@pytest.mark.parametrize(
    ("cell", "near"),
    [
        ("head_pich_deg", "head_pitch_deg"),
        ("t1_roll", "t1_roll_deg"),
        ("t1_ay_mps", "t1_ay_mps2"),
        ("head_y_disp_mm", "head_z_disp_mm"),
    ],
)
def test_near_miss_is_an_error_naming_the_known_column(tmp_path, cell, near):
    p = _file(tmp_path, T1 + "," + cell)
    for reader in (lambda q: sc.get(str(q), DT), motion_formats.load_t1_motion):
        err = _error(reader, p)
        msg = str(err)
        assert msg.startswith(f"{p}, row 1, column '{cell}': unknown column; "), msg
        assert f"did you mean '{near}'?" in msg and "known T1 motion columns" in msg
        assert f"'# extra_columns: {cell}'" in msg
        assert (err.row, err.column, err.value) == (1, cell, cell)


def test_declared_extra_column_is_kept(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    meta = "# extra_columns: head_y_disp_mm, sled_ax_mps2\n"
    p = _file(tmp_path, T1 + ",head_y_disp_mm,sled_ax_mps2", meta=meta)
    s = sc.get(str(p), DT)
    assert s.description.endswith("(columns not used: head_y_disp_mm, sled_ax_mps2)")
    assert motion_formats.load_t1_motion(p).meta["extra_columns"] == (
        "head_y_disp_mm, sled_ax_mps2"
    )


def test_column_of_another_format_is_an_error(tmp_path):
    p = _file(tmp_path, T1 + ",sled_ax_mps2")
    err = _error(motion_formats.load_t1_motion, p)
    assert "column 'sled_ax_mps2': a column of the sled pulse format in a T1 motion file" in str(
        err
    )
    # the header is still read as the T1 motion (more of its columns), not as a sled pulse
    assert "sled pulse format in a T1 motion file" in str(_error(sc.get, str(p), DT))


@pytest.mark.parametrize(
    ("meta", "header", "row", "words"),
    [
        ("# extra_columns: foo\n", T1, 1, "metadata 'extra_columns': column 'foo' is not in"),
        ("# a: b\n# extra_columns: t1_roll_deg\n", T1 + ",t1_roll_deg", 2, "a known column"),
        ("", T1 + ",0.5", 1, "header cell is a number"),
        ("", "time_s,t1_ax_mps2,t1_pitch_deg,neck_force_n", 1, "required column(s) missing"),
    ],
)
def test_bad_declarations_and_headers(tmp_path, meta, header, row, words):
    p = _file(tmp_path, header, meta=meta)
    err = _error(motion_formats.load_t1_motion, p)
    assert f"{p}, row {row}" in str(err) and words in str(err), str(err)
    if "missing" in words:
        assert err.column == "t1_az_mps2"
        assert "neck_force_n" not in str(err)  # the list is the format's columns


def test_extra_column_values_are_checked(tmp_path):
    p = _file(tmp_path, T1 + ",neck_force_n")
    text = p.read_text().splitlines()
    text[5] = text[5][:-1] + "abc"
    p.write_text("\n".join(text) + "\n")
    err = _error(motion_formats.load_t1_motion, p)
    assert str(err) == f"{p}, row 6, column 'neck_force_n': value 'abc' is not a number"


def test_huge_extra_value_is_not_blamed_for_an_overflow(tmp_path):
    p = _file(tmp_path, T1 + ",neck_force_n", value="1e308")
    text = p.read_text().replace(",1e308,1e308,1e308,", ",0,0,0,")
    p.write_text(text)
    s = sc.get(str(p), DT)  # the T1 columns are 0: nothing overflows
    assert np.all(np.isfinite(s.veh_pos))
    bad = _file(tmp_path, T1 + ",neck_force_n", value="1e308", name="bad.csv")
    assert "column 't1_ax_mps2'" in str(_error(sc.get, str(bad), DT))


# ---- trial files ------------------------------------------------------------------------------


def test_trial_keeps_extra_columns_with_a_note(tmp_path, caplog):
    caplog.set_level(logging.WARNING, logger="mjx_rider.input")
    header = T1 + ",t1_roll_deg,head_pitch_deg,head_x_disp_mm,chest_band_n"
    p = _file(tmp_path, header, meta="# condition: aware\n", value="0.5")
    tr = load_trial(p)
    assert tr.input_kind == "t1"
    assert list(tr.inputs) == ["t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg", "t1_roll_deg"]
    assert list(tr.measured) == ["head_pitch_deg", "head_x_disp_mm"]
    assert list(tr.extra) == ["chest_band_n"] and np.all(tr.extra["chest_band_n"] == 0.5)
    assert not tr.extra["chest_band_n"].flags.writeable
    assert tr.notes == (
        f"{p}: note: measured head_x_disp_mm kept in Trial.measured, not fitted (fits read head "
        "angles; reference as the file's source gives it; mjx-rider validate rates the NBDL "
        "runs' head displacement relative to T1)",
        f"{p}: note: extra column(s) chest_band_n kept in Trial.extra, not used",
    )
    assert [r.getMessage() for r in caplog.records] == list(tr.notes)
    r = tr.resampled(2e-3)
    assert r.extra["chest_band_n"].shape == r.t.shape and r.notes == tr.notes


def test_trial_typo_is_an_error(tmp_path):
    p = _file(tmp_path, "time_s,sled_ax_mps2,head_pitch_deg,head_roll_rad")
    msg = str(_error(load_trial, p))
    assert "column 'head_roll_rad': unknown column; did you mean 'head_roll_deg'?" in msg
    assert "known trial columns" in msg


def test_trial_round_trip_with_3d_input_displacements_and_extras(tmp_path):
    t = np.arange(400) * 1e-3
    rng = np.random.default_rng(0)
    inputs = {
        c: rng.normal(size=t.size)
        for c in ("t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg", "t1_ay_mps2", "t1_roll_deg")
    }
    inputs["t1_yaw_deg"] = np.linspace(0.0, 40.0, t.size)
    measured = {"head_pitch_deg": np.sin(t), "head_z_disp_mm": 3 * t}
    extra = {"chest_band_n": t**2, "head_ax_mps2": -t}  # the second is named like sled_ax_mps2
    trial = Trial(
        "oblique",
        Path("oblique.csv"),
        "t1",
        t,
        inputs,
        measured,
        {"subject": "S1"},
        "",
        extra=extra,
    )
    path = write_trial(tmp_path / "oblique.csv", trial)
    assert "# extra_columns: head_ax_mps2\n" in path.read_text()
    back = load_trial(path)
    for a, b in ((back.inputs, inputs), (back.measured, measured), (back.extra, extra)):
        assert list(a) == list(b)
        for k in b:
            np.testing.assert_array_equal(a[k], b[k])
    assert back.meta == {"subject": "S1", "extra_columns": "head_ax_mps2"}
    assert write_trial(tmp_path / "again.csv", back).read_bytes() == path.read_bytes()
    with pytest.raises(ValueError, match="trial columns"):
        write_trial(
            tmp_path / "x.csv",
            Trial("x", path, "t1", t, inputs, measured, {}, "", extra={"head_roll_deg": t}),
        )
    with pytest.raises(ValueError, match="measured"):
        write_trial(
            tmp_path / "x.csv", Trial("x", path, "t1", t, inputs, {"head_x_disp_mm": t}, {}, "")
        )


def test_3d_trial_scenario_equals_the_csv_code_path(tmp_path):
    t = np.arange(500) * 1e-3
    cols = {
        "time_s": t,
        "t1_ax_mps2": -30 * np.sin(6 * t) ** 2,
        "t1_az_mps2": 2 * t,
        "t1_pitch_deg": 10 * np.sin(3 * t) ** 2,
        "t1_ay_mps2": 15 * np.sin(5 * t) ** 2,
        "t1_roll_deg": -6 * np.sin(4 * t) ** 2,
        "t1_yaw_deg": 8 * np.sin(3 * t) ** 2,
    }
    motion_file = write_table(tmp_path / "oblique.csv", cols)
    trial_file = write_table(
        tmp_path / "oblique_trial.csv", {**cols, "head_pitch_deg": 0 * t, "head_roll_deg": 0 * t}
    )
    got = prepare.trial_scenario(load_trial(trial_file), DT, lead_in=0.4)
    want = measured_scenarios.from_t1_csv(motion_file, DT, lead_in=0.4)
    for k in ("t", "veh_pos", "veh_vel", "veh_acc", "t1_pos", "t1_vel"):
        np.testing.assert_array_equal(getattr(got, k), getattr(want, k), err_msg=k)
    assert np.ptp(want.veh_pos[:, 1]) > 0 and np.ptp(want.veh_pos[:, 3]) > 0
    assert np.ptp(want.t1_pos[:, 1]) > 0


def test_cli_prints_the_note_line(tmp_path):
    """``mjx-rider fit`` loads the trials first; a bad hold-out name then stops it (exit 2)
    before anything is compiled: stderr has the note naming the file and the column."""
    p = _file(tmp_path, "time_s,sled_ax_mps2,head_pitch_deg,emg_scm_mv", name="S1.csv")
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "tuning.cli",
            "fit",
            "--trials",
            str(p),
            "--holdout",
            "nope",
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert f"{p}: note: extra column(s) emg_scm_mv kept in Trial.extra, not used" in lines
    assert any(line.startswith("mjx-rider: error: unknown hold-out") for line in lines)


def test_formats_document_the_new_columns():
    from tuning import formats

    csv_doc, trial_doc = formats.text("csv"), formats.text("trial")
    for needle in (
        "t1_ay_mps2",
        "t1_roll_deg",
        "t1_yaw_deg",
        "Rz(yaw) Ry(pitch) Rx(roll)",
        "# extra_columns:",
        "head_x_disp_mm",
    ):
        assert needle in csv_doc, needle
    for needle in (
        "t1_yaw_deg",
        "head_x_disp_mm",
        "head_z_disp_mm",
        "Trial.extra",
        "Trial.notes",
        "does not state the reference",
        "# extra_columns:",
    ):
        assert needle in trial_doc, needle
