"""Prescribed-motion scenarios: the :class:`Scenario` and :class:`Drive` types, the paper's sled,
circle and braking tests, and ``get`` (a name or a CSV file) and ``stack``.

A :class:`Scenario` is host-side (NumPy) and fixed-length: reference position, velocity and
acceleration of the vehicle's four driven joints (x, y, z, yaw) on the simulation step, plus
optional prescribed T1 rotation. ``Scenario.drive()`` gives the JAX arrays a rollout scans over.

Every scenario starts with a ``lead_in`` (default 1 s) of steady motion so the head settles under
gravity before the event at t = 0; reported times run from ``-lead_in``.

Paper scenarios (SCIENCE.md, figures 5-12):
* ``sled``: 0 -> ~180 km/h at +1.7 g for 3 s, 2 s at constant speed, -1.7 g for 3 s.
* ``circle``: uniform circle to the left, 0.8 g lateral, radius 5 m, 8 s (omega ~ 1.25 rad/s);
  the lead-in runs straight at the circle's speed, so the lateral load steps on at t = 0.
* ``braking_0.2g`` / ``braking_0.4g``: inverted braking sled, steady deceleration from a speed
  that ends at rest after ``duration`` (volunteer trials, N=8, aware/unaware).
* ``braking_0.2g_4s`` / ``braking_0.4g_4s``: beyond the paper, the same decelerations held for
  4 s (to rest from ~28 / ~56 km/h): steady phases long enough to show a controller's limit
  cycle that the 1.5 s tests cut off (issue 10's smoothness rows; ``mjx-rider validate`` runs
  them beside the paper's four).

Impact pulses: ``pulse_frontal_<g>g`` / ``pulse_lateral_<g>g`` (``mjx_rider.pulses``).

Measured inputs: ``from_sled_arrays`` / ``from_vehicle_arrays`` / ``from_t1_arrays`` build a
scenario from sampled arrays (``tuning.prepare`` uses them for trials); ``from_sled_csv`` /
``from_vehicle_csv`` / ``from_t1_csv`` read and check a file (``mjx_rider.motion_formats``) and
call them; they live in ``mjx_rider.measured_scenarios``.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.motion_formats import G0  # standard gravity: the one "g" (= the model's gravity)

MIN_EVENT_S = 0.05  # s, least event time (t >= 0) a truncated scenario keeps: >= 2 samples at
# the rollout's default recording step (20 ms); a shorter one has nothing to summarise


class Drive(NamedTuple):
    """Per-step JAX inputs of a rollout (leading axis = time)."""

    veh_pos: jnp.ndarray  # (T, 4) x, y, z (m), yaw (rad)
    veh_vel: jnp.ndarray  # (T, 4)
    veh_acc: jnp.ndarray  # (T, 4)
    t1_pos: jnp.ndarray  # (T, 2) prescribed torso pitch, roll (rad) when t1_drive = 1
    t1_vel: jnp.ndarray  # (T, 2)
    t1_drive: jnp.ndarray  # () 0: restraint springs hold T1; 1: T1 rotation is prescribed
    # (T, 3) veh_pos[n + 1] - veh_pos[n] of x, y, z (m; 0 in the last row), differenced on the
    # host in float64: the rollout's origin moves with the reference by these steps
    # (mjx_rider.rollout, *Moving origin*), so no float32 world coordinate grows with the path
    veh_step: jnp.ndarray


@dataclass(frozen=True)
class Scenario:
    name: str
    dt: float
    t: np.ndarray  # (T,) s, 0 = start of the event
    veh_pos: np.ndarray
    veh_vel: np.ndarray
    veh_acc: np.ndarray
    t1_pos: np.ndarray = field(default=None)
    t1_vel: np.ndarray = field(default=None)
    t1_drive: float = 0.0
    description: str = ""
    # (start s, end s, label) of the scenario's phases, for plots and per-phase metrics
    phases: tuple[tuple[float, float, str], ...] = ()

    @property
    def steps(self) -> int:
        return len(self.t)

    def drive(self) -> Drive:
        T = self.steps
        t1p = np.zeros((T, 2)) if self.t1_pos is None else self.t1_pos
        t1v = np.zeros((T, 2)) if self.t1_vel is None else self.t1_vel
        return Drive(
            jnp.asarray(self.veh_pos),
            jnp.asarray(self.veh_vel),
            jnp.asarray(self.veh_acc),
            jnp.asarray(t1p),
            jnp.asarray(t1v),
            jnp.asarray(float(self.t1_drive)),
            jnp.asarray(np.diff(self.veh_pos[:, :3], axis=0, append=self.veh_pos[-1:, :3])),
        )

    @property
    def lead_in(self) -> float:
        """Seconds of steady motion before the event (t < 0)."""
        return max(-float(self.t[0]), 0.0) if self.steps else 0.0

    def truncated(self, duration: float) -> Scenario:
        """The first ``duration`` seconds after the lead-in start (for tests and quick looks).

        ``duration`` counts the lead-in and must keep at least ``MIN_EVENT_S`` of the event
        (or all of it, if shorter); longer than the scenario gives the whole scenario. Anything
        else is an ``InputError`` that names the lead-in and the durations to use.
        """
        lead, full = self.lead_in, self.steps * self.dt
        event = int(np.sum(self.t >= -1e-9 * self.dt))
        need = min(round(MIN_EVENT_S / self.dt), event)
        lo = (self.steps - event + need) * self.dt
        use = (
            f"use a duration from {lo:.10g} s to {full:.10g} s (the whole scenario); durations "
            f"count from the start of its {lead:.10g} s lead-in (t = {-lead:.10g} s)"
        )
        try:
            d = float(duration)
        except (TypeError, ValueError):
            raise InputError(
                f"scenario {self.name!r}: duration {duration!r} is not a number; {use}"
            ) from None
        if not math.isfinite(d) or d <= 0:
            raise InputError(
                f"scenario {self.name!r}: duration {d:g} s is not a finite positive number of "
                f"seconds; {use}"
            )
        n = min(self.steps, round(d / self.dt))
        kept = int(np.sum(self.t[:n] >= -1e-9 * self.dt))
        if kept < need:
            if kept == 0:
                got = f"ends inside the {lead:.10g} s lead-in: no event (t >= 0) is left"
            else:
                got = (
                    f"keeps only {kept * self.dt:.10g} s of the event (t >= 0), need "
                    f"{need * self.dt:.10g} s"
                )
            raise InputError(f"scenario {self.name!r}: duration {d:g} s {got}; {use}")
        cut = {k: getattr(self, k)[:n] for k in ("t", "veh_pos", "veh_vel", "veh_acc")}
        if self.t1_pos is not None:
            cut.update(t1_pos=self.t1_pos[:n], t1_vel=self.t1_vel[:n])
        return Scenario(
            name=self.name,
            dt=self.dt,
            t1_drive=self.t1_drive,
            description=self.description,
            phases=_clip_phases(self.phases, float(cut["t"][-1])),
            **cut,
        )

    def padded(self, steps: int) -> Scenario:
        """Hold the last state for ``steps`` steps in all (so scenarios can be stacked)."""
        n = self.steps
        if steps < n:
            raise ValueError(f"scenario {self.name}: cannot pad {n} steps down to {steps}")
        extra = steps - n
        t = np.concatenate([self.t, self.t[-1] + self.dt * np.arange(1, extra + 1)])
        vel = np.concatenate(
            [self.veh_vel, np.repeat(self.veh_vel[-1:] * 0 + _hold_vel(self), extra, 0)]
        )
        pos = np.concatenate(
            [self.veh_pos, self.veh_pos[-1] + np.arange(1, extra + 1)[:, None] * self.dt * vel[-1]]
        )
        acc = np.concatenate([self.veh_acc, np.zeros((extra, 4))])
        kw = {}
        if self.t1_pos is not None:
            kw = dict(
                t1_pos=np.concatenate([self.t1_pos, np.repeat(self.t1_pos[-1:], extra, 0)]),
                t1_vel=np.concatenate([self.t1_vel, np.zeros((extra, 2))]),
            )
        return Scenario(
            self.name,
            self.dt,
            t,
            pos,
            vel,
            acc,
            t1_drive=self.t1_drive,
            description=self.description,
            phases=self.phases,
            **kw,
        )


# ---- building blocks (also of mjx_rider.measured_scenarios) ---------------------------------


def steady_windows(scenario: Scenario, steady: float = 0.5) -> list[tuple[float, float, str]]:
    """``(start, end, label)`` (scenario time) of the steady windows of a scenario: the last
    ``steady`` s at rest before the event (the lead-in, if the scenario has one), then each of
    its ``phases``. Whoever rates them reads the last ``steady`` s of each (the validation's
    smoothness rows, the ``activation_swing`` objective term: ``metrics.steady_swings``)."""
    t0 = float(scenario.t[0])
    windows = [(max(t0, -steady), 0.0, "at rest before")] if t0 < 0 else []
    return windows + [(a, b, label) for a, b, label in scenario.phases]


def _clip_phases(phases, t_end: float) -> tuple:
    """Phases cut at ``t_end`` (those starting after it dropped)."""
    t_end = round(t_end, 9)
    return tuple((a, min(b, t_end), lab) for a, b, lab in phases if a < t_end)


def _hold_vel(s: Scenario) -> np.ndarray:
    return s.veh_vel[-1] if np.allclose(s.veh_acc[-1], 0) else np.zeros(4)


def _time(dt: float, lead_in: float, duration: float) -> np.ndarray:
    n = round((lead_in + duration) / dt)
    return -lead_in + dt * np.arange(n)


def driven_joints(t: np.ndarray, x=None, y=None, z=None, yaw=None) -> np.ndarray:
    """(T, 4) columns of the driven joints x, y, z, yaw on the grid ``t``; omitted ones are 0."""
    zero = np.zeros_like(t)
    return np.stack([zero if c is None else c for c in (x, y, z, yaw)], 1)


def running_integral(y: np.ndarray, dt: float) -> np.ndarray:
    """The running trapezoidal integral of ``y`` sampled every ``dt``, 0 at the first sample."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * dt)])


