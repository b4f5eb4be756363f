"""Scenarios from measured inputs: sampled arrays, or the prescribed-motion CSV files of
`mjx_rider.motion_formats` (host side, NumPy only).

``from_sled_arrays`` / ``from_vehicle_arrays`` / ``from_t1_motion`` (3-D T1 motion, a
:class:`T1Motion`; ``from_t1_arrays`` is its sagittal case) build a
:class:`~mjx_rider.scenarios.Scenario` from samples that may be non-uniform (``tuning.fit``
uses them for trials): the first sample is scenario time 0, the input is linearly resampled onto
the simulation step and a ``lead_in`` of steady motion goes before it. ``from_sled_csv`` /
``from_vehicle_csv`` / ``from_t1_csv`` read and check a file and call them; ``from_csv`` picks
the format by the header's columns (``scenarios.get`` reads ``.csv`` names through it). A file
must last at least one simulation step and at most ``MAX_CSV_DURATION_S``; motion that
overflows when integrated or differentiated is an error naming the file's largest value.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjx_rider import csvio, motion_formats
from mjx_rider.csvio import InputError
from mjx_rider.scenarios import Scenario, driven_joints, from_longitudinal, running_integral

__all__ = [
    "CSV_FORMATS",
    "MAX_CSV_DURATION_S",
    "T1Motion",
    "from_csv",
    "from_sled_arrays",
    "from_sled_csv",
    "from_t1_arrays",
    "from_t1_csv",
    "from_t1_motion",
    "from_vehicle_arrays",
    "from_vehicle_csv",
    "t1_offset",
]

MAX_CSV_DURATION_S = 3600.0  # s, longest scenario file (an hour; longer is likely ms given as s)


# ---- from sampled arrays ---------------------------------------------------------------------


def _event_grid(t_src: np.ndarray, dt: float) -> np.ndarray:
    """``dt * k`` (s) from 0 to the input's duration ``t_src[-1] - t_src[0]`` (whole steps)."""
    return dt * np.arange(int(np.floor((t_src[-1] - t_src[0]) / dt)) + 1)


