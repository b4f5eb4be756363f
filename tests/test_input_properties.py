"""Property tests: every reader of user files, fed random and mutated files, either returns a
valid result or raises a clean ``InputError`` whose message names the file - never another
exception (a traceback for the user).

Deterministic (``derandomize=True``: the same examples on every run and machine, no example
database) and small (``max_examples`` of a few dozen to a few hundred), so CI stays reproducible
and fast. A failure prints the falsifying file; add it to ``tests/test_bad_input.py`` as a case.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjx_rider import csvio, motion_formats
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from tuning import trials
from tuning.spec import ParamSpec, pid_spec

PROFILE = dict(
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
DT = 0.01  # s, a coarse step keeps the scenarios built from the files small

# ---- valid files (one per format), the seeds of the mutations ---------------------------------


def _rows(header: list[str], n: int, f) -> str:
    lines = [",".join(header)]
    for i in range(n):
        t = i * 0.01
        lines.append(",".join(f"{x:.6g}" for x in f(t)))
    return "\n".join(lines) + "\n"


META = "# source: synthetic, property test\n# subject: S01\n"
VALID = {
    "sled": META + _rows(["time_s", "sled_ax_mps2"], 30, lambda t: (t, -3.9 * min(t / 0.05, 1))),
    "vehicle": META
    + _rows(["time_s", "x_m", "y_m", "heading_deg"], 30, lambda t: (t, 10 * t, 0.1 * t * t, t)),
    "t1": META
    + _rows(
        ["time_s", "t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg"],
        30,
        lambda t: (t, -4 * math.sin(10 * t), 0.5 * t, 3 * t),
    ),
    "t1_3d": META
    + _rows(
        ["time_s", "t1_ax_mps2", "t1_ay_mps2", "t1_az_mps2", "t1_pitch_deg", "t1_roll_deg"]
        + ["t1_yaw_deg"],
        30,
        lambda t: (t, -4 * math.sin(10 * t), 2 * t, 0.5 * t, 3 * t, -2 * t, 5 * t),
    ),
    "trial": META
    + "# condition: aware\n"
    + _rows(
        ["time_s", "sled_ax_mps2", "head_pitch_deg", "head_roll_deg"],
        30,
        lambda t: (t, -3.9, 10 * t, 0.1),
    ),
    # an NBDL-like T1 trial: displacement channels, an extra column and a declared one
    "trial_t1_extra": META
    + "# extra_columns: head_y_disp_mm\n"
    + _rows(
        ["time_s", "t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg", "t1_roll_deg", "head_pitch_deg"]
        + ["head_x_disp_mm", "head_z_disp_mm", "head_y_disp_mm", "neck_force_n"],
        30,
        lambda t: (t, -40 * t, 2 * t, 8 * t, -t, 30 * t, 5 * t, -t, 0.1, 3.0),
    ),
}

JUNK_CELLS = [
    "",
    " ",
    "abc",
    "nan",
    "NaN",
    "-inf",
    "Infinity",
    "1e400",
    "-1e308",
    "1e308",
    "1" * 400,
    "0x10",
    "1_000",
    "\uff11",  # full-width digit one
    "1,5",
    '"',
    '"1"',
    "#",
    "\ufeff",
    "\x00",
    "1e-320",
    "-0",
    "+.5",
    "5.",
    "time_s",
]


def _cells(text: str) -> list[list[str]]:
    return [line.split(",") for line in text.split("\n")]


def _join(rows: list[list[str]]) -> str:
    return "\n".join(",".join(r) for r in rows)


@st.composite
def mutated_csv(draw, seed: str | None = None) -> bytes:
    """A valid file with a few random edits (cells dropped, duplicated or replaced by junk,
    lines deleted, duplicated or swapped, BOM, CRLF, truncation, random bytes)."""
    kind = seed or draw(st.sampled_from(sorted(VALID)))
    rows = _cells(VALID[kind])
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, len(rows) - 1))
        row = rows[i]
        j = draw(st.integers(0, max(len(row) - 1, 0)))
        op = draw(
            st.sampled_from(
                [
                    "drop_cell",
                    "dup_cell",
                    "junk_cell",
                    "text_cell",
                    "big_cell",
                    "drop_line",
                    "dup_line",
                    "swap_lines",
                    "comment_line",
                    "blank_line",
                ]
            )
        )
        if op == "drop_cell" and row:
            del row[j]
        elif op == "dup_cell" and row:
            row.insert(j, row[j])
        elif op == "junk_cell" and row:
            row[j] = draw(st.sampled_from(JUNK_CELLS))
        elif op == "text_cell" and row:
            row[j] = draw(st.text(max_size=12))
        elif op == "big_cell" and row:
            row[j] = repr(draw(st.floats(allow_nan=True, allow_infinity=True)))
        elif op == "drop_line":
            del rows[i]
        elif op == "dup_line":
            rows.insert(i, list(row))
        elif op == "swap_lines":
            k = draw(st.integers(0, len(rows) - 1))
            rows[i], rows[k] = rows[k], rows[i]
        elif op == "comment_line":
            rows.insert(i, ["# " + draw(st.text(max_size=10))])
        elif op == "blank_line":
            rows.insert(i, [""])
        if not rows:
            rows = [[""]]
    text = _join(rows)
    if draw(st.booleans()):
        text = text.replace("\n", "\r\n")
    data = text.encode("utf-8", errors="surrogatepass")
    if draw(st.booleans()):
        data = b"\xef\xbb\xbf" + data
    if draw(st.integers(0, 4)) == 0:
        data = data[: draw(st.integers(0, len(data)))]
    if draw(st.integers(0, 4)) == 0:
        k = draw(st.integers(0, len(data)))
        data = data[:k] + draw(st.binary(min_size=1, max_size=4)) + data[k:]
    return data


any_csv = st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200).map(lambda s: s.encode("utf-8", errors="surrogatepass")),
    mutated_csv(),
)

# ---- readers --------------------------------------------------------------------------------

CSV_READERS = {
    "read_table(sled)": lambda p: csvio.read_table(p, motion_formats.SLED_PULSE_COLUMNS),
    "read_table(t1)": lambda p: csvio.read_table(p, motion_formats.T1_MOTION_COLUMNS),
    "read_table(vehicle)": lambda p: csvio.read_table(p, motion_formats.VEHICLE_TRAJECTORY_COLUMNS),
    "read_table(trial)": lambda p: csvio.read_table(p, trials.TRIAL_COLUMNS),
    "load_vehicle_trajectory": motion_formats.load_vehicle_trajectory,
    "load_t1_motion": motion_formats.load_t1_motion,
    "load_sled_pulse": motion_formats.load_sled_pulse,
    "scenarios.get": lambda p: sc.get(str(p), DT),
    "load_trial": trials.load_trial,
}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bad_input")


def _clean(path: Path, fn) -> object | None:
    """``fn(path)``: its result, or None after a clean InputError naming the file. Any other
    exception fails the test (hypothesis then shrinks the file and prints it)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # overflow in huge valid numbers
            return fn(path)
    except InputError as e:
        assert type(e) is InputError
        assert path.name in str(e), str(e)
        assert "\n" not in str(e).strip(), f"not one line: {e}"
        return None


