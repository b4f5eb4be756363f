"""Half-sine impact pulses at T1: the stability set of issue 9 (frontal 5-15 g, lateral 3-7 g).

* :func:`frontal`: T1-driven mode (``measured_scenarios.from_t1_arrays``): T1 decelerates along
  the sled's x axis by a half-sine of ``peak_g`` (the NBDL frontal (-Gx) direction: the head
  flexes), vertical acceleration and T1 rotation prescribed zero.
* :func:`lateral`: the vehicle's y slide accelerates the seat to the left (+y) by a half-sine of
  ``peak_g`` with T1 rotation prescribed zero (``t1_drive = 1``, torso pitch and roll held at
  0), so the head bends to the right. (3-D T1 input columns are another branch's work; this
  drives the seat directly.)

Duration: 120 ms by default. The T1 pulses of the NBDL 8 g / 12 g runs
(``shared/data/nbdl``) peak at 14-23 g with a half-width of ~90 ms, the half-width of a
~135 ms half-sine; 120 ms at 15 g gives a velocity change of 11.2 m/s (NBDL: 12-15 m/s).
Every pulse starts after a 1 s lead-in at rest and is followed by ``tail`` s at constant speed.
``g`` is standard gravity (``motion_formats.G0``, the model's gravity). Names for
``scenarios.get``: ``pulse_frontal_<g>g`` and ``pulse_lateral_<g>g`` (e.g. ``pulse_frontal_12g``,
``pulse_lateral_4.5g``).
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np

from mjx_rider import measured_scenarios
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from mjx_rider.motion_formats import G0

DURATION_S = 0.12  # s, half-sine length (module docstring)
TAIL_S = 0.5  # s after the pulse
FRONTAL_G = (5.0, 8.0, 10.0, 12.0, 15.0)  # peak T1 deceleration of the stability set
LATERAL_G = (3.0, 5.0, 7.0)  # peak lateral seat acceleration of the stability set
NAME = re.compile(r"^pulse_(frontal|lateral)_(\d+(?:\.\d+)?)g$")


def half_sine(t: np.ndarray, peak: float, duration: float) -> np.ndarray:
    """``peak * sin(pi t / duration)`` on ``0 <= t <= duration``, 0 elsewhere."""
    on = (t >= 0.0) & (t <= duration)
    return np.where(on, peak * np.sin(np.pi * np.clip(t, 0.0, duration) / duration), 0.0)


def _check(peak_g: float, duration: float, tail: float) -> None:
    if not (np.isfinite(peak_g) and 0 < peak_g <= 50):
        raise InputError(f"pulse peak {peak_g!r} g: must be in (0, 50] g")
    if not (np.isfinite(duration) and 0.01 <= duration <= 1.0):
        raise InputError(f"pulse duration {duration!r} s: must be in [0.01, 1] s")
    if not (np.isfinite(tail) and 0 <= tail <= 10):
        raise InputError(f"pulse tail {tail!r} s: must be in [0, 10] s")


def frontal(dt: float, peak_g: float, duration: float = DURATION_S, tail: float = TAIL_S,
            lead_in: float = 1.0) -> sc.Scenario:
    """T1 decelerated by a half-sine of ``peak_g`` (T1-driven; module docstring)."""
    _check(peak_g, duration, tail)
    t = dt * np.arange(round((duration + tail) / dt) + 1)
    ax = -half_sine(t, peak_g * G0, duration)
    zero = np.zeros_like(t)
    s = measured_scenarios.from_t1_arrays(
        f"pulse_frontal_{peak_g:g}g", t, ax, zero, zero, dt, lead_in=lead_in,
        description=f"T1 half-sine deceleration, {peak_g:g} g peak, {duration * 1e3:.0f} ms; T1 "
        "rotation prescribed zero")
    return replace(s, phases=((0.0, duration, f"-{peak_g:g} g pulse"),
                                 (duration, float(s.t[-1]), "after")))


def lateral(dt: float, peak_g: float, duration: float = DURATION_S, tail: float = TAIL_S,
            lead_in: float = 1.0) -> sc.Scenario:
    """The seat accelerated to the left by a half-sine of ``peak_g``, T1 rotation held at zero
    (module docstring)."""
    _check(peak_g, duration, tail)
    t = sc._time(dt, lead_in, duration + tail)
    ay = half_sine(t, peak_g * G0, duration)
    vy = sc.running_integral(ay, dt)
    y = sc.running_integral(vy, dt)
    n = len(t)
    return sc.Scenario(
        f"pulse_lateral_{peak_g:g}g", dt, t,
        sc.driven_joints(t, y=y), sc.driven_joints(t, y=vy), sc.driven_joints(t, y=ay),
        t1_pos=np.zeros((n, 2)), t1_vel=np.zeros((n, 2)), t1_drive=1.0,
        description=f"seat half-sine acceleration to the left, {peak_g:g} g peak, "
        f"{duration * 1e3:.0f} ms; T1 rotation prescribed zero",
        phases=((0.0, duration, f"+{peak_g:g} g lateral pulse"), (duration, float(t[-1]), "after")),
    )


def from_name(name: str, dt: float) -> sc.Scenario | None:
    """The pulse named ``pulse_frontal_<g>g`` / ``pulse_lateral_<g>g``, or None."""
    m = NAME.match(name)
    if m is None:
        return None
    build = frontal if m.group(1) == "frontal" else lateral
    return build(dt, float(m.group(2)))


def stability_set(dt: float) -> list[sc.Scenario]:
    """The frontal (``FRONTAL_G``) and lateral (``LATERAL_G``) pulses of the stability check."""
    return [frontal(dt, g) for g in FRONTAL_G] + [lateral(dt, g) for g in LATERAL_G]