def _derivatives(t_src: np.ndarray, y: np.ndarray, dt: float, t_new: np.ndarray):
    """Resample ``y`` (columns) onto ``t_new`` and differentiate twice (central differences)."""
    yn = np.stack([np.interp(t_new, t_src, c) for c in np.atleast_2d(y.T)], 1)
    v = np.gradient(yn, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    return yn, v, a


def _with_lead_in(name, t_ev, pos, vel, acc, dt, lead_in, description) -> Scenario:
    n = round(lead_in / dt)
    tl = -lead_in + dt * np.arange(n)
    v0 = vel[0].copy()
    v0[3] = 0.0
    pre_pos = pos[0] + (tl[:, None] - 0.0) * v0
    pre = (pre_pos, np.repeat(v0[None], n, 0), np.zeros((n, 4)))
    return Scenario(
        name,
        dt,
        np.concatenate([tl, t_ev]),
        np.concatenate([pre[0], pos]),
        np.concatenate([pre[1], vel]),
        np.concatenate([pre[2], acc]),
        description=description,
    )


def from_sled_arrays(
    name: str,
    t: np.ndarray,
    ax: np.ndarray,
    dt: float,
    lead_in: float = 1.0,
    description: str = "",
) -> Scenario:
    """A straight-line sled pulse from samples (the kinematics of :func:`from_sled_csv`).

    ``t`` (s, increasing; may be non-uniform): its first sample is scenario time 0. ``ax``
    (m/s^2): forward acceleration of the sled, negative = braking. It is linearly resampled onto
    ``dt * k`` for k = 0 .. floor((t[-1] - t[0]) / dt). A pulse whose net speed change is
    negative (braking) starts at the speed that makes it end at rest, any other at rest; the
    ``lead_in`` (s, rounded to whole steps) before it runs at that speed with zero acceleration.
    """
    t = np.asarray(t, float)
    t_ev = _event_grid(t, dt)
    a = np.interp(t_ev + t[0], t, ax)
    # start at the speed that makes the pulse end at rest if it is a braking pulse
    dv = np.trapezoid(a, dx=dt)
    v0 = max(-dv, 0.0)
    n = round(lead_in / dt)
    t_all = np.concatenate([-lead_in + dt * np.arange(n), t_ev])
    a_full = np.concatenate([np.zeros(n), a])
    return from_longitudinal(name, t_all, a_full, v0, dt, description)


def from_vehicle_arrays(
    name: str,
    t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    heading_deg: np.ndarray,
    dt: float,
    z: np.ndarray | None = None,
    lead_in: float = 1.0,
    description: str = "",
) -> Scenario:
    """A vehicle trajectory from samples (the kinematics of :func:`from_vehicle_csv`).

    ``t`` (s, increasing; may be non-uniform): its first sample is scenario time 0. ``x``, ``y``
    (m): world position, x = the forward direction at the first sample, y positive to the left;
    ``heading_deg`` (deg): yaw about world z (up), positive to the left, 0 at the first sample
    and unwrapped; ``z`` (m, up; None = flat road). The path is linearly resampled onto
    ``t[0] + dt * k`` for k = 0 .. floor((t[-1] - t[0]) / dt) and differentiated twice by central
    differences. During the ``lead_in`` (s, rounded to whole steps) the vehicle moves straight at
    the first sample's translational velocity (zero yaw rate, zero acceleration).
    """
    t = np.asarray(t, float)
    zc = np.zeros_like(t) if z is None else z
    cols = np.stack([x, y, zc, np.deg2rad(heading_deg)], 1)
    t_ev = t[0] + _event_grid(t, dt)
    pos, vel, acc = _derivatives(t, cols, dt, t_ev)
    return _with_lead_in(name, t_ev - t_ev[0], pos, vel, acc, dt, lead_in, description)


def _seat_below_t1() -> float:
    """The rider model's seat-to-T1 height (m)."""
    from mjx_rider import model as M

    return M.load().meta["anthropometry"]["seat_below_t1"]


class T1Motion(NamedTuple):
    """Sampled T1 motion: the columns of the T1 motion format (``motion_formats``, format b).

    ``t`` (s, increasing; may be non-uniform). ``ax``, ``az`` and ``ay`` (m/s^2): the T1 point's
    linear acceleration along the sled's x (forward), z (up) and y (left), kinematic (gravity
    not included, 0 at rest). ``pitch_deg``, ``roll_deg``, ``yaw_deg`` (deg, relative to the
    initial posture): T1's orientation in the sled frame is ``Rz(yaw) Ry(pitch) Rx(roll)``;
    pitch + = forward flexion, roll + = to the right, yaw + = to the left. None = 0 throughout.
    """

    t: np.ndarray
    ax: np.ndarray
    az: np.ndarray
    pitch_deg: np.ndarray
    ay: np.ndarray | None = None
    roll_deg: np.ndarray | None = None
    yaw_deg: np.ndarray | None = None

    @classmethod
    def from_columns(cls, t: np.ndarray, columns: Mapping[str, np.ndarray]) -> T1Motion:
        """From the format's column names (``t1_ax_mps2``, ..., optional ones may be absent)."""
        return cls(
            t,
            columns["t1_ax_mps2"],
            columns["t1_az_mps2"],
            columns["t1_pitch_deg"],
            columns.get("t1_ay_mps2"),
            columns.get("t1_roll_deg"),
            columns.get("t1_yaw_deg"),
        )


def t1_offset(h: float, pitch, roll, yaw) -> np.ndarray:
    """T1 minus seat (m, shape ``(..., 3)``, sled frame x, y, z) for the torso rotation
    ``Rz(yaw) Ry(pitch) Rx(roll)`` (rad) of the offset ``h`` (m) straight above the seat: the
    model's joint chain (vehicle ``veh_yaw``, then the torso's ``t1_pitch``, ``t1_roll``)::

        h (cos r sin p cos y + sin r sin y,  cos r sin p sin y - sin r cos y,  cos r cos p)
    """
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    cy, sy = np.cos(yaw), np.sin(yaw)
    ux, uy, uz = cr * sp, -sr, cr * cp  # Ry(p) Rx(r) e_z
    return h * np.stack([cy * ux - sy * uy, sy * ux + cy * uy, uz], -1)


def _offset_acceleration(h: float, ang: np.ndarray, d1: np.ndarray, d2: np.ndarray):
    """d2/dt2 of :func:`t1_offset` ((T, 3)) from the angles (pitch, roll, yaw: ``ang``, rad)
    and their first and second time derivatives ``d1``, ``d2`` (columns in the same order).

    With ``u(p, r) = Ry(p) Rx(r) e_z = (cr sp, -sr, cr cp)`` and ``J v = e_z x v``, the offset
    ``h Rz(y) u`` has the acceleration ``h Rz(y) [u'' + 2 y' J u' + y'' J u + y'^2 J J u]``,
    ``u' = u_p p' + u_r r'`` and ``u'' = u_p p'' + u_pp p'^2 + u_r r'' + u_rr r'^2 + 2 u_pr p' r'``.
    Written so that with roll and yaw 0 every added term is an exact 0 and the sagittal sum
    ``h (cp p'' - sp p'^2, 0, -sp p'' - cp p'^2)`` comes out to the last bit.
    """
    p, r, y = ang.T
    dp, dr, dy = d1.T
    ddp, ddr, ddy = d2.T
    cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    u = (cr * sp, -sr, cr * cp)
    u_p = (cr * cp, 0.0, -(cr * sp))
    u_pp = (-(cr * sp), 0.0, -(cr * cp))
    u_r = (-(sr * sp), -cr, -(sr * cp))
    u_rr = (-(cr * sp), sr, -(cr * cp))
    u_pr = (-(sr * cp), 0.0, sr * sp)
    dp2, dr2 = dp**2, dr**2
    rel = [
        u_p[k] * ddp + u_pp[k] * dp2 + (u_r[k] * ddr + u_rr[k] * dr2 + 2.0 * u_pr[k] * dp * dr)
        for k in range(3)
    ]
    du = [u_p[k] * dp + u_r[k] * dr for k in range(3)]
    # the yaw terms: J v = (-v_y, v_x, 0), J J v = (-v_x, -v_y, 0)
    rel[0] = rel[0] + (-2.0 * dy * du[1] - ddy * u[1] - dy**2 * u[0])
    rel[1] = rel[1] + (2.0 * dy * du[0] + ddy * u[0] - dy**2 * u[1])
    cy, sy = np.cos(y), np.sin(y)
    return h * np.stack([cy * rel[0] - sy * rel[1], sy * rel[0] + cy * rel[1], rel[2]], 1)


def _seat_motion(t_ev, acc, ang, dt, h):
    """Seat position, velocity, acceleration ((T, 4) each: x, y, z, yaw) that move T1 = seat +
    ``t1_offset(h, *ang.T)`` with the linear acceleration ``acc`` ((T, 3), x, y, z) under the
    prescribed rotation ``ang`` ((T, 3) pitch, roll, yaw, rad; the yaw is the vehicle's);
    also the angles' rates ((T, 3))."""
    d1 = np.gradient(ang, dt, axis=0)
    d2 = np.gradient(d1, dt, axis=0)
    # seat acceleration = T1 acceleration - d2/dt2 of the offset, integrated twice
    seat_acc = acc - _offset_acceleration(h, ang, d1, d2)
    vel = [running_integral(c, dt) for c in seat_acc.T]
    pos = [running_integral(v, dt) for v in vel]
    joints = [
        driven_joints(t_ev, *xyz, yaw=y)
        for xyz, y in ((pos, ang[:, 2]), (vel, d1[:, 2]), (list(seat_acc.T), d2[:, 2]))
    ]
    return (*joints, d1)


def from_t1_arrays(
    name: str,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    pitch_deg: np.ndarray,
    dt: float,
    lead_in: float = 1.0,
    t1_height: float | None = None,
    description: str = "",
) -> Scenario:
    """Planar (sagittal) T1-driven mode from samples: :func:`from_t1_motion` of
    ``T1Motion(t, ax, az, pitch_deg)`` (lateral acceleration, roll and yaw 0)."""
    motion = T1Motion(t, ax, az, pitch_deg)
    return from_t1_motion(name, motion, dt, lead_in, t1_height, description)


def from_t1_motion(
    name: str,
    motion: T1Motion,
    dt: float,
    lead_in: float = 1.0,
    t1_height: float | None = None,
    description: str = "",
) -> Scenario:
    """T1-driven mode from samples (the kinematics of :func:`from_t1_csv`).

    ``motion`` (:class:`T1Motion`): its first sample is scenario time 0; every channel is
    linearly resampled onto ``dt * k`` for k = 0 .. floor((t[-1] - t[0]) / dt), the angles are
    differentiated twice by central differences. The torso's pitch and roll hinges at the seat
    are prescribed (``t1_drive = 1``, ``t1_pos`` / ``t1_vel``), the T1 yaw is the vehicle's yaw
    reference, and the vehicle's x/y/z reference (the seat) is chosen so that the T1 point,
    ``t1_height`` (m; default: the model's) above the seat at rest and turned with the torso
    (:func:`t1_offset`), follows the measured acceleration: seat acceleration = T1 acceleration
    - d2/dt2 of the offset, integrated twice from rest. During the ``lead_in`` (s, rounded to
    whole steps) the seat is at rest and the angles hold their first values.
    """
    t = np.asarray(motion.t, float)
    h = _seat_below_t1() if t1_height is None else t1_height
    t_ev = _event_grid(t, dt)

    def on_grid(y):
        return np.zeros_like(t_ev) if y is None else np.interp(t_ev + t[0], t, y)

    acc = np.stack([on_grid(motion.ax), on_grid(motion.ay), on_grid(motion.az)], 1)
    angles = (motion.pitch_deg, motion.roll_deg, motion.yaw_deg)
    ang = np.deg2rad(np.stack([on_grid(a) for a in angles], 1))
    pos, vel, veh_acc, rates = _seat_motion(t_ev, acc, ang, dt, h)
    s = _with_lead_in(name, t_ev, pos, vel, veh_acc, dt, lead_in, description)
    n = s.steps - len(t_ev)
    return Scenario(
        s.name,
        dt,
        s.t,
        s.veh_pos,
        s.veh_vel,
        s.veh_acc,
        t1_pos=np.concatenate([np.repeat(ang[:1, :2], n, 0), ang[:, :2]]),
        t1_vel=np.concatenate([np.zeros((n, 2)), rates[:, :2]]),
        t1_drive=1.0,
        description=s.description,
    )


# ---- from files ------------------------------------------------------------------------------


def _check_span(tab: csvio.Table, dt: float) -> None:
    """The file's time span holds at least 2 simulation steps and at most MAX_CSV_DURATION_S."""
    t = tab.columns["time_s"]
    span = float(t[-1] - t[0])
    if not span <= MAX_CSV_DURATION_S:
        raise tab.error(
            f"the file lasts {span:.6g} s (from {t[0]:.10g} s at row {tab.row_of(0)}); a scenario "
            f"may last at most {MAX_CSV_DURATION_S:g} s (time_s is in seconds: milliseconds?)",
            index=-1,
            column="time_s",
            value=f"{t[-1]:.10g}",
        )
    if np.floor(span / dt) < 1:
        raise tab.error(
            f"the file lasts {span:.6g} s (from {t[0]:.10g} s at row {tab.row_of(0)}), less than "
            f"one simulation step ({dt:g} s); give a longer input",
            index=-1,
            column="time_s",
            value=f"{t[-1]:.10g}",
        )


def _check_finite(scn: Scenario, tab: csvio.Table, columns) -> Scenario:
    """``scn`` if its kinematics are finite; else an error naming the largest value of the
    file's format ``columns`` (huge values overflow when integrated or differentiated)."""
    arrays = [scn.veh_pos, scn.veh_vel, scn.veh_acc]
    arrays += [a for a in (scn.t1_pos, scn.t1_vel) if a is not None]
    if all(np.all(np.isfinite(a)) for a in arrays):
        return scn
    used = {c: v for c, v in tab.columns.items() if c in columns and c != "time_s"}
    col, i = max(
        ((c, int(np.argmax(np.abs(v)))) for c, v in used.items()),
        key=lambda ci: abs(used[ci[0]][ci[1]]),
    )
    x = used[col][i]
    raise tab.error(
        f"value '{x:.10g}' is too large: the motion computed from the file overflows "
        "(velocity or acceleration not finite); check the units",
        index=i,
        column=col,
        value=f"{x:.10g}",
    )


def _description(what: str, tab: csvio.Table, columns) -> str:
    """``"<what> from <file>"``, and the columns the file carries besides the format's."""
    ignored = motion_formats.extra_columns(tab, columns)
    extra = f" (columns not used: {', '.join(ignored)})" if ignored else ""
    return f"{what} from {tab.path.name}{extra}"


def from_sled_csv(path: str | Path, dt: float, lead_in: float = 1.0) -> Scenario:
    """A sled pulse file (``motion_formats.load_sled_pulse`` documents the format; see
    :func:`from_sled_arrays`)."""
    tab = motion_formats.load_sled_pulse(path)
    _check_span(tab, dt)
    cols = motion_formats.SLED_PULSE_COLUMNS
    with np.errstate(over="ignore", invalid="ignore"):  # overflow: _check_finite tells
        scn = from_sled_arrays(
            Path(path).stem,
            tab.columns["time_s"],
            tab.columns["sled_ax_mps2"],
            dt,
            lead_in,
            _description("sled pulse", tab, cols),
        )
    return _check_finite(scn, tab, cols)


def from_vehicle_csv(path: str | Path, dt: float, lead_in: float = 1.0) -> Scenario:
    """A vehicle trajectory file (``motion_formats.load_vehicle_trajectory`` documents the
    format; see :func:`from_vehicle_arrays`)."""
    tab = motion_formats.load_vehicle_trajectory(path)
    _check_span(tab, dt)
    c, cols = tab.columns, motion_formats.VEHICLE_TRAJECTORY_COLUMNS
    with np.errstate(over="ignore", invalid="ignore"):  # overflow: _check_finite tells
        scn = from_vehicle_arrays(
            Path(path).stem,
            c["time_s"],
            c["x_m"],
            c["y_m"],
            c["heading_deg"],
            dt,
            z=c.get("z_m"),
            lead_in=lead_in,
            description=_description("vehicle trajectory", tab, cols),
        )
    return _check_finite(scn, tab, cols)


def from_t1_csv(
    path: str | Path, dt: float, lead_in: float = 1.0, t1_height: float | None = None
) -> Scenario:
    """A T1 motion file (``motion_formats.load_t1_motion`` documents the format; see
    :func:`from_t1_motion`): measured T1 acceleration (x, z, optional y) and rotation (pitch,
    optional roll and yaw) drive the torso and the seat."""
    tab = motion_formats.load_t1_motion(path)
    _check_span(tab, dt)
    cols = motion_formats.T1_MOTION_COLUMNS
    motion = T1Motion.from_columns(tab.columns["time_s"], tab.columns)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow: _check_finite tells
        scn = from_t1_motion(
            Path(path).stem,
            motion,
            dt,
            lead_in=lead_in,
            t1_height=t1_height,
            description=_description("T1 motion", tab, cols),
        )
    return _check_finite(scn, tab, cols)


# Scenario file formats, in the order that wins a tie in the detection by columns.
CSV_FORMATS: dict[str, tuple[dict[str, csvio.ColumnSpec], Callable[..., Scenario]]] = {
    "vehicle trajectory": (motion_formats.VEHICLE_TRAJECTORY_COLUMNS, from_vehicle_csv),
    "sled pulse": (motion_formats.SLED_PULSE_COLUMNS, from_sled_csv),
    "T1 motion": (motion_formats.T1_MOTION_COLUMNS, from_t1_csv),
}


def _formats_text() -> str:
    return "; ".join(
        f"{name}: " + ", ".join(c if s.required else f"[{c}]" for c, s in cols.items())
        for name, (cols, _) in CSV_FORMATS.items()
    )


def _numeric(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def from_csv(path: str | Path, dt: float) -> Scenario:
    """A scenario file of any of the ``CSV_FORMATS``: the one whose columns the header is
    closest to (``csvio.closest_format``), so a typo in a column name is reported against the
    right format. A missing file, or a header close to no format, is an `InputError`."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such scenario file")
    header, row = csvio.read_header(p)
    inputs = [c for c in header if c not in motion_formats.MEASURED_COLUMNS]
    kind = csvio.closest_format(inputs, {k: cols for k, (cols, _) in CSV_FORMATS.items()})
    if kind is None:
        if not row or all(_numeric(c) for c in header if c):
            why = "no header row (the first line that is not a '#' line names the columns)"
            row = row or None
        else:
            why = f"the header ({', '.join(header)}) matches no scenario file format"
        raise InputError(
            f"{why}; a scenario file has the columns of one of: {_formats_text()}",
            path=p,
            row=row,
        )
    return CSV_FORMATS[kind][1](p, dt)