def _check_csv_result(name: str, out) -> None:
    if out is None:
        return
    if isinstance(out, csvio.Table):
        t = out["time_s"]
        assert len(t) >= 2 and np.all(np.diff(t) > 0)
        assert all(np.all(np.isfinite(c)) for c in out.columns.values())
    elif isinstance(out, sc.Scenario):
        assert out.steps >= 2
        for a in (out.veh_pos, out.veh_vel, out.veh_acc, out.t1_pos, out.t1_vel):
            assert a is None or np.all(np.isfinite(a))
    else:
        assert isinstance(out, trials.Trial), name
        assert out.duration_s >= trials.MIN_DURATION_S - 1e-9
        for group in (out.inputs, out.measured, out.extra):
            assert all(np.all(np.isfinite(c)) and c.shape == out.t.shape for c in group.values())
        assert all("\n" not in n and str(out.path) in n for n in out.notes)


@settings(max_examples=400, **PROFILE)
@given(data=any_csv)
def test_csv_readers_fail_cleanly(folder, data):
    path = folder / "input.csv"
    path.write_bytes(data)
    for name, fn in CSV_READERS.items():
        _check_csv_result(name, _clean(path, fn))


@settings(max_examples=150, **PROFILE)
@given(kind=st.sampled_from(sorted(VALID)), data=st.data())
def test_mutations_of_each_format(folder, kind, data):
    path = folder / f"{kind}.csv"
    path.write_bytes(data.draw(mutated_csv(kind)))
    for name, fn in CSV_READERS.items():
        _check_csv_result(name, _clean(path, fn))


def test_seeds_are_valid(folder):
    """The seeds of the mutations are accepted (else the mutations test only error paths)."""
    for kind, text in VALID.items():
        path = folder / f"seed_{kind}.csv"
        path.write_text(text)
        if kind.startswith("trial"):
            tr = trials.load_trial(path)
            assert tr.input_kind == ("sled" if kind == "trial" else "t1")
        assert sc.get(str(path), DT).steps > 2  # a trial file simulates as its input


