"""Issue 10: where each fitted head starts. The absolute head pitch of `mjx-rider simulate` runs of
one NBDL trial (lead-in included) beside the volunteer's, whose angles are zeroed at sled onset
(the volunteers sat upright). A fit compared on changes from onset (`--relative-angles`, validate)
cannot see a head that leans before the sled moves; this figure shows it.

    mjx-rider simulate --scenario experiments/data/nbdl/nbdl_8g_frontal_1587.csv --no-compare \\
        --params FIT/result.json --out SIM_DIR          (once per fit)
    python experiments/nbdl_fit/onset_figure.py \\
        --trial experiments/data/nbdl/nbdl_8g_frontal_1587.csv \\
        NAME=SIM_DIR [NAME=SIM_DIR ...] --out onset.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sims", nargs="+", metavar="NAME=SIM_DIR",
                    help="a `mjx-rider simulate` output folder (its active.npz) per fit")
    ap.add_argument("--trial", required=True, type=Path, help="the NBDL trial CSV simulated")
    ap.add_argument("--out", required=True, type=Path, help="the PNG to write")
    a = ap.parse_args(argv)
    from mjx_rider.motion_formats import load_t1_motion
    from mjx_rider.plots import agg

    plt = agg()
    trial = load_t1_motion(a.trial).columns  # bad input: an InputError naming file and column
    if "head_pitch_deg" not in trial:
        raise SystemExit(f"{a.trial}: no head_pitch_deg column (the volunteer's head pitch)")
    fig, ax = plt.subplots(figsize=(8, 4.2))
    t_v = trial["time_s"] - trial["time_s"][0]
    ax.plot(t_v, trial["head_pitch_deg"], "k-", lw=2.2, label="volunteer (zeroed at onset)")
    for spec in a.sims:
        name, _, folder = spec.partition("=")
        path = Path(folder) / "active.npz"
        if not folder or not path.exists():
            raise SystemExit(f"{spec!r}: give NAME=SIM_DIR with SIM_DIR/active.npz")
        sim = np.load(path)
        t, pitch = sim["time_s"], sim["head_pitch_deg"]
        keep = t <= t_v[-1]
        onset = float(np.interp(0.0, t, pitch))
        ax.plot(t[keep], pitch[keep], lw=1.4, label=f"{name} (at onset {onset:.1f} deg)")
    ax.axvline(0.0, color="0.5", lw=0.8, ls="--")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("time from sled onset (s); the lead-in before it")
    ax.set_ylabel("head pitch (deg), + flexion, absolute")
    ax.set_title(f"{a.trial.stem}: where each fitted head starts", fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    plt.close(fig)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
