"""Experimental trials to fit the controller gains against (host side, NumPy only).

## Trial file format

One CSV file per trial, in the general layout of `mjx_rider.csvio` (UTF-8, comma separated,
optional `# key: value` metadata lines, then one header row, then >= 2 data rows). The trial's
name is the file name without `.csv` (`S03_0.4g_aware.csv` -> `S03_0.4g_aware`); names must be
unique within a fit.

```
# subject: S03
# condition: aware
# source: inverted braking sled, 0.4 g, marker-based head angles
time_s,sled_ax_mps2,head_pitch_deg
0.000,0.0,0.12
0.001,0.0,0.12
...
```

Columns (order free; units as in the names):

| group    | columns                                        | unit              | notes          |
|----------|------------------------------------------------|-------------------|----------------|
| time     | `time_s`                                       | s                 | required       |
| input    | `sled_ax_mps2`                                 | m/s^2             | kind `sled`    |
| input    | `x_m`, `y_m`, `heading_deg` (+ optional `z_m`) | m, m, deg (, m)   | kind `vehicle` |
| input    | `t1_ax_mps2`, `t1_az_mps2`, `t1_pitch_deg`     | m/s^2, m/s^2, deg | kind `t1`      |
|          | (+ optional `t1_ay_mps2`, `t1_roll_deg`,       | (m/s^2, deg, deg) |                |
|          | `t1_yaw_deg`: lateral and oblique tests)       |                   |                |
| measured | `head_pitch_deg`, `head_roll_deg`              | deg               | at least one   |
| measured | `head_x_disp_mm`, `head_z_disp_mm`             | mm                | optional, kept |
|          |                                                |                   | (not fitted)   |
| other    | any other column (see *Extra columns*)         | as given          | kept, not used |

- **Inputs:** exactly one complete group: the sled pulse, the vehicle trajectory or the T1 motion
  of `mjx_rider.motion_formats` (same columns, units and sign conventions: sled x forward,
  negative acceleration = braking; vehicle y and heading positive to the left, heading 0 at the
  first row and unwrapped; T1 accelerations along the sled's x forward, y left, z up, z without
  gravity; T1 orientation `Rz(yaw) Ry(pitch) Rx(roll)` in the sled frame, pitch + = forward
  flexion, roll + = to the right, yaw + = to the left and unwrapped). Columns of two groups,
  or an incomplete group, is an error naming the columns.
- **Measured outputs** (absolute head angles, in space, as the model's vestibular sensor; the
  paper's conventions, reference = head upright): `head_pitch_deg` positive = head down
  (flexion), `head_roll_deg` positive = to the right. `head_x_disp_mm`, `head_z_disp_mm`: head
  displacement (mm) along x (forward) and z (up) as the trial's source gives it, e.g. the NBDL
  sled runs; that source does not state the reference point or frame (NBDL head displacement
  is usually reported relative to T1 in the sled frame), so check it before using them. They
  are kept in `Trial.measured` but not fitted (fits read head angles); loading a trial with them
  gives a note. For the NBDL runs the source also gives T1's displacement beside it
  (`experiments/data/nbdl/displacement/`): `mjx-rider validate` rates the head's displacement
  relative to T1 from the two.
- **Extra columns:** a column that is not one of the above is kept in `Trial.extra` (not used
  by the fit) with a note in `Trial.notes`, also printed on stderr ("`<file>: note: ...`",
  naming the file and the columns), when its name is not close to a known column (a `difflib`
  ratio below 0.6 to every column above). A near miss (`head_pich_deg`, `t1_pitch`,
  `head_pitch_rad`) is an error that names the known column: a typo must not silently drop
  data. A channel that is merely named like a known one (`head_y_disp_mm`) is kept when it is
  declared in a metadata line `# extra_columns: head_y_disp_mm` (comma separated). Extra
  columns must hold numbers, as every cell.
- **Sampling:** every interval between consecutive samples <= 20 ms (>= 50 Hz); the error names
  the first row after a longer gap. Non-uniform sampling is fine (trials are resampled).
- **Duration:** last minus first `time_s` >= 0.2 s.
- **Metadata** (all optional; other keys are kept in `Trial.meta`): `# subject: S03`,
  `# condition: aware` or `unaware` (whether the volunteer triggered the sled; checked),
  `# source: ...` (where the data come from; write `synthetic, ...` for generated data),
  `# extra_columns: ...` (above).

`write_trial` writes this format back; `load_trial(write_trial(p, trial))` reproduces the
trial's time, inputs, measured signals, extra columns and metadata exactly.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjx_rider.csvio import TIME, ColumnSpec, InputError, Table, resample, write_table
from mjx_rider.csvparse import SIMILAR
from mjx_rider.motion_formats import (
    EXTRA_COLUMNS_KEY,
    MEASURED_COLUMNS,
    SLED_PULSE_COLUMNS,
    T1_MOTION_COLUMNS,
    VEHICLE_TRAJECTORY_COLUMNS,
    check_t1_motion,
    check_vehicle_trajectory,
    extra_columns,
    note,
    read_with_extras,
)

__all__ = [
    "CONDITIONS",
    "DISPLACEMENTS",
    "INPUT_KINDS",
    "MEASURED",
    "MIN_DURATION_S",
    "MIN_RATE_HZ",
    "TRIAL_COLUMNS",
    "Trial",
    "load_trial",
    "load_trials",
    "split_holdout",
    "write_trial",
]

MIN_RATE_HZ = 50.0
MIN_DURATION_S = 0.2
CONDITIONS = ("aware", "unaware")
MEASURED = ("head_pitch_deg", "head_roll_deg")  # the fitted channels: at least one
DISPLACEMENTS = ("head_x_disp_mm", "head_z_disp_mm")  # kept in Trial.measured, not fitted
# Required input columns of each kind (optional extras listed in _OPTIONAL_INPUTS).
INPUT_KINDS: dict[str, tuple[str, ...]] = {
    "sled": ("sled_ax_mps2",),
    "vehicle": ("x_m", "y_m", "heading_deg"),
    "t1": ("t1_ax_mps2", "t1_az_mps2", "t1_pitch_deg"),
}
_OPTIONAL_INPUTS: dict[str, tuple[str, ...]] = {
    "sled": (),
    "vehicle": ("z_m",),
    "t1": ("t1_ay_mps2", "t1_roll_deg", "t1_yaw_deg"),
}
_TOL = 1e-9


def _optional(spec: ColumnSpec) -> ColumnSpec:
    return dataclasses.replace(spec, required=False)


TRIAL_COLUMNS: dict[str, ColumnSpec] = {TIME: ColumnSpec("s")}
for _fmt_cols in (SLED_PULSE_COLUMNS, VEHICLE_TRAJECTORY_COLUMNS, T1_MOTION_COLUMNS):
    for _name, _spec in _fmt_cols.items():
        if _name != TIME:
            TRIAL_COLUMNS[_name] = _optional(_spec)
for _name in (*MEASURED, *DISPLACEMENTS):
    TRIAL_COLUMNS[_name] = MEASURED_COLUMNS[_name]
del _fmt_cols, _name, _spec


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Trial:
    """One experimental trial: prescribed input, measured head angles and provenance.

    `input_kind` is `'sled'`, `'vehicle'` or `'t1'`; `inputs` maps that kind's columns (see the
    module docstring) and `measured` maps `'head_pitch_deg'` and/or `'head_roll_deg'` (and the
    optional, unfitted `'head_x_disp_mm'`, `'head_z_disp_mm'`) to arrays sampled at `t` (s).
    `extra` holds the file's other columns (kept, not used); `notes` what loading noticed (one
    line each, naming the file). `sha256` is the hash of the source file's bytes (kept by
    `resampled`, so a run manifest points at the file the data came from).
    """

    name: str
    path: Path
    input_kind: str
    t: np.ndarray
    inputs: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]
    meta: dict[str, str]
    sha256: str
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def sample_rate_hz(self) -> float:
        """Median sampling rate."""
        return float(1.0 / np.median(np.diff(self.t)))

    def resampled(self, dt: float) -> Trial:
        """This trial linearly interpolated onto `t[0] + dt * k` (up to the last sample)."""
        try:
            t_new, inputs = resample(self.t, self.inputs, dt)
            _, measured = resample(self.t, self.measured, dt)
            _, extra = resample(self.t, self.extra, dt)
        except ValueError as exc:
            raise InputError(
                f"cannot resample trial '{self.name}': {exc}", path=self.path
            ) from None
        return dataclasses.replace(
            self,
            t=_readonly(t_new),
            inputs={k: _readonly(v) for k, v in inputs.items()},
            measured={k: _readonly(v) for k, v in measured.items()},
            extra={k: _readonly(v) for k, v in extra.items()},
        )


def load_trial(path: str | Path) -> Trial:
    """Read and check one trial file (format in the module docstring); `InputError` if bad.
    Its notes (extra columns, unfitted displacement channels) are logged (`Trial.notes`)."""
    table = read_with_extras(path, TRIAL_COLUMNS, "trial")
    kind = _input_kind(table)
    measured_names = _measured_names(table)
    _check_condition(table)
    _check_sampling(table)
    if kind == "vehicle":
        check_vehicle_trajectory(table)
    if kind == "t1":
        check_t1_motion(table)
    input_names = [c for c in (*INPUT_KINDS[kind], *_OPTIONAL_INPUTS[kind]) if c in table]
    extra = extra_columns(table, TRIAL_COLUMNS)
    disp = [c for c in DISPLACEMENTS if c in table]
    notes = []
    if disp:
        notes.append(
            f"measured {', '.join(disp)} kept in Trial.measured, not fitted (fits read head "
            "angles; reference as the file's source gives it; mjx-rider validate rates the NBDL "
            "runs' head displacement relative to T1)"
        )
    if extra:
        notes.append(f"extra column(s) {', '.join(extra)} kept in Trial.extra, not used")
    return Trial(
        name=table.path.stem,
        path=table.path,
        input_kind=kind,
        t=table[TIME],
        inputs={c: table[c] for c in input_names},
        measured={c: table[c] for c in (*measured_names, *disp)},
        meta=dict(table.meta),
        sha256=table.sha256,
        extra={c: table[c] for c in extra},
        notes=tuple(note(table.path, n) for n in notes),
    )


def _input_kind(table: Table) -> str:
    """The one input kind whose columns the header has, all of its required ones."""
    touched = {
        kind: [c for c in (*cols, *_OPTIONAL_INPUTS[kind]) if c in table]
        for kind, cols in INPUT_KINDS.items()
    }
    kinds = [k for k, cols in touched.items() if cols]
    if len(kinds) > 1:
        cols = tuple(c for k in kinds for c in touched[k])
        raise table.error(
            "input columns of more than one kind (" + " and ".join(kinds) + "); a trial has "
            "exactly one input: " + _kinds_text(),
            row=table.header_row,
            column=cols,
        )
    if not kinds:
        raise table.error(
            "no input columns; a trial needs exactly one input: " + _kinds_text(),
            row=table.header_row,
            column=tuple(c for cols in INPUT_KINDS.values() for c in cols),
        )
    kind = kinds[0]
    missing = [c for c in INPUT_KINDS[kind] if c not in table]
    if missing:
        raise table.error(
            f"incomplete '{kind}' input: missing from the header (a '{kind}' trial needs "
            + ", ".join(INPUT_KINDS[kind])
            + ")",
            row=table.header_row,
            column=missing[0] if len(missing) == 1 else tuple(missing),
        )
    return kind


def _measured_names(table: Table) -> list[str]:
    """The measured head angles in the header (at least one)."""
    names = [c for c in MEASURED if c in table]
    if not names:
        raise table.error(
            "no measured output; a trial needs head_pitch_deg and/or head_roll_deg",
            row=table.header_row,
            column=MEASURED,
        )
    return names


def _check_condition(table: Table) -> None:
    """The optional `# condition:` metadata is one of `CONDITIONS`."""
    condition = table.meta.get("condition")
    if condition is not None and condition not in CONDITIONS:
        raise table.error(
            f"metadata 'condition': value '{condition}' is not one of " + " | ".join(CONDITIONS),
            row=table.meta_rows["condition"],
            value=condition,
        )


def _check_sampling(table: Table) -> None:
    """Every interval <= 1 / MIN_RATE_HZ and the trial lasts >= MIN_DURATION_S."""
    t = table[TIME]
    gaps = np.diff(t)
    max_gap = 1.0 / MIN_RATE_HZ
    slow = np.flatnonzero(gaps > max_gap * (1 + _TOL))
    if slow.size:
        i = int(slow[0]) + 1
        worst = float(gaps.max())
        raise table.error(
            f"gap of {gaps[i - 1]:.6g} s since row {table.row_of(i - 1)} "
            f"({1.0 / gaps[i - 1]:.3g} Hz); trials must be sampled at {MIN_RATE_HZ:g} Hz or "
            f"faster (every interval <= {max_gap * 1000:g} ms); {slow.size} interval(s) too "
            f"long, the longest {worst:.6g} s",
            index=i,
            column=TIME,
            value=f"{t[i]:.10g}",
        )
    duration = float(t[-1] - t[0])
    if duration < MIN_DURATION_S - _TOL:
        raise table.error(
            f"trial lasts {duration:.6g} s (from {t[0]:.10g} s at row {table.row_of(0)}); "
            f"it must last at least {MIN_DURATION_S:g} s",
            index=-1,
            column=TIME,
            value=f"{t[-1]:.10g}",
        )


def _kinds_text() -> str:
    return "; ".join(f"{k}: {', '.join(cols)}" for k, cols in INPUT_KINDS.items())


def load_trials(paths: str | Path | Iterable[str | Path]) -> list[Trial]:
    """Load several trials. A directory stands for its `*.csv` files (sorted by name).

    Raises `InputError` if nothing is given, a directory has no CSV file, or two trials have
    the same name (file stem).
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            found = sorted(p.glob("*.csv"))
            if not found:
                raise InputError("directory has no *.csv trial files", path=p)
            files.extend(found)
        else:
            files.append(p)
    if not files:
        raise InputError("no trial files given")
    trials = [load_trial(f) for f in files]
    first: dict[str, Path] = {}
    for tr in trials:
        if tr.name in first:
            raise InputError(
                f"trial name '{tr.name}' also used by {first[tr.name]}; trial names (file "
                "names without .csv) must be unique",
                path=tr.path,
            )
        first[tr.name] = tr.path
    return trials


