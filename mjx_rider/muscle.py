"""Hill-type muscle model in pure JAX, with MuJoCo's own curve shapes.

Why not MuJoCo's ``<muscle>`` actuator: in MJX float32 its smooth activation time scale divides by
``mjMINVAL`` (~1e-15) and the gradients come out NaN. So the muscle is computed here, in JAX, and
the resulting force is applied through a plain ``<motor tendon="..." gear="1">`` actuator. The
curve SHAPES are MuJoCo 3.17's (``engine_util_misc.c``), so native MuJoCo is the test oracle:

* ``force_length``   == ``mju_muscleGainLength``: piecewise quadratic (C1), peak 1 at
  ``l_norm = 1``, zero outside ``[lmin, lmax]``.
* ``force_velocity`` == the FV curve inside ``mju_muscleGain``: 0 for ``v_norm <= -1``
  (shortening at ``vmax`` or faster), ``(v+1)^2`` while shortening, rising quadratically to
  ``fvmax`` at ``v_norm = fvmax - 1`` while lengthening, flat beyond (C1).
* ``passive_force``  == the FP curve of ``mju_muscleBias`` (normalised, >= 0): zero up to
  ``l_norm = 1``, half-quadratic up to ``b = (1 + lmax)/2`` (where it reaches ``fpmax/2``),
  LINEAR beyond ``b`` (unbounded, slope ``fpmax/(b - 1)``; FP(lmax) = 1.5*fpmax, not fpmax).
* ``activation_step`` integrates ``mju_muscleDynamics`` (with ``tausmooth = 0``) exactly over a
  step, holding the activation-dependent time constant of Millard et al. (2013) fixed.

Muscle-tendon unit (per muscle, everything elementwise and broadcasting over a vector of muscles):
rigid tendon of slack length ``lts``, constant pennation angle ``pennation`` (rad), optimal fibre
length ``lopt``, maximum isometric force ``f0``. With the musculotendon length ``l_mt`` and its
rate ``v_mt`` (positive = lengthening, i.e. MuJoCo's ``ten_length`` / ``ten_velocity``)::

    l_f    = (l_mt - lts) / cos(pennation)          fibre length
    l_norm = l_f / lopt
    v_norm = v_mt / cos(pennation) / (lopt * vmax)  vmax in optimal lengths per second
    F      = f0 * (act * FL(l_norm) * FV(v_norm) + FP(l_norm)) * cos(pennation)

Units: lengths m, velocities m/s, forces N, times s, angles rad; ``act``/``excitation`` in [0, 1].

Sign convention: ``tendon_force`` returns the TENSION, ``F >= 0``, which pulls the tendon shorter.
MuJoCo's actuator force on a tendon is positive when it lengthens the tendon (generalised force
``moment^T * force`` with ``moment = d ten_length / d qpos``), so the caller applies
``ctrl = -F`` to a ``<motor tendon=... gear="1">`` (ctrllimited false, or ctrlrange ``[-Fmax, 0]``).
This is the same sign MuJoCo's own muscle uses (``mju_muscleGain`` / ``mju_muscleBias`` return
``-force * ...``).

All functions are pure, jit/vmap/grad-safe: no Python branching on data, every ``jnp.where``
branch is finite everywhere, and divisions are guarded with ``jnp.maximum(mjMINVAL, ...)`` like
MuJoCo's ``mjMAX(mjMINVAL, ...)``. Float32 and float64 inputs both work (constants are Python
floats, so they do not promote the dtype).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco

MINVAL = mujoco.mjMINVAL  # 1e-15, MuJoCo's division guard
TAU_MIN = 1e-6  # s; floor on the activation time constant so exp(-dt/tau) and its grads stay finite


class HillConstants(NamedTuple):
    """MuJoCo's ``<muscle>`` defaults (dimensionless, normalised by ``lopt`` / ``f0``)."""

    lmin: float = 0.5  # lower end of the active force-length curve, in optimal lengths
    lmax: float = 1.6  # upper end of the active force-length curve, in optimal lengths
    vmax: float = 1.5  # maximum shortening velocity, optimal lengths per second
    fpmax: float = 1.3  # passive-force scale, units of f0: FP(b)=fpmax/2, FP(lmax)=1.5*fpmax
    fvmax: float = 1.2  # eccentric force plateau of the force-velocity curve, in units of f0


