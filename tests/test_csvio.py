"""CSV input formats: parsing, every error path, resampling, the example files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjx_rider.csvio import ColumnSpec, InputError, read_table, resample, write_table
from mjx_rider.motion_formats import (
    G0,
    SLED_PULSE_COLUMNS,
    T1_MOTION_COLUMNS,
    VEHICLE_TRAJECTORY_COLUMNS,
    load_sled_pulse,
    load_t1_motion,
    load_vehicle_trajectory,
)

DATA = Path(__file__).resolve().parents[1] / "experiments" / "data"
SLED = SLED_PULSE_COLUMNS


def _write(tmp_path: Path, text: str, name: str = "input.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _err(path: Path, columns=SLED, loader=None) -> InputError:
    with pytest.raises(InputError) as info:
        loader(path) if loader else read_table(path, columns)
    return info.value


def _assert_located(err: InputError, path: Path, row: int | None, column: str | None) -> None:
    msg = str(err)
    assert path.name in msg, msg
    assert err.path is not None and Path(err.path).name == path.name
    if row is not None:
        assert f"row {row}" in msg, msg
        assert err.row == row
    if column is not None:
        assert f"'{column}'" in msg, msg


def test_read_basic_meta_and_units(tmp_path):
    p = _write(
        tmp_path,
        "# Source: synthetic, test: with colon\n"
        "# just a comment without a key\n"
        "\n"
        "# subject : S03\n"
        "sled_ax_mps2, time_s\n"
        "-1.5,0\n"
        "-2e0, 0.001\n"
        "\n"
        "-3.0,0.003\n",
    )
    table = read_table(p, SLED)
    assert table.meta == {"source": "synthetic, test: with colon", "subject": "S03"}
    assert table.meta_rows == {"source": 1, "subject": 4}
    assert list(table.columns) == ["sled_ax_mps2", "time_s"]
    np.testing.assert_array_equal(table["time_s"], [0.0, 0.001, 0.003])
    np.testing.assert_array_equal(table["sled_ax_mps2"], [-1.5, -2.0, -3.0])
    assert table.units == {"sled_ax_mps2": "m/s^2", "time_s": "s"}
    assert table.header_row == 5
    assert list(table.line_numbers) == [6, 7, 9]
    assert len(table) == 3 and "time_s" in table
    assert not table["time_s"].flags.writeable
    assert len(table.sha256) == 64


def test_crlf_bom_and_aliases(tmp_path):
    p = tmp_path / "win.csv"
    p.write_bytes("\ufefftime,ax\r\n0,1\r\n0.5,2\r\n".encode())
    spec = {"time_s": ColumnSpec("s", aliases=("time",)), "ax": ColumnSpec("m/s^2")}
    table = read_table(p, spec)
    assert list(table.columns) == ["time_s", "ax"]
    np.testing.assert_array_equal(table["ax"], [1.0, 2.0])


def test_optional_column(tmp_path):
    p = _write(tmp_path, "time_s,x_m,y_m,heading_deg\n0,0,0,0\n0.1,1,0,0\n")
    table = load_vehicle_trajectory(p)
    assert "z_m" not in table
    p = _write(tmp_path, "time_s,x_m,y_m,heading_deg,z_m\n0,0,0,0,0.5\n0.1,1,0,0,0.5\n")
    assert "z_m" in load_vehicle_trajectory(p)


# ---- error paths: file, row and column in every message ---------------------------------------

ERROR_CASES = {
    # name: (file text, expected row, expected column, words in the message)
    "not a number": (
        "time_s,sled_ax_mps2\n0,1\n0.1,abc\n",
        3,
        "sled_ax_mps2",
        "'abc' is not a number",
    ),
    "nan": ("# a: b\ntime_s,sled_ax_mps2\n0,1\n0.1,NaN\n0.2,1\n", 4, "sled_ax_mps2", "finite"),
    "inf": ("time_s,sled_ax_mps2\n0,-inf\n0.1,1\n", 2, "sled_ax_mps2", "finite"),
    "empty cell": ("time_s,sled_ax_mps2\n0,\n0.1,1\n", 2, "sled_ax_mps2", "empty"),
    "missing cell": ("time_s,sled_ax_mps2\n0,1\n0.1\n", 3, "sled_ax_mps2", "value missing"),
    "extra cell": ("time_s,sled_ax_mps2\n0,1\n0.1,1,5\n", 3, None, "decimal commas"),
    "time not increasing": (
        "time_s,sled_ax_mps2\n0,1\n0.1,1\n0.2,1\n0.2,1\n0.3,1\n",
        5,
        "time_s",
        "strictly increasing",
    ),
    "time decreasing": (
        "time_s,sled_ax_mps2\n0,1\n0.1,1\n0.05,1\n",
        4,
        "time_s",
        "not greater than the previous value 0.1 (row 3)",
    ),
    "missing required column": ("# k: v\ntime_s\n0\n0.1\n", 2, "sled_ax_mps2", "missing"),
    "unknown column": (
        "time_s,sled_ax_mps2,sled_ax_mps\n0,1,1\n0.1,1,1\n",
        1,
        "sled_ax_mps",
        "known columns: time_s [s], sled_ax_mps2 [m/s^2]",
    ),
    "repeated column": ("time_s,sled_ax_mps2,time_s\n0,1,0\n0.1,1,0.1\n", 1, "time_s", "repeated"),
    "too few rows": ("time_s,sled_ax_mps2\n0,1\n", 2, "time_s", "need at least 2"),
    "no data rows": ("# a: b\ntime_s,sled_ax_mps2\n\n", 2, "time_s", "0 data row"),
    "no header": ("0,1\n0.1,2\n", 1, None, "no header"),
    "empty file": ("", 1, None, "no header"),
    "semicolons": ("time_s;sled_ax_mps2\n0;1\n", 1, None, "separated by ','"),
    "comment after header": ("time_s,sled_ax_mps2\n0,1\n# 0.1,1\n0.2,1\n", 3, None, "'#' line"),
    "repeated metadata": ("# a: 1\n# A: 2\ntime_s,sled_ax_mps2\n0,1\n0.1,1\n", 2, None, "repeated"),
}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_error_located(tmp_path, case):
    text, row, column, words = ERROR_CASES[case]
    p = _write(tmp_path, text, name="trial.csv")
    err = _err(p)
    _assert_located(err, p, row, column)
    assert words in str(err)
    assert isinstance(err, ValueError)


def test_error_message_format(tmp_path):
    p = _write(tmp_path, "time_s,sled_ax_mps2\n0,1\n0.1,1\n0.2,abc\n", name="trial.csv")
    err = _err(p)
    assert str(err) == f"{p}, row 4, column 'sled_ax_mps2': value 'abc' is not a number"
    assert (err.row, err.column, err.value) == (4, "sled_ax_mps2", "abc")


def test_unknown_column_suggests_close_name(tmp_path):
    p = _write(tmp_path, "time_s,sled_ax_mps\n0,1\n0.1,1\n")
    assert "did you mean 'sled_ax_mps2'?" in str(_err(p))


def test_missing_file_and_bad_encoding(tmp_path):
    p = tmp_path / "absent.csv"
    _assert_located(_err(p), p, None, None)
    p = tmp_path / "latin1.csv"
    p.write_bytes(b"# source: M\xfcnchen\ntime_s,sled_ax_mps2\n0,1\n0.1,1\n")
    err = _err(p)
    _assert_located(err, p, 1, None)
    assert "UTF-8" in str(err)


def test_vehicle_heading_checks(tmp_path):
    p = _write(tmp_path, "time_s,x_m,y_m,heading_deg\n0,0,0,5\n0.1,1,0,5\n", name="veh.csv")
    err = _err(p, loader=load_vehicle_trajectory)
    _assert_located(err, p, 2, "heading_deg")
    p = _write(
        tmp_path, "time_s,x_m,y_m,heading_deg\n0,0,0,0\n0.1,1,0,179\n0.2,1,0,-179\n", "veh.csv"
    )
    err = _err(p, loader=load_vehicle_trajectory)
    _assert_located(err, p, 4, "heading_deg")
    assert "unwrapped" in str(err)


def test_format_column_sets():
    assert list(SLED_PULSE_COLUMNS) == ["time_s", "sled_ax_mps2"]
    assert [n for n, s in T1_MOTION_COLUMNS.items() if s.required] == [
        "time_s",
        "t1_ax_mps2",
        "t1_az_mps2",
        "t1_pitch_deg",
    ]
    assert [n for n, s in T1_MOTION_COLUMNS.items() if not s.required] == [
        "t1_ay_mps2",
        "t1_roll_deg",
        "t1_yaw_deg",
    ]
    assert [n for n, s in VEHICLE_TRAJECTORY_COLUMNS.items() if s.required] == [
        "time_s",
        "x_m",
        "y_m",
        "heading_deg",
    ]


# ---- writing -----------------------------------------------------------------------------------


def test_write_read_round_trip_exact(tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(1e-4, 2e-3, 50))
    ax = rng.normal(size=50) * 1e3
    ax[3] = -0.0
    p = write_table(tmp_path / "rt.csv", {"time_s": t, "sled_ax_mps2": ax}, {"source": "x: y"})
    table = read_table(p, SLED)
    np.testing.assert_array_equal(table["time_s"], t)
    np.testing.assert_array_equal(table["sled_ax_mps2"], ax)
    assert table.meta == {"source": "x: y"}


def test_write_refuses_what_read_rejects(tmp_path):
    with pytest.raises(ValueError, match="non-finite"):
        write_table(tmp_path / "a.csv", {"time_s": [0.0, np.nan]})
    with pytest.raises(ValueError, match="shape"):
        write_table(tmp_path / "a.csv", {"time_s": [0.0, 1.0], "x": [1.0]})
    with pytest.raises(ValueError, match="metadata"):
        write_table(tmp_path / "a.csv", {"time_s": [0.0, 1.0]}, {"a": "two\nlines"})


# ---- resampling --------------------------------------------------------------------------------


def test_resample_exact_on_linear_data():
    t = np.array([0.1, 0.13, 0.2, 0.45, 0.5, 1.1])  # non-uniform
    v = np.stack([3.0 * t - 1.0, -2.0 * t], axis=1)
    t_new, v_new = resample(t, v, 0.01)
    assert t_new[0] == t[0] and t_new.size == 101
    np.testing.assert_allclose(np.diff(t_new), 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t_new[-1], 1.1, atol=1e-12)
    np.testing.assert_allclose(v_new[:, 0], 3.0 * t_new - 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_new[:, 1], -2.0 * t_new, rtol=0, atol=1e-12)


def test_resample_dict_t_end_and_partial_last_step():
    t = np.array([0.0, 1.0])
    t_new, out = resample(t, {"a": np.array([0.0, 2.0])}, 0.3)
    np.testing.assert_allclose(t_new, [0.0, 0.3, 0.6, 0.9])
    np.testing.assert_allclose(out["a"], 2.0 * t_new)
    t_new, out = resample(t, np.array([0.0, 2.0]), 0.25, t_end=0.5)
    np.testing.assert_allclose(t_new, [0.0, 0.25, 0.5])


@pytest.mark.parametrize(
    ("dt", "t_end", "match"),
    [
        (0.0, None, "> 0"),
        (-0.1, None, "> 0"),
        (float("nan"), None, "> 0"),
        (1.5, None, "larger than the duration"),
        (0.1, 2.0, "t_end"),
    ],
)
def test_resample_errors(dt, t_end, match):
    with pytest.raises(ValueError, match=match):
        resample(np.array([0.0, 1.0]), np.array([0.0, 1.0]), dt, t_end)


def test_resample_shape_mismatch():
    with pytest.raises(ValueError, match="first axis"):
        resample(np.array([0.0, 1.0]), np.zeros(3), 0.1)


# ---- example files -----------------------------------------------------------------------------


def _check_example(path: Path) -> None:
    assert path.stat().st_size < 200_000
    assert path.read_text(encoding="utf-8").startswith("# source: synthetic, ")


def test_example_sled_pulse():
    path = DATA / "sled_pulse_example.csv"
    _check_example(path)
    table = load_sled_pulse(path)
    t, ax = table["time_s"], table["sled_ax_mps2"]
    assert table.meta["source"].startswith("synthetic")
    np.testing.assert_allclose(np.diff(t), 1e-3, atol=1e-12)  # 1 kHz
    np.testing.assert_allclose(t[-1] - t[0], 1.5)
    assert ax[0] == 0.0 and np.all(ax <= 0.0)
    plateau = ax[t >= 0.15]
    np.testing.assert_allclose(plateau, -0.4 * G0, rtol=1e-7)
    ramp = (t > 0.1) & (t < 0.15)
    assert np.all(np.diff(ax[ramp]) < 0)  # monotone 50 ms onset
    assert ramp.sum() == 49


def test_example_vehicle():
    path = DATA / "vehicle_example.csv"
    _check_example(path)
    table = load_vehicle_trajectory(path)
    t, x, y, h = (table[c] for c in ("time_s", "x_m", "y_m", "heading_deg"))
    straight = x <= 20.0 + 1e-9
    np.testing.assert_allclose(y[straight], 0.0, atol=1e-12)
    np.testing.assert_allclose(h[straight], 0.0, atol=1e-12)
    assert x[straight][-1] == pytest.approx(20.0)
    assert y[-1] > 19.0 and 85.0 < h[-1] <= 90.0  # turned left
    assert np.all(np.diff(h) >= 0)
    speed = np.hypot(np.diff(x), np.diff(y)) / np.diff(t)
    np.testing.assert_allclose(speed, 10.0, rtol=1e-3)


def test_example_t1():
    path = DATA / "t1_example.csv"
    _check_example(path)
    table = load_t1_motion(path)
    assert table["time_s"][-1] == pytest.approx(1.0)
    assert table["t1_ax_mps2"].min() == pytest.approx(-4.0, rel=1e-4)
    assert 0.0 <= table["t1_pitch_deg"].max() <= 3.0