def split_holdout(
    trials: Sequence[Trial], holdout_names: str | Iterable[str]
) -> tuple[list[Trial], list[Trial]]:
    """Split into (fit, test): `test` are the trials named in `holdout_names` (input order kept).

    Raises `InputError` naming unknown names (with the known ones), or if no trial is left to fit.
    """
    if isinstance(holdout_names, str):
        holdout_names = [holdout_names]
    wanted = list(dict.fromkeys(holdout_names))
    known = [tr.name for tr in trials]
    unknown = [n for n in wanted if n not in known]
    if unknown:
        hints = []
        for n in unknown:
            close = difflib.get_close_matches(n, known, n=1, cutoff=0.6)
            hints.append(f"'{n}'" + (f" (did you mean '{close[0]}'?)" if close else ""))
        raise InputError(
            "unknown hold-out trial name(s): "
            + ", ".join(hints)
            + "; known trials: "
            + (", ".join(known) if known else "(none)")
        )
    held = set(wanted)
    fit = [tr for tr in trials if tr.name not in held]
    test = [tr for tr in trials if tr.name in held]
    if not fit:
        raise InputError("every trial is held out; no trial is left to fit")
    return fit, test


def _declare_near_misses(trial: Trial) -> dict[str, str]:
    """`trial.meta`, with the extra columns that `load_trial` would take for typos (names close
    to a known column) added to its `# extra_columns:` line."""
    meta = dict(trial.meta)
    declared = [n.strip() for n in meta.get(EXTRA_COLUMNS_KEY, "").split(",") if n.strip()]
    near = [
        c
        for c in trial.extra
        if c not in declared and difflib.get_close_matches(c, list(TRIAL_COLUMNS), 1, SIMILAR)
    ]
    if near:
        meta[EXTRA_COLUMNS_KEY] = ", ".join([*declared, *near])
    return meta


