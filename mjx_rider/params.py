"""Everything tunable, as a pytree of arrays (vmappable, differentiable).

Units: PID gains act on angles in radians and give activation (dimensionless, 0..1) — ``kp`` in
1/rad, ``ki`` in 1/(rad s), ``kd`` in s/rad. The paper (its Table 1 and text) tuned gains by
Ziegler-Nichols and trial and error and reports no values; ``default_params`` are our hand-set
gains (experiments/README.md documents how they were chosen).

Physical ranges: :data:`BOUNDS` (one row per field; :mod:`mjx_rider.params_bounds`) is checked
on the host wherever parameters enter from outside (``from_dict``, ``load``,
``default_params(**overrides)``; ``validate`` for other callers), never inside jit: traced
values are skipped, so tuning can vmap/jit/grad freely.
"""

from __future__ import annotations

import difflib
import functools
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError
from mjx_rider.helmet import DEFAULT_COM as HELMET_COM
from mjx_rider.jsonio import kind_of, read_json
from mjx_rider.model import GROUPS
from mjx_rider.params_bounds import (
    AXIS_LABELS,
    BOUNDS,
    MAX_DELAY_S,
    MAX_HELMET_KG,
    MAX_HELMET_OFFSET_M,
    MAX_TIME_CONSTANT_S,
    Bound,
    bound,
    bound_key,
)
from mjx_rider.passive import DIRECTIONS as PASSIVE_DIRECTIONS

__all__ = [
    "AXIS_LABELS",
    "BOUNDS",
    "CALIBRATED_STRENGTH",
    "MAX_DELAY_S",
    "MAX_HELMET_KG",
    "MAX_HELMET_OFFSET_M",
    "MAX_TIME_CONSTANT_S",
    "PID",
    "Bound",
    "RiderParams",
    "bound",
    "bound_key",
    "default_params",
    "fitted_params",
    "from_dict",
    "load",
    "load_named",
    "load_set",
    "passive_of",
    "passive_params",
    "save",
    "to_dict",
    "validate",
]

# Group strength scales (GROUPS order) that put the all-joint isometric strength within 1 SD of
# Fice, Siegmund & Blouin 2014 (Ann Biomed Eng 42:1691) in flexion, extension, lateral bending
# and axial rotation: the smallest change (sum ln(s)^2) with every direction within 0.8 SD,
# rounded (experiments/strength_calibration.py; table in models/README.md).
CALIBRATED_STRENGTH = (0.95, 0.99, 0.98, 1.0, 0.9)
# The force-velocity curve's two constants as the NBDL fit of issue 10 set them (default_params;
# MuJoCo's <muscle> defaults, muscle.NECK_HILL, are 1.5 optimal lengths/s and 1.2 F0; the
# strength calibration is isometric, so unaffected by either).
MUSCLE_VMAX = 1.505
MUSCLE_FVMAX = 1.793
# The chin-chest contact (mjx_rider.chin_contact) as the NBDL fit set it (issue 10; default_params).
CHIN_GAP = 0.02524
CHIN_STIFFNESS = 2.903e4


class PID(NamedTuple):
    kp: jax.Array
    ki: jax.Array
    kd: jax.Array


