"""How smooth is a rollout in its parameters on this device? The noise floor of secant Jacobians.

The identifiability study's information-matrix errors came out 18-165x smaller on an H100 than
on the CPU for the same trial, code and float32 dtype (experiments/README.md, *Levenberg-Marquardt
beside CMA-ES and Adam*). Smaller errors from the same data mean a larger ``J^T J``: secants that
carry noise, not signal. Two suspects on the GPU are
* TF32: JAX computes float32 dot products on recent NVIDIA cards with 10-bit mantissas unless
  ``jax_default_matmul_precision`` says otherwise (``--precision highest``);
* atomics: scatter-adds summed in a different order per world give each world its own rounding.

This script measures both on the test's smooth trial (a 0.6 g sled step of 0.5 s after a 0.3 s
lead-in, flexor kp 5, ki 14, delay 30 ms, tau_d 5 ms, head pitch on a 2 ms base):

1. **replicas**: the same parameter set ``--copies`` times in one batch; the largest difference
   of head pitch between copies (deg; 0 on a deterministic device);
2. **secants**: per free coordinate (kp, ki, delay in the spec's z), the central secant of head
   pitch for steps ``h = w / 2^k``; its relative distance from the widest one
   (``||J_h - J_w|| / ||J_w||``). Smooth outputs give O(h^2) distances that shrink with h;
   noise gives distances that grow as h shrinks (noise / h);
3. ``--save FILE.npz`` keeps the head pitch at the truth; ``--compare A.npz ...`` (run it on the
   CPU with ``JAX_ENABLE_X64=1``) prints each file's largest difference from this run's pitch.

    python benchmarks/precision_probe.py [--precision default|highest] [--copies 8]
        [--save OUT.npz] [--compare A.npz ...] [--results benchmarks/results]

Each run prints its table and appends it, with the device, precision, dtype, date and command,
to ``<results>/precision_probe.md``.
"""

from __future__ import annotations

import argparse
import datetime
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--precision", default="default",
                    help="jax_default_matmul_precision for this run (default: JAX's own)")
    ap.add_argument("--copies", type=int, default=8)
    ap.add_argument("--width", type=float, default=0.04, help="widest secant step w (z units)")
    ap.add_argument("--levels", type=int, default=6, help="steps w, w/2, ... (this many)")
    ap.add_argument("--save", default=None, metavar="OUT.npz")
    ap.add_argument("--compare", nargs="*", default=[], metavar="A.npz")
    ap.add_argument("--results", default=str(HERE / "results"))
    return ap.parse_args(argv)


def setup():
    """(model, batch of the one trial, spec of kp, ki, delay, truth z): the identifiability
    study's ``smooth`` case (experiments/identifiability.py), with its 5 ms derivative filter."""
    sys.path.insert(0, str(HERE.parent / "experiments"))
    import identifiability as ident

    from mjx_rider import model as M
    from mjx_rider import rollout
    from mjx_rider.batch import make_batch
    from tuning.spec import ParamSpec

    model = M.load("rider")
    truth = ident.truth_params(0.005, "smooth")
    ((_, scen, _, _),) = ident.scenarios(model.dt, "smooth")
    batch = make_batch(model, [scen], rollout.Settings(record_every=2))
    spec = ParamSpec(ident.free_entries("smooth"), base=truth)
    z0 = np.asarray(spec.z_of_values(spec.values(truth)), np.float64)
    return model, batch, spec, z0


def pitch(batch, spec, zs) -> tuple[np.ndarray, np.ndarray]:
    """Head pitch (K, n) of each row of ``zs`` in one batched call, and the statuses (K,)."""
    import jax
    import jax.numpy as jnp

    zs = jnp.asarray(np.asarray(zs).astype(jnp.zeros(()).dtype))
    res = batch.run(jax.vmap(spec.to_params)(zs), progress=False, chunk_size=zs.shape[0])
    n = batch.infos[0].n_rec
    return np.asarray(res.values.head)[:, 0, :n, 0].astype(np.float64), res.status[:, 0]


def secant_rows(batch, spec, z0, width: float, levels: int):
    """Per coordinate: ``(name, [(h, rel. distance from J_w)])`` from one batched call."""
    steps = width / 2.0 ** np.arange(levels)
    pts = []
    for j in range(spec.dim):
        for h in steps:
            e = np.zeros(spec.dim)
            e[j] = h
            pts += [z0 + e, z0 - e]
    p, status = pitch(batch, spec, np.array(pts))
    out = []
    k = 0
    for j in range(spec.dim):
        Js = []
        for h in steps:
            Js.append((p[k] - p[k + 1]) / (2 * h))
            k += 2
        ref = np.linalg.norm(Js[0])
        out.append((spec.names[j], [(float(h), float(np.linalg.norm(J - Js[0]) / ref))
                                    for h, J in zip(steps, Js, strict=True)]))
    return out, int((status != 0).sum())


def main(argv=None) -> int:
    a = _parse(argv)
    import jax

    if a.precision != "default":
        jax.config.update("jax_default_matmul_precision", a.precision)
    dev = jax.devices()[0]
    dtype = str(jax.numpy.zeros(()).dtype)
    _, batch, spec, z0 = setup()
    t0 = time.perf_counter()
    reps, st = pitch(batch, spec, np.tile(z0, (a.copies, 1)))
    spread = float(np.max(np.abs(reps - reps[0])))
    rows, failed = secant_rows(batch, spec, z0, a.width, a.levels)
    wall = time.perf_counter() - t0
    lines = [
        f"## {datetime.date.today()} {dev.platform}:{getattr(dev, 'device_kind', dev)} "
        f"({platform.node()}), {dtype}, matmul precision {a.precision}",
        "",
        f"Command: `python benchmarks/precision_probe.py {' '.join(sys.argv[1:])}`; "
        f"jax {jax.__version__}; {wall:.1f} s with compiles; failed worlds "
        f"{failed + int((st != 0).sum())}.",
        "",
        f"- replicas: {a.copies} copies of the truth in one batch, largest pitch difference "
        f"**{spread:.3g} deg** (peak pitch {np.max(np.abs(reps[0])):.2f} deg)",
        "",
        "| coordinate | " + " | ".join(f"h = {h:.4g}" for h, _ in rows[0][1]) + " |",
        "|---|" + "---|" * len(rows[0][1]),
    ]
    for name, vals in rows:
        lines.append(f"| {name} | " + " | ".join(f"{d:.2e}" for _, d in vals) + " |")
    lines.append("")
    lines.append("Cells: `||J_h - J_w|| / ||J_w||` of the head pitch's central secant (w the "
                 "first column). Smooth: shrinking with h; noise: growing as h shrinks.")
    for f in a.compare:
        other = np.load(f)["pitch"]
        n = min(len(other), reps.shape[1])
        lines.append(f"- vs `{Path(f).name}`: largest pitch difference "
                     f"{np.max(np.abs(other[:n] - reps[0, :n])):.3g} deg over {n} samples")
    lines.append("")
    text = "\n".join(lines)
    print(text)
    if a.save:
        np.savez(a.save, pitch=reps[0], device=str(dev), precision=a.precision, dtype=dtype)
    res = Path(a.results)
    res.mkdir(parents=True, exist_ok=True)
    with open(res / "precision_probe.md", "a") as fh:
        fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    raise SystemExit(main())
