"""The parameter names of :mod:`tuning.spec`: paths into
:class:`~mjx_rider.params.RiderParams` (``"flexor.kp"``, ``"delay"``, ``"cocontraction[1]"``,
``"recruit.extensor.roll_ext"``, ...; the module docstring of :mod:`tuning.spec` lists them) and
their resolution into (field, PID gain, array index).
"""

from __future__ import annotations

import functools
import re

import numpy as np

from mjx_rider import params as rp
from mjx_rider.csvio import InputError
from mjx_rider.params import PID

SWITCHES = ("yaw_on", "feedback")
# labels of the axes of array fields (others are indexed by number)
AXIS_LABELS = rp.AXIS_LABELS  # cocontraction by group, recruit by (pitch PID, group)
_INDEX = re.compile(r"^(\w+)((?:\[\s*\d+\s*(?:,\s*\d+\s*)*\])+)$")


@functools.lru_cache(maxsize=1)
def _layout() -> tuple[tuple[str, ...], dict[str, tuple[int, ...]]]:
    """(PID fields, shape of every other leaf) of RiderParams, read from ``default_params`` once
    (lazily: nothing is built at import)."""
    d = rp.default_params()._asdict()
    pids = tuple(f for f, v in d.items() if isinstance(v, PID))
    return pids, {f: tuple(np.shape(v)) for f, v in d.items() if not isinstance(v, PID)}


def _pid_fields() -> tuple[str, ...]:
    return _layout()[0]


def _shapes() -> dict[str, tuple[int, ...]]:
    return dict(_layout()[1])


def _labels(field: str, shape: tuple[int, ...]) -> tuple[tuple[str, ...], ...]:
    lab = AXIS_LABELS.get(field)
    if lab is not None and tuple(len(a) for a in lab) == shape:
        return lab
    return tuple(tuple(str(i) for i in range(n)) for n in shape)


def _array_entries(field: str, shape) -> list[tuple[str, tuple[int, ...]]]:
    labels = _labels(field, shape)
    out = []
    for idx in np.ndindex(*shape):
        out.append((".".join([field, *(labels[a][i] for a, i in enumerate(idx))]), idx))
    return out


def known_names() -> list[str]:
    """Every name a :class:`Free` entry accepts (array fields also accept ``field[i, ...]``)."""
    out = [f"{pid}.{g}" for pid in _pid_fields() for g in PID._fields]
    for f, shape in _shapes().items():
        if f in SWITCHES:
            continue
        out.append(f)
        if shape:
            out += [n for n, _ in _array_entries(f, shape)]
    return out


def _unknown(name: str, why: str = "") -> InputError:
    why = f" ({why})" if why else ""
    return InputError(
        f"unknown parameter {name!r}{why}; known: {', '.join(known_names())} "
        "(array entries also by index, e.g. cocontraction[1])"
    )


def resolve(name: str) -> list[tuple[str, str, str | None, tuple[int, ...] | None]]:
    """name -> [(canonical name, field, PID gain or None, array index or None)]."""
    if not isinstance(name, str):
        raise InputError(f"parameter name must be a string, got {name!r}")
    shapes = _shapes()
    m = _INDEX.match(name.strip())
    if m:
        field = m.group(1)
        idx = tuple(int(i) for i in re.findall(r"\d+", m.group(2)))
        shape = shapes.get(field)
        if field in _pid_fields() or shape is None or not shape:
            raise _unknown(name, f"{field!r} is not an array field")
        if len(idx) != len(shape) or any(i >= n for i, n in zip(idx, shape, strict=True)):
            raise _unknown(name, f"index {list(idx)} out of range for shape {shape}")
        labels = _labels(field, shape)
        canon = ".".join([field, *(labels[a][i] for a, i in enumerate(idx))])
        return [(canon, field, None, idx)]
    field, _, sub = name.partition(".")
    if field in _pid_fields():
        if sub not in PID._fields:
            raise _unknown(name, f"{field!r} is a PID: name one of its gains kp, ki, kd")
        return [(name, field, sub, None)]
    if field in SWITCHES and not sub:
        raise _unknown(name, f"{field!r} is a 0/1 switch, not a tunable parameter")
    shape = shapes.get(field)
    if shape is None or field in SWITCHES:
        raise _unknown(name)
    if not shape:
        if sub:
            raise _unknown(name, f"{field!r} is a scalar")
        return [(name, field, None, None)]
    entries = _array_entries(field, shape)
    picked = [(n, idx) for n, idx in entries if n == name or n.startswith(name + ".")]
    if not picked:
        labels = _labels(field, shape)
        raise _unknown(name, f"{field!r} has entries "
                             f"{' x '.join('/'.join(a) for a in labels)}")
    return [(n, field, None, idx) for n, idx in picked]
