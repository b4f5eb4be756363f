"""Everything tunable, as a pytree of arrays (vmappable, differentiable).

Units: PID gains act on angles in radians and give activation (dimensionless, 0..1) — ``kp`` in
1/rad, ``ki`` in 1/(rad s), ``kd`` in s/rad. The paper (its Table 1 and text) tuned gains by
Ziegler-Nichols and trial and error and reports no values; ``default_params`` are our hand-set
gains (experiments/README.md documents how they were chosen).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider.csvio import InputError, read_json
from mjx_rider.model import GROUPS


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
    strength: jax.Array  # scale on every muscle's maximum isometric force
    passive_stiffness: jax.Array  # scale on the neck's passive stiffness and damping
    antiwindup: jax.Array  # 1/s, back-calculation gain of every PID integrator
    tau_d: jax.Array  # s, first-order filter on every PID's derivative term (0: none, the paper)
    recruit: jax.Array  # (2, 5) extra, bilateral recruitment of each group by the flexor (row 0)
    # and extensor (row 1) PID outputs, beyond the paper (which uses only the pure flexor and
    # extensor groups: recruit = 0). E.g. recruit[1, roll_ext] = 0.5 lets the pitch PID also
    # use trapezius/levator on both sides.


def _pid(kp, ki, kd) -> PID:
    return PID(jnp.asarray(kp, float), jnp.asarray(ki, float), jnp.asarray(kd, float))


def default_params(**overrides) -> RiderParams:
    """Gains that hold the head in the paper's scenarios.

    Chosen by batched random search, not by hand: the best of 4096 random gain sets over the
    sled, circle and both braking scenarios (``benchmarks/bench_rollout.py --sweep`` on an H200,
    2026-12-13, ``benchmarks/results/sweep_best_2026-12-13.json``), rounded to 2 digits. The
    paper's gains are not published. ``experiments/README.md`` compares them with ZN and tuned.
    """
    rec = np.zeros((2, len(GROUPS)))
    rec[1, GROUPS.index("roll_ext")] = 0.40  # extensor PID also drives trapezius/levator...
    rec[1, GROUPS.index("yaw")] = 0.91  # ... and the splenii/SCM/semispinalis capitis, bilaterally
    p = RiderParams(
        flexor=_pid(5.0, 14.0, 0.16),
        extensor=_pid(0.87, 1.4, 0.065),
        roll=_pid(2.4, 0.27, 0.059),
        yaw=_pid(2.0, 2.0, 0.1),
        yaw_on=jnp.asarray(0.0, float),
        feedback=jnp.asarray(1.0, float),
        delay=jnp.asarray(0.0, float),
        cocontraction=jnp.asarray([0.017, 0.017, 0.0006, 0.014, 0.049], float),
        tau_act=jnp.asarray(0.0, float),
        tau_deact=jnp.asarray(0.0, float),
        strength=jnp.asarray(1.0, float),
        passive_stiffness=jnp.asarray(1.0, float),
        antiwindup=jnp.asarray(10.0, float),
        tau_d=jnp.asarray(0.0, float),
        recruit=jnp.asarray(rec, float),
    )
    return p._replace(**{k: _as_leaf(p, k, v) for k, v in overrides.items()})


def passive_params(**overrides) -> RiderParams:
    """The paper's passive HNC: no feedback and no muscle tone (activation 0)."""
    return default_params(feedback=0.0, cocontraction=np.zeros(len(GROUPS)), **overrides)


def _as_leaf(p: RiderParams, key: str, value):
    if key not in RiderParams._fields:
        raise InputError(f"unknown parameter {key!r} (known: {', '.join(RiderParams._fields)})")
    cur = getattr(p, key)
    if isinstance(cur, PID):
        if isinstance(value, PID):
            return value
        if isinstance(value, dict):
            bad = set(value) - set(PID._fields)
            if bad:
                raise InputError(f"parameter {key}: unknown field(s) {sorted(bad)}; use kp/ki/kd")
            return cur._replace(**{k: jnp.asarray(float(v)) for k, v in value.items()})
        raise InputError(f"parameter {key}: expected {{kp, ki, kd}}, got {value!r}")
    arr = jnp.asarray(value, float)
    if arr.shape != jnp.shape(cur):
        raise InputError(f"parameter {key}: expected shape {jnp.shape(cur)}, got {arr.shape}")
    return arr


def to_dict(p: RiderParams) -> dict:
    """JSON-ready nested dict (lists for arrays)."""
    out = {}
    for k, v in p._asdict().items():
        if isinstance(v, PID):
            out[k] = {f: float(np.asarray(x)) for f, x in v._asdict().items()}
        else:
            a = np.asarray(v)
            out[k] = a.tolist() if a.ndim else float(a)
    return out


def from_dict(d: dict, base: RiderParams | None = None, source: str = "params") -> RiderParams:
    base = default_params() if base is None else base
    try:
        return base._replace(**{k: _as_leaf(base, k, v) for k, v in d.items()})
    except InputError as e:
        raise InputError(f"{source}: {e}") from None


def save(path: str | Path, p: RiderParams) -> None:
    Path(path).write_text(json.dumps(to_dict(p), indent=1) + "\n")


def load(path: str | Path) -> RiderParams:
    path = Path(path)
    d = read_json(path, "parameter")
    if not isinstance(d, dict):
        raise InputError(f"{path}: expected a JSON object of parameters")
    if "params" in d and isinstance(d["params"], dict):  # a result file of `tune`/`fit`
        d = d["params"]
    return from_dict(d, source=str(path))
