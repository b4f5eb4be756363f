"""The paper's controller: PIDs on the head's absolute pitch and roll driving muscle groups.

Pure ``init``/``update`` pairs over small NamedTuple states. Beyond the paper: an optional yaw
PID, a neural delay line (fractional, so the delay is differentiable), back-calculation
anti-windup, baseline co-contraction per group and an optional first-order filter on the
derivative term (``tau_d``).

Derivative filter: ``D_k = D_{k-1} + a (kd (e_k - e_{k-1}) / dt - D_{k-1})`` with
``a = dt / (tau_d + dt)`` (backward-Euler discretisation of ``kd s / (tau_d s + 1)``);
``tau_d = 0`` gives ``a = 1``, the unfiltered one-step difference. Why it matters for fitting:
the delay line interpolates linearly between samples, which low-passes the delayed signal by an
amount that depends on the fractional part of ``delay / dt``; the unfiltered derivative passes
that difference on at full gain, so rollouts (and losses) zigzag in the delay with period ``dt``
and a gradient in the delay sees the zigzag. A filter of a few ms removes the high frequencies
where the interpolation's effect lives.

Channels (``model.CHANNELS``): flexor PID on -pitch, extensor PID on +pitch (pitch + = head down),
one rectified roll PID (+ roll = head to the right -> left rollers; - -> right rollers, as the
paper), an optional rectified yaw PID. Each PID's output is saturated to [0, 1] activation.

The flexor and extensor PIDs share one pitch integrator, ``s = integral of -pitch dt`` (rad s):
the flexor's integral term is ``ki_f s`` and the extensor's ``-ki_e s``, which is what two
separate integrators compute as long as neither output saturates. Back-calculation acts at the
upper limit only, and only on the integral's own share of the excess. An output held at 1 pulls
``s`` back by ``antiwindup (raw - 1) / ki`` per second, but never past 0, where the integral term
no longer drives that output: the flexor's excess unwinds a positive ``s``, the extensor's a
negative one. An output at 0 is the antagonist's turn, not a windup. Without the stop at 0 an
output saturated by its proportional term would pump ``s`` towards the antagonist (an extensor
saturated by a flexed head drove ``s`` up, and the flexors to 1 with it, through the sled's
braking). Why shared: with two integrators each wound back at its own 0 limit (the controller up
to 2026-12-24), every transient that swung the head through upright raised both integrators and
nothing lowered them again, so the antagonists' co-contraction ratcheted up (the NBDL fit held
0.9 flexor and 0.35 extensor activation at rest: ``experiments/rest_activation.py``). One state
has no common mode to drift. The roll and yaw PIDs are single rectified PIDs (output in
[-1, 1]) with ordinary back-calculation at both limits; their integrators are in activation
units.

The reflex boost (beyond the paper; ``reflex_boost = 0``, the default, turns it off exactly):
every channel's output is multiplied by ``1 + reflex_boost z`` and kept in [0, 1]. ``z`` in
[0, 1] is a perturbation state: the share ``a^2 / (a^2 + boost_accel^2)`` of the seat's
prescribed linear acceleration ``a`` (m/s^2, read through the same neural delay and linear
interpolation as the angles), held at its peak and released with the time constant
``boost_release``. At rest ``a = 0``, so ``z`` stays 0 and the reflex keeps its resting gain; a
sled pulse raises it within the delay. Why: with one constant gain, the NBDL fit's reflex had to
be either stiff enough to time the volunteers' flexion peaks (and then it held the head at rest
by a limit cycle) or quiet at rest (and then the peaks came 40-50 ms early:
``experiments/README.md``, *The flexion peak's time as a fit term*). Volunteers brace and
startle; this is a simple, fitted stand-in for that, not a published model: its saturation of
the boosted output does not unwind the PID integrators.

The seat's acceleration is prescribed, so ``z`` depends on the parameters and the scenario only,
not on the rider's state: :func:`boost_series` computes its whole series before the step loop
(an associative scan) and each step reads its sample. Updated inside the loop (a fourth
delay-line column and the state, until 2026-12-25) it cost 2 % of the H100's forward rate
(``benchmarks/results/gpu_2026-12-25.md``).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_rider.params import PID, RiderParams


class DelayLine(NamedTuple):
    buf: jax.Array  # (L, 3) past sensed angles, ring buffer
    k: jax.Array  # int, index of the newest sample


class ControllerState(NamedTuple):
    integ: jax.Array  # (4,) integrators: pitch (rad s of -pitch, shared by the flexor and
    # extensor PIDs), unused (0), roll and yaw (activation units)
    prev: jax.Array  # (4,) previous error of each PID (for the derivative)
    delay: DelayLine  # rows: sensed pitch, roll, yaw (rad)
    deriv: jax.Array  # (4,) filtered derivative term of each PID (activation units)


def delay_init(length: int, first: jax.Array) -> DelayLine:
    return DelayLine(jnp.tile(first[None, :], (length, 1)), jnp.asarray(0, jnp.int32))


def _delay_index(delay, dt: float, delay_steps: int):
    """(whole steps back, interpolation weight) of a ``delay`` (s) on a line that holds
    ``delay_steps`` steps of history (longer delays are clipped to it)."""
    s = jnp.clip(delay / dt, 0.0, float(delay_steps))
    i0 = jnp.floor(s)
    return i0.astype(jnp.int32), s - i0


def delay_update(line: DelayLine, x: jax.Array, delay: jax.Array, dt: float):
    """Push ``x`` and read the signal ``delay`` seconds ago (linear interpolation)."""
    n = line.buf.shape[0]
    k = (line.k + 1) % n
    buf = line.buf.at[k].set(x)
    i0, w = _delay_index(delay, dt, n - 2)
    a = buf[(k - i0) % n]
    b = buf[(k - i0 - 1) % n]
    return DelayLine(buf, k), (1.0 - w) * a + w * b


def controller_init(delay_steps: int, angles0: jax.Array) -> ControllerState:
    return ControllerState(
        integ=jnp.zeros(4, angles0.dtype),
        prev=jnp.zeros(4, angles0.dtype),
        delay=delay_init(delay_steps + 2, angles0),
        deriv=jnp.zeros(4, angles0.dtype),
    )


def _hold_release(x, y):
    """Two steps ``z -> max(share, decay z)`` composed, ``x`` first (associative)."""
    (s1, c1), (s2, c2) = x, y
    return jnp.maximum(s2, c2 * s1), c1 * c2


def boost_series(p: RiderParams, accel: jax.Array, dt: float, delay_steps: int) -> jax.Array:
    """The reflex boost's perturbation state ``z`` after each step (module docstring), ``(T,)``
    from the seat's prescribed acceleration magnitude ``accel`` at each step (m/s^2, ``(T,)``,
    0 before the first step as at rest): read ``p.delay`` back (linearly interpolated, at most
    ``delay_steps`` steps, as :func:`delay_update` reads the angles), its share
    ``a^2 / (a^2 + boost_accel^2)``, held at its peak and released with the time constant
    ``boost_release`` (``z_t = max(share_t, exp(-dt / boost_release) z_{t-1})``, ``z_{-1} = 0``)."""
    i0, w = _delay_index(p.delay, dt, delay_steps)
    t = jnp.arange(accel.shape[0])

    def back(j):  # the acceleration j steps back, 0 before the first step
        k = t - j
        return jnp.where(k >= 0, accel[jnp.maximum(k, 0)], 0.0)

    sensed = (1.0 - w) * back(i0) + w * back(i0 + 1)
    a2 = sensed**2
    share = a2 / (a2 + jnp.maximum(p.boost_accel, 1e-9) ** 2)
    decay = jnp.broadcast_to(jnp.exp(-dt / jnp.maximum(p.boost_release, dt)), share.shape)
    # an associative scan, not a loop of T steps: a lax.scan of the same recursion gave back
    # less of the in-loop form's cost on an H100 (benchmarks/results/gpu_2026-12-25.md, call 4)
    return jax.lax.associative_scan(_hold_release, (share, decay))[0]


def _deriv(g: PID, e, prev, d_prev, dt, a):
    """Filtered derivative term (module docstring); ``a = 1``: unfiltered, bit for bit."""
    raw = g.kd * (e - prev) / dt
    return jnp.where(a < 1.0, d_prev + a * (raw - d_prev), raw)


def _pid_step(g: PID, e, integ, d, dt, aw, lo=0.0):
    """PID in activation units; returns (output saturated to [lo, 1], new integ). D on the
    error, ``d`` its (filtered) derivative term."""
    raw = g.kp * e + integ + d
    sat = jnp.clip(raw, lo, 1.0)
    integ = integ + dt * (g.ki * e + aw * (sat - raw))
    return sat, integ


def _over_ki(x, ki):
    """``x / ki``, 0 where ``ki <= 0`` (that side's integral term is 0 and winds nothing)."""
    pos = ki > 0.0
    return jnp.where(pos, x / jnp.where(pos, ki, 1.0), 0.0)


def _pitch_pair(p: RiderParams, e, s, d_f, d_e, dt, aw):
    """The flexor (error ``e = -pitch``) and extensor (error ``-e``) PIDs on one shared
    integrator ``s`` (rad s); returns (flexor, extensor outputs in [0, 1], new ``s``)."""
    f, x = p.flexor, p.extensor
    raw_f = f.kp * e + f.ki * s + d_f
    raw_e = -x.kp * e - x.ki * s + d_e
    u_f, u_e = jnp.clip(raw_f, 0.0, 1.0), jnp.clip(raw_e, 0.0, 1.0)
    # back-calculation at the upper limit, of the integral's share only: the flexor's excess
    # lowers a positive s (its ki_f s term) at most to 0, the extensor's raises a negative s
    # (its -ki_e s term) at most to 0, so neither winds s towards its antagonist
    wind = jnp.minimum(_over_ki(jnp.maximum(raw_e - 1.0, 0.0), x.ki), jnp.maximum(-s, 0.0)) - (
        jnp.minimum(_over_ki(jnp.maximum(raw_f - 1.0, 0.0), f.ki), jnp.maximum(s, 0.0))
    )
    return u_f, u_e, s + dt * (e + aw * wind)


def controller_update(p: RiderParams, st: ControllerState, angles: jax.Array, dt: float, z=0.0):
    """One control step. ``angles`` = (pitch, roll, yaw) of the head in rad (paper's signs),
    ``z`` the reflex boost's perturbation state at this step (:func:`boost_series`).

    Returns the new state and the six channel outputs (flexor, extensor, roll_left, roll_right,
    yaw_left, yaw_right) in [0, 1], already multiplied by ``p.feedback``.
    """
    line, sensed = delay_update(st.delay, angles, p.delay, dt)
    pitch, roll, yaw = sensed[0], sensed[1], sensed[2]
    err = jnp.stack([-pitch, pitch, roll, yaw])
    aw = p.antiwindup
    a = dt / (jnp.maximum(p.tau_d, 0.0) + dt)
    pids = (p.flexor, p.extensor, p.roll, p.yaw)
    d = jnp.stack([_deriv(g, err[j], st.prev[j], st.deriv[j], dt, a) for j, g in enumerate(pids)])
    uf, ue, i0 = _pitch_pair(p, err[0], st.integ[0], d[0], d[1], dt, aw)
    i1 = jnp.zeros_like(i0)
    # Rectified roll/yaw: one PID with output in [-1, 1]; its sign picks the side.
    ur, i2 = _pid_step(p.roll, err[2], st.integ[2], d[2], dt, aw, lo=-1.0)
    uy, i3 = _pid_step(p.yaw, err[3], st.integ[3], d[3], dt, aw, lo=-1.0)
    uy = uy * p.yaw_on
    out = jnp.stack(
        [
            uf,
            ue,
            jnp.maximum(ur, 0.0),
            jnp.maximum(-ur, 0.0),
            jnp.maximum(-uy, 0.0),
            jnp.maximum(uy, 0.0),
        ]
    )
    # Yaw: head turned left (+) -> muscles that turn it right (yaw_right channel) and vice versa.
    new = ControllerState(integ=jnp.stack([i0, i1, i2, i3]), prev=err, delay=line, deriv=d)
    # the reflex boost: every output times 1 + boost z, kept in [0, 1] (boost 0: out exactly)
    out = jnp.clip(out * (1.0 + p.reflex_boost * z), 0.0, 1.0)
    return new, out * p.feedback


def excitation(p: RiderParams, channels: jax.Array, channel_mask, group_mask) -> jax.Array:
    """Per-muscle excitation: baseline of its group + its channel's output, clipped to [0, 1]."""
    u = channels @ channel_mask + (channels[:2] @ p.recruit + p.cocontraction) @ group_mask
    return jnp.clip(u, 0.0, 1.0)