class RiderParams(NamedTuple):
    flexor: PID  # on -pitch (head extended -> flexors)
    extensor: PID  # on +pitch (head flexed -> extensors)
    roll: PID  # rectified: + roll (head to the right) -> left rollers, - -> right rollers
    yaw: PID  # rectified, used only when yaw_on = 1 (beyond the paper)
    yaw_on: jax.Array  # 0 or 1 (a float, so that it can be batched)
    feedback: jax.Array  # 1 active, 0 passive (no controller: baseline activation only)
    delay: jax.Array  # s, neural loop delay on the sensed angles (paper: 0)
    cocontraction: jax.Array  # (5,) baseline activation per group, GROUPS order
    tau_act: jax.Array  # s, activation time constant (paper: none; ~10 ms, Millard 2013)
    tau_deact: jax.Array  # s, deactivation time constant (~40 ms)
    strength: jax.Array  # (5,) scale on the maximum isometric force of each group's muscles
    # (GROUPS order; 1 = HYOID's F0). Defaults: calibrated to Fice et al. 2014 (models/README.md)
    passive_stiffness: jax.Array  # (4,) scale on the end-of-range (stiffening) part of the
    # passive neck curves per direction: flexion, extension, lateral bending, axial rotation
    passive_rom: jax.Array  # (4,) stretch of those curves along the angle axis per direction
    # (the passive range of motion scales by it; same directions)
    passive_k0: jax.Array  # scale on the neutral-zone stiffness of every neck dof
    passive_tone: jax.Array  # scale on the resting-tone stiffness of every neck dof
    passive_damping: jax.Array  # scale on the damping of every neck dof
    antiwindup: jax.Array  # 1/s, back-calculation gain of every PID integrator
    tau_d: jax.Array  # s, first-order filter on every PID's derivative term (0: none, the paper)
    recruit: jax.Array  # (2, 5) extra, bilateral recruitment of each group by the flexor (row 0)
    # and extensor (row 1) PID outputs, beyond the paper (which uses only the pure flexor and
    # extensor groups: recruit = 0). E.g. recruit[1, roll_ext] = 0.5 lets the pitch PID also
    # use trapezius/levator on both sides.
    helmet_mass: jax.Array  # kg, a helmet rigid on the head (0: none; mjx_rider.helmet)
    helmet_com: jax.Array  # (3,) m, its centre of mass from the head's, head frame (x, y, z)
    muscle_vmax: jax.Array  # maximum shortening velocity of every neck muscle, optimal
    # lengths/s (MuJoCo's default 1.5, which the calibration used; Thelen 2003: 10, young adults)
    muscle_fvmax: jax.Array  # eccentric plateau of the force-velocity curve, units of F0
    # (MuJoCo's default 1.2; Thelen 2003: 1.4; Katz 1939: ~1.8)
    chin_gap: jax.Array  # m, chin-sternum point distance at which the chin meets the chest
    # (mjx_rider.chin_contact: the bone and soft tissue between the two anatomical points)
    chin_stiffness: jax.Array  # N/m^1.5, Hertz stiffness of that contact (0: no contact)
    reflex_boost: jax.Array  # the reflex's extra gain while the seat is accelerated: outputs x
    # (1 + reflex_boost z), z the perturbation state (mjx_rider.control; 0: none, the paper)
    boost_accel: jax.Array  # m/s^2, seat acceleration that gives z = 1/2
    boost_release: jax.Array  # s, time constant of z's decay after the perturbation


def _pid(kp, ki, kd) -> PID:
    return PID(jnp.asarray(kp, float), jnp.asarray(ki, float), jnp.asarray(kd, float))


def _defaults() -> RiderParams:
    # The paper's controller tuned on the neck fitted to the NBDL calibration runs (issue 10;
    # provenance in default_params' docstring), values rounded to 4 significant digits.
    return RiderParams(
        flexor=_pid(44.12, 99.61, 1.81),
        extensor=_pid(44.71, 99.9, 2.844),
        roll=_pid(12.97, 39.9, 0.8431),
        yaw=_pid(2.0, 2.0, 0.1),
        yaw_on=jnp.asarray(0.0, float),
        feedback=jnp.asarray(1.0, float),
        delay=jnp.asarray(0.0, float),  # the paper's controller: no neural delay
        cocontraction=jnp.asarray([1.92e-07, 0.03859, 0.0006, 2.844e-07, 1.667e-06], float),
        # the paper ignored activation dynamics: MuJoCo's muscle defaults, not the fit's
        tau_act=jnp.asarray(0.01, float),
        tau_deact=jnp.asarray(0.04, float),
        strength=jnp.asarray(CALIBRATED_STRENGTH, float),
        passive_stiffness=jnp.asarray([1.4, 1.0, 1.0, 1.0], float),
        passive_rom=jnp.ones(len(PASSIVE_DIRECTIONS)),
        passive_k0=jnp.asarray(1.0, float),
        passive_tone=jnp.asarray(1.0, float),
        passive_damping=jnp.asarray(1.0, float),
        antiwindup=jnp.asarray(10.0, float),
        tau_d=jnp.asarray(0.005, float),
        recruit=jnp.zeros((2, len(GROUPS))),  # the paper's groups only
        helmet_mass=jnp.asarray(0.0, float),
        helmet_com=jnp.asarray(HELMET_COM, float),
        muscle_vmax=jnp.asarray(MUSCLE_VMAX, float),
        muscle_fvmax=jnp.asarray(MUSCLE_FVMAX, float),
        chin_gap=jnp.asarray(CHIN_GAP, float),
        chin_stiffness=jnp.asarray(CHIN_STIFFNESS, float),
        reflex_boost=jnp.asarray(0.0, float),  # the paper's constant-gain controller
        boost_accel=jnp.asarray(9.80665, float),
        boost_release=jnp.asarray(0.5, float),
    )


