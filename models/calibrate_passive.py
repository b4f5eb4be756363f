"""Calibrate the nonlinear passive neck (``mjx_rider.passive``) and draw it beside its sources.

Run: ``python models/calibrate_passive.py [--out experiments/results/passive] [--quick]
[--model FILE.xml]`` (a variant's calibration goes beside it as ``FILE_passive.json``)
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
import json
import sys
from pathlib import Path
from typing import NamedTuple

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from calibrate_passive_steps import (  # noqa: E402
    FERRARIO,
    ITERATIONS,
    M_ROM,
    OUT_PARAMS,
    PENG_HZ,
    PENG_PEAK_DB,
    THETA_TONE,
    axis_damping,
    axis_dofs,
    calibrate_damping,
    calibrate_rom,
    calibrate_yaw,
    euler_margin,
    fit_joint,
    initial_params,
    make,
    neutral_bias,
    read_segments,
    series_curves,
    stabilise,
    stiffness_diag,
    with_rom_scale,
)

from mjx_rider import passive  # noqa: E402
from mjx_rider import passive_statics as ps  # noqa: E402
from mjx_rider.model import NECK_DOFS, load  # noqa: E402


class RomTone(NamedTuple):
    """Steps 2-3: the ROM scales and the tone stiffness, iterated to a fixed point."""

    scales: dict
    rom_rep: dict
    P: dict
    bias: np.ndarray
    dk: float
    lam0: float
    lam1: float
    q_rest: np.ndarray
    ok: bool
    gamma: float


class Damping(NamedTuple):
    """Step 4: the final parameters with their damping."""

    P: dict
    p: passive.PassiveParams
    damping: np.ndarray
    end_damping: np.ndarray
    gamma_axes: dict
    modes: list


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=HERE.parent / "experiments/results/passive")
    ap.add_argument("--quick", action="store_true", help="coarser continuation, no plots")
    ap.add_argument("--no-write", action="store_true", help="do not rewrite calibrated.json")
    ap.add_argument(
        "--params-out",
        type=Path,
        help="where to write the calibration (default: passive_data/calibrated.json for rider, "
        "<stem>_passive.json beside any other --model, which mjx_rider.model.load reads for it)",
    )
    ap.add_argument(
        "--model",
        default="rider",
        help="the model to calibrate: rider (default) or an MJCF file (a variant)",
    )
    ap.add_argument("--bmin", type=float, default=3.0, help="lower bound of beta * theta")
    return ap.parse_args(argv)


def fit_shape(model, rows, b_min: float):
    """Step 1: the lumped pitch curves from the levels in series and their fits; the initial
    parameters (no tone yet)."""
    series, r23 = series_curves(rows, model.meta)
    fits = {j: fit_joint(series, j, b_min) for j in ("lower", "upper")}
    print("1. lumped pitch curves from the levels in series (deg at 0.5..3.5 N m)")
    for (j, dr), (th, _) in series.items():
        print(f"   {j:5s} {dr:9s}: {np.round(th, 1).tolist()}")
    print(f"   C3-C2 = {r23:.3f} x C4-C3 (HYOID pitch shares)")
    for j, f in fits.items():
        print(f"   fit {j}: " + ", ".join(f"{k} {v:.3f}" for k, v in f.items()))
    P0 = initial_params(fits, model)
    P0["k_tone"] = np.zeros(len(NECK_DOFS))
    return series, r23, fits, P0


def damping_target() -> float:
    """Peng et al. 1996's resonant peak as a trunk-driven 2nd-order system: its damping ratio."""
    fn_t, zeta_t = ps.second_order_from_peak(PENG_PEAK_DB, PENG_HZ)
    print(
        f"   Peng et al. 1996: {PENG_PEAK_DB} dB at {PENG_HZ} Hz = trunk-driven 2nd order with "
        f"natural frequency {fn_t:.3f} Hz, damping ratio {zeta_t:.3f}"
    )
    return zeta_t


def rom_and_tone(neck, P0, quick: bool) -> RomTone:
    """Steps 2-3: ROM scales, neutral bias, stabilising tone and the yaw tone, alternated (the
    yaw tone moves the axial ROM) until the scales stop moving; updates ``P0["k_tone"]``."""
    prev = None
    for it in range(ITERATIONS):  # the yaw tone moves the axial ROM: alternate to a fixed point
        scales, rom_rep = calibrate_rom(neck, P0, quick=quick)
        P = with_rom_scale(P0, scales)
        bias = neutral_bias(neck, P)
        P, dk, lam0, lam1 = stabilise(neck, P, bias)
        q_rest, ok = ps.rest_posture(neck, make(P, bias=bias))
        P, gamma, peak = calibrate_yaw(neck, P, bias, q_rest)
        P0["k_tone"] = P["k_tone"].copy()
        print(
            f"   iteration {it + 1}: ROM scales {scales}; pitch/roll tone {dk:.2f}, yaw tone "
            f"{P['k_tone'][axis_dofs('yaw')[0]]:.2f} N m/rad; yaw response peak "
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
    return RomTone(scales, rom_rep, P, bias, dk, lam0, lam1, q_rest, ok, gamma)


def damp(neck, r: RomTone, zeta_t: float) -> Damping:
    """Step 4: stiffness-proportional damping per axis for Peng's ratio, the yaw pair solved
    again, and the end-of-range damping."""
    P, bias, q_rest = r.P, r.bias, r.q_rest
    _, gamma_axes, _ = calibrate_damping(neck, P, bias, q_rest, r.gamma, zeta_t)
    # the raised pitch/roll damping couples into the yaw response: solve the yaw pair again
    fixed = {a: gamma_axes[a] for a in ("pitch", "roll")}
    P, gamma, _ = calibrate_yaw(neck, P, bias, q_rest, fixed=fixed)
    gamma_axes = {**fixed, "yaw": gamma}
    damping = axis_damping(stiffness_diag(neck, P, bias, q_rest), gamma_axes)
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
        f"converged {r.ok}"
    )
    for md in modes:
        print(
            f"   mode {md['freq_hz']:.2f} Hz zeta {md['zeta']:.3f} shape "
            f"{np.round(md['shape'], 2).tolist()}"
        )
    return Damping(P, p, damping, end_damping, gamma_axes, modes)


