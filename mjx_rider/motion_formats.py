"""The prescribed-motion file formats (scenario inputs): vehicle trajectory, T1 motion and sled
acceleration pulse - their columns, the checks beyond the general CSV layout of
`mjx_rider.csvio`, the columns a file may carry besides its format's, and their loaders (host
side, NumPy only). `mjx_rider.measured_scenarios` turns a loaded file into a scenario.

## Prescribed-motion formats (scenario inputs)

### a. Vehicle trajectory - `load_vehicle_trajectory(path)`
Planar motorcycle path in the world frame, as in the paper (x, y and heading prescribed over
time, no banking).

| column        | unit | required | meaning                                                     |
|---------------|------|----------|-------------------------------------------------------------|
| `time_s`      | s    | yes      | time, strictly increasing                                   |
| `x_m`         | m    | yes      | position along world x = the forward direction at t = t0    |
| `y_m`         | m    | yes      | position along world y, positive to the rider's left        |
| `heading_deg` | deg  | yes      | yaw of the vehicle about world z (up), positive to the left |
|               |      |          | (counter-clockwise seen from above); 0 at the first row     |
| `z_m`         | m    | no       | height, positive up (absent = flat road)                    |

Checks beyond the general ones: `heading_deg` is 0 (within 1e-3 deg) at the first row (world x
is the initial forward direction; rotate the path otherwise) and continuous: no jump of more than
180 deg between consecutive rows (give an unwrapped angle, e.g. 190 not -170).

### b. T1 motion - `load_t1_motion(path)`
Prescribed motion of the first thoracic vertebra, as in volunteer sled tests against which
head-neck models are validated: frontal (sagittal plane: the required columns), lateral and
oblique (the optional ones).

| column          | unit  | required | meaning                                                 |
|-----------------|-------|----------|---------------------------------------------------------|
| `time_s`        | s     | yes      | time, strictly increasing                               |
| `t1_ax_mps2`    | m/s^2 | yes      | T1 linear acceleration along sled x (forward)           |
| `t1_az_mps2`    | m/s^2 | yes      | T1 linear acceleration along sled z (up); kinematic     |
|                 |       |          | acceleration, gravity NOT included (0 at rest)          |
| `t1_pitch_deg`  | deg   | yes      | T1 rotation about the lateral axis (sled y, turned by   |
|                 |       |          | the yaw), positive = forward flexion (tilting forward)  |
| `t1_ay_mps2`    | m/s^2 | no       | T1 linear acceleration along sled y (left); absent = 0  |
| `t1_roll_deg`   | deg   | no       | T1 rotation about its forward axis, positive = to the   |
|                 |       |          | right (top of T1 moving to -y); absent = 0              |
| `t1_yaw_deg`    | deg   | no       | T1 rotation about the vertical, positive = to the left  |
|                 |       |          | (counter-clockwise seen from above); absent = 0         |

The sled frame is fixed to the sled (for a straight-line sled it does not rotate): x forward,
y to the left, z up. The accelerations are the T1 point's acceleration along the sled's axes
(not along T1's own). The angles are relative to the initial posture and compose as the head
angles do (ZYX): T1's orientation in the sled frame is `Rz(yaw) Ry(pitch) Rx(roll)` - yaw about
the sled's vertical, then pitch about the yawed lateral axis, then roll about T1's forward axis
(the sled's x when pitch and yaw are 0), the order of the model's joint chain (vehicle yaw,
then the torso's `t1_pitch` and `t1_roll` hinges). `t1_yaw_deg` must be continuous: no jump
of more than 180 deg between consecutive rows (unwrapped). A file without the optional columns
gives exactly the planar (sagittal) motion.

### c. Sled acceleration pulse - `load_sled_pulse(path)`
Straight-line acceleration of the sled or vehicle (e.g. the inverted braking sled of the paper's
volunteer trials, or its 1.7 g linear sled scenario).

| column         | unit  | required | meaning                                                  |
|----------------|-------|----------|----------------------------------------------------------|
| `time_s`       | s     | yes      | time, strictly increasing                                |
| `sled_ax_mps2` | m/s^2 | yes      | forward acceleration of the sled; negative = braking     |

(g = 9.80665 m/s^2, so 0.4 g braking is `sled_ax_mps2 = -3.92266`.)

### Other columns in a motion file
This refines the general rule that an unknown column is an error. A motion file may also carry:

- the measured columns of a trial file (`head_pitch_deg`, `head_roll_deg`, `head_x_disp_mm`,
  `head_z_disp_mm`; `mjx-rider formats trial`), so that a trial can be simulated as it is;
- any other column whose name is not close to a known column name (a `difflib` ratio below
  0.6 to every column of every format, e.g. `neck_force_n`).

They are read (their values must be numbers, as every cell) but not used: the loader prints a
note naming the file and the ignored columns, and the scenario's description lists them. A
column whose name is close to a known one (`t1_pitch` for `t1_pitch_deg`, `head_pich_deg`) is
still an error that names the known column: a typo must not silently drop data. A channel that
is merely named like a known one (`head_y_disp_mm`) is declared with a metadata line before the
header, `# extra_columns: head_y_disp_mm` (comma separated); then it is an ordinary extra
column. A column of another motion format (`sled_ax_mps2` in a T1 file) is an error unless
declared so.

## Which format a scenario file is
`mjx_rider.scenarios.get` reads a `.csv` scenario as the format whose columns its header is
closest to (`closest_format`: exact names count 1, near misses their `difflib` similarity; the
measured trial columns do not count), so a typo such as `sled_ax_mps` is reported as an unknown
column of the sled pulse, with the near miss and that format's columns.
"""

