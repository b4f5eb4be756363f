"""The calibration steps of ``models/calibrate_passive.py`` (its docstring explains them): the
segment data and their series, the joint fits, the ROM scales, the stabilising tone, the yaw tone
and the damping, each a function of the neck (``passive_statics.Neck``) and the parameters."""

from __future__ import annotations

import csv
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import brentq, least_squares  # noqa: E402

from mjx_rider import passive  # noqa: E402
from mjx_rider import passive_statics as ps  # noqa: E402
from mjx_rider.model import NECK_DOFS  # noqa: E402

HERE = Path(__file__).resolve().parent
DATA = HERE / "passive_data" / "nightingale_segments.csv"
OUT_PARAMS = HERE / "passive_data" / "calibrated.json"
M_GRID = np.arange(0.5, 3.51, 0.5)  # N m, the table's columns
M_ROM = 10.0  # N m (McGill et al. 1994)
FERRARIO = {"flexion_extension": (130.0, 20.0), "lateral": (77.0, 12.0), "axial": (155.0, 14.0)}
B_MIN = 3.0  # beta * theta >= 3
K_MIN = 1.0  # N m/rad, stability margin of the upright passive neck (lowest eigenvalue)
THETA_TONE = 0.2  # rad, saturation angle of the tone stiffness
PENG_PEAK_DB, PENG_HZ = 5.2, 2.1
ITERATIONS = 8  # ROM scales <-> yaw tone (converged when the scales move < 0.002)
LOWER = ("C7T1", "C6C7", "C5C6", "C4C5", "C3C4")  # + C3-C2 from C3C4 (HYOID ratio)


def axis_dofs(axis: str) -> list[int]:
    """Indices into NECK_DOFS of the dofs turning about ``axis`` (pitch, roll or yaw)."""
    return [i for i, d in enumerate(NECK_DOFS) if d.endswith(f"_{axis}")]


def zeta_from_peak(db: float) -> float:
    """Damping ratio of a 2nd-order system whose resonant peak is ``db`` decibels."""
    mr = 10 ** (db / 20)
    return brentq(lambda z: 1 / (2 * z * np.sqrt(1 - z * z)) - mr, 1e-3, 0.707)


def read_segments(path=DATA) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(ln for ln in f if not ln.startswith("#")))


def level_curves(rows, level, direction):
    cols = [f"rot_{m:.1f}" for m in M_GRID]
    X = np.array(
        [
            [float(r[c]) if r[c] else np.nan for c in cols]
            for r in rows
            if r["level"] == level and r["direction"] == direction
        ]
    )
    return X  # (n specimens, 7) deg


def series_curves(rows, meta):
    """Lumped-joint rotation (deg) at M_GRID: {(joint, direction): (median series, detail)}."""
    lr = meta["joints"]["neck_pitch"]["level_ratios"]
    r23 = lr["cerv3-cerv2"] / lr["cerv4-cerv3"]
    out = {}
    for dr in ("flexion", "extension"):
        meds = {lv: np.nanmedian(level_curves(rows, lv, dr), 0) for lv in (*LOWER, "C0C2")}
        meds["C2C3"] = r23 * meds["C3C4"]
        out[("lower", dr)] = (sum(meds[lv] for lv in (*LOWER, "C2C3")), meds)
        out[("upper", dr)] = (meds["C0C2"], meds)
    return out, r23