def default_params(**overrides) -> RiderParams:
    """The paper's controller on the calibrated human neck (issue 10).

    The plant is ``models/rider.xml`` with the head's centre of mass from cadaver data
    (``models/build_rider.HEAD_COM_SHIFT``) and its passive neck recalibrated on that head
    (``models/passive_data/calibrated.json``). Two steps of ``experiments/nbdl_fit/run.sh``
    (float32, 2026-12-25):

    1. the active neck fitted to the NBDL 8 g / 12 g calibration runs (14 fitted, 6 held out;
       the 15 g runs are never used) with its own reflex (:func:`fitted_params`: delay,
       activation dynamics, reflex boost): ``mjx-rider fit --method cmaes`` (32 x 80 on one
       NVIDIA H100, ``spec_nbdl_chin_fv_boost.json``, objective ``tracking_rms=1,
       tracking_peak=0.5, activation_ripple=30, onset_tilt=1, onset_activation=50,
       tracking_peak_time=1``, 2 s lead-in;
       ``experiments/results/nbdl_fit/gpu_2026-12-25_com/ptime10/fit_cmaes/``). Kept from it:
       co-contraction (extensor 3.9 %, the other groups ~0), flexion stiffening x 1.40, the
       chin-chest contact (gap 25.2 mm, stiffness 2.90e4 N/m^1.5) and the muscles'
       force-velocity constants (vmax 1.505 optimal lengths/s, eccentric plateau 1.793 F0);
    2. the paper's three PIDs (no delay, the paper's groups only: ``recruit`` 0, no boost) tuned
       on that neck by ``mjx-rider tune --method cmaes --zn-relative --start-from-zn``
       (24 x 25, the 2-core CPU, 944 s) on the sled, circle, 0.4 g braking sled and the 0.2 g
       and 0.4 g brakings held for 4 s, against Ziegler-Nichols, with a 5 ms derivative filter
       (``tau_d``), and MuJoCo's activation time constants, 10 / 40 ms, instead of the fit's
       5.0 / 178 ms: the paper ignored activation dynamics, and with the fit's the tuned
       controller held the sled's braking by a roll limit cycle
       (``experiments/results/nbdl_fit/gpu_2026-12-25_com/recalibrated/cpu_tune_paper_tau1040/``).

    The tuned gains beat ZN on the tuning objective in four of the five scenarios, not in the
    sled, where both saturate the flexors (the strength conflict): every tune on this neck that
    beat ZN there too (``tune --zn-relative worst|beat``) held the head by a slow roll limit
    cycle (``experiments/README.md``, *The adopted neck*). On the NBDL runs this controller,
    without the fit's boost, lets the head flex past the volunteers' peaks (the soft fitted chin
    contact no longer stops it); :func:`fitted_params` meets them.

    History: from 2026-12-24 to 2026-12-25 the defaults were the same two steps on HYOID's head
    centre of mass (``gpu_2026-12-24_rest/fit_cmaes`` and ``cpu_tune_paper_24x25_brake4s_both``:
    flexor 49.17 / 52.32 / 0.2999, extensor 23.21 / 94.86 / 2.758, roll 5.582 / 46.51 / 0.6105;
    tau 7.9 / 20.1 ms; co-contraction flexor 0.21 %, extensor 3.3 %, extensor-rollers 1.4 %, yaw
    0.34 %; stiffening x 1.079; chin 48.6 mm / 2.97e6; MuJoCo's force-velocity constants), whose
    NBDL peaks came 30-40 ms early. Before them: ``cpu_cmaes_12x50_chin_implicit`` with
    ``cpu_tune_paper_12x15_chin_refit`` (2026-12-24), ``cpu_cmaes_12x25_chin_peak_lead2_onset``
    (2026-12-23, fitted on the explicit step), and before 2026-12-23 the two steps without the
    chin-chest contact (``cpu_cmaes_12x25_physio``, ``cpu_tune_paper_12x15_znrel``); a parameter
    file written then reads with this contact unless it sets ``chin_stiffness`` 0.

    Rounded to 4 significant digits. The paper's gains are not published;
    ``experiments/README.md`` compares these with the paper, ZN and the volunteers.

    ``overrides`` (field=value) replace fields; concrete values are checked against
    :data:`BOUNDS` (``InputError``), traced ones (inside jit/vmap/grad) are not.
    """
    return _overridden(_defaults(), overrides)