from __future__ import annotations

import difflib
import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mjx_rider import csvparse
from mjx_rider.csvio import TIME, ColumnSpec, InputError, Table, fmt_value, read_table

__all__ = [
    "EXTRA_COLUMNS_KEY",
    "G0",
    "HEADING_MAX_STEP_DEG",
    "HEADING_START_TOL_DEG",
    "MEASURED_COLUMNS",
    "MOTION_FORMATS",
    "SLED_PULSE_COLUMNS",
    "T1_MOTION_COLUMNS",
    "VEHICLE_TRAJECTORY_COLUMNS",
    "check_t1_motion",
    "check_vehicle_trajectory",
    "extra_columns",
    "load_sled_pulse",
    "load_t1_motion",
    "load_vehicle_trajectory",
    "note",
    "read_with_extras",
]

G0 = 9.80665  # standard gravity, m/s^2
HEADING_START_TOL_DEG = 1e-3
HEADING_MAX_STEP_DEG = 180.0
EXTRA_COLUMNS_KEY = "extra_columns"  # metadata key declaring extra columns (module docstring)
EXTRA_UNIT = "extra"  # the unit an undeclared-unit extra column is listed with

VEHICLE_TRAJECTORY_COLUMNS: dict[str, ColumnSpec] = {
    TIME: ColumnSpec("s"),
    "x_m": ColumnSpec("m"),
    "y_m": ColumnSpec("m"),
    "heading_deg": ColumnSpec("deg"),
    "z_m": ColumnSpec("m", required=False),
}
T1_MOTION_COLUMNS: dict[str, ColumnSpec] = {
    TIME: ColumnSpec("s"),
    "t1_ax_mps2": ColumnSpec("m/s^2"),
    "t1_az_mps2": ColumnSpec("m/s^2"),
    "t1_pitch_deg": ColumnSpec("deg"),
    "t1_ay_mps2": ColumnSpec("m/s^2", required=False),
    "t1_roll_deg": ColumnSpec("deg", required=False),
    "t1_yaw_deg": ColumnSpec("deg", required=False),
}
SLED_PULSE_COLUMNS: dict[str, ColumnSpec] = {
    TIME: ColumnSpec("s"),
    "sled_ax_mps2": ColumnSpec("m/s^2"),
}
MOTION_FORMATS: dict[str, dict[str, ColumnSpec]] = {
    "vehicle trajectory": VEHICLE_TRAJECTORY_COLUMNS,
    "sled pulse": SLED_PULSE_COLUMNS,
    "T1 motion": T1_MOTION_COLUMNS,
}
# The measured channels of a trial file (tuning.trials documents them); a motion file may carry
# them (a trial simulated as it is): read, and ignored for the scenario.
MEASURED_COLUMNS: dict[str, ColumnSpec] = {
    "head_pitch_deg": ColumnSpec("deg", required=False),
    "head_roll_deg": ColumnSpec("deg", required=False),
    "head_x_disp_mm": ColumnSpec("mm", required=False),
    "head_z_disp_mm": ColumnSpec("mm", required=False),
}

NOTES = logging.getLogger("mjx_rider.input")  # notes on input files (stderr unless configured)