# The neck's Hill curves: MuJoCo's shapes with the passive element scaled down from MuJoCo's
# fpmax=1.3 so that FP(1.3 lopt) = 0.125 f0, as Thelen's (2003) exponential curve (strain 0.6 at
# f0) gives. The plant (``plant.PlantConstants.hill``) and the native statics (``strength``,
# ``passive_statics``) all use this one.
NECK_HILL = HillConstants(fpmax=0.25)


def _clip01(x):
    """Clip to [0, 1] with gradient 1 on the closed interval (0 outside).

    ``jnp.clip`` gives gradient 1/2 at exactly 0 or 1 (ties in ``maximum``/``minimum``); an
    activation of exactly 1.0 is common (saturated excitation, tau -> 0), so use ``where``.
    """
    return jnp.where(x < 0.0, 0.0, jnp.where(x > 1.0, 1.0, x))


def force_length(l_norm, lmin=0.5, lmax=1.6):
    """Active force-length curve FL(l_norm), == ``mju_muscleGainLength(l_norm, lmin, lmax)``.

    Four quadratic pieces joined C1 at ``a = (lmin+1)/2``, 1 and ``b = (1+lmax)/2``; value 1 at
    ``l_norm = 1``, 0.5 at ``a`` and ``b``, and exactly 0 outside ``[lmin, lmax]``.
    """
    l_norm = jnp.asarray(l_norm)
    a = 0.5 * (lmin + 1.0)
    b = 0.5 * (1.0 + lmax)
    x1 = (l_norm - lmin) / jnp.maximum(MINVAL, a - lmin)
    x2 = (1.0 - l_norm) / jnp.maximum(MINVAL, 1.0 - a)
    x3 = (l_norm - 1.0) / jnp.maximum(MINVAL, b - 1.0)
    x4 = (lmax - l_norm) / jnp.maximum(MINVAL, lmax - b)
    inside = jnp.where(
        l_norm <= a,
        0.5 * x1 * x1,
        jnp.where(
            l_norm <= 1.0,
            1.0 - 0.5 * x2 * x2,
            jnp.where(l_norm <= b, 1.0 - 0.5 * x3 * x3, 0.5 * x4 * x4),
        ),
    )
    return jnp.where((lmin <= l_norm) & (l_norm <= lmax), inside, 0.0)


def force_velocity(v_norm, fvmax=1.2):
    """Force-velocity curve FV(v_norm), == the FV curve inside ``mju_muscleGain``.

    ``v_norm`` = fibre velocity / (lopt * vmax), positive = lengthening (eccentric). 0 for
    ``v_norm <= -1``, ``(v_norm+1)^2`` on ``(-1, 0]``, ``fvmax - (y-v)^2/y`` on ``(0, y]`` with
    ``y = fvmax - 1``, and ``fvmax`` beyond. C1; FV(0) = 1.
    """
    v_norm = jnp.asarray(v_norm)
    y = fvmax - 1.0
    conc = (v_norm + 1.0) * (v_norm + 1.0)
    ecc = fvmax - (y - v_norm) * (y - v_norm) / jnp.maximum(MINVAL, y)
    return jnp.where(
        v_norm <= -1.0,
        0.0,
        jnp.where(v_norm <= 0.0, conc, jnp.where(v_norm <= y, ecc, fvmax)),
    )


def passive_force(l_norm, lmax=1.6, fpmax=1.3):
    """Passive force-length curve FP(l_norm) >= 0, in units of f0; == ``-mju_muscleBias / force``.

    0 for ``l_norm <= 1``; ``fpmax * x^2/2`` with ``x = (l_norm-1)/(b-1)`` up to
    ``b = (1+lmax)/2``; then linear, ``fpmax * (1/2 + (l_norm-b)/(b-1))`` (C1 at ``b``). Note
    MuJoCo's curve is linear, not exponential, above ``b``, and despite the documented meaning of
    ``fpmax`` ("passive force at lmax") FP reaches ``fpmax`` at ``(3b - 1)/2`` (1.45 with the
    defaults) and ``1.5 * fpmax`` at ``lmax``; it keeps rising beyond.
    """
    l_norm = jnp.asarray(l_norm)
    b = 0.5 * (1.0 + lmax)
    w = jnp.maximum(MINVAL, b - 1.0)
    xq = (l_norm - 1.0) / w
    xl = (l_norm - b) / w
    return jnp.where(
        l_norm <= 1.0,
        0.0,
        jnp.where(l_norm <= b, fpmax * 0.5 * xq * xq, fpmax * (0.5 + xl)),
    )