def fit_joint(series, joint, b_min=B_MIN):
    """k0, beta_pos, beta_neg for one lumped joint (theta fixed at the 3.5 N m angle;
    ``beta theta >= b_min``)."""
    tf = np.deg2rad(series[(joint, "flexion")][0])
    te = np.deg2rad(series[(joint, "extension")][0])
    thf, the = tf[-1], te[-1]

    def resid(x):
        k0, bf, be = x
        mf = passive.side_moment(jnp.asarray(tf), k0, thf, bf)
        me = passive.side_moment(jnp.asarray(te), k0, the, be)
        return np.concatenate([np.asarray(mf) - M_GRID, np.asarray(me) - M_GRID])

    lo = [0.01, b_min / thf, b_min / the]
    hi = [0.95 * min(passive.M_END / thf, passive.M_END / the), 200.0, 200.0]
    x0 = [1.0, max(5.0, 1.1 * lo[1]), max(5.0, 1.1 * lo[2])]
    s = least_squares(resid, x0, bounds=(lo, hi))
    return {
        "k0": float(s.x[0]),
        "theta_pos": float(thf),
        "theta_neg": float(the),
        "beta_pos": float(s.x[1]),
        "beta_neg": float(s.x[2]),
        "rms_Nm": float(np.sqrt(np.mean(s.fun**2))),
        "max_abs_Nm": float(np.abs(s.fun).max()),
    }


def initial_params(fits, model) -> dict:
    rng = model.neck_range  # HYOID ranges of the lumped joints (rad)
    P = {k: np.zeros(6) for k in ("k0", "theta_pos", "theta_neg", "beta_pos", "beta_neg")}
    for i, dof in enumerate(NECK_DOFS):
        f = fits["lower" if dof.startswith("neck") else "upper"]
        if dof.endswith("pitch"):
            for k in P:
                P[k][i] = f[k]
            continue
        kap = np.mean([f["k0"] * f["theta_pos"], f["k0"] * f["theta_neg"]]) / passive.M_END
        b = np.mean([f["beta_pos"] * f["theta_pos"], f["beta_neg"] * f["theta_neg"]])
        th = rng[i, 1]
        P["theta_pos"][i] = P["theta_neg"][i] = th
        P["k0"][i] = kap * passive.M_END / th
        P["beta_pos"][i] = P["beta_neg"][i] = b / th
    return P


def make(P, damping=None, bias=None, end_damping=None) -> passive.PassiveParams:
    n = len(P["k0"])
    base = {k: jnp.asarray(v) for k, v in P.items() if k != "k_tone"}
    return passive.PassiveParams(
        **base,
        k_tone=jnp.asarray(P.get("k_tone", np.zeros(n))),
        theta_tone=jnp.full(n, THETA_TONE),
        damping=jnp.zeros(n) if damping is None else jnp.asarray(damping),
        bias=jnp.zeros(n) if bias is None else jnp.asarray(bias),
        scale_pos=jnp.ones(n),
        scale_neg=jnp.ones(n),
        end_damping=jnp.zeros(n) if end_damping is None else jnp.asarray(end_damping),
    )


def with_rom_scale(P, scales: dict) -> dict:
    """Multiply theta / divide beta (and divide k0: same normalised shape) per direction."""
    Q = {k: v.copy() for k, v in P.items()}
    for i, dof in enumerate(NECK_DOFS):
        axis = dof.rsplit("_", 1)[1]
        key = {"pitch": "flexion_extension", "roll": "lateral", "yaw": "axial"}[axis]
        s = scales.get(key, 1.0)
        Q["theta_pos"][i] *= s
        Q["theta_neg"][i] *= s
        Q["beta_pos"][i] /= s
        Q["beta_neg"][i] /= s
        Q["k0"][i] /= s
    return Q


def arc(neck, p, key, m_rom=M_ROM, steps=40, pe_scale=1.0):
    spec = {"flexion_extension": (1, 0), "lateral": (0, 1), "axial": (2, 2)}[key]
    ax, comp = spec
    Ms = np.linspace(0.0, m_rom, steps + 1)
    a = ps.pure_moment_path(neck, p, ax, +1.0, Ms, pe_scale=pe_scale)
    b = ps.pure_moment_path(neck, p, ax, -1.0, Ms, pe_scale=pe_scale)
    ok = all(x["converged"] for x in a + b)
    return a[-1]["angles"][comp] - b[-1]["angles"][comp], ok, a, b