def _overridden(p: RiderParams, overrides: dict) -> RiderParams:
    """``p`` with ``overrides`` (field=value) in place, concrete values checked (:data:`BOUNDS`)."""
    if not overrides:
        return p
    p = p._replace(**{k: _as_leaf(p, k, v) for k, v in overrides.items()})
    _check(p, overrides)
    return p


def _fitted_reflex() -> dict:
    # The NBDL fit's own reflex on default_params()' neck (fitted_params' docstring), values
    # rounded to 4 significant digits.
    return dict(
        flexor=_pid(0.9487, 14.0, 0.16),
        extensor=_pid(3.725, 0.6786, 0.1239),
        roll=_pid(2.4, 0.27, 0.059),
        delay=jnp.asarray(0.025, float),
        tau_act=jnp.asarray(0.005008, float),
        tau_deact=jnp.asarray(0.1779, float),
        recruit=jnp.asarray([[0.0] * 5, [0.0, 0.0, 0.0, 0.2052, 1.0]], float),
        reflex_boost=jnp.asarray(9.995, float),
        boost_accel=jnp.asarray(49.75, float),
        boost_release=jnp.asarray(2.0, float),
    )


def fitted_params(**overrides) -> RiderParams:
    """The neck fitted to the NBDL calibration runs with its own reflex (issue 10): the
    controller that met the volunteers, where :func:`default_params` is the paper's controller
    on the same neck.

    Every plant field (strength, passive neck, co-contraction, chin-chest contact, the muscles'
    force-velocity constants) is ``default_params()``'s: one neck for both jobs. The reflex is the
    fit's: the extensor PID and flexor kp, a 25 ms neural delay, activation time constants
    5.0 / 178 ms, the extensor PID's recruitment of the extensor-rollers (0.21) and the yaw
    group (1.0), and the reflex boost (``mjx_rider.control``: every reflex output x (1 + 9.995 z),
    ``z`` the perturbation state, 1/2 at 49.75 m/s^2 of seat acceleration, released over 2 s).
    The fit: ``mjx-rider fit --method cmaes`` (32 x 80 on one NVIDIA H100, 2026-12-25,
    ``experiments/nbdl_fit/gpu_fit_call.sh``, variant ``chinfvb_peak_lead2_onset_rest_ptime``
    with ``PTIME_W=1.0``: ``spec_nbdl_chin_fv_boost.json``, objective ``tracking_rms=1,
    tracking_peak=0.5, activation_ripple=30, onset_tilt=1, onset_activation=50,
    tracking_peak_time=1``, 2 s lead-in) on 14 of the NBDL 8 g / 12 g runs, 6 held out; the
    NBDL 15 g runs were never used (``experiments/results/nbdl_fit/gpu_2026-12-25_com/ptime10/``).
    It ran on the head-COM model before its passive recalibration; ``mjx-rider validate`` rates
    it on the shipped model (``fitted`` rows). Several values sit on their bounds (delay,
    tau_act, flexion stiffening, chin gap, muscle_vmax, the boost's three constants):
    ``experiments/README.md``, *The adopted neck*; their standard errors, those on a bound held:
    *The fit's standard errors* (``experiments/nbdl_fit/fitted_uncertainty.py``).

    Not for the paper's scenarios: the boost answers the seat's acceleration (a stand-in for
    bracing and startle, not a published model), and it was fitted to 8-12 g impacts only.
    ``overrides`` as in :func:`default_params`.
    """
    return _overridden(_defaults()._replace(**_fitted_reflex()), overrides)


