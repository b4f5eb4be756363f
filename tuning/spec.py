"""Declarative parameter specs: which fields of :class:`~mjx_rider.params.RiderParams` are free,
their bounds, and the bijection between an unconstrained vector ``z`` and bounded parameters.

A spec is a tuple of :class:`Free` entries plus a ``base`` parameter set that supplies every
field that is not free::

    spec = ParamSpec((Free("extensor.kp", 0.1, 50, log=True), Free("delay", 0.0, 0.12)),
                     base=default_params())
    p = spec.to_params(z)            # z: (dim,) unconstrained -> RiderParams (jit/vmap/grad-able)
    z = spec.from_params(p)          # the inverse (values clipped just inside the bounds)

Names are paths into ``RiderParams`` (the fields and shapes are read from ``default_params``):

* ``"<pid>.<gain>"`` for ``pid`` in flexor, extensor, roll, yaw and ``gain`` in kp, ki, kd;
* a scalar field: ``"delay"``, ``"tau_act"``, ``"tau_deact"``, ``"passive_k0"``,
  ``"passive_tone"``, ``"passive_damping"``, ``"antiwindup"``, ``"tau_d"``, ``"helmet_mass"``
  (kg, a helmet on the head: ``mjx_rider.helmet``), ``"muscle_vmax"`` and ``"muscle_fvmax"``
  (every neck muscle's force-velocity curve: maximum shortening velocity in optimal lengths/s,
  eccentric plateau in F0);
* one entry of an array field: ``"cocontraction[1]"`` or ``"cocontraction.extensor"`` (groups as
  :data:`mjx_rider.model.GROUPS`; ``strength`` likewise), ``"passive_stiffness.axial"`` or
  ``"passive_rom[2]"`` (directions flexion, extension, lateral, axial), ``"helmet_com.z"`` or
  ``"helmet_com[2]"`` (the helmet's centre of mass from the head's, m, head frame x, y, z),
  ``"recruit[1, 3]"`` or ``"recruit.extensor.roll_ext"`` (row: the flexor/extensor PID); a
  whole field or row (``"cocontraction"``, ``"recruit.extensor"``) expands to one entry per
  element, named as above, all with the same bounds.

``yaw_on`` and ``feedback`` are switches (0/1), not tunable. The map of an entry is
``lo + (hi - lo) * sigmoid(z)``, or with ``log=True`` ``exp(log lo + (log hi - log lo) *
sigmoid(z))`` (then ``lo > 0``), so every ``z`` in R^dim gives parameters inside the bounds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_rider import params as rp
from mjx_rider.csvio import InputError
from mjx_rider.jsonio import kind_of, read_json
from mjx_rider.params import RiderParams
from tuning.spec_names import known_names, resolve

__all__ = [
    "Free",
    "ParamSpec",
    "fit_spec",
    "known_names",
    "model_spec",
    "pid_spec",
]

INIT_MARGIN = 0.01  # init_z keeps inits >= 1 % of the (mapped) range inside the bounds
ROUND_TRIP_MARGIN = 1e-9  # from_params clips this fraction of the range inside the bounds


@dataclass(frozen=True)
class Free:
    """One free parameter: ``name`` (a path, see the module docstring), bounds ``lo < hi``,
    optional ``init`` (default: the base parameter's value), ``spread`` (std of ``sample_z`` in
    the unconstrained space) and ``log`` (map in log space; needs ``lo > 0``)."""

    name: str
    lo: float
    hi: float
    init: float | None = None
    spread: float = 0.25
    log: bool = False

    def __post_init__(self):
        resolved = resolve(self.name)  # raises for unknown names
        for key in ("lo", "hi"):
            v = getattr(self, key)
            if not _finite(v):
                raise InputError(f"parameter {self.name}: {key} must be a finite number, got {v!r}")
        if not self.lo < self.hi:
            raise InputError(
                f"parameter {self.name}: lower bound lo={self.lo!r} must be < upper bound "
                f"hi={self.hi!r}"
            )
        if not isinstance(self.log, (bool, np.bool_)):
            raise InputError(f"parameter {self.name}: log must be true or false, got {self.log!r}")
        if self.log and self.lo <= 0:
            raise InputError(
                f"parameter {self.name}: log=True needs lo > 0, got lo={self.lo!r} (hi={self.hi!r})"
            )
        _, field, sub, _ = resolved[0]
        b = rp.bound(field, sub)
        if self.lo < b.lo or self.hi > b.hi:
            raise InputError(
                f"parameter {self.name}: bounds [lo={self.lo!r}, hi={self.hi!r}] leave its "
                f"physical range: values {b.text()}; {b.why}"
            )
        if self.init is not None and not (_finite(self.init) and self.lo <= self.init <= self.hi):
            raise InputError(
                f"parameter {self.name}: init={self.init!r} outside [lo={self.lo!r}, "
                f"hi={self.hi!r}]"
            )
        if not (_finite(self.spread) and self.spread >= 0):
            raise InputError(
                f"parameter {self.name}: spread must be a finite number >= 0, got {self.spread!r}"
            )


def _finite(v) -> bool:
    """A finite real number that fits a float; not a boolean (JSON true/false are no bounds)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
        return False
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an integer beyond float range
        return False