def write_trial(path: str | Path, trial: Trial) -> Path:
    """Write `trial` in the trial file format (full float64 precision, metadata first; extra
    columns named like known ones are declared in `# extra_columns:`)."""
    if trial.input_kind not in INPUT_KINDS:
        raise ValueError(f"unknown input_kind {trial.input_kind!r}; one of {list(INPUT_KINDS)}")
    allowed = (*INPUT_KINDS[trial.input_kind], *_OPTIONAL_INPUTS[trial.input_kind])
    if set(INPUT_KINDS[trial.input_kind]) - set(trial.inputs) or set(trial.inputs) - set(allowed):
        raise ValueError(
            f"inputs {sorted(trial.inputs)} do not match kind '{trial.input_kind}' ({allowed})"
        )
    measured = (*MEASURED, *DISPLACEMENTS)
    if not set(trial.measured) & set(MEASURED) or set(trial.measured) - set(measured):
        raise ValueError(
            f"measured {sorted(trial.measured)} must hold one of {MEASURED} and no other than "
            f"{measured}"
        )
    known = [c for c in trial.extra if c in TRIAL_COLUMNS]
    if known:
        raise ValueError(f"extra columns {known} are trial columns; give them as such")
    columns = {TIME: trial.t}
    columns.update({c: trial.inputs[c] for c in allowed if c in trial.inputs})
    columns.update({c: trial.measured[c] for c in measured if c in trial.measured})
    columns.update(trial.extra)
    return write_table(path, columns, _declare_near_misses(trial))