def _passive_off() -> dict:
    """The fields a passive rider sets: no feedback and no muscle tone (activation 0)."""
    return dict(feedback=0.0, cocontraction=np.zeros(len(GROUPS)))


def passive_params(**overrides) -> RiderParams:
    """The paper's passive HNC: no feedback and no muscle tone (activation 0)."""
    return default_params(**_passive_off(), **overrides)


def passive_of(p: RiderParams) -> RiderParams:
    """``p`` made passive as :func:`passive_params` makes the defaults: its feedback and
    co-contraction off, every plant field (passive scales, strength, chin-chest contact,
    helmet, force-velocity constants) its own."""
    return p._replace(**{k: _as_leaf(p, k, v) for k, v in _passive_off().items()})


def _is_group(x) -> bool:
    """A NamedTuple of parameters inside RiderParams (a PID)."""
    return isinstance(x, tuple) and hasattr(x, "_fields")


@functools.lru_cache(maxsize=1)
def _shapes() -> dict[str, tuple[int, ...]]:
    """Shape of every field that is not a NamedTuple (whose entries are scalars)."""
    return {k: tuple(np.shape(v)) for k, v in _defaults()._asdict().items() if not _is_group(v)}


def _element_name(field: str, gain: str | None, idx: tuple[int, ...]) -> str:
    """``flexor.kp``, ``cocontraction.extensor``, ``recruit.extensor.yaw``; leading (batch)
    axes as ``... of parameter set (i, ...)``."""
    if gain is not None:
        name, core = f"{field}.{gain}", 0
    else:
        name, core = field, len(_shapes().get(field, ()))
    lead, trail = idx[: len(idx) - core], idx[len(idx) - core :]
    labels = AXIS_LABELS.get(field)
    if trail:
        if labels is not None and len(labels) == len(trail):
            name += "".join(f".{labels[a][i]}" for a, i in enumerate(trail))
        else:
            name += f"[{', '.join(map(str, trail))}]"
    if lead:
        name += f" of parameter set {lead[0] if len(lead) == 1 else lead}"
    return name


def _show(value) -> str:
    """A value for a message: JSON-like, shortened if long."""
    if isinstance(value, (jax.Array, np.ndarray, np.generic)):
        text = np.array2string(np.asarray(value), separator=", ", threshold=8)
    else:
        try:
            text = json.dumps(value, allow_nan=True)
        except (TypeError, ValueError):
            text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _check_leaf(field: str, gain: str | None, value) -> None:
    if isinstance(value, jax.core.Tracer):
        return  # inside jit/vmap/grad: only concrete values are checked
    b = bound(field, gain)
    name = f"{field}.{gain}" if gain else field
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"parameter {name} = {_show(value)}: not a number ({b.unit})") from None
    ok = b.admits(a)
    if ok.all():
        return
    idx = tuple(int(i) for i in np.unravel_index(int(np.argmin(ok.ravel())), a.shape))
    x = float(a[idx])
    what = "is not a finite number; " if not math.isfinite(x) else ""
    raise InputError(
        f"parameter {_element_name(field, gain, idx)} = {_fmt(x)}: {what}{b.text()}; {b.why}",
        value=_fmt(x),
    )


def _check(p: RiderParams, fields: Iterable[str]) -> None:
    for field in fields:
        leaf = getattr(p, field)
        if _is_group(leaf):
            for gain, v in leaf._asdict().items():
                _check_leaf(field, gain, v)
        else:
            _check_leaf(field, None, leaf)