def from_longitudinal(
    name: str, t: np.ndarray, ax: np.ndarray, v0: float, dt: float, description: str = ""
) -> Scenario:
    """Straight-line motion along x from its forward acceleration ``ax(t)`` (m/s^2)."""
    vx = v0 + running_integral(ax, dt)
    x = running_integral(vx, dt)
    pos, vel, acc = driven_joints(t, x=x), driven_joints(t, x=vx), driven_joints(t, x=ax)
    return Scenario(name, dt, t, pos, vel, acc, description=description)


# ---- the paper's scenarios ------------------------------------------------------------------


def sled(
    dt: float,
    lead_in: float = 1.0,
    accel_g: float = 1.7,
    t_acc: float = 3.0,
    t_cruise: float = 2.0,
    t_brake: float = 3.0,
    tail: float = 0.0,
) -> Scenario:
    t = _time(dt, lead_in, t_acc + t_cruise + t_brake + tail)
    a = accel_g * G0
    ax = np.where((t >= 0) & (t < t_acc), a, 0.0)
    ax = np.where((t >= t_acc + t_cruise) & (t < t_acc + t_cruise + t_brake), -a, ax)
    s = from_longitudinal(
        "sled",
        t,
        ax,
        0.0,
        dt,
        f"linear sled: +{accel_g} g {t_acc} s, cruise {t_cruise} s, -{accel_g} g {t_brake} s",
    )
    t1, t2, t3 = t_acc, t_acc + t_cruise, t_acc + t_cruise + t_brake
    phases = ((0.0, t1, f"+{accel_g:g} g"), (t1, t2, "cruise"), (t2, t3, f"-{accel_g:g} g"))
    if tail > 0:
        phases += ((t3, t3 + tail, "at rest"),)
    return replace(s, phases=_clip_phases(phases, float(t[-1])))