def calibrate_rom(neck, P, quick=False):
    steps = 20 if quick else 40
    scales = {}
    report = {}
    for key in ("flexion_extension", "lateral", "axial"):
        target, tol = FERRARIO[key]
        a1, ok1, *_ = arc(neck, make(P), key, steps=steps)
        if key == "flexion_extension" and abs(a1 - target) <= tol and ok1:
            scales[key] = 1.0  # keep the cadaver-derived curves
            report[key] = {"arc_unscaled": a1, "scale": 1.0, "arc": a1}
            continue

        def g(s, key=key, target=target):
            a, ok, *_ = arc(neck, make(with_rom_scale(P, {key: s})), key, steps=steps)
            return (a if ok else np.nan) - target

        # end angles between 0.6x and 1.6x the HYOID-range ones; if the arc cannot reach the
        # target inside that band the joints are not what limits it: keep 1.0 and report
        grid = np.array([0.6, 0.8, 1.0, 1.25, 1.6])
        vals = np.array([g(s) for s in grid])
        s_best, feasible = 1.0, False
        sign = np.sign(vals)
        for i in range(len(grid) - 1):
            if np.isfinite(vals[i]) and np.isfinite(vals[i + 1]) and sign[i] != sign[i + 1]:
                s_best, feasible = brentq(g, grid[i], grid[i + 1], xtol=1e-3), True
                break
        scales[key] = s_best
        a2, *_ = arc(neck, make(with_rom_scale(P, {key: s_best})), key, steps=steps)
        report[key] = {
            "arc_unscaled": a1,
            "scale": s_best,
            "arc": a2,
            "grid": grid.tolist(),
            "grid_minus_target": vals.tolist(),
            "feasible": feasible,
        }
    return scales, report


def neutral_bias(neck, P):
    """Constant moments that make the upright neutral the passive equilibrium under 1 g."""
    tau, _, _ = ps.generalized_passive(neck, np.zeros(len(NECK_DOFS)), make(P), gravity=True)
    return -tau


def stabilise(neck, P, bias):
    """Add a saturating tone stiffness on the pitch and roll dofs (the two directions in which
    the head's weight tips it) until the upright neck is stable.

    The cadaver neutral zone (k0 ~2-4 N m/rad) is softer than the head's weight is unstable
    (m g h ~ 4.5 kg x 9.81 x 0.15 m = 6.6 N m/rad at the lower joint), so the upright passive
    head would fall over forwards or sideways (with no muscle stretched at neutral, the
    muscles' parallel elastic element adds no stiffness there); the living neck is held by
    resting muscle tone and the compressive preload of the head's weight, which stiffen the
    neutral zone. K_MIN is the margin asked of
    the lowest eigenvalue of the neutral stiffness matrix (gravity included). The tone term
    (``k_tone theta_tone tanh(q / theta_tone)``) leaves the cadaver-fitted curves unchanged
    beyond ~2 theta_tone.
    """
    i = axis_dofs("pitch") + axis_dofs("roll")

    def lam(dk):
        Q = {k: v.copy() for k, v in P.items()}
        Q["k_tone"] = np.array(P.get("k_tone", np.zeros(len(NECK_DOFS))), float)
        Q["k_tone"][i] = dk
        _, K, _ = ps.linear_modes(neck, make(Q, bias=bias), np.zeros(6))
        return float(np.linalg.eigvalsh(0.5 * (K + K.T)).min()), Q

    lam0, _ = lam(0.0)
    if lam0 >= K_MIN:
        return lam(0.0)[1], 0.0, lam0, lam0
    dk = brentq(lambda x: lam(x)[0] - K_MIN, 0.0, 20.0, xtol=1e-4)
    return lam(dk)[1], dk, lam0, lam(dk)[0]


def stiffness_diag(neck, P, bias, q):
    _, K, _ = ps.linear_modes(neck, make(P, bias=bias), q)
    return np.clip(np.diag(K), 0.1, None)


def axis_damping(kdiag, g: dict) -> np.ndarray:
    """c_k = gamma_axis(k) K_kk."""
    return kdiag * np.array([g[d.rsplit("_", 1)[1]] for d in NECK_DOFS])


