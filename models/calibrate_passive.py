"""Calibrate the nonlinear passive neck (``mjx_rider.passive``) and draw it beside its sources.

Run: ``python models/calibrate_passive.py [--out experiments/results/passive] [--quick]``
(native MuJoCo + SciPy, CPU, ~2 min). Writes ``models/passive_data/calibrated.json`` (read by
``mjx_rider.passive.load_params``), ``calibration.json`` and the figures in ``--out``, and prints
the parameters and tables. Every number it uses is cited below; ``models/README.md`` (*Passive
neck*) explains the choices.

1. Shape, flexion/extension: per-level medians of the cadaver flexibility tests of Nightingale
   et al. 2002 (female) / 2007 (male) (``passive_data/nightingale_segments.csv``), combined **in
   series** (the same moment on every level, rotations add) into the lumped joints: lower = T1-C7
   + C7-C6 + C6-C5 + C5-C4 + C4-C3 + C3-C2, upper = C0-C2. C3-C2 was not tested: it is taken as
   C4-C3 times HYOID's ratio of the two levels' shares of the lower pitch coordinate
   (``rider_meta.json`` ``level_ratios``: 0.110 / 0.165). The end-of-range angle ``theta`` of each
   side is the series angle at 3.5 N m (the tests' largest moment); ``k0`` (shared by both sides)
   and ``beta`` are least-squares fits to the 0.5..3.5 N m points, with ``beta theta >= 3`` (the
   moment keeps rising steeply past the data, facets and ligaments near their end: an e-fold
   per third of the end angle at most; the lower joint's extension data alone would give an
   almost linear curve that lets a passive head hyperextend far past the volunteers' range).
2. Shape, lateral bending / axial rotation (no segment data): the joint's flexion/extension
   curve in normalised form (``k0 theta / m_end`` and ``beta theta``, mean of the two sides), with
   end-of-range angles in proportion to HYOID's coordinate ranges.
3. Range of motion: the model's **passive ROM** is the head-T1 angle (T1 upright, gravity off, no
   activation) at which the whole-neck passive moment -- lumped joints + the muscles' parallel
   elastic element (``fpmax`` 0.25, ``rollout.Settings.hill``) -- reaches ``M_ROM`` = 10 N m on a
   pure moment applied to the head: in living men, passive bending moments up to ~10 N m were
   tolerated before subjects stopped the test (McGill, Jones, Bennett & Bishop 1994, Clin Biomech
   9:193, abstract: "less than 10 N m on average for all conditions", flexion/extension/lateral
   bending on a frictionless jig). Targets, full arcs for men (Ferrario et al. 2002, J Orthop Res
   20:122): flexion-extension 130, lateral bending 77, axial rotation 155 deg; the tolerance is
   the day-to-day variation +-20 / +-12 / +-14 deg (Christensen & Nilsson 1998). Flexion/extension
   keeps the cadaver-derived end angles when its arc is inside the tolerance; lateral bending and
   axial rotation (no segment data) get one ``rom_scale`` each, solved so the arc equals the
   target (axial: as close as the muscles' passive tension allows).
4. Damping: Peng, Hain & Peterson 1996 (Biol Cybern 75:309, abstract): without reflexes the
   head-neck (horizontal plane) is a second-order underdamped system with a 5.2 dB resonant peak
   at 2.1 Hz -> damping ratio 0.29 (peak 1/(2 zeta sqrt(1-zeta^2)) = 10^(5.2/20)). Damping is
   stiffness-proportional per dof (c = gamma_axis K_kk about the passive rest posture with
   gravity); gamma_yaw is solved so the yaw mode has zeta = 0.29, and the pitch and roll modes
   get the same ratio (assumption); checked with a native-MuJoCo simulation.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import brentq, least_squares  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from mjx_rider import passive as pv  # noqa: E402
from mjx_rider import passive_statics as ps  # noqa: E402
from mjx_rider.model import NECK_DOFS, load  # noqa: E402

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


def _axis_dofs(axis: str) -> list[int]:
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


def fit_joint(series, joint):
    """k0, beta_pos, beta_neg for one lumped joint (theta fixed at the 3.5 N m angle)."""
    tf = np.deg2rad(series[(joint, "flexion")][0])
    te = np.deg2rad(series[(joint, "extension")][0])
    thf, the = tf[-1], te[-1]

    def resid(x):
        k0, bf, be = x
        mf = pv.side_moment(jnp.asarray(tf), k0, thf, bf)
        me = pv.side_moment(jnp.asarray(te), k0, the, be)
        return np.concatenate([np.asarray(mf) - M_GRID, np.asarray(me) - M_GRID])

    lo = [0.01, B_MIN / thf, B_MIN / the]
    hi = [0.95 * min(pv.M_END / thf, pv.M_END / the), 200.0, 200.0]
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
        kap = np.mean([f["k0"] * f["theta_pos"], f["k0"] * f["theta_neg"]]) / pv.M_END
        b = np.mean([f["beta_pos"] * f["theta_pos"], f["beta_neg"] * f["theta_neg"]])
        th = rng[i, 1]
        P["theta_pos"][i] = P["theta_neg"][i] = th
        P["k0"][i] = kap * pv.M_END / th
        P["beta_pos"][i] = P["beta_neg"][i] = b / th
    return P


def make(P, damping=None, bias=None, end_damping=None) -> pv.PassiveParams:
    n = len(P["k0"])
    base = {k: jnp.asarray(v) for k, v in P.items() if k != "k_tone"}
    return pv.PassiveParams(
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
    i = _axis_dofs("pitch") + _axis_dofs("roll")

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


def _kdiag(neck, P, bias, q):
    _, K, _ = ps.linear_modes(neck, make(P, bias=bias), q)
    return np.clip(np.diag(K), 0.1, None)


def _axis_damping(kdiag, g: dict) -> np.ndarray:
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
    iy = _axis_dofs("yaw")

    def with_tone(ky):
        Q = {k: v.copy() for k, v in P.items()}
        Q["k_tone"] = np.array(P["k_tone"], float)
        Q["k_tone"][iy] = ky
        return Q

    def params(x):
        ky, g = np.exp(x)
        Q = with_tone(ky)
        gg = {"pitch": g, "roll": g, **(fixed or {}), "yaw": g}
        return Q, make(Q, _axis_damping(_kdiag(neck, Q, bias, q_rest), gg), bias)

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
    kdiag = _kdiag(neck, P, bias, q_rest)
    axes = ("pitch", "roll", "yaw")
    cols = {a: _axis_dofs(a) for a in axes}

    def damping(g):
        return _axis_damping(kdiag, g)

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


def plots(out: Path, rows, series, r23, neck, p, rom_rep, step):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    # 1. per-level data
    levels = ("C0C2", "C3C4", "C4C5", "C5C6", "C6C7", "C7T1")
    fig, axs = plt.subplots(2, 3, figsize=(12, 7), sharey=True)
    for ax, lv in zip(axs.ravel(), levels):
        for dr, col in (("flexion", "tab:blue"), ("extension", "tab:red")):
            sgn = 1 if dr == "flexion" else -1
            for r in rows:
                if r["level"] == lv and r["direction"] == dr:
                    y = [float(r[f"rot_{m:.1f}"]) if r[f"rot_{m:.1f}"] else np.nan for m in M_GRID]
                    ls = "-" if r["sex"] == "m" else ":"
                    ax.plot(sgn * np.array(y), sgn * M_GRID, ls, color=col, alpha=0.3, lw=0.8)
            med = np.nanmedian(level_curves(rows, lv, dr), 0)
            ax.plot(sgn * med, sgn * M_GRID, "o-", color=col, lw=2, label=f"{dr} median")
        ax.set_title(f"{lv} (solid male 2007, dotted female 2002)", fontsize=9)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("rotation (deg)")
    axs[0, 0].set_ylabel("moment (N m)")
    axs[1, 0].set_ylabel("moment (N m)")
    axs[0, 0].legend(fontsize=8)
    fig.suptitle("Nightingale et al. 2002/2007 segment flexibility (source data)")
    fig.tight_layout()
    fig.savefig(out / "segments.png", dpi=120)
    plt.close(fig)
    # 2. lumped joints: series of the level medians vs the calibrated curve
    fig, axs = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, joint, di in (
        (axs[0], "lower", NECK_DOFS.index("neck_pitch")),
        (axs[1], "upper", NECK_DOFS.index("head_pitch")),
    ):
        qq = np.linspace(-1.3, 1.4, 400)
        q6 = np.zeros((400, 6))
        q6[:, di] = qq
        mm = np.asarray(jax.vmap(lambda q: pv.elastic_moment(q, p))(jnp.asarray(q6)))[:, di]
        ax.plot(np.rad2deg(qq), mm, "k-", lw=2, label="model (mjx_rider.passive)")
        for dr, sg, col in (("flexion", 1, "tab:blue"), ("extension", -1, "tab:red")):
            th = series[(joint, dr)][0]
            ax.plot(sg * th, sg * M_GRID, "o", color=col, ms=7, label=f"{dr}: levels in series")
            meds = series[(joint, dr)][1]
            if joint == "lower":  # HYOID-coupled (energy-equivalent) curve from the same medians
                lr = neck.meta["joints"]["neck_pitch"]["level_ratios"]
                name = {
                    "spine-cerv7": "C7T1",
                    "cerv7-cerv6": "C6C7",
                    "cerv6-cerv5": "C5C6",
                    "cerv5-cerv4": "C4C5",
                    "cerv4-cerv3": "C3C4",
                    "cerv3-cerv2": "C2C3",
                }
                qs = np.linspace(0, np.deg2rad(th[-1]) * 1.6, 80)
                mc = []
                for q in qs:
                    tot = 0.0
                    for lvn, rho in lr.items():
                        curve = np.concatenate([[0.0], meds[name[lvn]]])
                        mgrid = np.concatenate([[0.0], M_GRID])
                        ang = np.rad2deg(rho * q)
                        tot += rho * (np.interp(ang, curve, mgrid) if ang <= curve[-1] else np.nan)
                    mc.append(tot)
                ax.plot(
                    sg * np.rad2deg(qs),
                    sg * np.array(mc),
                    "--",
                    color=col,
                    alpha=0.7,
                    label=f"{dr}: levels coupled in HYOID's ratios",
                )
        ax.set_ylim(-8, 8)
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
        ax.set_title(
            f"{'lower (T1..C2)' if joint == 'lower' else 'upper (C2..skull)'} lumped joint, pitch"
        )
        ax.set_xlabel("joint angle (deg), + flexion")
        ax.set_ylabel("elastic moment (N m)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "lumped_joints.png", dpi=120)
    plt.close(fig)
    # 3. whole neck (joints + muscle parallel elastic) vs head angle, with ROM targets
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.3))
    for ax, key, comp, lab in (
        (axs[0], "flexion_extension", 0, "head pitch re T1 (deg), + flexion"),
        (axs[1], "lateral", 1, "head roll re T1 (deg), + right"),
        (axs[2], "axial", 2, "head yaw re T1 (deg), + left"),
    ):
        _, _, a, b = arc(neck, p, key, m_rom=12.0, steps=48)
        for path, sg in ((a, 1), (b, -1)):
            x = [pt["angles"][comp] for pt in path]
            lab1 = "whole neck (joints + muscle parallel elastic)" if sg == 1 else None
            ax.plot(x, [sg * pt["M"] for pt in path], "k-", lw=2, label=lab1)
        # joints only (no muscle parallel elastic)
        _, _, a0, b0 = arc(neck, p, key, m_rom=12.0, steps=48, pe_scale=0.0)
        for path, sg in ((a0, 1), (b0, -1)):
            x = [pt["angles"][comp] for pt in path]
            lab0 = "lumped joints only" if sg == 1 else None
            ax.plot(x, [sg * pt["M"] for pt in path], "k--", lw=1, label=lab0)
        tgt, tol = FERRARIO[key]
        for sg in (1, -1):
            ax.axvspan(sg * (tgt - tol) / 2, sg * (tgt + tol) / 2, color="tab:green", alpha=0.15)
            ax.axhline(sg * M_ROM, color="tab:orange", lw=1, ls="--")
        ax.set_title(f"whole neck: {key.replace('_', '-')}; Ferrario arc {tgt:.0f}+-{tol:.0f}")
        ax.set_xlabel(lab)
        ax.set_ylabel("moment on the head (N m)")
        ax.axhline(0, color="k", lw=0.5)
        ax.axvline(0, color="k", lw=0.5)
    axs[0].legend(fontsize=7, loc="lower right")
    axs[0].text(
        0.02,
        0.95,
        "green: Ferrario 2002 half-arcs +- day-to-day\norange: McGill 1994 10 N m",
        transform=axs[0].transAxes,
        fontsize=7,
        va="top",
    )
    fig.tight_layout()
    fig.savefig(out / "whole_neck.png", dpi=120)
    plt.close(fig)
    # 4. step responses
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name, (t, x) in step.items():
        ax.plot(t, np.rad2deg(x - x[-1]), label=name)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("angle - final (deg)")
    ax.set_title("passive head released from a 1 deg perturbation (native MuJoCo)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "step_response.png", dpi=120)
    plt.close(fig)


def main(argv=None):
    global B_MIN
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE.parent / "experiments/results/passive")
    ap.add_argument("--quick", action="store_true", help="coarser continuation, no plots")
    ap.add_argument("--no-write", action="store_true", help="do not rewrite calibrated.json")
    ap.add_argument("--params-out", type=Path, default=OUT_PARAMS)
    ap.add_argument("--bmin", type=float, default=3.0, help="lower bound of beta * theta")
    args = ap.parse_args(argv)
    B_MIN = args.bmin

    model = load()
    neck = ps.Neck.from_model(model.mj, model.meta, NECK_DOFS)
    rows = read_segments()
    series, r23 = series_curves(rows, model.meta)
    fits = {j: fit_joint(series, j) for j in ("lower", "upper")}
    print("1. lumped pitch curves from the levels in series (deg at 0.5..3.5 N m)")
    for (j, dr), (th, _) in series.items():
        print(f"   {j:5s} {dr:9s}: {np.round(th, 1).tolist()}")
    print(f"   C3-C2 = {r23:.3f} x C4-C3 (HYOID pitch shares)")
    for j, f in fits.items():
        print(f"   fit {j}: " + ", ".join(f"{k} {v:.3f}" for k, v in f.items()))
    P0 = initial_params(fits, model)
    P0["k_tone"] = np.zeros(len(NECK_DOFS))
    fn_t, zeta_t = ps.second_order_from_peak(PENG_PEAK_DB, PENG_HZ)
    print(
        f"   Peng et al. 1996: {PENG_PEAK_DB} dB at {PENG_HZ} Hz = trunk-driven 2nd order with "
        f"natural frequency {fn_t:.3f} Hz, damping ratio {zeta_t:.3f}"
    )
    prev = None
    for it in range(ITERATIONS):  # the yaw tone moves the axial ROM: alternate to a fixed point
        scales, rom_rep = calibrate_rom(neck, P0, quick=args.quick)
        P = with_rom_scale(P0, scales)
        bias = neutral_bias(neck, P)
        P, dk, lam0, lam1 = stabilise(neck, P, bias)
        q_rest, ok = ps.rest_posture(neck, make(P, bias=bias))
        P, gamma, peak = calibrate_yaw(neck, P, bias, q_rest)
        P0["k_tone"] = P["k_tone"].copy()
        print(
            f"   iteration {it + 1}: ROM scales {scales}; pitch/roll tone {dk:.2f}, yaw tone "
            f"{P['k_tone'][_axis_dofs('yaw')[0]]:.2f} N m/rad; yaw response peak "
            f"{peak[0]:.3f} Hz, {peak[1]:.2f} dB; gamma {gamma:.4f} s"
        )
        now = np.array([scales["lateral"], scales["axial"]])
        if prev is not None and np.abs(now - prev).max() < 2e-3:
            break
        prev = now
    for k, v in rom_rep.items():
        print(
            f"   {k}: arc unscaled {v['arc_unscaled']:.1f} -> {v['arc']:.1f} deg "
            f"(target {FERRARIO[k][0]:.0f} +- {FERRARIO[k][1]:.0f})"
        )
    print(f"   neutral bias (N m, upright 1 g): {np.round(bias, 3).tolist()}")
    print(
        f"   stability: lowest neutral stiffness eigenvalue {lam0:.2f} -> {lam1:.2f} N m/rad "
        f"(pitch/roll tone stiffness {dk:.2f} N m/rad, saturating beyond {THETA_TONE} rad)"
    )
    _, gamma_axes, _ = calibrate_damping(neck, P, bias, q_rest, gamma, zeta_t)
    # the raised pitch/roll damping couples into the yaw response: solve the yaw pair again
    fixed = {a: gamma_axes[a] for a in ("pitch", "roll")}
    P, gamma, peak = calibrate_yaw(neck, P, bias, q_rest, fixed=fixed)
    gamma_axes = {**fixed, "yaw": gamma}
    damping = _axis_damping(_kdiag(neck, P, bias, q_rest), gamma_axes)
    _, _, M_rest = ps.linear_modes(neck, make(P, damping, bias), q_rest)
    # end-of-range damping: 2 zeta sqrt(M_kk) (M_kk: each dof's inertia at rest, torso fixed),
    # so each dof's stiffening spring alone has the neutral neck's damping ratio zeta
    # (passive.damping_coefficient). No data on the damping of the stiff end of the range were
    # read here: this carries Peng et al.'s ratio over to it (an assumption; passive_damping
    # scales both)
    end_damping = 2.0 * zeta_t * np.sqrt(np.diag(M_rest))
    p = make(P, damping, bias, end_damping)
    modes, *_ = ps.linear_modes(neck, p, q_rest)
    margin = euler_margin(neck, p, q_rest)
    print(f"   explicit-damping step margin dt*max eig(M^-1 C) = {margin:.3f} (Euler: < 2)")
    print(
        f"4. damping: zeta target {zeta_t:.3f} (Peng 5.2 dB, trunk-driven); gamma (s) "
        f"{gamma_axes}; response peak {ps.response_peak(neck, p, q_rest)}"
    )
    print(
        f"   rest posture with gravity (deg): {np.round(np.rad2deg(q_rest), 1).tolist()} "
        f"converged {ok}"
    )
    for md in modes:
        print(
            f"   mode {md['freq_hz']:.2f} Hz zeta {md['zeta']:.3f} shape "
            f"{np.round(md['shape'], 2).tolist()}"
        )
    # ROM tables of the final parameters at several moments
    table = {}
    for mr in (3.5, M_ROM):
        r = ps.rom(neck, p, mr, steps=20 if args.quick else 40)
        table[mr] = {k: v for k, v in r.items() if not k.endswith("_path")}
    r0 = ps.rom(neck, p, 3.5, pe_scale=0.0, steps=14)
    table["3.5_joints_only"] = {k: v for k, v in r0.items() if not k.endswith("_path")}
    for k, v in table.items():
        print(
            f"   ROM at {k} N m: F-E {v['flexion_extension_arc']:.1f} (flex {v['flexion']:.1f}, "
            f"ext {v['extension']:.1f}), lateral {v['lateral_arc']:.1f}, axial "
            f"{v['axial_arc']:.1f}, converged {v['converged']}"
        )
    # native MuJoCo check of the yaw (and pitch) small-perturbation response
    step = {}
    checks = {}
    # native MuJoCo check: release from a small displacement, compare with the linear model
    modes_final, K0, M0 = ps.linear_modes(neck, p, q_rest)
    dq0 = np.deg2rad(0.5) * np.array([0.3, 0.2, 0.5, 0.6, 0.1, 1.0])
    t, qs = ps.step_response(neck, p, q_rest, dq0, t_end=3.0)
    ql = ps.linear_response(K0, M0, np.asarray(p.damping), dq0, t)
    err = float(np.abs(qs - q_rest - ql).max() / np.abs(dq0).max())
    checks["release_vs_linear_max_rel_error"] = err
    print(f"   MuJoCo release vs linear model: max error {100 * err:.1f} % of the displacement")
    for label, ax in (("yaw", "yaw"), ("pitch", "pitch")):
        cols = _axis_dofs(ax)
        md = max(modes_final, key=lambda x: x["shape"][cols].sum() / x["shape"].sum())
        shape = np.real(md["vector"])
        tt, qq = ps.step_response(neck, p, q_rest, np.deg2rad(1.0) * shape, t_end=4.0)
        k = int(np.argmax(np.abs(shape)))
        step[f"{label} mode, {NECK_DOFS[k]} ({md['freq_hz']:.2f} Hz, zeta {md['zeta']:.2f})"] = (
            tt,
            qq[:, k],
        )
        checks[f"{label}_mode"] = {"hz": md["freq_hz"], "zeta": md["zeta"]}
    out = {
        "dofs": list(NECK_DOFS),
        "params": {
            **{k: np.asarray(v).tolist() for k, v in P.items()},
            "damping": np.asarray(damping).tolist(),
            "bias": np.asarray(bias).tolist(),
            "end_damping": np.asarray(end_damping).tolist(),
            "theta_tone": [THETA_TONE] * len(NECK_DOFS),
            "m_end": pv.M_END,
            "m_cap": pv.M_CAP,
        },
        "sources": "models/calibrate_passive.py (Nightingale 2002/2007 series shape, Ferrario 2002 "
        "ROM at 10 N m (McGill 1994), Peng 1996 damping ratio)",
        "fits": fits,
        "rom_scales": scales,
        "stability": {"dk0_pitch": dk, "lambda_min_before": lam0, "lambda_min_after": lam1},
        "rom_report": {k: {kk: vv for kk, vv in v.items()} for k, v in rom_rep.items()},
        "rom_tables": {str(k): v for k, v in table.items()},
        "damping": {
            "gamma_s": gamma_axes,
            "zeta_target": zeta_t,
            "rest_posture_deg": np.rad2deg(q_rest).tolist(),
            "modes": [
                {
                    k: (v.tolist() if hasattr(v, "tolist") else v)
                    for k, v in md.items()
                    if k != "vector"
                }
                for md in modes
            ],
            "checks": checks,
            "peng_hz": PENG_HZ,
        },
    }
    if not args.no_write:
        args.params_out.write_text(
            json.dumps({k: out[k] for k in ("dofs", "params", "sources")}, indent=1) + "\n"
        )
        print(f"wrote {args.params_out}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    if not args.quick:
        plots(args.out, rows, series, r23, neck, p, rom_rep, step)
        print(f"figures in {args.out}")
    print(json.dumps(out["params"], indent=1))


if __name__ == "__main__":
    main()
