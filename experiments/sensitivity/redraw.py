"""Redraw a Sobol' study's figure from its ``indices.json`` alone (a study whose figure did not
come back from a device call, e.g. issue 11's GPU run): the S1/ST bars with their bootstrap
intervals, drawn by the function the command uses.

    python experiments/sensitivity/redraw.py STUDY_DIR        (writes STUDY_DIR/sobol.png)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tuning import sensitivity_plots as splots


def redraw(study: Path) -> Path:
    d = json.loads((study / "indices.json").read_text())
    params, outputs = list(d["params"]), list(d["outputs"])
    if d["method"] != "sobol":
        raise SystemExit(f"{study / 'indices.json'}: method {d['method']!r}; only sobol redraws")
    keys = ("S1", "S1_conf", "ST", "ST_conf")
    indices = {}
    for o in outputs:
        rows = {r["parameter"]: r for r in d["rows"] if r["output"] == o}
        full = {k: np.array([float(rows[p].get(k, np.nan)) if rows[p].get(k) is not None
                             else np.nan for p in params]) for k in keys}
        indices[o] = {"full": full, "flag": d["failures"].get(o, {}).get("flag", "")}
    title = f"{d['method']} sensitivity, {d['rollouts']} parameter sets"
    return splots.sobol_bars(study / "sobol.png", outputs, params, indices, title)


if __name__ == "__main__":
    for arg in sys.argv[1:] or ["."]:
        print(redraw(Path(arg)))
