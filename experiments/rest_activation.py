"""What the neck's muscles do at rest, and why (issue 10: "smooth, physiological activation").

Each parameter set stands still for ``--duration`` s (the vehicle at rest, ``standstill``), as
every scenario's lead-in does. For each: the group activations held at the end, their peak to
peak in three windows (the last 0.5 s of a 1 s lead-in, as ``mjx-rider validate`` rates "at rest
before", then 2.5-3 s and the last 0.5 s), what they are 1 s and 2 s in (the lead-ins of the
paper's scenarios and of the NBDL fit), and the head's pitch. Two what-ifs per set, neither
fitted nor adopted: ``feedback = 0`` (the reflex off: where the passive neck and the groups'
baseline co-contraction put the head) and ``antiwindup = 0`` (the PIDs' back-calculation off).

    python experiments/rest_activation.py [--duration 6] [--out table.md]
        [--model FILE.xml] [--params LABEL=result.json ...]

``--params`` replaces the built-in sets by the named ones (a fit's or tune's ``result.json``);
``--model`` runs another MJCF (e.g. ``neck_structure_whatif.py --write-model``'s lower hinge).

Float64 on the CPU, 1 ms records, one world at a time.
"""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from mjx_rider import params as rp  # noqa: E402
from mjx_rider import rollout  # noqa: E402
from mjx_rider import scenarios as sc  # noqa: E402
from mjx_rider.model import GROUPS, load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FITS = ROOT / "experiments" / "results" / "nbdl_fit"
SETS = {  # label -> the folder of a fit's or tune's result.json (None: default_params())
    "default_params() (paper PIDs)": None,
    "NBDL fit (its own reflex, delay 25 ms)": FITS / "gpu_2026-12-24_rest" / "fit_cmaes",
    "physio tune": FITS / "gpu_2026-12-24_rest" / "tune_physio",
    # the fit before the shared pitch integrator, now run with it (it rested at 0.905 / 0.353)
    "previous NBDL fit (cpu_cmaes_12x50_chin_implicit)": FITS / "cpu_cmaes_12x50_chin_implicit",
    "previous defaults' PIDs (cpu_tune_paper_12x15_chin_refit)":
        FITS / "cpu_tune_paper_12x15_chin_refit",
    # nineteenth session: the NBDL fit with the peak-time term and the force-velocity curve
    # free, and the paper's PIDs and the two options tuned on its neck
    "NBDL fit, peak time weighed (gpu_2026-12-24_ptime)":
        FITS / "gpu_2026-12-24_ptime" / "chinfv_peak_lead2_onset_rest_ptime" / "fit_cmaes",
    "its paper tune": FITS / "gpu_2026-12-24_ptime" / "tunes" / "tune-paper",
    "its physio tune": FITS / "gpu_2026-12-24_ptime" / "tunes" / "tune-physio",
    "its recruit tune": FITS / "gpu_2026-12-24_ptime" / "tunes" / "tune-recruit",
    "NBDL fit with the reflex boost (gpu_2026-12-24_ptime)":
        FITS / "gpu_2026-12-24_ptime" / "chinfvb_peak_lead2_onset_rest_ptime" / "fit_cmaes",
}
WINDOWS = ((0.5, 1.0), (2.5, 3.0))  # s, besides the last 0.5 s


def load_sets(named: list[str] | None = None) -> dict:
    """The built-in ``SETS``, or the ``LABEL=FILE`` pairs of ``named`` (``rp.load_named``)."""
    if named:
        return rp.load_named(named)
    out = {}
    for label, folder in SETS.items():
        path = None if folder is None else folder / "result.json"
        if path is None:
            out[label] = rp.default_params()
        elif path.exists():
            out[label] = rp.load(path)
    return out


def rest_rows(model, sets: dict, duration: float) -> list[dict]:
    mx = rollout.put_model(model)
    ro = rollout.make_rollout(model, rollout.Settings(record_every=1))
    run = jax.jit(lambda p, drive: ro(mx, p, drive))
    scen = sc.standstill(model.dt, duration=duration)
    rows = []
    for label, p in sets.items():
        for what, q in (
            ("as fitted", p),
            ("feedback = 0", p._replace(feedback=jax.numpy.zeros_like(p.feedback))),
            ("antiwindup = 0", p._replace(antiwindup=jax.numpy.zeros_like(p.antiwindup))),
        ):
            r = run(q, scen.drive())
            t, a = np.asarray(r.out.t), np.asarray(r.out.activation)
            pitch = np.asarray(r.out.head)[:, 0]
            end = t >= duration - 0.5
            spans = [(lo, hi) for lo, hi in WINDOWS if hi <= duration]
            spans.append((duration - 0.5, duration))
            pp = [float(np.ptp(a[(t >= lo) & (t < hi)], axis=0).max()) for lo, hi in spans]
            at = {s: a[min(np.searchsorted(t, s), len(t) - 1)] for s in (1.0, 2.0)}
            rows.append(dict(set=label, what=what, status=rollout.status_names(r.status)[0],
                             held=a[end].mean(0), pp=pp, spans=spans, at=at,
                             pitch=float(pitch[end].mean())))
    return rows


def table(rows: list[dict]) -> str:
    spans = rows[0]["spans"]
    head = ["set", "case", "status", "head pitch at the end (deg, + down)",
            *[f"worst p-p {lo:g}-{hi:g} s" for lo, hi in spans],
            *[f"{g} at the end" for g in GROUPS], "flexor / extensor at 1 s", "at 2 s"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["set"], r["what"], r["status"], f"{r['pitch']:+.2f}",
                 *[f"{v:.3f}" for v in r["pp"]], *[f"{v:.3f}" for v in r["held"]],
                 f"{r['at'][1.0][0]:.3f} / {r['at'][1.0][1]:.3f}",
                 f"{r['at'][2.0][0]:.3f} / {r['at'][2.0][1]:.3f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=6.0, help="seconds at rest (>= 1)")
    ap.add_argument("--out", type=Path, default=None, help="write the table here (Markdown)")
    ap.add_argument("--model", default=None, help="an MJCF file instead of the shipped rider")
    ap.add_argument("--params", nargs="+", default=None, metavar="LABEL=FILE",
                    help="the sets to run instead of the built-in ones")
    a = ap.parse_args(argv)
    if not a.duration >= 1.0:
        ap.error(f"--duration {a.duration:g}: must be at least 1 s")
    t0 = time.perf_counter()
    sets = load_sets(a.params)
    model = load(a.model) if a.model else load()
    rows = rest_rows(model, sets, a.duration)
    extra = (f" --model {shlex.quote(a.model)}" if a.model else "") + (
        " --params " + " ".join(map(shlex.quote, a.params)) if a.params else "")
    text = (f"Rest activation, {a.duration:g} s standstill, float64 CPU, "
            f"{time.perf_counter() - t0:.0f} s (`python experiments/rest_activation.py "
            f"--duration {a.duration:g}{extra}`)\n\n" + table(rows) + "\n")
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