def note(path: str | Path, text: str) -> str:
    """Log ``"<path>: note: <text>"`` (a WARNING of the ``mjx_rider.input`` logger: printed on
    stderr by Python's last-resort handler when logging is not configured) and return it."""
    msg = f"{path}: note: {text}"
    NOTES.warning(msg)
    return msg


# ---- columns beyond a format's ---------------------------------------------------------------


def _header_and_declared(path: Path) -> tuple[list[str], int, list[str], int]:
    """The header cells and line, and the names of an ``# extra_columns:`` line and its line
    (``[]``, 0 when absent); ``([], 0, ...)`` for a file without a header."""
    text, _ = csvparse.read_text(path)
    declared: list[str] = []
    drow = 0
    for lineno, line in enumerate(csvparse.lines(text), start=1):
        s = line.strip()
        if not s:
            continue
        if not s.startswith("#"):
            return csvparse.split_cells(s, path, lineno), lineno, declared, drow
        key, sep, value = s[1:].partition(":")
        if sep and key.strip().lower() == EXTRA_COLUMNS_KEY and not drow:
            declared, drow = [n.strip() for n in value.split(",") if n.strip()], lineno
    return [], 0, declared, drow


def _names(columns: Mapping[str, ColumnSpec]) -> dict[str, str]:
    """Every accepted spelling (names and aliases) -> canonical name."""
    return {n: c for c, spec in columns.items() for n in (c, *spec.aliases)}


def _check_declared(path, declared, drow, header, known) -> None:
    for n in declared:
        if n not in header:
            raise InputError(
                f"metadata '{EXTRA_COLUMNS_KEY}': column '{n}' is not in the header",
                path=path,
                row=drow,
                value=n,
            )
        if n in known:
            raise InputError(
                f"metadata '{EXTRA_COLUMNS_KEY}': '{n}' is a known column, not an extra one",
                path=path,
                row=drow,
                value=n,
            )


def _typo_error(path, hrow, cell, close, what, columns) -> InputError:
    return InputError(
        f"unknown column; did you mean '{close}'? known {what} columns: "
        f"{csvparse.known_list(columns)} (if '{cell}' is another channel, declare it with a "
        f"line '# {EXTRA_COLUMNS_KEY}: {cell}' before the header)",
        path=path,
        row=hrow,
        column=cell,
        value=cell,
    )


def _classify(path, header, hrow, declared, what, columns, carried, foreign) -> list[str]:
    """The header's extra columns (carried, declared, or far from every known name); a near
    miss of a known name, a column of another format or a number is an `InputError`."""
    own, other = _names(columns), _names(carried)
    alien = {n: fmt for fmt, cols in foreign.items() for n in _names(cols) if n not in own}
    everything = [*own, *other, *alien]
    extras = []
    for cell in header:
        if not cell or cell in own:
            continue
        if cell in other or cell in declared:
            extras.append(cell)
            continue
        where = dict(path=path, row=hrow, column=cell, value=cell)
        if cell in alien:
            raise InputError(
                f"a column of the {alien[cell]} format in a {what} file; a motion file has the "
                f"columns of one format ({what}: {csvparse.known_list(columns)}; declare other "
                f"channels with a line '# {EXTRA_COLUMNS_KEY}: {cell}' before the header)",
                **where,
            )
        if csvparse.is_number(cell):
            raise InputError("header cell is a number, not a column name", **where)
        close = difflib.get_close_matches(cell, everything, n=1, cutoff=csvparse.SIMILAR)
        if close:
            raise _typo_error(path, hrow, cell, close[0], what, columns)
        extras.append(cell)
    return extras


def _check_required(path, header, hrow, what, columns) -> None:
    """The required columns are in the header (the message lists the format's columns only)."""
    given = {_names(columns).get(c) for c in header}
    missing = [n for n, spec in columns.items() if spec.required and n not in given]
    if missing:
        raise InputError(
            f"required column(s) missing from the header; known {what} columns: "
            f"{csvparse.known_list(columns)}",
            path=path,
            row=hrow,
            column=missing[0] if len(missing) == 1 else tuple(missing),
        )