def calibrate_yaw(neck, P, bias, q_rest, fixed=None):
    """Yaw tone and damping from Peng, Hain & Peterson 1996 (Biol Cybern 75:309, abstract): the
    reflex-free head driven by trunk rotation in the horizontal plane is a second-order
    underdamped system with a 5.2 dB resonant peak at 2.1 Hz. Two unknowns, two targets: a
    saturating tone stiffness ``k_yaw`` on the yaw dofs (the living neutral zone; the cadaver
    curves alone give a 1.4 Hz mode) and one stiffness-proportional damping coefficient
    ``gamma`` (c_k = gamma K_kk on every dof) are solved so that the linearised model's
    trunk-yaw -> head-yaw response (``passive_statics.base_yaw_response``) peaks at 2.1 Hz with
    5.2 dB. ``fixed``: gammas of other axes ({"pitch": g, "roll": g}) held fixed instead of
    following the yaw one. Returns (P with the yaw tone, gamma, (peak Hz, peak dB))."""
    iy = axis_dofs("yaw")

    def with_tone(ky):
        Q = {k: v.copy() for k, v in P.items()}
        Q["k_tone"] = np.array(P["k_tone"], float)
        Q["k_tone"][iy] = ky
        return Q

    def params(x):
        ky, g = np.exp(x)
        Q = with_tone(ky)
        gg = {"pitch": g, "roll": g, **(fixed or {}), "yaw": g}
        return Q, make(Q, axis_damping(stiffness_diag(neck, Q, bias, q_rest), gg), bias)

    def resid(x):
        f, db = ps.response_peak(neck, params(x)[1], q_rest)
        return [np.log(f / PENG_HZ), (db - PENG_PEAK_DB) / 10.0]

    sol = least_squares(resid, np.log([2.0, 0.05]), xtol=1e-10, ftol=1e-12)
    Q, p = params(sol.x)
    return Q, float(np.exp(sol.x[1])), ps.response_peak(neck, p, q_rest)


def calibrate_damping(neck, P, bias, q_rest, gamma, zeta_t):
    """Damping per axis, c_k = gamma_axis K_kk (K about the rest posture): every dof starts with
    the yaw gamma of :func:`calibrate_yaw`; the pitch (then roll) dofs' gamma is raised until
    the slowest pitch (roll) dominated mode has at least Peng's damping ratio (no pitch- or
    roll-plane data of the kind: an assumption, stated in the README)."""
    kdiag = stiffness_diag(neck, P, bias, q_rest)
    axes = ("pitch", "roll", "yaw")
    cols = {a: axis_dofs(a) for a in axes}

    def damping(g):
        return axis_damping(kdiag, g)

    def share(md, a):
        return md["shape"][cols[a]].sum() / md["shape"].sum()

    def modes_for(gg):
        return ps.linear_modes(neck, make(P, damping(gg), bias), q_rest)[0]

    g = dict.fromkeys(axes, gamma)

    def f_axis(x, a):
        modes = [md for md in modes_for(dict(g, **{a: x})) if share(md, a) > 0.5]
        return min(modes, key=lambda md: md["freq_hz"])["zeta"] - zeta_t if modes else 1.0

    for a in ("pitch", "roll"):
        if f_axis(gamma, a) < 0:
            g[a] = brentq(f_axis, gamma, 20 * gamma, args=(a,), xtol=1e-6)
    modes, *_ = ps.linear_modes(neck, make(P, damping(g), bias), q_rest)
    return damping(g), g, modes


def euler_margin(neck, p, q):
    """dt * largest eigenvalue of M^-1 C: explicit damping is stable with Euler below ~2."""
    _, _, M = ps.linear_modes(neck, p, q)
    lam = np.linalg.eigvals(np.linalg.solve(M, np.diag(np.asarray(p.damping))))
    return float(neck.m.opt.timestep * np.abs(lam).max())
