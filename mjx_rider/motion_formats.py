"""The prescribed-motion file formats (scenario inputs): vehicle trajectory, T1 motion and sled
acceleration pulse - their columns, the checks beyond the general CSV layout of
`mjx_rider.csvio`, and their loaders (host side, NumPy only). `mjx_rider.measured_scenarios`
turns a loaded file into a scenario.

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
head-neck models are validated (planar, sagittal plane).

| column          | unit  | required | meaning                                                 |
|-----------------|-------|----------|---------------------------------------------------------|
| `time_s`        | s     | yes      | time, strictly increasing                               |
| `t1_ax_mps2`    | m/s^2 | yes      | T1 linear acceleration along sled x (forward)           |
| `t1_az_mps2`    | m/s^2 | yes      | T1 linear acceleration along sled z (up); kinematic     |
|                 |       |          | acceleration, gravity NOT included (0 at rest)          |
| `t1_pitch_deg`  | deg   | yes      | T1 rotation about the sled's lateral axis, positive =   |
|                 |       |          | forward flexion (T1 tilting forward/down); relative to  |
|                 |       |          | the initial posture                                     |

The sled frame is fixed to the sled (for a straight-line sled it does not rotate): x forward,
z up, y to the left.

A T1 motion file may also carry the recorded head response beside its input, as the NBDL
volunteer runs do (`T1_MOTION_RESPONSE_COLUMNS`, all optional): `head_pitch_deg`,
`head_roll_deg` (deg, as in a trial) and `head_x_disp_mm`, `head_z_disp_mm` (mm). They are read
and returned with the table (so one reader gives a run's input and its measurement) and ignored
by the scenario built from the file.

### c. Sled acceleration pulse - `load_sled_pulse(path)`
Straight-line acceleration of the sled or vehicle (e.g. the inverted braking sled of the paper's
volunteer trials, or its 1.7 g linear sled scenario).

| column         | unit  | required | meaning                                                  |
|----------------|-------|----------|----------------------------------------------------------|
| `time_s`       | s     | yes      | time, strictly increasing                                |
| `sled_ax_mps2` | m/s^2 | yes      | forward acceleration of the sled; negative = braking     |

(g = 9.80665 m/s^2, so 0.4 g braking is `sled_ax_mps2 = -3.92266`.)

## Which format a scenario file is
`mjx_rider.scenarios.get` reads a `.csv` scenario as the format whose columns its header is
closest to (`closest_format`: exact names count 1, near misses their `difflib` similarity), so a
typo such as `sled_ax_mps` is reported as an unknown column of the sled pulse, with the near miss
and that format's columns.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_rider.csvio import TIME, ColumnSpec, Table, fmt_value, read_table

__all__ = [
    "G0",
    "HEADING_MAX_STEP_DEG",
    "HEADING_START_TOL_DEG",
    "SLED_PULSE_COLUMNS",
    "T1_MOTION_COLUMNS",
    "T1_MOTION_RESPONSE_COLUMNS",
    "VEHICLE_TRAJECTORY_COLUMNS",
    "check_vehicle_trajectory",
    "load_sled_pulse",
    "load_t1_motion",
    "load_vehicle_trajectory",
]

G0 = 9.80665  # standard gravity, m/s^2
HEADING_START_TOL_DEG = 1e-3
HEADING_MAX_STEP_DEG = 180.0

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
}
T1_MOTION_RESPONSE_COLUMNS: dict[str, ColumnSpec] = {
    "head_pitch_deg": ColumnSpec("deg", required=False),
    "head_roll_deg": ColumnSpec("deg", required=False),
    "head_x_disp_mm": ColumnSpec("mm", required=False),
    "head_z_disp_mm": ColumnSpec("mm", required=False),
}
SLED_PULSE_COLUMNS: dict[str, ColumnSpec] = {
    TIME: ColumnSpec("s"),
    "sled_ax_mps2": ColumnSpec("m/s^2"),
}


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
    jumps = np.flatnonzero(np.abs(np.diff(heading)) > HEADING_MAX_STEP_DEG)
    if jumps.size:
        i = int(jumps[0]) + 1
        raise table.error(
            f"value '{fmt_value(heading[i])}' jumps by {fmt_value(heading[i] - heading[i - 1])} "
            f"deg from row {table.row_of(i - 1)}; give a continuous (unwrapped) heading, e.g. 190 "
            "rather than -170",
            index=i,
            column="heading_deg",
            value=fmt_value(heading[i]),
        )


def load_vehicle_trajectory(path: str | Path) -> Table:
    """Read a vehicle trajectory file (`time_s, x_m, y_m, heading_deg[, z_m]`, format a)."""
    table = read_table(path, VEHICLE_TRAJECTORY_COLUMNS, "vehicle trajectory")
    check_vehicle_trajectory(table)
    return table


def load_t1_motion(path: str | Path) -> Table:
    """Read a T1 motion file (`time_s, t1_ax_mps2, t1_az_mps2, t1_pitch_deg`, format b; the
    optional recorded head columns `T1_MOTION_RESPONSE_COLUMNS` are read too)."""
    return read_table(path, {**T1_MOTION_COLUMNS, **T1_MOTION_RESPONSE_COLUMNS}, "T1 motion")


def load_sled_pulse(path: str | Path) -> Table:
    """Read a sled acceleration pulse (`time_s, sled_ax_mps2`, format c)."""
    return read_table(path, SLED_PULSE_COLUMNS, "sled pulse")