_NAMES = st.one_of(
    st.text(max_size=16),
    st.sampled_from(
        [
            "head_pich_deg",
            "t1_roll",
            "t1_yaw_deg",
            "head_x_disp_mm",
            "sled_ax_mps2",
            "neck_force_n",
            "time_s",
            "x_m",
            "head_y_disp_mm",
            "1e3",
            "extra_columns",
        ]
    ),
)


@settings(max_examples=120, **PROFILE)
@given(
    kind=st.sampled_from(["t1", "t1_3d", "sled", "trial", "trial_t1_extra"]),
    name=_NAMES,
    declare=st.booleans(),
    cell=st.sampled_from(["0", "1.5", "-2e3", "abc", "", "nan"]),
)
def test_extra_columns_fail_cleanly_or_are_kept(folder, kind, name, declare, cell):
    """A seed plus one more column of any name (declared or not, any cell): a clean error, or
    the column is read, kept in the trial's extra columns or ignored for the scenario."""
    rows = _cells(VALID[kind])
    head = next(i for i, r in enumerate(rows) if not r[0].startswith("#"))
    rows[head] = [*rows[head], name.replace(",", "").replace("\n", "")]
    for r in rows[head + 1 :]:
        if r != [""]:
            r.append(cell)
    if declare:
        rows.insert(0, [f"# extra_columns: {name}"])
    path = folder / f"extra_{kind}.csv"
    path.write_bytes(_join(rows).encode("utf-8", errors="surrogatepass"))
    for fn_name, fn in CSV_READERS.items():
        out = _clean(path, fn)
        _check_csv_result(fn_name, out)
        if isinstance(out, trials.Trial) and name in out.extra:
            assert any(name in n for n in out.notes)


# ---- JSON readers ---------------------------------------------------------------------------

_fields = list(rp.RiderParams._fields)
_keys = st.one_of(st.sampled_from([*_fields, "kp", "ki", "kd", "params"]), st.text(max_size=6))
_scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
json_trees = st.recursive(
    _scalars,
    lambda c: st.lists(c, max_size=6) | st.dictionaries(_keys, c, max_size=6),
    max_leaves=20,
)


@st.composite
def mutated_params(draw) -> object:
    """``params.to_dict(default_params())`` with a few leaves replaced by random trees."""
    d = rp.to_dict(rp.default_params())
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(_fields))
        if isinstance(d[key], dict) and draw(st.booleans()):
            d[key][draw(st.sampled_from(["kp", "ki", "kd"]))] = draw(json_trees)
        elif isinstance(d[key], list) and d[key] and draw(st.booleans()):
            d[key] = list(d[key])
            d[key][0] = draw(json_trees)
        else:
            d[key] = draw(st.one_of(_scalars, json_trees))
    return d if draw(st.booleans()) else {"loss": 1.0, "params": d}


@st.composite
def mutated_spec(draw) -> object:
    d = pid_spec().to_dict()
    d["free"] = [dict(e) for e in d["free"]]
    for _ in range(draw(st.integers(1, 3))):
        e = draw(st.sampled_from(d["free"]))
        key = draw(st.sampled_from(["name", "lo", "hi", "init", "spread", "log", "extra"]))
        e[key] = draw(st.one_of(_scalars, json_trees, st.sampled_from(["delay", "cocontraction"])))
    if draw(st.integers(0, 3)) == 0:
        d["base"] = draw(json_trees)
    return d


def _json_bytes(draw_obj, raw: bool) -> bytes:
    if raw:
        return draw_obj
    return json.dumps(draw_obj, allow_nan=True).encode()


any_json = st.one_of(
    st.binary(max_size=100).map(lambda b: (b, True)),
    json_trees.map(lambda o: (o, False)),
    mutated_params().map(lambda o: (o, False)),
    mutated_spec().map(lambda o: (o, False)),
)


def _load_spec_warm(path: Path):
    return pid_spec().warm_start(path)


JSON_READERS = {
    "params.load": rp.load,
    "ParamSpec.load": ParamSpec.load,
    "warm_start": _load_spec_warm,
}


@settings(max_examples=250, **PROFILE)
@given(obj=any_json, bom=st.booleans())
def test_json_readers_fail_cleanly(folder, obj, bom):
    path = folder / "params.json"
    data = _json_bytes(*obj)
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + data)
    for name, fn in JSON_READERS.items():
        out = _clean(path, fn)
        if isinstance(out, rp.RiderParams):
            rp.validate(out, name)  # a loaded parameter set lies inside BOUNDS
        elif isinstance(out, ParamSpec):
            rp.validate(out.base, name)
            rp.validate(out.to_params(out.init_z()), name)