def read_with_extras(
    path: str | Path,
    columns: Mapping[str, ColumnSpec],
    what: str,
    carried: Mapping[str, ColumnSpec] | None = None,
    foreign: Mapping[str, Mapping[str, ColumnSpec]] | None = None,
) -> Table:
    """`csvio.read_table`, but a column outside `columns` is read too (module docstring,
    "Other columns in a motion file"), when it is one of `carried` (known columns a file may
    also have), declared in an ``# extra_columns:`` line, or not close to any known name (a
    `difflib` ratio below ``csvparse.SIMILAR`` to every name of `columns`, `carried` and the
    `foreign` formats). A near miss is an `InputError` that names the known column; a column of
    a `foreign` format (name -> columns) is one too. The table holds every column read
    (`extra_columns` lists those outside `columns`)."""
    path = Path(path)
    carried, foreign = carried or {}, foreign or {}
    header, hrow, declared, drow = _header_and_declared(path)
    if not header or all(csvparse.is_number(c) for c in header if c):
        return read_table(path, columns, what)  # no header: read_table says so
    known = {**_names(columns), **_names(carried)}
    _check_declared(path, declared, drow, header, known)
    extras = _classify(path, header, hrow, declared, what, columns, carried, foreign)
    if not extras:
        return read_table(path, columns, what)
    _check_required(path, header, hrow, what, columns)
    spec = {e: carried.get(e, ColumnSpec(EXTRA_UNIT, required=False)) for e in extras}
    return read_table(path, {**columns, **spec}, what)


def extra_columns(table: Table, columns: Mapping[str, ColumnSpec]) -> list[str]:
    """The columns of `table` outside the format `columns` (header order)."""
    return [c for c in table.columns if c not in columns]


def _load(path: str | Path, columns: dict[str, ColumnSpec], what: str) -> Table:
    """A motion file of format `what`, other columns read and noted as ignored."""
    foreign = {k: v for k, v in MOTION_FORMATS.items() if v is not columns}
    table = read_with_extras(path, columns, what, MEASURED_COLUMNS, foreign)
    ignored = extra_columns(table, columns)
    if ignored:
        cols = ", ".join(ignored)
        note(table.path, f"column(s) {cols} ignored for the scenario (not {what} input)")
    return table


# ---- checks and loaders ----------------------------------------------------------------------


def _check_unwrapped(table: Table, column: str, what: str) -> None:
    """No jump of more than HEADING_MAX_STEP_DEG between consecutive rows of `column`."""
    angle = table[column]
    jumps = np.flatnonzero(np.abs(np.diff(angle)) > HEADING_MAX_STEP_DEG)
    if jumps.size:
        i = int(jumps[0]) + 1
        raise table.error(
            f"value '{fmt_value(angle[i])}' jumps by {fmt_value(angle[i] - angle[i - 1])} "
            f"deg from row {table.row_of(i - 1)}; give a continuous (unwrapped) {what}, e.g. 190 "
            "rather than -170",
            index=i,
            column=column,
            value=fmt_value(angle[i]),
        )


def check_vehicle_trajectory(table: Table) -> None:
    """Heading is 0 at the first row and has no jump > 180 deg between rows (unwrapped)."""
    heading = table["heading_deg"]
    if abs(heading[0]) > HEADING_START_TOL_DEG:
        raise table.error(
            f"value '{fmt_value(heading[0])}' at the first row must be 0: world x is the initial "
            "forward direction (rotate the path by -heading[0], or subtract it)",
            index=0,
            column="heading_deg",
            value=fmt_value(heading[0]),
        )
    _check_unwrapped(table, "heading_deg", "heading")


def check_t1_motion(table: Table) -> None:
    """The optional T1 yaw has no jump > 180 deg between rows (unwrapped)."""
    if "t1_yaw_deg" in table:
        _check_unwrapped(table, "t1_yaw_deg", "yaw")


def load_vehicle_trajectory(path: str | Path) -> Table:
    """Read a vehicle trajectory file (`time_s, x_m, y_m, heading_deg[, z_m]`, format a)."""
    table = _load(path, VEHICLE_TRAJECTORY_COLUMNS, "vehicle trajectory")
    check_vehicle_trajectory(table)
    return table


def load_t1_motion(path: str | Path) -> Table:
    """Read a T1 motion file (`time_s, t1_ax_mps2, t1_az_mps2, t1_pitch_deg[, t1_ay_mps2,
    t1_roll_deg, t1_yaw_deg]`, format b)."""
    table = _load(path, T1_MOTION_COLUMNS, "T1 motion")
    check_t1_motion(table)
    return table


def load_sled_pulse(path: str | Path) -> Table:
    """Read a sled acceleration pulse (`time_s, sled_ax_mps2`, format c)."""
    return _load(path, SLED_PULSE_COLUMNS, "sled pulse")