def _get(p: RiderParams, field: str, sub: str | None, idx: tuple[int, ...] | None):
    leaf = getattr(p, field)
    if sub is not None:
        return getattr(leaf, sub)
    if idx is not None:
        return jnp.asarray(leaf)[(Ellipsis, *idx)]
    return leaf


def _logit(u):
    return jnp.log(u) - jnp.log1p(-u)


def _to_unit(xp, v, a, b, log, floor):
    """Values -> their place ``u`` in the mapped range [a, b] (of ``log v`` where ``log``,
    ``v`` floored at ``floor`` there), with ``xp`` numpy or jax.numpy."""
    w = xp.where(log, xp.log(xp.where(log, xp.maximum(v, floor), 1.0)), v)
    return (w - a) / (b - a)


def _from_unit(xp, u, a, b, log):
    """The inverse of :func:`_to_unit`."""
    w = a + (b - a) * u
    return xp.where(log, xp.exp(xp.where(log, w, 0.0)), w)


@dataclass(frozen=True, eq=False)
class ParamSpec:
    """Free entries (vector names expanded, one per scalar) and the base parameters.

    ``free`` holds the expanded entries (``Free("cocontraction", ...)`` becomes five
    ``cocontraction.<group>`` entries), so ``len(free) == dim``. Hashed by identity.
    """

    free: tuple[Free, ...]
    base: RiderParams

    def __post_init__(self):
        if isinstance(self.free, Free):
            raise InputError("ParamSpec.free must be a sequence of Free entries, not one Free")
        entries, slots = [], []
        for f in self.free:
            if not isinstance(f, Free):
                raise InputError(f"ParamSpec.free: expected Free entries, got {f!r}")
            for canon, field, sub, idx in resolve(f.name):
                entries.append(Free(canon, f.lo, f.hi, f.init, f.spread, f.log))
                slots.append((field, sub, idx))
        names = [e.name for e in entries]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InputError(f"ParamSpec: parameter(s) given twice: {', '.join(dup)}")
        if not isinstance(self.base, RiderParams):
            raise InputError(f"ParamSpec.base must be a RiderParams, got {type(self.base)}")
        object.__setattr__(self, "free", tuple(entries))
        object.__setattr__(self, "_slots", tuple(slots))
        lo = np.array([e.lo for e in entries], float)
        hi = np.array([e.hi for e in entries], float)
        log = np.array([e.log for e in entries], bool)
        object.__setattr__(self, "_lo", lo)
        object.__setattr__(self, "_hi", hi)
        object.__setattr__(self, "_log", log)
        # mapped-space bounds: log lo/hi for log entries
        object.__setattr__(self, "_a", np.where(log, np.log(np.where(log, lo, 1.0)), lo))
        object.__setattr__(self, "_b", np.where(log, np.log(np.where(log, hi, 1.0)), hi))

    # -- basic properties ---------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return len(self.free)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.free)

    @property
    def lower(self) -> np.ndarray:
        return self._lo.copy()

    @property
    def upper(self) -> np.ndarray:
        return self._hi.copy()

    # -- maps -----------------------------------------------------------------------------------
    def values(self, p: RiderParams) -> jax.Array:
        """The free entries of ``p`` as an array (..., dim); ``p`` may carry leading axes."""
        if self.dim == 0:
            return jnp.zeros((0,))
        return jnp.stack([jnp.asarray(_get(p, *s)) for s in self._slots], axis=-1)

    def from_values(self, v) -> RiderParams:
        """``base`` with the free entries set to ``v`` (dim,) (no clipping). Differentiable."""
        v = jnp.asarray(v)
        if v.shape != (self.dim,):
            if v.ndim >= 2 and v.shape[-1] == self.dim:
                return jax.vmap(self.from_values)(v)
            raise ValueError(f"expected values of shape ({self.dim},), got {v.shape}")
        p = self.base
        for k, (field, sub, idx) in enumerate(self._slots):
            leaf = getattr(p, field)
            if sub is not None:
                p = p._replace(**{field: leaf._replace(**{sub: v[k]})})
            elif idx is not None:
                p = p._replace(**{field: jnp.asarray(leaf, v.dtype).at[idx].set(v[k])})
            else:
                p = p._replace(**{field: v[k]})
        return p

    def to_params(self, z) -> RiderParams:
        """Unconstrained ``z`` (dim,) -> RiderParams inside the bounds (jit/vmap/grad-able).

        ``z`` of shape (..., dim) gives parameters with the same leading axes on every leaf.
        """
        z = jnp.asarray(z)
        if z.ndim == 0 or z.shape[-1] != self.dim:
            raise ValueError(f"expected z of shape (..., {self.dim}), got {z.shape}")
        if z.ndim > 1:
            return jax.vmap(self.to_params)(z)
        return self.from_values(self._map(z))

    def _map(self, z):
        a, b = jnp.asarray(self._a, z.dtype), jnp.asarray(self._b, z.dtype)
        return _from_unit(jnp, jax.nn.sigmoid(z), a, b, jnp.asarray(self._log))

    def from_params(self, p: RiderParams, margin: float = ROUND_TRIP_MARGIN) -> jax.Array:
        """The inverse of ``to_params``: z (..., dim). Values are clipped to at least ``margin``
        of the (mapped) range inside the bounds, so out-of-bound values give a finite z."""
        return self.z_of_values(self.values(p), margin)

    def z_of_values(self, v, margin: float = ROUND_TRIP_MARGIN) -> jax.Array:
        v = jnp.asarray(v, float)
        log = jnp.asarray(self._log)
        a, b = jnp.asarray(self._a, v.dtype), jnp.asarray(self._b, v.dtype)
        u = jnp.clip(_to_unit(jnp, v, a, b, log, self._lo), margin, 1.0 - margin)
        return _logit(u)

    def unit_of_values(self, v) -> np.ndarray:
        """Values (..., dim) -> their place in the mapped range, ``u`` in [0, 1] at the
        bounds (``(v - lo) / (hi - lo)``, or of ``log v`` for log entries; numpy, no clip)."""
        return _to_unit(np, np.asarray(v, np.float64), self._a, self._b, self._log, 1e-300)

    def values_of_unit(self, u) -> np.ndarray:
        """The inverse of :meth:`unit_of_values` (numpy)."""
        return _from_unit(np, np.asarray(u, np.float64), self._a, self._b, self._log)

    def init_values(self) -> np.ndarray:
        """Inits in parameter units (``init`` or the base value), before the margin clip."""
        base = np.asarray(self.values(self.base), float)
        init = np.array(
            [b if e.init is None else e.init for e, b in zip(self.free, base, strict=True)], float
        )
        return init

    def init_z(self) -> jax.Array:
        """z of the inits (``Free.init``, or the base value when None), each kept at least 1 %
        of its mapped range inside the bounds (a value at a bound would sit where the sigmoid
        is flat: no gradient, no spread)."""
        return self.z_of_values(self.init_values(), INIT_MARGIN)

    def sample_z(self, key: jax.Array, n: int, include_init: bool = False) -> jax.Array:
        """(n, dim): ``init_z() + spread * N(0, 1)`` per entry, from the PRNG ``key``.
        With ``include_init`` the first row is ``init_z()`` itself."""
        spread = jnp.asarray([e.spread for e in self.free], float)
        z0 = self.init_z()
        z = z0 + spread * jax.random.normal(key, (n, self.dim), dtype=z0.dtype)
        if include_init and n > 0:
            z = z.at[0].set(z0)
        return z

    def bounds_violation(self, p: RiderParams) -> jax.Array:
        """(..., dim) distance of each free value outside its bounds (0 inside), in its unit."""
        v = self.values(p)
        lo, hi = jnp.asarray(self._lo, v.dtype), jnp.asarray(self._hi, v.dtype)
        return jnp.maximum(lo - v, 0.0) + jnp.maximum(v - hi, 0.0)

    def violations(self, p: RiderParams) -> dict[str, float]:
        """Host helper: {name: distance outside the bounds} for the violated entries only."""
        d = np.asarray(self.bounds_violation(p))
        if d.ndim > 1:
            d = d.reshape(-1, self.dim).max(axis=0)
        return {n: float(x) for n, x in zip(self.names, d, strict=True) if x > 0}

    # -- persistence ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "free": [asdict(e) for e in self.free],
            "base": rp.to_dict(self.base),
        }

    @classmethod
    def from_dict(cls, d: dict, source: str = "spec") -> ParamSpec:
        """A spec from ``to_dict``'s layout: ``{"free": [{"name", "lo", "hi", "init"?,
        "spread"?, "log"?}, ...], "base"?: <params.to_dict>, "description"?: text}`` (the
        description is for the reader: why these parameters and bounds); anything else is an
        ``InputError`` naming ``source``, the entry and the key."""
        if not isinstance(d, dict) or "free" not in d:
            raise InputError(f"{source}: expected an object with keys 'free' (and 'base')")
        unknown = sorted(set(d) - {"free", "base", "description"})
        if unknown:
            raise InputError(
                f"{source}: unknown key(s) {unknown}; a spec has 'free', 'base' and "
                "'description'"
            )
        if not isinstance(d.get("description", ""), str):
            what = kind_of(d["description"])
            raise InputError(f"{source}: 'description' must be text, got {what}")
        if not isinstance(d["free"], list):
            raise InputError(
                f"{source}: 'free' must be a list of entries {{name, lo, hi, ...}}, "
                f"got {kind_of(d['free'])}"
            )
        entries = []
        keys = {"name", "lo", "hi", "init", "spread", "log"}
        for i, e in enumerate(d["free"]):
            if not isinstance(e, dict):
                raise InputError(f"{source}: free[{i}] must be an object, got {e!r}")
            bad = set(e) - keys
            if bad:
                raise InputError(
                    f"{source}: free[{i}]: unknown key(s) {sorted(bad)}; known: {sorted(keys)}"
                )
            missing = [k for k in ("name", "lo", "hi") if k not in e]
            if missing:
                raise InputError(f"{source}: free[{i}]: missing key(s) {missing}")
            try:
                entries.append(Free(**e))
            except InputError as err:
                raise InputError(f"{source}: free[{i}]: {err}") from None
        base = d.get("base", {})
        if not isinstance(base, dict):
            raise InputError(
                f"{source}: 'base' must be an object of parameters, got {kind_of(base)}"
            )
        base = rp.from_dict(base, source=f"{source}: base")
        try:
            return cls(tuple(entries), base)
        except InputError as err:
            raise InputError(f"{source}: {err}") from None

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> ParamSpec:
        return cls.from_dict(read_json(path, "spec"), source=str(Path(path)))

    def warm_start(self, result, update_base: bool = False) -> ParamSpec:
        """A copy whose inits are the free values of an earlier result.

        ``result``: a path to a JSON file or a dict, either ``{"params": <params.to_dict>...}``
        (a tuning result) or a bare ``params.to_dict`` object. Values are clipped into the
        bounds. With ``update_base`` the result's parameters also become the new base (for staged
        fits: a PID fit first, then the model parameters on top of it).
        """
        source = "result"
        if isinstance(result, (str, Path)):
            source = str(result)
            result = read_json(result, "result")
        if not isinstance(result, dict):
            raise InputError(f"{source}: expected a JSON object")
        d = result.get("params", result)
        if not isinstance(d, dict):
            raise InputError(f"{source}: 'params' must be an object of parameters")
        p = rp.from_dict(d, base=self.base, source=source)
        v = np.asarray(self.values(p), float)
        v = np.clip(v, self._lo, self._hi)
        free = tuple(
            Free(e.name, e.lo, e.hi, float(x), e.spread, e.log)
            for e, x in zip(self.free, v, strict=True)
        )
        return ParamSpec(free, p if update_base else self.base)

    def describe(self, z=None) -> str:
        """A table of names, bounds, log flag and the values at ``z`` (default: the inits)."""
        v = np.asarray(self._map(jnp.asarray(self.init_z() if z is None else z)))
        rows = [f"{'name':24s} {'lo':>9s} {'hi':>9s} log {'value':>10s}"]
        for e, x in zip(self.free, v, strict=True):
            flag = "y" if e.log else "n"
            rows.append(f"{e.name:24s} {e.lo:9.4g} {e.hi:9.4g} {flag:>3s} {x:10.4g}")
        return "\n".join(rows)


