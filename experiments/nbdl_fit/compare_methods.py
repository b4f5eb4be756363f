"""CMA-ES against gradient descent on the same NBDL fit: best loss against wall time, and the
fitted / held-out ratings of each result (issue 10, item 1).

    python experiments/nbdl_fit/compare_methods.py FIT_DIR [FIT_DIR ...] --out DIR

Each ``FIT_DIR`` is a ``mjx-rider fit`` folder (``result.json``, ``search/history.csv`` or
``history.csv``). Writes ``DIR/methods.md`` (one row per fit) and ``DIR/methods.png`` (best loss
so far against search wall time, compile included, as the history records it).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def _history(fit_dir: Path) -> list[dict]:
    for p in (fit_dir / "search" / "history.csv", fit_dir / "history.csv"):
        if p.is_file():
            with open(p, newline="") as f:
                return list(csv.DictReader(f))
    raise SystemExit(f"{fit_dir}: no search/history.csv or history.csv (is it a fit folder?)")


def summarise(fit_dir: Path) -> dict:
    """One row: method, size, losses, ratings, wall times of the fit in ``fit_dir``."""
    res_path = fit_dir / "result.json"
    if not res_path.is_file():
        raise SystemExit(f"{fit_dir}: no result.json (an unfinished fit: resume it first)")
    res = json.loads(res_path.read_text())
    hist = _history(fit_dir)
    cfg = res["config"]["fit"] if "fit" in res.get("config", {}) else res.get("config", {})
    first = float(hist[0]["best_so_far"])
    return {
        "dir": str(fit_dir),
        "method": res["method"],
        "size": (f"{cfg.get('popsize')} x {cfg.get('generations')}" if res["method"] == "cmaes"
                 else f"{len(hist)} steps, lr {cfg.get('lr')}"),
        "first_loss": first,
        "best_loss": float(hist[-1]["best_so_far"]),
        "search_s": float(res["timings_s"]["search_s"]),
        "fit_iso": res["summary"]["fit"]["iso"],
        "holdout_iso": res["summary"]["holdout"]["iso"],
        "holdout_rms_deg": res["summary"]["holdout"]["rms_deg"],
        "curve": [(float(h["elapsed_s"]), float(h["best_so_far"])) for h in hist],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fits", nargs="+", type=Path, help="mjx-rider fit folders")
    ap.add_argument("--out", type=Path, required=True, help="folder for methods.md / .png")
    a = ap.parse_args(argv)
    rows = [summarise(d) for d in a.fits]
    a.out.mkdir(parents=True, exist_ok=True)
    md = ["| fit | method | size | loss at the start | best loss | search wall s | ISO fitted | "
          "ISO held out | RMS held out (deg) |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| `{r['dir']}` | {r['method']} | {r['size']} | {r['first_loss']:.2f} | "
                  f"{r['best_loss']:.2f} | {r['search_s']:.0f} | {r['fit_iso']:.3f} | "
                  f"{r['holdout_iso']:.3f} | {r['holdout_rms_deg']:.1f} |")
    text = "\n".join(md)
    print(text)
    (a.out / "methods.md").write_text(text + "\n")
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for r in rows:
        t, y = zip(*r["curve"], strict=True)
        ax.plot(t, y, marker=".", label=f"{r['method']} ({r['size']})")
    ax.set_xlabel("search wall time (s, compile included)")
    ax.set_ylabel("best loss so far")
    ax.set_title("NBDL fit: CMA-ES vs gradient, same start, same loss")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(a.out / "methods.png", dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