def circle(
    dt: float,
    lead_in: float = 1.0,
    lateral_g: float = 0.8,
    radius: float = 5.0,
    duration: float = 8.0,
) -> Scenario:
    t = _time(dt, lead_in, duration)
    w = np.sqrt(lateral_g * G0 / radius)
    v = w * radius
    tc = np.maximum(t, 0.0)
    on = t >= 0
    x = np.where(on, radius * np.sin(w * tc), v * t)
    y = np.where(on, radius * (1 - np.cos(w * tc)), 0.0)
    psi = np.where(on, w * tc, 0.0)
    vx = np.where(on, v * np.cos(w * tc), v)
    vy = np.where(on, v * np.sin(w * tc), 0.0)
    ax = np.where(on, -v * w * np.sin(w * tc), 0.0)
    ay = np.where(on, v * w * np.cos(w * tc), 0.0)
    wz = np.where(on, w, 0.0)
    return Scenario(
        "circle",
        dt,
        t,
        driven_joints(t, x=x, y=y, yaw=psi),
        driven_joints(t, x=vx, y=vy, yaw=wz),
        driven_joints(t, x=ax, y=ay),
        description=f"uniform circle to the left: {lateral_g} g lateral, radius {radius} m, "
        f"omega {w:.3f} rad/s, {duration} s",
        phases=((0.0, float(t[-1]), f"circle, {lateral_g:g} g to the left"),),
    )