# ------------------------------------------------------------------------------------------------
# presets
# ------------------------------------------------------------------------------------------------
PAPER_LOOPS = ("flexor", "extensor", "roll")
KP_BOUNDS = (0.1, 50.0)  # 1/rad, log-mapped
KI_BOUNDS = (0.0, 100.0)  # 1/(rad s)
KD_BOUNDS = (0.0, 5.0)  # s/rad


def _pid_entries(loops: Sequence[str] = PAPER_LOOPS) -> tuple[Free, ...]:
    out = []
    for loop in loops:
        out += [
            Free(f"{loop}.kp", *KP_BOUNDS, log=True),
            Free(f"{loop}.ki", *KI_BOUNDS),
            Free(f"{loop}.kd", *KD_BOUNDS),
        ]
    return tuple(out)


def pid_spec(base: RiderParams | None = None) -> ParamSpec:
    """The paper's 9 PID gains (flexor, extensor, roll): kp [0.1, 50] 1/rad (log), ki [0, 100]
    1/(rad s), kd [0, 5] s/rad. ``base`` defaults to ``default_params()``."""
    return ParamSpec(_pid_entries(), rp.default_params() if base is None else base)


def fit_spec(base: RiderParams | None = None) -> ParamSpec:
    """PID gains + what made active models fit volunteers (SCIENCE.md; Meijer et al. 2012):
    neural delay [0, 0.12] s (EMG onsets 60-110 ms), co-contraction [0, 0.5] per group, and
    first-order activation dynamics tau_act [2, 50] ms, tau_deact [10, 200] ms (log; Millard
    et al. 2013 defaults 10 / 40 ms)."""
    free = (
        *_pid_entries(),
        Free("delay", 0.0, 0.12),
        Free("cocontraction", 0.0, 0.5),
        Free("tau_act", 0.002, 0.05, log=True),
        Free("tau_deact", 0.01, 0.2, log=True),
    )
    return ParamSpec(free, rp.default_params() if base is None else base)


def model_spec(base: RiderParams | None = None) -> ParamSpec:
    """The plant's calibrated quantities, for fitting a subject: per-group strength [0.5, 2]
    (x the calibrated default; ``strength.<group>``), the passive neck's stiffening per
    direction [0.25, 4] (``passive_stiffness.<direction>``) and range of motion per direction
    [0.75, 1.33] (``passive_rom.<direction>``; Ferrario et al. 2002's arcs vary by +-12-20 deg
    day to day, Christensen & Nilsson 1998), and its neutral-zone stiffness, resting tone and
    damping [0.25, 4]; every entry log-scaled. Bounds are on the parameter values (scale
    factors, 1 = calibrated, except strength whose default is ``params.CALIBRATED_STRENGTH``)."""
    free = (
        Free("strength", 0.5, 2.0, log=True),
        Free("passive_stiffness", 0.25, 4.0, log=True),
        Free("passive_rom", 0.75, 1.33, log=True),
        Free("passive_k0", 0.25, 4.0, log=True),
        Free("passive_tone", 0.25, 4.0, log=True),
        Free("passive_damping", 0.25, 4.0, log=True),
    )
    return ParamSpec(free, rp.default_params() if base is None else base)
