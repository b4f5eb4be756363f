"""NBDL ratings of ``mjx-rider validate`` split into the fit's fitted and held-out runs.

    python experiments/nbdl_fit/split_iso.py FIT_RESULT.json VALIDATION.json [VALIDATION.json ...]

``FIT_RESULT.json`` (a ``mjx-rider fit`` result) says which runs were fitted and which held out
(``trials[].role``); each ``validation.json`` (``mjx-rider validate``) holds every NBDL run's ISO/TS
18571 rating, peak and RMS (``details.nbdl``, the ``default`` rows: the parameters validated;
``--rows fitted``: the ``fitted`` rows, validate's ``--fitted`` set).
Prints, per file, severity and role, the number of runs and their mean ISO, peak and RMS, and the
mean ISO of all held-out runs. A run of the validation that the fit does not list is an error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def _entry(path: Path, *keys: str, what: str):
    """``path``'s JSON at ``keys``, or a clear stop when the file is not ``what``."""
    d = json.loads(path.read_text())
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            raise SystemExit(f"{path}: no {'.'.join(keys)} entry: not {what} (the arguments are "
                             "FIT_RESULT.json, then VALIDATION.json ...)")
        d = d[k]
    return d


def roles(fit_result: Path) -> dict[str, str]:
    trials = _entry(fit_result, "trials", what="a mjx-rider fit result")
    return {t["name"]: t["role"] for t in trials}


def split(validation: Path, role_of: dict[str, str], rows: str = "default") -> list[dict]:
    """Per severity and role, the mean rating of the validation's ``rows`` (``default``: the
    parameters validated; ``fitted``: the ``--fitted`` set's rows)."""
    nbdl = _entry(validation, "details", "nbdl", what="a mjx-rider validate validation.json")
    runs = {k.rsplit(" ", 1)[0]: v for k, v in nbdl.items() if k.endswith(f" {rows}")}
    if not runs:
        raise SystemExit(f"{validation}: no NBDL rows '{rows}' (validate's --fitted rows are "
                         "'fitted', its --params rows 'default')")
    unknown = sorted(set(runs) - set(role_of))
    if unknown:
        raise SystemExit(f"{validation}: runs {unknown} are not in the fit's trials")
    rows = []
    for sev in sorted({v["severity"] for v in runs.values()}, key=lambda s: float(s[:-1])):
        for role in sorted({role_of[k] for k in runs}):
            sel = [v for k, v in runs.items() if v["severity"] == sev and role_of[k] == role]
            if sel:
                rows.append({"severity": sev, "role": role, "runs": len(sel),
                             "iso": float(np.mean([v["iso18571"] for v in sel])),
                             "peak_deg": float(np.mean([v["peak_deg"] for v in sel])),
                             "rms_deg": float(np.mean([v["rms_deg"] for v in sel]))})
    held = [v["iso18571"] for k, v in runs.items() if role_of[k] != "fit"]
    rows.append({"severity": "all", "role": "held out", "runs": len(held),
                 "iso": float(np.mean(held)) if held else float("nan")})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fit_result", type=Path)
    ap.add_argument("validation", type=Path, nargs="+")
    ap.add_argument("--rows", choices=("default", "fitted"), default="default",
                    help="which rows of each validation: 'default' (the --params set, the "
                         "default) or 'fitted' (the --fitted set)")
    a = ap.parse_args(argv)
    role_of = roles(a.fit_result)
    for v in a.validation:
        print(f"{v}:")
        for r in split(v, role_of, a.rows):
            extra = (f" peak {r['peak_deg']:6.1f} deg  RMS {r['rms_deg']:5.1f} deg"
                     if "peak_deg" in r else "")
            head = f"  {r['severity']:>4s} {r['role']:9s} {r['runs']:2d} runs"
            print(f"{head}  ISO {r['iso']:.3f}{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