BRAKING_DURATION = 1.5  # s, the paper's braking tests; other durations name themselves


def braking(
    dt: float,
    decel_g: float,
    lead_in: float = 1.0,
    duration: float = BRAKING_DURATION,
    ramp: float = 0.05,
    tail: float = 1.0,
) -> Scenario:
    t = _time(dt, lead_in, duration + tail)
    a = decel_g * G0
    up = np.clip(t / ramp, 0.0, 1.0)
    down = np.clip((duration - t) / ramp, 0.0, 1.0)
    ax = -a * np.minimum(up, down)
    v0 = a * duration  # ends (nearly) at rest; the ramps make the profile trapezoidal
    v0 -= a * ramp  # each half ramp loses a*ramp/2 of speed change
    name = f"braking_{decel_g:g}g" + ("" if duration == BRAKING_DURATION else f"_{duration:g}s")
    s = from_longitudinal(
        name,
        t,
        ax,
        v0,
        dt,
        f"inverted braking sled: {decel_g} g deceleration for {duration} s "
        f"(ramps {ramp * 1e3:.0f} ms)",
    )
    # the braking phase is the plateau: its last ``steady`` s (metrics.summary, the validation's
    # smoothness rows) must not hold the release ramp (duration - ramp .. duration), whose
    # response is a transient, not a steady phase; the ramp belongs to no phase
    phases = (
        (0.0, duration - ramp, f"braking {decel_g:g} g"),
        (duration, duration + tail, "at rest"),
    )
    return replace(s, phases=_clip_phases(phases, float(t[-1])))


def constant_acceleration(
    dt: float, accel: float, duration: float = 3.0, lead_in: float = 1.0, ramp: float = 0.5
) -> Scenario:
    """Forward acceleration ``accel`` (m/s^2) ramped on over ``ramp`` s, then held (tests)."""
    t = _time(dt, lead_in, duration)
    ax = accel * np.clip(t / ramp, 0.0, 1.0)
    return from_longitudinal("constant_accel", t, ax, 0.0, dt, f"constant {accel} m/s^2")


def standstill(dt: float, duration: float = 1.0) -> Scenario:
    t = _time(dt, 0.0, duration)
    return from_longitudinal("standstill", t, np.zeros_like(t), 0.0, dt, "vehicle at rest")


# ---- by name, and stacked --------------------------------------------------------------------

REGISTRY: dict[str, Callable[[float], Scenario]] = {
    "sled": sled,
    "circle": circle,
    "braking_0.2g": lambda dt: braking(dt, 0.2),
    "braking_0.4g": lambda dt: braking(dt, 0.4),
    "braking_0.2g_4s": lambda dt: braking(dt, 0.2, duration=4.0),
    "braking_0.4g_4s": lambda dt: braking(dt, 0.4, duration=4.0),
    "standstill": standstill,
}


def get(name: str, dt: float) -> Scenario:
    """A registered scenario, or a CSV file (vehicle, sled pulse or T1 motion by its columns:
    the format whose columns the header is closest to, so a typo in a column name is reported
    against the right format; ``measured_scenarios.from_csv``)."""
    try:
        ok = math.isfinite(float(dt)) and float(dt) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(f"simulation time step dt = {dt!r} s must be a positive number")
    if name in REGISTRY:
        return REGISTRY[name](dt)
    if name.startswith("pulse_"):
        from mjx_rider import pulses  # it builds on this module

        pulse = pulses.from_name(name, dt)
        if pulse is not None:
            return pulse
    p = Path(name)
    if p.suffix.lower() == ".csv":
        from mjx_rider import measured_scenarios  # it builds on this module

        return measured_scenarios.from_csv(p, dt)
    close = difflib.get_close_matches(name, list(REGISTRY), n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise InputError(
        f"unknown scenario {name!r}{hint}: use one of {', '.join(REGISTRY)}, a half-sine "
        "pulse pulse_frontal_<g>g / pulse_lateral_<g>g (e.g. pulse_frontal_12g), or a .csv file"
    )


def stack(scenarios: list[Scenario]) -> Drive:
    """Pad to a common length and stack along a new leading axis (for vmap over scenarios)."""
    n = max(s.steps for s in scenarios)
    ds = [s.padded(n).drive() for s in scenarios]
    return Drive(*(jnp.stack(x) for x in zip(*ds)))
