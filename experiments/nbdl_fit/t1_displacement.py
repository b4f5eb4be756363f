"""Convert the NBDL calibration runs' T1 displacement channels (8 g and 12 g) from the ARCGen
source into ``experiments/data/nbdl/displacement/``.

The trial CSVs of ``experiments/data/nbdl/`` (copies of ``../shared/data/nbdl/``) carry the
head's x / z displacement, but not T1's. The source has both as separate channels
(``T1 XDisp``, ``T1 ZDisp``, ``Head XDisp``, ``Head ZDisp``, mm, on one time base), so the
head's displacement relative to T1 is their difference (``head_translation.py``). This script
reads the source's ``.mat`` files from a git copy of IMMC-UWaterloo/ARCGen at commit d82b2db5
(the commit SOURCE.md names), checks that its head channels equal the trial CSVs' (they must:
the same source), and writes one CSV per severity: ``time_s`` and, per run,
``t1_x_disp_mm_<run>``, ``t1_z_disp_mm_<run>``. The NBDL 15 g folder is not read.

    python experiments/nbdl_fit/t1_displacement.py --arcgen-git /path/to/ARCGen/.git

(``git`` must be on the path; the mirror need not have a work tree.)
"""

from __future__ import annotations

import argparse
import io
import subprocess
from pathlib import Path

import numpy as np
import scipy.io

from mjx_rider import motion_formats

COMMIT = "d82b2db5"
SEVERITIES = ("8g", "12g")
DATA = Path(__file__).resolve().parents[1] / "data" / "nbdl"


def _curves(git: Path, sev: str, channel: str) -> dict[str, np.ndarray]:
    """{run: (n, 2) [time ms, value]} of one source channel."""
    if sev not in SEVERITIES:
        raise SystemExit(f"{sev}: only the calibration severities {SEVERITIES} are read")
    path = f"TestCases/NBDL {sev} Frontal/NBDL {sev} Frontal - {channel}.mat"
    blob = subprocess.run(["git", f"--git-dir={git}", "show", f"{COMMIT}:{path}"],
                          capture_output=True, check=True).stdout
    rc = scipy.io.loadmat(io.BytesIO(blob), squeeze_me=True, struct_as_record=False)
    return {str(r.specId): np.asarray(r.data, float) for r in rc["responseCurves"]}


def _trial(sev: str, run: str) -> dict:
    """The trial CSV's columns (the project's own reader)."""
    return motion_formats.load_t1_motion(DATA / f"nbdl_{sev}_frontal_{run}.csv").columns


def convert(git: Path, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for sev in SEVERITIES:
        tx, tz = _curves(git, sev, "T1 XDisp"), _curves(git, sev, "T1 ZDisp")
        hx, hz = _curves(git, sev, "Head XDisp"), _curves(git, sev, "Head ZDisp")
        runs = sorted(tx)
        t_ms = tx[runs[0]][:, 0]
        cols, names = [t_ms / 1e3], ["time_s"]
        for run in runs:
            for c in (tx, tz, hx, hz):
                if not np.array_equal(c[run][:, 0], t_ms):
                    raise SystemExit(f"{sev} run {run}: channels on different time bases")
            trial = _trial(sev, run)
            for key, src in (("head_x_disp_mm", hx), ("head_z_disp_mm", hz)):
                n = min(len(trial[key]), len(t_ms))
                err = np.max(np.abs(trial[key][:n] - src[run][:n, 1]))
                if err > 1e-3:
                    raise SystemExit(f"{sev} run {run}: {key} differs from the source by {err} mm")
            cols += [tx[run][:, 1], tz[run][:, 1]]
            names += [f"t1_x_disp_mm_{run}", f"t1_z_disp_mm_{run}"]
        path = out / f"nbdl_{sev}_t1_displacement.csv"
        header = (f"# NBDL {sev} frontal, T1 x / z displacement (mm) as the source gives it, "
                  f"beside its head x / z displacement (the trial CSVs' head_x_disp_mm, "
                  f"head_z_disp_mm)\n"
                  f"# source: IMMC-UWaterloo/ARCGen @{COMMIT} TestCases/NBDL {sev} Frontal/ "
                  f"'NBDL {sev} Frontal - T1 XDisp.mat', '... T1 ZDisp.mat' (GPL-3.0, NOTICE.md)\n"
                  f"# written by experiments/nbdl_fit/t1_displacement.py\n")
        body = io.StringIO()
        np.savetxt(body, np.column_stack(cols), delimiter=",", fmt="%.6g",
                   header=",".join(names), comments="")
        path.write_text(header + body.getvalue())
        written.append(path)
    return written


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arcgen-git", type=Path, required=True,
                    help="git directory of a copy of IMMC-UWaterloo/ARCGen holding commit "
                         f"{COMMIT}")
    ap.add_argument("--out", type=Path, default=DATA / "displacement")
    a = ap.parse_args(argv)
    for p in convert(a.arcgen_git, a.out):
        print(p)


if __name__ == "__main__":
    main()
