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
from mjx_rider.muscle import NECK_HILL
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
# The force-velocity curve's two constants, MuJoCo's <muscle> defaults (muscle.NECK_HILL: 1.5
# optimal lengths/s, 1.2 F0): the values the strength calibration (isometric, so unaffected) and
# the NBDL fit of issue 10 used.
MUSCLE_VMAX = NECK_HILL.vmax
MUSCLE_FVMAX = NECK_HILL.fvmax
# The chin-chest contact (mjx_rider.chin_contact) as the NBDL fit set it (issue 10; default_params).
CHIN_GAP = 0.04857
CHIN_STIFFNESS = 2.967e6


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
        flexor=_pid(49.17, 52.32, 0.2999),
        extensor=_pid(23.21, 94.86, 2.758),
        roll=_pid(5.582, 46.51, 0.6105),
        yaw=_pid(2.0, 2.0, 0.1),
        yaw_on=jnp.asarray(0.0, float),
        feedback=jnp.asarray(1.0, float),
        delay=jnp.asarray(0.0, float),  # the paper's controller: no neural delay
        cocontraction=jnp.asarray([0.002057, 0.03305, 0.0006, 0.01376, 0.003398], float),
        tau_act=jnp.asarray(0.007898, float),
        tau_deact=jnp.asarray(0.02011, float),
        strength=jnp.asarray(CALIBRATED_STRENGTH, float),
        passive_stiffness=jnp.asarray([1.079, 1.0, 1.0, 1.0], float),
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

    Two steps of ``experiments/nbdl_fit/run.sh`` (float32, 2026-12-24; the fit on one NVIDIA
    H200 through ``gpu_fit_call.sh``), on the implicit-muscle step and the controller whose
    antagonist pair shares one pitch integrator (``mjx_rider.control``: the co-contraction
    cannot ratchet up at rest):

    1. the active neck fitted to the NBDL 8 g / 12 g calibration runs (14 fitted, 6 held out;
       the 15 g runs are never used) with the head upright at onset and the groups relaxed
       there (``onset_activation``: at most 5 % held): ``mjx-rider fit --method cmaes``
       (32 x 80, ``spec_nbdl_chin.json``, objective ``tracking_rms=1, tracking_peak=0.5,
       activation_ripple=30, onset_tilt=1, onset_activation=50``, 2 s lead-in) of the reflex,
       delay, activation dynamics, co-contraction, passive flexion stiffening and the
       chin-chest contact (``mjx_rider.chin_contact``) within their bounds, strength and
       passive damping kept at their calibration
       (``experiments/results/nbdl_fit/gpu_2026-12-24_rest/fit_cmaes/``). Kept from it:
       activation time constants (7.9 / 20.1 ms), co-contraction (flexor 0.21 %, extensor
       3.3 %, extensor-rollers 1.4 %, yaw group 0.34 %), flexion stiffening x 1.079, chin gap
       48.6 mm and stiffness 2.97e6 N/m^1.5;
    2. the paper's three PIDs (no delay, the paper's groups only: ``recruit`` 0) tuned on that
       neck by ``mjx-rider tune --method cmaes --zn-relative --start-from-zn`` (24 x 25, the
       2-core CPU, ~30 min on a shared CPU) on the sled, circle, 0.4 g braking sled and the
       0.2 g and 0.4 g brakings held for 4 s (``braking_0.2g_4s``, ``braking_0.4g_4s``),
       against Ziegler-Nichols, with a 5 ms derivative filter (``tau_d``)
       (``experiments/results/nbdl_fit/cpu_tune_paper_24x25_brake4s_both/``). The 4 s brakings
       are beyond the paper: the tune before them (the same without them,
       ``gpu_2026-12-24_rest/tune_paper/``: flexor 48.98 / 96.37 / 0.9985, extensor 48.59 /
       90.06 / 1.677, roll 10.07 / 98.70 / 0.8186) held a roll limit cycle in a steady 0.4 g
       braking that builds up after the 1.5 s test has ended (rollers 0.09 peak to peak;
       ``experiments/braking_limit_cycle.py``).

    The reflex boost (``reflex_boost``, ``mjx_rider.control``, beyond the paper) is off (0): the
    paper's controller has one constant gain. Refits of the NBDL neck with it, and the paper's
    PIDs tuned on their necks, are in ``experiments/README.md``, *The flexion peak's time as a
    fit term*; none of them is adopted here.

    The fit ran with the shared integrator's first form, whose back-calculation could push
    ``s`` past 0 (``mjx_rider.control``). With the fit's own reflex no pitch group's activation
    exceeds 0.31 in the NBDL runs, so the two forms agree there; the PIDs were tuned with the
    final form.

    History: from 2026-12-24 (morning) to this refit the defaults were the CPU fit
    ``cpu_cmaes_12x50_chin_implicit`` (tau 15.7 / 173 ms; co-contraction flexor 2.8 %,
    extensor 1.2 %, extensor-rollers 8.1 %, yaw 0.85 %; stiffening x 0.932; chin 47.8 mm /
    2.70e6) with ``cpu_tune_paper_12x15_chin_refit``'s PIDs (flexor 39.02 / 98.49 / 4.628,
    extensor 48.66 / 99.70 / 4.867, roll 48.01 / 99.73 / 0.7072). Both were found with the
    flexor and extensor integrating separately, which let the pair's integrators ratchet up
    together: at rest the fitted neck with its own reflex held the flexors at 90 % and the
    extensors at 35 %, and those defaults 21 % and 13 % (``experiments/rest_activation.py``,
    table of 2026-12-24 in git history). The neck of 2026-12-23
    (``cpu_cmaes_12x25_chin_peak_lead2_onset``: yaw-group tone 49 %, tau 5.9 / 32 ms,
    stiffening x 1.40, chin 52.5 mm / 1.68e6) was fitted on the explicit step, on which the
    active neck's yaw hinges chattered. Before 2026-12-23 the defaults were the same two
    steps without the chin-chest contact (``cpu_cmaes_12x25_physio``,
    ``cpu_tune_paper_12x15_znrel``); a parameter file written then reads with this contact
    unless it sets ``chin_stiffness`` 0.

    Rounded to 4 significant digits. The paper's gains are not published;
    ``experiments/README.md`` compares these with the paper, ZN and the volunteers.

    ``overrides`` (field=value) replace fields; concrete values are checked against
    :data:`BOUNDS` (``InputError``), traced ones (inside jit/vmap/grad) are not.
    """
    p = _defaults()
    if not overrides:
        return p
    p = p._replace(**{k: _as_leaf(p, k, v) for k, v in overrides.items()})
    _check(p, overrides)
    return p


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
