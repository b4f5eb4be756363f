"""Whole-neck passive statics and small-motion dynamics with native MuJoCo (NumPy; calibration).

The whole-neck passive moment of the rider is the lumped joints' elastic moment
(:mod:`mjx_rider.passive`) plus the muscles' parallel elastic element acting through the tendons
(``muscle.passive_force``, ``fpmax`` of ``rollout.Settings.hill``). This module computes:

* :func:`generalized_passive`: both, as generalised forces on the neck dofs at a posture;
* :func:`pure_moment_path`: the equilibrium postures under a pure moment on the head (the head
  loaded like a cadaver spine in a flexibility test, or a relaxed subject on McGill et al.'s
  frictionless jig), by continuation in the moment; every lumped joint then carries the same
  moment, so the joints act in series;
* :func:`rom`: the model's **passive range of motion**: the head-to-T1 angle (the head's pitch,
  roll or yaw from :mod:`mjx_rider.orientation`, T1 upright) at which the whole-neck passive
  moment reaches a stated moment, gravity off, no activation;
* :func:`linear_modes`: natural frequencies and damping ratios about an equilibrium (gravity on);
* :func:`step_response`: a native-MuJoCo Python-loop simulation of the passive head (the
  passive torques applied as ``qfrc_applied``), for a small perturbation.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from scipy.optimize import root

from mjx_rider import muscle, orientation, passive
from mjx_rider.model import moment_arms

HILL = muscle.NECK_HILL  # the plant's (plant.PlantConstants.hill)


@dataclass
class Neck:
    """Native model + index maps for the neck dofs (any number of lumped joints)."""

    m: mujoco.MjModel
    meta: dict
    dofs: tuple  # neck dof names
    qi: np.ndarray  # their qpos addresses
    vi: np.ndarray  # their dof addresses
    f0: np.ndarray
    lopt: np.ndarray
    lts: np.ndarray
    pen: np.ndarray
    head: int

    @classmethod
    def from_model(cls, m: mujoco.MjModel, meta: dict, dofs=None) -> Neck:
        if dofs is None:
            from mjx_rider.strength import neck_dofs

            dofs = tuple(m.joint(j).name for j in neck_dofs(m))
        mus = meta["muscles"]
        return cls(
            m=m,
            meta=meta,
            dofs=tuple(dofs),
            qi=np.array([m.jnt_qposadr[m.joint(j).id] for j in dofs]),
            vi=np.array([m.jnt_dofadr[m.joint(j).id] for j in dofs]),
            f0=np.array([x["f0"] for x in mus]),
            lopt=np.array([x["lopt"] for x in mus]),
            lts=np.array([x["lts"] for x in mus]),
            pen=np.array([x["pennation"] for x in mus]),
            head=m.body("head").id,
        )


_jit_torque = jax.jit(passive.passive_torque)
_jit_stiff = jax.jit(passive.stiffness)


def _to_np(p: passive.PassiveParams):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), p)


def generalized_passive(
    neck: Neck, q, p: passive.PassiveParams | None, hill=HILL, pe_scale=1.0, d=None, gravity=False
):
    """Passive generalised force on the neck dofs at neck angles ``q`` (torso, vehicle at 0).

    Returns ``(tau, jac_rot_head (3, ndof), head_xmat (3, 3))`` where ``tau`` = joint elastic
    (``p``; None for none) + muscle parallel elastic (x ``pe_scale``) [+ gravity].
    """
    m = neck.m
    d = mujoco.MjData(m) if d is None else d
    d.qpos[:] = m.qpos0
    d.qpos[neck.qi] = q
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    n = len(neck.f0)
    ln, _ = muscle.fibre_state(d.ten_length[:n], 0.0, neck.lopt, neck.lts, neck.pen, hill.vmax)
    fp = np.asarray(muscle.passive_force(np.asarray(ln), hill.lmax, hill.fpmax))
    fp = pe_scale * fp * neck.f0 * np.cos(neck.pen)
    J = moment_arms(m, d)[:n][:, neck.vi]
    tau = -(J * fp[:, None]).sum(0)
    if p is not None:
        tau = tau + np.asarray(_jit_torque(jnp.asarray(q), jnp.zeros(len(q)), p))
    if gravity:
        tau = tau - np.array(d.qfrc_bias)[neck.vi]
    jr = np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, None, jr, neck.head)
    return tau, jr[:, neck.vi], d.xmat[neck.head].reshape(3, 3).copy()


RESIDUAL_TOL = 1e-6  # N m: an equilibrium is accepted when every dof's residual is below this


def _solve(f, q0, tries: int = 3):
    """Root of ``f`` from ``q0`` (``(q, converged)``): Powell's hybrid method, then
    Levenberg-Marquardt; accepted on the residual alone (hybr's "not making good progress"
    often comes with a residual of 1e-10). ``q0`` is returned when both fail."""
    for method, opts in (("hybr", {"xtol": 1e-10}), ("lm", {"xtol": 1e-12, "ftol": 1e-12})):
        for _ in range(tries):
            sol = root(f, q0, method=method, options=opts)
            if np.all(np.isfinite(sol.x)) and np.abs(f(sol.x)).max() < RESIDUAL_TOL:
                return sol.x, True
            q0 = sol.x if np.all(np.isfinite(sol.x)) else q0
    return q0, False


def pure_moment_path(
    neck: Neck, p, axis: int, sign: float, moments, hill=HILL, pe_scale=1.0, q0=None
):
    """Equilibria under a pure moment ``sign * M e_axis`` (world) on the head, M in ``moments``.

    Gravity off, activation 0. Returns a list of dicts: M, q (ndof), head angles (deg: pitch,
    roll, yaw), converged.
    """
    m = neck.m
    d = mujoco.MjData(m)
    grav = m.opt.gravity.copy()
    m.opt.gravity[:] = 0.0
    try:
        e = np.zeros(3)
        e[axis] = sign
        q = np.zeros(len(neck.dofs)) if q0 is None else np.array(q0, float)
        out = []
        for M in moments:

            def f(qq, M=M):
                tau, jr, _ = generalized_passive(neck, qq, p, hill, pe_scale, d)
                return tau + jr.T @ (M * e)

            q, ok = _solve(f, q)
            _, _, R = generalized_passive(neck, q, p, hill, pe_scale, d)
            ang = np.rad2deg(np.asarray(orientation.head_orientation(jnp.asarray(R))))
            out.append({"M": float(M), "q": q.copy(), "angles": ang, "converged": ok})
        return out
    finally:
        m.opt.gravity[:] = grav


def rom(neck: Neck, p, m_rom: float, hill=HILL, pe_scale=1.0, steps=60) -> dict:
    """Passive range of motion (deg) per direction at the whole-neck moment ``m_rom`` (N m).

    Flexion/extension: head pitch at +-m_rom about y; lateral: head roll at +-m_rom about x;
    axial: head yaw at +-m_rom about z. Angles are relative to the posture at zero moment (the
    passive neutral, which the muscles' passive tension moves off the anatomical neutral); the
    full arcs add the two sides. ``converged`` is False if a continuation step failed.
    """
    Ms = np.linspace(0.0, m_rom, steps + 1)
    res = {}
    spec = {
        "flexion": (1, 1.0, 0),
        "extension": (1, -1.0, 0),
        "lateral_right": (0, 1.0, 1),
        "lateral_left": (0, -1.0, 1),
        "axial_left": (2, 1.0, 2),
        "axial_right": (2, -1.0, 2),
    }
    ok = True
    for name, (ax, sg, comp) in spec.items():
        path = pure_moment_path(neck, p, ax, sg, Ms, hill, pe_scale)
        ok &= all(x["converged"] for x in path)
        res[name] = float(path[-1]["angles"][comp] - path[0]["angles"][comp])
        res[f"{name}_path"] = path
    res["neutral_angles"] = path[0]["angles"].tolist()
    res["flexion_extension_arc"] = res["flexion"] - res["extension"]
    res["lateral_arc"] = res["lateral_right"] - res["lateral_left"]
    res["axial_arc"] = res["axial_left"] - res["axial_right"]
    res["converged"] = bool(ok)
    return res


def rest_posture(neck: Neck, p, hill=HILL, pe_scale=1.0, gravity=True):
    """Passive equilibrium of the neck with gravity (torso upright), no activation."""
    d = mujoco.MjData(neck.m)

    def f(q):
        return generalized_passive(neck, q, p, hill, pe_scale, d, gravity=gravity)[0]

    return _solve(f, np.zeros(len(neck.dofs)))


def linear_modes(neck: Neck, p, q_eq, hill=HILL, pe_scale=1.0, gravity=True, h=1e-6):
    """Natural frequencies (Hz), damping ratios and mode shapes about ``q_eq`` (torso fixed).

    K = -d tau/dq (finite differences: joint elastic + muscle parallel elastic [+ gravity]),
    C = diag(damping), M = the mass matrix restricted to the neck dofs.
    """
    m = neck.m
    d = mujoco.MjData(m)
    n = len(neck.dofs)
    K = np.zeros((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = h
        tp = generalized_passive(neck, q_eq + dq, p, hill, pe_scale, d, gravity=gravity)[0]
        tm = generalized_passive(neck, q_eq - dq, p, hill, pe_scale, d, gravity=gravity)[0]
        K[:, j] = -(tp - tm) / (2 * h)
    d.qpos[:] = m.qpos0
    d.qpos[neck.qi] = q_eq
    mujoco.mj_forward(m, d)
    Mfull = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, Mfull)
    Mn = Mfull[np.ix_(neck.vi, neck.vi)]
    C = np.diag(np.asarray(p.damping, float)) if p is not None else np.zeros((n, n))
    # first-order form: x = [q, qd]; xdot = A x
    Minv = np.linalg.inv(Mn)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam, vec = np.linalg.eig(A)
    modes = []
    for k in range(len(lam)):
        if lam[k].imag <= 0:  # one of each conjugate pair (overdamped real modes: skipped)
            continue
        wn = abs(lam[k])
        modes.append(
            {
                "freq_hz": float(wn / (2 * np.pi)),
                "damped_hz": float(lam[k].imag / (2 * np.pi)),
                "zeta": float(-lam[k].real / wn),
                "shape": np.abs(vec[:n, k]) / np.abs(vec[:n, k]).max(),
                "vector": vec[:n, k] / vec[:n, k][np.argmax(np.abs(vec[:n, k]))],
            }
        )
    modes.sort(key=lambda x: x["freq_hz"])
    return modes, K, Mn


def step_response(
    neck: Neck, p, q_eq, dq, t_end=2.0, hill=HILL, pe_scale=1.0, gravity=True, dof=None
):
    """Native-MuJoCo simulation of the passive head released from ``q_eq + dq`` at rest.

    ``dq``: (ndof,) initial displacement (e.g. a mode shape), or a scalar with ``dof`` naming
    the one dof to displace. The torso and the vehicle are locked (armature 1e9 on their dofs,
    so the neck sees the fixed-torso inertia of :func:`linear_modes`); the passive joint torques
    (``mjx_rider.passive``, as ``qfrc_applied``) and the muscles' parallel elastic forces (as
    actuator controls on their tendons) are recomputed every step from the current state
    (MuJoCo's Euler at the model's time step). Returns ``(t, q)`` with q (nsteps, ndof).
    """
    m = neck.m
    grav = m.opt.gravity.copy()
    arm = m.dof_armature.copy()
    other = np.setdiff1d(np.arange(m.nv), neck.vi)
    if not gravity:
        m.opt.gravity[:] = 0.0
    m.dof_armature[other] = 1e9
    try:
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        d.qpos[neck.qi] = q_eq
        if dof is not None:
            d.qpos[neck.qi[neck.dofs.index(dof)]] += float(dq)
        else:
            d.qpos[neck.qi] += np.asarray(dq, float)
        n = len(neck.f0)
        steps = round(t_end / m.opt.timestep)
        ts, qs = np.zeros(steps), np.zeros((steps, len(neck.dofs)))
        for k in range(steps):
            mujoco.mj_forward(m, d)
            ln, _ = muscle.fibre_state(d.ten_length[:n], 0.0, neck.lopt, neck.lts, neck.pen)
            fp = np.asarray(muscle.passive_force(np.asarray(ln), hill.lmax, hill.fpmax))
            d.ctrl[:n] = -pe_scale * fp * neck.f0 * np.cos(neck.pen)
            q, qd = d.qpos[neck.qi].copy(), d.qvel[neck.vi].copy()
            d.qfrc_applied[:] = 0.0
            if p is not None:
                tau = _jit_torque(jnp.asarray(q), jnp.asarray(qd), p)
                d.qfrc_applied[neck.vi] = np.asarray(tau)
            mujoco.mj_step(m, d)
            ts[k] = d.time
            qs[k] = d.qpos[neck.qi]
        return ts, qs
    finally:
        m.opt.gravity[:] = grav
        m.dof_armature[:] = arm


def linear_response(K, M, damping, dq0, t):
    """q(t) of ``M q'' + diag(damping) q' + K q = 0`` from ``q(0) = dq0``, ``q'(0) = 0``."""
    from scipy.linalg import expm

    n = len(dq0)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ np.diag(damping)]])
    x0 = np.concatenate([dq0, np.zeros(n)])
    return np.array([(expm(A * tt) @ x0)[:n] for tt in t])


def undamped_modes(K, M):
    """Generalised eigenproblem K v = w^2 M v: (frequencies Hz, mode shapes as columns)."""
    L = np.linalg.cholesky(M)
    Li = np.linalg.inv(L)
    w2, U = np.linalg.eigh(Li @ (0.5 * (K + K.T)) @ Li.T)
    V = Li.T @ U
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi), V / np.abs(V).max(axis=0)


def oscillation(t, x):
    """Frequency (Hz) and damping ratio of a decaying oscillation ``x(t)`` about its end value.

    Log decrement between the first two positive peaks and their spacing; nan if fewer than
    two peaks. Use on a single-mode response (displace along a mode shape).
    """
    y = x - x[-1]
    pk = [i for i in range(1, len(y) - 1) if y[i] > y[i - 1] and y[i] >= y[i + 1] and y[i] > 0]
    if len(pk) < 2:
        return float("nan"), float("nan")
    period = float(t[pk[1]] - t[pk[0]])
    delta = float(np.log(y[pk[0]] / y[pk[1]]))
    zeta = delta / np.sqrt(4 * np.pi**2 + delta**2)
    return 1.0 / period / np.sqrt(1 - zeta**2), zeta


# --- the passive head's response to trunk rotation (Peng, Hain & Peterson 1996) ---------------


def transmissibility(f, fn, zeta):
    """|head / trunk| of a head on a viscoelastic neck driven by trunk rotation (spring and
    damper between trunk and head): ``|(1 + 2 j zeta r) / (1 - r^2 + 2 j zeta r)|``, r = f/fn."""
    r = np.asarray(f, float) / fn
    return np.abs((1 + 2j * zeta * r) / (1 - r**2 + 2j * zeta * r))


def second_order_from_peak(peak_db: float, peak_hz: float) -> tuple[float, float]:
    """(natural frequency Hz, damping ratio) of the :func:`transmissibility` whose resonant peak
    is ``peak_db`` at ``peak_hz``: Peng et al.'s reflex-free head is such a system, driven by
    the trunk (5.2 dB at 2.1 Hz, Biol Cybern 75:309, abstract)."""
    from scipy.optimize import brentq, minimize_scalar

    def peak(zeta):  # (peak magnitude, r at the peak) for fn = 1
        res = minimize_scalar(lambda r: -transmissibility(r, 1.0, zeta), bounds=(0.2, 1.5),
                              method="bounded", options={"xatol": 1e-10})
        return -res.fun, res.x

    zeta = brentq(lambda z: 20 * np.log10(peak(z)[0]) - peak_db, 0.05, 0.7, xtol=1e-10)
    return peak_hz / peak(zeta)[1], zeta


def base_yaw_response(neck: Neck, p, q_eq, freqs, base: str = "veh_yaw", hill=HILL,
                      pe_scale=1.0, gravity=True):
    """Complex frequency response head yaw in space / trunk yaw of the linearised passive neck
    about ``q_eq`` (torso locked to the vehicle, whose yaw ``base`` is the input):
    ``M_nn q'' + C q' + K q = -M_nb theta''``, head yaw = theta + J_z q (first order)."""
    m = neck.m
    _, K, Mn = linear_modes(neck, p, q_eq, hill, pe_scale, gravity)
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    d.qpos[neck.qi] = q_eq
    mujoco.mj_forward(m, d)
    Mfull = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, Mfull)
    b = m.jnt_dofadr[m.joint(base).id]
    Mnb = Mfull[neck.vi, b]
    jr = np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, None, jr, neck.head)
    C = np.diag(np.asarray(p.damping, float))
    out = []
    for f in np.atleast_1d(freqs):
        w = 2 * np.pi * f
        q = np.linalg.solve(-(w**2) * Mn + 1j * w * C + K, w**2 * Mnb)
        out.append(jr[2, b] + jr[2, neck.vi] @ q)
    return np.array(out)


def response_peak(neck: Neck, p, q_eq, f_lo=0.5, f_hi=8.0, n=200, **kw):
    """(peak frequency Hz, peak gain dB) of :func:`base_yaw_response`: the grid maximum,
    refined by a bounded scalar search between its neighbours (smooth in the parameters)."""
    from scipy.optimize import minimize_scalar

    f = np.geomspace(f_lo, f_hi, n)
    g = np.abs(base_yaw_response(neck, p, q_eq, f, **kw))
    i = int(np.argmax(g))
    lo, hi = f[max(i - 1, 0)], f[min(i + 1, n - 1)]
    res = minimize_scalar(lambda x: -abs(base_yaw_response(neck, p, q_eq, [x], **kw)[0]),
                          bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    return float(res.x), float(20 * np.log10(-res.fun))