def validate(p: RiderParams, source: str | Path | None = "params") -> RiderParams:
    """``p`` if every concrete value lies in its :data:`BOUNDS` range, else an ``InputError``
    naming ``source``, the parameter, its value and the allowed range with its unit, e.g.
    ``gains.json: parameter flexor.kp = -1: must be >= 0 (1/rad); ...``. Leaves may carry
    leading (batch) axes; traced leaves are skipped, so it is a no-op inside jit."""
    if not isinstance(p, RiderParams):
        raise InputError(f"expected RiderParams, got {type(p).__name__}", path=source)
    try:
        _check(p, RiderParams._fields)
    except InputError as e:
        raise InputError(str(e), path=source, value=e.value) from None
    return p


# ---- conversion of user values ----------------------------------------------------------------


def _expected(field: str, shape: tuple[int, ...], unit: str) -> str:
    if not shape:
        return f"a number ({unit})"
    labels = AXIS_LABELS.get(field)
    if len(shape) == 1:
        what = f"a list of {shape[0]} numbers ({unit})"
        if labels is not None and len(labels[0]) == shape[0]:
            what += ", one per group: " + ", ".join(labels[0])
        return what
    what = f"{shape[0]} lists of {' x '.join(map(str, shape[1:]))} numbers ({unit})"
    if labels is not None and len(labels) == len(shape):
        what += f", rows {'/'.join(labels[0])}, columns {'/'.join(labels[1])}"
    return what


def _as_array(field: str, name: str, value, shape: tuple[int, ...], unit: str):
    """``value`` (a number, nested lists of numbers, or an array) as a float array of ``shape``
    (a single number fills every element of an array field); ``InputError`` naming ``name`` and
    the value otherwise. Arrays and tracers pass through."""
    expected = _expected(field, shape, unit)
    if isinstance(value, (jax.Array, np.ndarray, np.generic)):
        if np.dtype(value.dtype).kind not in "iuf":
            raise InputError(
                f"parameter {name} = {_show(value)}: expected {expected}, got {value.dtype} values"
            )
        arr = jnp.asarray(value, float)
    else:
        stack = [((), value)]
        while stack:
            idx, x = stack.pop()
            if isinstance(x, (list, tuple)):
                stack.extend(((*idx, i), y) for i, y in enumerate(x))
            elif isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
                if not idx:
                    raise InputError(
                        f"parameter {name} = {_show(value)}: expected {expected}, got {kind_of(x)}",
                        value=_show(value),
                    )
                labels = AXIS_LABELS.get(field)
                if (
                    labels is not None
                    and len(idx) == len(labels)
                    and all(i < len(lab) for i, lab in zip(idx, labels))
                ):
                    elem = name + "".join(f".{lab[i]}" for i, lab in zip(idx, labels))
                else:
                    elem = name + "".join(f"[{i}]" for i in idx)
                raise InputError(
                    f"parameter {elem} = {_show(x)}: expected a number ({unit}) in {name}, "
                    f"{expected}; got {kind_of(x)}",
                    value=_show(x),
                )
        try:
            a = np.asarray(value, dtype=np.float64)
        except OverflowError:
            raise InputError(
                f"parameter {name} = {_show(value)}: expected {expected}, got a number too large "
                "for a float",
                value=_show(value),
            ) from None
        except ValueError:
            raise InputError(
                f"parameter {name} = {_show(value)}: expected {expected}, got lists of uneven "
                "lengths",
                value=_show(value),
            ) from None
        if a.ndim == 0 and shape:  # one number for an array field: every element (a file
            a = np.broadcast_to(a, shape)  # written before the field was per group / direction)
        arr = jnp.asarray(a, float)  # under jit this may be a tracer: check on the host copy
        with np.errstate(over="ignore"):
            lost = np.isfinite(a) & ~np.isfinite(a.astype(np.dtype(arr.dtype)))
        if lost.any():  # float32 (JAX's default without x64) ends at 3.4e38
            raise InputError(
                f"parameter {name} = {_show(value)}: {a[lost].flat[0]:g} is too large for "
                f"{arr.dtype}",
                value=_show(value),
            )
    if arr.shape != shape:
        raise InputError(
            f"parameter {name} = {_show(value)}: expected {expected}, got shape {arr.shape}",
            value=_show(value),
        )
    return arr