def fibre_state(l_mt, v_mt, lopt, lts, pennation, vmax=1.5):
    """Normalised fibre length and velocity for a rigid tendon and constant pennation.

    Args:
      l_mt: musculotendon (MuJoCo tendon) length, m.
      v_mt: its rate, m/s, positive = lengthening.
      lopt: optimal fibre length, m.
      lts: tendon slack length, m (rigid tendon: the tendon is always exactly this long).
      pennation: pennation angle, rad (constant).
      vmax: maximum shortening velocity, optimal lengths per second.

    Returns:
      ``(l_norm, v_norm)`` with ``l_norm = (l_mt - lts)/cos(pennation)/lopt`` and
      ``v_norm = v_mt/cos(pennation)/(lopt*vmax)``.
    """
    cos_p = jnp.maximum(MINVAL, jnp.cos(pennation))
    l_f = (l_mt - lts) / cos_p
    l_norm = l_f / jnp.maximum(MINVAL, lopt)
    v_norm = v_mt / cos_p / jnp.maximum(MINVAL, lopt * vmax)
    return l_norm, v_norm


# HillConstants is an immutable NamedTuple, so a call in the default is safe (B008).
def tendon_force(act, l_mt, v_mt, f0, lopt, lts, pennation, consts=HillConstants()):
    """Muscle tension transmitted to the tendon, N, ``>= 0``.

    ``F = f0 * (act*FL*FV + FP) * cos(pennation)``, with FL/FV/FP the MuJoCo curves above
    evaluated at ``fibre_state(l_mt, v_mt, lopt, lts, pennation, consts.vmax)``. ``act`` is
    clipped to [0, 1] (gradient passes on the closed interval). The tension pulls the tendon
    shorter: apply ``ctrl = -F`` to a ``<motor tendon=... gear="1">`` (see module docstring).
    """
    l_norm, v_norm = fibre_state(l_mt, v_mt, lopt, lts, pennation, consts.vmax)
    fl = force_length(l_norm, consts.lmin, consts.lmax)
    fv = force_velocity(v_norm, consts.fvmax)
    fp = passive_force(l_norm, consts.lmax, consts.fpmax)
    return f0 * (_clip01(act) * fl * fv + fp) * jnp.cos(pennation)


def activation_step(act, excitation, dt, tau_act=0.01, tau_deact=0.04):
    """One step of first-order activation dynamics, integrated exactly over ``dt``.

    Time constant as in ``mju_muscleDynamics`` with ``tausmooth = 0`` (Millard et al. 2013,
    J Biomech Eng 135(2):021005)::

        tau = tau_act * (0.5 + 1.5*act)    if excitation > act   (activation)
        tau = tau_deact / (0.5 + 1.5*act)  otherwise             (deactivation)

    with ``act`` clamped to [0, 1] inside ``tau`` and ``excitation`` clipped to [0, 1], as MuJoCo
    does. Holding ``tau`` constant over the step, ``d act/dt = (exc - act)/tau`` integrates to
    ``act_new = exc + (act - exc) * exp(-dt/tau)``: unconditionally stable, never overshoots
    ``exc`` (``act_new`` stays in [0, 1] if ``act`` is), and ``d act_new/d dt`` at ``dt = 0``
    equals ``mju_muscleDynamics`` exactly. ``tau`` is floored at ``TAU_MIN`` = 1e-6 s so gradients
    stay finite; ``tau_act = tau_deact = 0`` then gives ``act_new = exc`` (no activation dynamics)
    for any ``dt`` >~ 1 ms, where ``exp(-dt/1e-6)`` underflows to 0.

    Defaults: tau_act = 10 ms, tau_deact = 40 ms (MuJoCo's ``<muscle timeconst="0.01 0.04">``,
    the values of Millard et al. 2013). Units: s.
    """
    exc = _clip01(excitation)
    act_c = _clip01(act)
    scale = 0.5 + 1.5 * act_c  # in [0.5, 2], never zero
    tau = jnp.where(exc - act > 0.0, tau_act * scale, tau_deact / scale)
    tau = jnp.maximum(TAU_MIN, tau)
    return exc + (act - exc) * jnp.exp(-dt / tau)