def rom_tables(neck, p, quick: bool) -> dict:
    """Step 5: ROM tables of the final parameters at several moments."""
    table = {}
    for mr in (3.5, M_ROM):
        r = ps.rom(neck, p, mr, steps=20 if quick else 40)
        table[mr] = {k: v for k, v in r.items() if not k.endswith("_path")}
    r0 = ps.rom(neck, p, 3.5, pe_scale=0.0, steps=14)
    table["3.5_joints_only"] = {k: v for k, v in r0.items() if not k.endswith("_path")}
    for k, v in table.items():
        print(
            f"   ROM at {k} N m: F-E {v['flexion_extension_arc']:.1f} (flex {v['flexion']:.1f}, "
            f"ext {v['extension']:.1f}), lateral {v['lateral_arc']:.1f}, axial "
            f"{v['axial_arc']:.1f}, converged {v['converged']}"
        )
    return table


def native_checks(neck, p, q_rest) -> tuple[dict, dict]:
    """Native MuJoCo check of the small-perturbation response: release from a small
    displacement vs the linear model, and the yaw and pitch modes' step responses."""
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
        cols = axis_dofs(ax)
        md = max(modes_final, key=lambda x: x["shape"][cols].sum() / x["shape"].sum())
        shape = np.real(md["vector"])
        tt, qq = ps.step_response(neck, p, q_rest, np.deg2rad(1.0) * shape, t_end=4.0)
        k = int(np.argmax(np.abs(shape)))
        step[f"{label} mode, {NECK_DOFS[k]} ({md['freq_hz']:.2f} Hz, zeta {md['zeta']:.2f})"] = (
            tt,
            qq[:, k],
        )
        checks[f"{label}_mode"] = {"hz": md["freq_hz"], "zeta": md["zeta"]}
    return step, checks


def result(fits, r: RomTone, d: Damping, table, checks, zeta_t) -> dict:
    """``calibration.json``'s content (its ``dofs``, ``params``, ``sources`` go to
    ``calibrated.json``)."""
    return {
        "dofs": list(NECK_DOFS),
        "params": {
            **{k: np.asarray(v).tolist() for k, v in d.P.items()},
            "damping": np.asarray(d.damping).tolist(),
            "bias": np.asarray(r.bias).tolist(),
            "end_damping": np.asarray(d.end_damping).tolist(),
            "theta_tone": [THETA_TONE] * len(NECK_DOFS),
            "m_end": passive.M_END,
            "m_cap": passive.M_CAP,
        },
        "sources": "models/calibrate_passive.py (Nightingale 2002/2007 series shape, Ferrario 2002 "
        "ROM at 10 N m (McGill 1994), Peng 1996 damping ratio)",
        "fits": fits,
        "rom_scales": r.scales,
        "stability": {"dk0_pitch": r.dk, "lambda_min_before": r.lam0, "lambda_min_after": r.lam1},
        "rom_report": {k: {kk: vv for kk, vv in v.items()} for k, v in r.rom_rep.items()},
        "rom_tables": {str(k): v for k, v in table.items()},
        "damping": {
            "gamma_s": d.gamma_axes,
            "zeta_target": zeta_t,
            "rest_posture_deg": np.rad2deg(r.q_rest).tolist(),
            "modes": [
                {
                    k: (v.tolist() if hasattr(v, "tolist") else v)
                    for k, v in md.items()
                    if k != "vector"
                }
                for md in d.modes
            ],
            "checks": checks,
            "peng_hz": PENG_HZ,
        },
    }


def params_out(args, model) -> Path:
    """Where the calibration goes: ``--params-out``, else ``passive_data/calibrated.json`` for
    the shipped rider and ``<stem>_passive.json`` beside any other model (never the shipped file
    for a variant)."""
    if args.params_out is not None:
        return args.params_out
    if args.model == "rider":
        return OUT_PARAMS
    return model.path.with_name(f"{model.path.stem}_passive.json")


def main(argv=None):
    args = _parse(argv)

    model = load(args.model)
    args.params_out = params_out(args, model)
    neck = ps.Neck.from_model(model.mj, model.meta, NECK_DOFS)
    rows = read_segments()
    series, _, fits, P0 = fit_shape(model, rows, args.bmin)
    zeta_t = damping_target()
    r = rom_and_tone(neck, P0, args.quick)
    d = damp(neck, r, zeta_t)
    table = rom_tables(neck, d.p, args.quick)
    step, checks = native_checks(neck, d.p, r.q_rest)
    out = result(fits, r, d, table, checks, zeta_t)
    if not args.no_write:
        args.params_out.write_text(
            json.dumps({k: out[k] for k in ("dofs", "params", "sources")}, indent=1) + "\n"
        )
        print(f"wrote {args.params_out}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "calibration.json").write_text(json.dumps(out, indent=1, default=float) + "\n")
    if not args.quick:
        from calibrate_passive_plots import plots

        plots(args.out, rows, series, neck, d.p, step)
        print(f"figures in {args.out}")
    print(json.dumps(out["params"], indent=1))


if __name__ == "__main__":
    main()
