"""The physical range of every tunable parameter: one :class:`Bound` row per field in
:data:`BOUNDS` (re-exported by :mod:`mjx_rider.params`, which checks values against it).

To add a parameter: add it to ``RiderParams`` and ``_defaults()`` in :mod:`mjx_rider.params`,
then its row here; that is all (from_dict, load, default_params and validate read this table).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjx_rider.model import GROUPS
from mjx_rider.passive import DIRECTIONS as PASSIVE_DIRECTIONS

MAX_DELAY_S = 0.15  # s, the rollout's delay line (rollout.Settings.max_delay; a test keeps it so)
MAX_TIME_CONSTANT_S = 1.0  # s, muscles (de)activate in ~10-40 ms (Millard et al. 2013)
MAX_HELMET_KG = 2.5  # kg, above any motorcycle helmet (~1.3-1.7 kg, SCIENCE.md)
MAX_MUSCLE_VMAX = 20.0  # optimal lengths/s, twice the published human value (Thelen 2003: 10)
MAX_HELMET_OFFSET_M = 0.1  # m, per axis: the helmet shell's radius is ~0.15 m


class Bound(NamedTuple):
    """Allowed range ``[lo, hi]`` of a parameter (``(lo, hi]`` with ``lo_open``), its unit and
    why (all three go into the error message)."""

    lo: float
    hi: float
    unit: str
    why: str
    lo_open: bool = False

    def admits(self, x: np.ndarray) -> np.ndarray:
        """Elementwise: finite and inside the range."""
        above = x > self.lo if self.lo_open else x >= self.lo
        return np.isfinite(x) & above & (x <= self.hi)

    def text(self) -> str:
        """``'must be >= 0 (1/rad)'``, ``'must be in [0, 0.15] (s)'``, ..."""
        if math.isinf(self.hi):
            rng = f"must be {'>' if self.lo_open else '>='} {self.lo:g}"
        else:
            rng = f"must be in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"
        return f"{rng} ({self.unit})"


_INF = math.inf
_ACTIVE_GAIN = "a negative gain turns the feedback positive: it pushes the head away from upright"
# One row per parameter, keyed by
# * a RiderParams field: the row holds for every element of an array field (so a per-group
#   strength of shape (5,) keeps the "strength" row, or gets its own row under its new name);
# * "<field>.<sub>" for a field that is a NamedTuple of parameters (a passive-neck curve, say);
# * a sub-field name alone for every NamedTuple field that has it: "kp", "ki", "kd" hold for
#   every PID (flexor, extensor, roll, yaw).
# To add a parameter: add it to RiderParams and _defaults() (mjx_rider/params.py), then its row
# here; that is all (from_dict, load, default_params and validate read this table).
# tests/test_bad_input.py fails for a parameter without a row or a stale row, and for defaults
# outside their range.
BOUNDS: dict[str, Bound] = {
    "kp": Bound(0.0, _INF, "1/rad", _ACTIVE_GAIN),
    "ki": Bound(0.0, _INF, "1/(rad s)", _ACTIVE_GAIN),
    "kd": Bound(0.0, _INF, "s/rad", _ACTIVE_GAIN),
    "yaw_on": Bound(0.0, 1.0, "switch", "0 = yaw loop off, 1 = on"),
    "feedback": Bound(0.0, 1.0, "switch", "1 = active (PID), 0 = passive"),
    "delay": Bound(
        0.0,
        MAX_DELAY_S,
        "s",
        f"the rollout's delay line is {MAX_DELAY_S:g} s long (rollout.Settings.max_delay)",
    ),
    "cocontraction": Bound(0.0, 1.0, "activation", "activation is a fraction of the maximum"),
    "tau_act": Bound(
        0.0, MAX_TIME_CONSTANT_S, "s", "0 = instantaneous; muscles activate in ~10 ms"
    ),
    "tau_deact": Bound(
        0.0, MAX_TIME_CONSTANT_S, "s", "0 = instantaneous; muscles deactivate in ~40 ms"
    ),
    "strength": Bound(
        0.0,
        _INF,
        "scale factor",
        "scales a muscle group's maximum isometric force (1 = HYOID's F0)",
        lo_open=True,
    ),
    "passive_stiffness": Bound(
        0.0,
        _INF,
        "scale factor",
        "scales the stiffening part of a direction's passive curve (1 = calibrated)",
        lo_open=True,
    ),
    "passive_rom": Bound(
        0.0,
        _INF,
        "scale factor",
        "stretches a direction's passive curve along the angle (1 = calibrated)",
        lo_open=True,
    ),
    "passive_k0": Bound(
        0.0, _INF, "scale factor", "scales the neck's neutral-zone stiffness (1 = calibrated)"
    ),
    "passive_tone": Bound(
        0.0, _INF, "scale factor", "scales the neck's resting-tone stiffness (1 = calibrated)"
    ),
    "passive_damping": Bound(
        0.0, _INF, "scale factor", "scales the neck's passive damping (1 = calibrated)"
    ),
    "antiwindup": Bound(0.0, _INF, "1/s", "a negative back-calculation gain winds integrators up"),
    "tau_d": Bound(
        0.0, MAX_TIME_CONSTANT_S, "s", "0 = no derivative filter (the paper); a few ms smooths it"
    ),
    "recruit": Bound(
        0.0, 1.0, "fraction of the PID output", "a group is recruited by 0 (not) to 1 (fully)"
    ),
    "helmet_mass": Bound(
        0.0, MAX_HELMET_KG, "kg", "0 = no helmet; motorcycle helmets weigh ~1.3-1.7 kg"
    ),
    "helmet_com": Bound(
        -MAX_HELMET_OFFSET_M,
        MAX_HELMET_OFFSET_M,
        "m",
        "the helmet's centre of mass sits within a few cm of the head's",
    ),
    "muscle_vmax": Bound(
        0.5,
        MAX_MUSCLE_VMAX,
        "optimal lengths/s",
        "skeletal muscle shortens at up to ~10 optimal lengths per second (Thelen 2003)",
    ),
    "muscle_fvmax": Bound(
        1.0,
        2.0,
        "units of F0",
        "lengthening muscle holds ~1.4-1.8 F0 (Thelen 2003; Katz 1939): a plateau >= 1",
    ),
    "chin_gap": Bound(
        0.0,
        0.1,
        "m",
        "the chin and sternum points lie a few cm of bone and tissue apart at contact",
    ),
    "chin_stiffness": Bound(
        0.0, 1e8, "N/m^1.5", "0 = no chin-chest contact; soft tissue: ~1e4-1e6"
    ),
    "reflex_boost": Bound(
        0.0, 100.0, "factor", "0 = the paper's constant-gain reflex; the outputs x (1 + boost z)"
    ),
    "boost_accel": Bound(
        1e-3, 1e3, "m/s^2", "the seat acceleration at which half the boost acts (> 0)"
    ),
    "boost_release": Bound(
        1e-3, 60.0, "s", "how long the boost takes to fade after the perturbation (> 0)"
    ),
}
# Labels of the axes of array fields, for names in messages (and tuning.spec's names).
AXIS_LABELS: dict[str, tuple[tuple[str, ...], ...]] = {
    "cocontraction": (GROUPS,),
    "strength": (GROUPS,),
    "passive_stiffness": (PASSIVE_DIRECTIONS,),
    "passive_rom": (PASSIVE_DIRECTIONS,),
    "recruit": (("flexor", "extensor"), GROUPS),  # row: pitch PID, column: recruited group
    "helmet_com": (("x", "y", "z"),),  # head frame: x forward, y left, z up
}


def bound_key(field: str, sub: str | None = None) -> str:
    """The :data:`BOUNDS` key of a field, or of entry ``sub`` of a NamedTuple field."""
    if sub is None:
        return field
    return f"{field}.{sub}" if f"{field}.{sub}" in BOUNDS else sub


def bound(field: str, sub: str | None = None) -> Bound:
    """The :data:`BOUNDS` row of a field (``sub``: an entry of a NamedTuple field, e.g. the
    ``kp`` of ``flexor``)."""
    key = bound_key(field, sub)
    if key not in BOUNDS:
        raise KeyError(
            f"no BOUNDS row for parameter {key!r}: add one in mjx_rider/params_bounds.py"
        )
    return BOUNDS[key]
