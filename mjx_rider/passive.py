"""Nonlinear passive neck: moment-angle per direction per lumped joint, plus damping (pure JAX).

Replaces the rollout's linear bushings + 25 N m/rad "ligament" term + cubic soft limits
(``rollout.passive_forces``). Each lumped neck dof ``q`` (``NECK_DOFS``: lower joint C7..C2 and
upper joint C2..skull, pitch/roll/yaw) carries an elastic moment that is soft around neutral (the
neutral zone of cadaver segments) and stiffens exponentially towards the end of its range, with
separate parameters on the two sides (flexion/extension, right/left)::

    x = |q| on the side of q,   E(z) = exp(z) - 1 - z
    M_side(x) = k0 x + A E(beta x),   A = (m_end - k0 theta) / E(beta theta)

so ``M_side(theta) = m_end``: ``theta`` is the **end-of-range angle** at which the passive moment
reaches ``m_end`` (3.5 N m, the largest moment of the non-destructive flexibility tests of
Nightingale et al. 2002/2007), ``beta`` how sharply it stiffens and ``k0`` the stiffness at
neutral (the same on both sides, so the curve is C1 at 0). Beyond the angle ``x_cap`` where the
moment reaches ``m_cap`` the curve continues as a straight line with the slope it has there
(C1, finite for any angle, gradients finite everywhere). ``scale_pos``/``scale_neg`` multiply
the stiffening part ``A E`` of each side (1 by default); ``k_tone`` adds a neutral stiffness that
saturates beyond ``theta_tone`` and ``bias`` a constant moment (both from the calibration: the
upright living neutral is a stable passive equilibrium). The generalised force on the dof is::

    tau = bias - sign(q) M_side(|q|) - k_tone theta_tone tanh(q / theta_tone) - c(q) * qdot

with ``c(q) = damping + end_damping (sqrt(k_s(q) + K_EPS) - sqrt(K_EPS))``: the neutral
damping plus that of the end-of-range stiffening (``k_s``, its tangent stiffness), so a head
driven into the stiff end of its range dissipates energy there instead of rebounding off an
almost undamped exponential spring (:func:`damping_coefficient`).

The muscles' parallel elastic element is NOT in here: it acts through the tendons
(``muscle.tendon_force``), and ``models/calibrate_passive.py`` accounts for it when it calibrates
these parameters against whole-neck data.

Parameters are arrays in :class:`PassiveParams` (one entry per dof), so they can become fit-able
fields of the rider's parameters; :func:`scaled` applies per-direction scales (flexion,
extension, lateral bending, axial rotation) on top. :func:`diverged` is a physical divergence
test to replace the Euler-angle one (angles far past the passive range, runaway velocity, or
non-finite state). Sign convention of the dofs (MuJoCo hinges, checked in tests): pitch + =
flexion, roll + = to the right, yaw + = to the left.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

M_END = 3.5  # N m: largest moment of Nightingale et al.'s flexibility tests (2002, 2007)
M_CAP = 150.0  # N m: beyond this the curve is linear (well above NBDL 12 g neck moments)
K_EPS = 1.0  # N m/rad: keeps the end-of-range damping's sqrt differentiable at k_s = 0
_EPS = 1e-9

DIRECTIONS = ("flexion", "extension", "lateral", "axial")
AXES = ("pitch", "roll", "yaw")


class PassiveParams(NamedTuple):
    """Per-dof parameters (arrays of shape (ndof,), dof order of the model's NECK_DOFS)."""

    k0: jnp.ndarray  # N m/rad, stiffness at neutral (both sides)
    theta_pos: jnp.ndarray  # rad > 0, end-of-range angle on the + side (flexion/right/left)
    theta_neg: jnp.ndarray  # rad > 0, end-of-range angle (magnitude) on the - side
    beta_pos: jnp.ndarray  # 1/rad > 0, stiffening rate on the + side
    beta_neg: jnp.ndarray  # 1/rad > 0, stiffening rate on the - side
    damping: jnp.ndarray  # N m s/rad
    bias: jnp.ndarray = jnp.asarray(0.0)  # N m, constant moment that makes the upright
    # anatomical neutral the passive equilibrium under the head's weight and the muscles' resting
    # passive tension (the tissues' reference state is the living neutral, not the cadaver zero)
    k_tone: jnp.ndarray = jnp.asarray(0.0)  # N m/rad, extra neutral stiffness that saturates
    # beyond +-theta_tone (moment k_tone theta_tone tanh(q / theta_tone)): resting muscle tone and
    # the compressive preload of the head, which stiffen the living neutral zone
    theta_tone: jnp.ndarray = jnp.asarray(0.2)  # rad
    scale_pos: jnp.ndarray = jnp.asarray(1.0)  # multiplies the stiffening part, + side
    scale_neg: jnp.ndarray = jnp.asarray(1.0)  # multiplies the stiffening part, - side
    m_end: jnp.ndarray = jnp.asarray(M_END)  # N m, moment at theta (scale 1)
    m_cap: jnp.ndarray = jnp.asarray(M_CAP)  # N m, end of the exponential part
    end_damping: jnp.ndarray = jnp.asarray(0.0)  # sqrt(kg m^2): damping of the end-of-range
    # stiffening, c_end = end_damping * (sqrt(k_s(q) + K_EPS) - sqrt(K_EPS)) with k_s the
    # stiffening part's tangent stiffness; calibrated as 2 zeta sqrt(M_kk) (M_kk: the dof's
    # inertia at neutral), so the stiffening spring carries the neutral neck's damping ratio


def _E(z):
    """exp(z) - 1 - z (>= 0, E(0) = E'(0) = 0)."""
    return jnp.expm1(z) - z


def _side_params(k0, theta, beta, scale, m_end, m_cap):
    """Amplitude A (scale included), the clamped rate beta and the cap angle x_cap for one
    side."""
    theta = jnp.maximum(theta, _EPS)
    beta = jnp.maximum(beta, _EPS)
    a = jnp.maximum(m_end - k0 * theta, 1e-6 * m_end) / jnp.maximum(_E(beta * theta), 1e-30)
    a = a * jnp.maximum(scale, _EPS)
    # the exponential part reaches ~m_cap where A e^{bx} = m_cap (the -1 - bx terms and k0 x
    # only move x_cap to the safe side)
    x_cap = jnp.maximum(theta, jnp.log1p(m_cap / a) / beta)
    return a, beta, x_cap


def _moment(x, k0, a, beta, x_cap):
    xc = jnp.minimum(x, x_cap)
    m = k0 * xc + a * _E(beta * xc)
    slope = k0 + a * beta * jnp.expm1(beta * xc)
    return m + slope * (x - xc)


def _stiffness(x, k0, a, beta, x_cap):
    return k0 + a * beta * jnp.expm1(beta * jnp.minimum(x, x_cap))


def side_moment(x, k0, theta, beta, scale=1.0, m_end=M_END, m_cap=M_CAP):
    """Elastic moment (N m, >= 0) at ``x >= 0`` rad on one side; C1, linear beyond ``x_cap``."""
    return _moment(x, k0, *_side_params(k0, theta, beta, scale, m_end, m_cap))


def side_stiffness(x, k0, theta, beta, scale=1.0, m_end=M_END, m_cap=M_CAP):
    """dM/dx of :func:`side_moment` (N m/rad)."""
    return _stiffness(x, k0, *_side_params(k0, theta, beta, scale, m_end, m_cap))


class Curves(NamedTuple):
    """:class:`PassiveParams` with what depends on them alone worked out (:func:`resolve`):
    each side's amplitude ``A``, clamped rate and cap angle, as ``(a, beta, x_cap)``. Every
    function below takes either form; the rollout resolves a parameter set once, before its
    step loop, so the step evaluates the curves without re-deriving them."""

    p: PassiveParams
    pos: tuple  # (a, beta, x_cap) of the + side, (ndof,) each
    neg: tuple  # the same, - side


def resolve(p: PassiveParams | Curves) -> Curves:
    """``p``'s :class:`Curves` (``p`` itself if it is one)."""
    if isinstance(p, Curves):
        return p
    return Curves(
        p,
        _side_params(p.k0, p.theta_pos, p.beta_pos, p.scale_pos, p.m_end, p.m_cap),
        _side_params(p.k0, p.theta_neg, p.beta_neg, p.scale_neg, p.m_end, p.m_cap),
    )


def _sides(fn, q, c: Curves):
    # jnp.where, not jnp.maximum: maximum's gradient is 1/2 at the tie q = 0
    xp = jnp.where(q >= 0.0, q, 0.0)
    xn = jnp.where(q < 0.0, -q, 0.0)
    return fn(xp, c.p.k0, *c.pos), fn(xn, c.p.k0, *c.neg)


def _tone(q, p):
    th = jnp.maximum(p.theta_tone, _EPS)
    return p.k_tone * th * jnp.tanh(q / th), p.k_tone / jnp.cosh(q / th) ** 2


def elastic_moment(q, p: PassiveParams | Curves):
    """Signed elastic moment (N m) per dof: + for q > 0 (it resists q: tau = -elastic_moment)."""
    c = resolve(p)
    pos, neg = _sides(_moment, q, c)
    return jnp.where(q >= 0.0, pos, -neg) + _tone(q, c.p)[0]


def stiffness(q, p: PassiveParams | Curves):
    """d elastic_moment / dq per dof (N m/rad)."""
    c = resolve(p)
    pos, neg = _sides(_stiffness, q, c)
    return jnp.where(q >= 0.0, pos, neg) + _tone(q, c.p)[1]


def stiffening_stiffness(q, p: PassiveParams | Curves):
    """Tangent stiffness (N m/rad, >= 0) of the end-of-range part ``A E(beta x)`` alone (0 at
    neutral, no k0, no tone)."""
    c = resolve(p)
    pos, neg = _sides(_stiffness, q, c)
    return jnp.maximum(jnp.where(q >= 0.0, pos, neg) - c.p.k0, 0.0)


def damping_coefficient(q, p: PassiveParams | Curves):
    """Viscous coefficient (N m s/rad) per dof: the neutral ``damping`` plus the end-of-range
    stiffening's own, ``end_damping (sqrt(k_s + K_EPS) - sqrt(K_EPS))``: with ``end_damping =
    2 zeta sqrt(M_kk)`` the stiffening spring alone has damping ratio zeta, and the explicit
    step stays stable wherever the stiffness itself is (dt c / M_kk = 2 zeta omega dt)."""
    c = resolve(p)
    ks = stiffening_stiffness(q, c)
    return c.p.damping + c.p.end_damping * (jnp.sqrt(ks + K_EPS) - jnp.sqrt(K_EPS))


def passive_torque(q, qd, p: PassiveParams | Curves):
    """Generalised passive force on each neck dof (N m): ``bias - elastic - c(q) qd``."""
    c = resolve(p)
    return c.p.bias - elastic_moment(q, c) - damping_coefficient(q, c) * qd


def cap_angles(p: PassiveParams | Curves):
    """(x_cap_pos, x_cap_neg) per dof (rad): where each side leaves its exponential part."""
    c = resolve(p)
    return c.pos[2], c.neg[2]


def direction_index(dof_names) -> tuple[np.ndarray, np.ndarray]:
    """Index into DIRECTIONS of the + side and of the - side of each dof (by its axis name)."""
    table = {"pitch": (0, 1), "roll": (2, 2), "yaw": (3, 3)}
    pos, neg = [], []
    for name in dof_names:
        axis = name.rsplit("_", 1)[-1]
        if axis not in table:
            raise ValueError(f"dof {name!r}: name must end in _pitch, _roll or _yaw")
        pos.append(table[axis][0])
        neg.append(table[axis][1])
    return np.array(pos), np.array(neg)


def scaled(
    p: PassiveParams,
    dof_names,
    stiffness_scale=None,
    rom_scale=None,
    k0_scale=None,
    damping_scale=None,
    tone_scale=None,
) -> PassiveParams:
    """Per-direction scales on top of per-dof parameters (the future fit-able fields).

    Args:
      stiffness_scale: (4,) in ``DIRECTIONS`` order; multiplies the stiffening (end-of-range)
        part of that direction's curve (the end moment becomes ``k0 theta + s (m_end - k0
        theta)``).
      rom_scale: (4,); multiplies the end-of-range angles and divides the stiffening rates and
        the neutral stiffnesses: the curve stretches along the angle axis (exactly for roll and
        yaw; pitch's shared k0 takes the mean of the flexion and extension scales), so the
        range of motion scales by it.
      k0_scale: scalar or (ndof,); multiplies the neutral stiffness.
      damping_scale: scalar or (ndof,); multiplies the damping (neutral and end of range).
      tone_scale: scalar or (ndof,); multiplies the tone stiffness ``k_tone``.
    """
    ip, ineg = direction_index(dof_names)
    out = p
    if rom_scale is not None:
        r = jnp.asarray(rom_scale)
        out = out._replace(
            theta_pos=out.theta_pos * r[ip],
            theta_neg=out.theta_neg * r[ineg],
            beta_pos=out.beta_pos / r[ip],
            beta_neg=out.beta_neg / r[ineg],
            k0=out.k0 / (0.5 * (r[ip] + r[ineg])),  # exact stretch where both sides share r
            theta_tone=out.theta_tone * 0.5 * (r[ip] + r[ineg]),
            k_tone=out.k_tone / (0.5 * (r[ip] + r[ineg])),
        )
    if stiffness_scale is not None:
        s = jnp.asarray(stiffness_scale)
        out = out._replace(scale_pos=out.scale_pos * s[ip], scale_neg=out.scale_neg * s[ineg])
    if k0_scale is not None:
        out = out._replace(k0=out.k0 * jnp.asarray(k0_scale))
    if damping_scale is not None:
        d = jnp.asarray(damping_scale)
        out = out._replace(damping=out.damping * d, end_damping=out.end_damping * d)
    if tone_scale is not None:
        out = out._replace(k_tone=out.k_tone * jnp.asarray(tone_scale))
    return out


# --- divergence ---------------------------------------------------------------------------

# Rad beyond the angle where the passive moment reaches M_CAP (150 N m): a neck there is broken.
DIVERGE_MARGIN = 0.35  # ~20 deg
DIVERGE_RATE = 150.0  # rad/s on any neck dof (NBDL 12 g heads peak at ~30-40 rad/s)


def diverged(q, qd, p, margin=DIVERGE_MARGIN, max_rate=DIVERGE_RATE):
    """Physical divergence test (bool): replaces ``|Euler pitch or roll| > 150 deg``.

    True when any neck dof is more than ``margin`` rad past the angle where its passive moment
    reaches ``m_cap`` (150 N m by default: several times the NBDL 12 g neck moments, so only a
    run-away gets there), or moves faster than ``max_rate``, or the state is not finite. It is
    defined on the joint angles, so a head that passes 90 deg of flexion is not flagged.
    """
    xp, xn = cap_angles(p)
    beyond = (q > xp + margin) | (-q > xn + margin)
    fast = jnp.abs(qd) > max_rate
    finite = jnp.all(jnp.isfinite(q)) & jnp.all(jnp.isfinite(qd))
    return jnp.any(beyond) | jnp.any(fast) | ~finite


# --- calibrated defaults ------------------------------------------------------------------

CALIBRATED = Path(__file__).resolve().parents[1] / "models" / "passive_data" / "calibrated.json"


def _calibrated_path() -> Path:
    try:  # installed package: models/ is mjx_rider.models
        from importlib import resources

        p = Path(str(resources.files("mjx_rider.models"))) / "passive_data" / "calibrated.json"
        if p.exists():
            return p
    except ModuleNotFoundError:
        pass
    return CALIBRATED


# dofs of the neck-resolution variants (models/build_variants.py) without calibrated values of
# their own yet: borrow those of the dof they stand for
ALIASES = {"atlas_yaw": "head_yaw", "head_yaw": "atlas_yaw", "lowneck_pitch": "neck_pitch",
           "lowneck_roll": "neck_roll", "lowneck_yaw": "neck_yaw"}  # fmt: skip


def load_params(path: str | Path | None = None, dofs=None, as_numpy: bool = False) -> PassiveParams:
    """Calibrated parameters written by ``models/calibrate_passive.py`` (``calibrated.json``).

    ``dofs``: the order wanted (default the file's); names missing from the file are looked up
    in :data:`ALIASES` (a stop-gap for the resolution variants: recalibrate before use).
    ``as_numpy``: NumPy leaves (static structure of a model) instead of JAX arrays.
    """
    path = Path(path or _calibrated_path())
    data = json.loads(path.read_text())
    names = data["dofs"]
    want = list(dofs or names)
    missing = [n for n in want if n not in names and ALIASES.get(n) not in names]
    if missing:
        raise ValueError(f"{path}: no passive parameters for dofs {missing} (it has {names}); "
                         "run models/calibrate_passive.py")
    order = [names.index(n if n in names else ALIASES[n]) for n in want]
    pr = data["params"]
    xp = np if as_numpy else jnp

    def col(key, default):
        return xp.asarray(np.asarray(pr.get(key, [default] * len(names)), float)[order])

    return PassiveParams(
        **{k: col(k, np.nan) for k in PassiveParams._fields[:6]},
        bias=col("bias", 0.0),
        k_tone=col("k_tone", 0.0),
        theta_tone=col("theta_tone", 0.2),
        scale_pos=xp.ones(len(order)),
        scale_neg=xp.ones(len(order)),
        m_end=xp.asarray(float(pr["m_end"])),
        m_cap=xp.asarray(float(pr["m_cap"])),
        end_damping=col("end_damping", 0.0),
    )