def _as_leaf(p: RiderParams, key: str, value):
    if key not in RiderParams._fields:
        close = difflib.get_close_matches(str(key), RiderParams._fields, n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(
            f"unknown parameter {key!r}{hint}; known: {', '.join(RiderParams._fields)}"
        )
    cur = getattr(p, key)
    if _is_group(cur):
        if isinstance(value, type(cur)):
            return value
        subs = cur._fields
        if isinstance(value, Mapping):
            bad = [str(k) for k in value if k not in subs]
            if bad:
                raise InputError(
                    f"parameter {key}: unknown field(s) {sorted(bad)}; use {', '.join(subs)}"
                )
            return cur._replace(
                **{
                    g: _as_array(key, f"{key}.{g}", v, (), bound(key, g).unit)
                    for g, v in value.items()
                }
            )
        fields = ", ".join(f'"{g}": ...' for g in subs)
        raise InputError(
            f"parameter {key} = {_show(value)}: expected an object {{{fields}}}, got "
            f"{kind_of(value)}",
            value=_show(value),
        )
    return _as_array(key, key, value, tuple(jnp.shape(cur)), bound(key).unit)


def to_dict(p: RiderParams) -> dict:
    """JSON-ready nested dict (lists for arrays)."""
    from mjx_rider.provenance import to_jsonable  # float32 values as their shortest decimal

    out = {}
    for k, v in p._asdict().items():
        if _is_group(v):
            out[k] = {f: float(to_jsonable(np.asarray(x))) for f, x in v._asdict().items()}
        else:
            a = np.asarray(v)
            out[k] = to_jsonable(a) if a.ndim else float(to_jsonable(a))
    return out


def from_dict(d: dict, base: RiderParams | None = None, source: str = "params") -> RiderParams:
    """``base`` (default: ``default_params()``) with the fields of ``d`` (as written by
    ``to_dict``; a PID may give only some of its gains) replaced and checked against :data:`BOUNDS`.
    Bad names, types, shapes or values raise ``InputError`` naming ``source``."""
    base = default_params() if base is None else base
    if not isinstance(d, Mapping):
        raise InputError(
            f"expected an object of parameters {{name: value}}, got {kind_of(d)}", path=source
        )
    try:
        p = base._replace(**{k: _as_leaf(base, k, v) for k, v in d.items()})
        _check(p, d)
    except InputError as e:
        raise InputError(str(e), path=source, value=e.value) from None
    return p


def save(path: str | Path, p: RiderParams) -> None:
    Path(path).write_text(json.dumps(to_dict(p), indent=1) + "\n")


def load(path: str | Path) -> RiderParams:
    """A parameter JSON file (``save``), or a ``tune``/``fit`` result (its ``params``)."""
    path = Path(path)
    d = read_json(path, "parameter")
    if not isinstance(d, dict):
        raise InputError(f"expected a JSON object of parameters, got {kind_of(d)}", path=path)
    if "params" in d and isinstance(d["params"], dict):  # a result file of `tune`/`fit`
        d = d["params"]
    return from_dict(d, source=str(path))


def load_named(items: Iterable[str], option: str = "--params") -> dict[str, RiderParams]:
    """``LABEL=FILE`` pairs (the scripts' ``--params`` arguments) as ``{label: parameters}``, in
    order. ``FILE`` is a parameter JSON or a ``tune``/``fit`` result (``load``), or ``default``
    for ``default_params()``. A pair without a label or a file raises ``InputError`` naming
    ``option`` and the pair; a file that cannot be read raises ``load``'s error naming it."""
    out = {}
    for item in items:
        label, sep, file = item.partition("=")
        if not (sep and label and file):
            raise InputError(
                f"{option} {item!r}: expected LABEL=FILE (FILE a parameter JSON, a fit's or "
                "tune's result.json, or 'default')"
            )
        out[label] = load_set(file)
    return out


def load_set(file: str | Path) -> RiderParams:
    """``default_params()`` for ``default``, else the parameter JSON or ``tune``/``fit`` result
    ``file`` (``load``): the ``FILE`` of the scripts' ``LABEL=FILE`` arguments."""
    return default_params() if str(file) == "default" else load(file)
