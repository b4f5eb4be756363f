"""Issue 10: NBDL fits side by side, from their files only: the fit's own report
(``result.json``) and ``mjx-rider validate --params result.json`` (``validate/validation.json``
beside it). One Markdown table row per fit, printed:

    python experiments/nbdl_fit/compare_fits.py NAME=FIT_DIR [NAME=FIT_DIR ...]

FIT_DIR holds ``result.json`` (a ``mjx-rider fit`` output) and ``validate/validation.json``.
Columns: the objective and lead-in, the search (size, seconds), the fit's RMS and ISO on the
fitted and held-out runs, validate's mean peak and ISO per severity with the runs in the
volunteers' range, the mean time of the peak (runs in range), the head's pitch at sled onset
(relative angles do not see it), the worst activation ripple at rest or in a steady phase, and
the free parameters the search left on a bound (within 1 % of the range)."""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np


def _rows(doc: dict) -> dict:
    return {(r["case"], r["quantity"], r["params"]): r for r in doc["rows"]}


def _nbdl(doc: dict, sev: str, what: str) -> str:
    for (case, q, p), r in _rows(doc).items():
        if p == "default" and case.startswith(f"NBDL {sev} ") and q.startswith(what):
            m = re.search(r"\((\d+)/(\d+)\)", r["rating"])
            mean = str(r["value"]).split(" ")[0]
            return f"{mean} ({m.group(1)}/{m.group(2)})" if m else mean
    return "-"


def _onset(doc: dict) -> str:
    on = [v["onset_pitch_deg"] for k, v in doc["details"]["nbdl"].items()
          if k.endswith(" default")]
    return f"{np.mean(on):.1f}" if on else "-"


def _ripple(doc: dict) -> str:
    vals = [r["value"] for (c, _, p), r in _rows(doc).items()
            if c.startswith("smoothness") and p == "default"]
    return f"{max(vals):.2f}" if vals else "-"


def _at_bounds(res: dict) -> str:
    out = []
    for name, f in res["free"].items():
        lo, hi, v = float(f["lo"]), float(f["hi"]), float(f["value"])
        if f.get("log") and lo > 0:
            lo, hi, v = np.log(lo), np.log(hi), np.log(max(v, 1e-300))
        tol = 0.01 * (hi - lo)
        if v <= lo + tol:
            out.append(f"{name} lo")
        elif v >= hi - tol:
            out.append(f"{name} hi")
    return ", ".join(out) or "none"


def _objective(obj) -> str:
    if isinstance(obj, dict):
        return ",".join(f"{k}={v:g}" for k, v in obj.items())
    return str(obj)


def row(name: str, folder: Path) -> str:
    res = json.loads((folder / "result.json").read_text())
    cfg = res["config"]
    s = res["summary"]
    vpath = folder / "validate" / "validation.json"
    doc = json.loads(vpath.read_text()) if vpath.exists() else None
    size = f"{cfg.get('popsize')} x {cfg.get('generations')}" if cfg["method"] == "cmaes" \
        else str(cfg.get("steps", "-"))
    cells = [
        name, f"`{_objective(cfg['objective'])}`", f"{cfg['lead_in_s']:g}",
        f"{cfg['method']} {size}", f"{res['timings_s']['search_s']:.0f}",
        f"{s['fit']['rms_deg']:.2f} / {s['fit']['iso']:.3f}",
        f"{s['holdout']['rms_deg']:.2f} / {s['holdout']['iso']:.3f}",
    ]
    if doc is None:
        cells += ["-"] * 7
    else:
        cells += [_nbdl(doc, "8g", "head flexion peak"), _nbdl(doc, "12g", "head flexion peak"),
                  " / ".join(_nbdl(doc, sev, "time of the peak") for sev in ("8g", "12g")),
                  f"{_nbdl(doc, '8g', 'ISO')} / {_nbdl(doc, '12g', 'ISO')}", _onset(doc),
                  _ripple(doc), _at_bounds(res)]
    return "| " + " | ".join(cells) + " |"


HEADER = ("| fit | objective | lead-in s | search | search s | fitted RMS deg / ISO | held-out "
          "RMS deg / ISO | validate peak 8 g (runs in range) | peak 12 g | peak time 8 g / 12 g "
          "(ms, runs in range) | validate ISO 8 g / 12 g | head pitch at onset (deg) | worst "
          "ripple (p-p) | on a bound |\n" + "|---" * 14 + "|")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fits", nargs="+", metavar="NAME=FIT_DIR")
    a = ap.parse_args(argv)
    print(HEADER)
    for spec in a.fits:
        name, _, folder = spec.partition("=")
        if not folder:
            raise SystemExit(f"{spec!r}: give NAME=FIT_DIR")
        folder = Path(folder)
        if not (folder / "result.json").exists():
            raise SystemExit(f"{folder}/result.json: no such file (a `mjx-rider fit` output)")
        print(row(name, folder))
    return 0


if __name__ == "__main__":
    sys.exit(main())
