"""Recorded end-to-end results that a refactor must reproduce (issue: "behaviour unchanged").

Three small runs through the command line, the interface users script against:

* ``simulate``: the paper's sled, its first 1.6 s (1 s lead-in + 0.6 s at +1.7 g), active and
  passive: the recorded head, T1 and joint angles and the group activations (NPZ arrays);
* ``tune --method cmaes``: 4 x 2 CMA-ES on 1.2 s of the 0.4 g braking sled against a fixed ZN
  baseline (``experiments/results/tune_vs_zn/zn.json``, so no ZN sweep runs): the tuned
  parameters and the losses;
* ``fit --method cmaes``: 4 x 2 CMA-ES of flexor kp and the delay to the example trial
  (``experiments/data/trial_example.csv``): fitted parameters, loss, RMS and ISO per trial.

All in float64 on the CPU (``--x64``), so a pure refactor reproduces them to ~1e-9.
``python tests/golden/cases.py --write`` re-records ``golden.json`` (do that only for a change
that is *meant* to change the physics, and say so in the commit); ``tests/test_golden.py``
compares.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from mjx_rider.model import NECK_DOFS

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
GOLDEN = HERE / "golden.json"
ZN = ROOT / "experiments" / "results" / "tune_vs_zn" / "zn.json"
TRIAL = ROOT / "experiments" / "data" / "trial_example.csv"
SIM_KEYS = ("head", "t1", "neck_angles", "activation", "activation_side")
FIT_SPEC = {
    "free": [
        {"name": "flexor.kp", "lo": 0.5, "hi": 50.0, "log": True},
        {"name": "delay", "lo": 0.0, "hi": 0.06},
    ]
}


def _cli(args: list[str]) -> None:
    from tuning import cli

    rc = cli.main(["--x64", *args])
    if rc != 0:
        raise RuntimeError(f"mjx-rider {' '.join(args)} exited {rc}")


def run_simulate(tmp: Path) -> dict:
    out = tmp / "simulate"
    _cli(["simulate", "--scenario", "sled", "--duration", "1.6", "--out", str(out)])
    res = {}
    for name in ("active", "passive"):
        with np.load(out / f"{name}.npz") as z:
            res[name] = {k: _sim_array(z, k).tolist() for k in SIM_KEYS}
            res[name]["time_s"] = np.asarray(z["time_s"]).tolist()
    return res


# The NPZ holds the output table's columns (mjx_rider.series) since the outputs fix; the
# recording stored whole Outputs fields: rebuild those from the columns.
_COLUMNS = {
    "head": ("head_pitch_deg", "head_roll_deg", "head_yaw_deg"),
    "t1": ("t1_pitch_deg", "t1_roll_deg"),
    "neck_angles": tuple(f"joint_{d}_deg" for d in NECK_DOFS),
    "activation": tuple(f"act_{g}" for g in ("flexor", "extensor", "roll_flex", "roll_ext",
                                             "yaw")),
    "activation_side": ("act_roll_left", "act_roll_right"),
}


def _sim_array(z, key: str) -> np.ndarray:
    if key in z:
        return np.asarray(z[key])
    return np.stack([np.asarray(z[c]) for c in _COLUMNS[key]], 1)


def run_tune(tmp: Path) -> dict:
    out = tmp / "tune"
    _cli(["tune", "--method", "cmaes", "--scenarios", "braking_0.4g", "--duration", "1.2",
          "--zn", str(ZN), "--popsize", "4", "--generations", "2", "--seed", "0",
          "--no-plots", "--no-progress", "--out", str(out)])
    r = json.loads((out / "result.json").read_text())
    return {"params": r["params"], "loss": r["loss"], "zn_loss": r["zn_loss"],
            "search_best_loss": r["search_best_loss"]}


def run_fit(tmp: Path) -> dict:
    out = tmp / "fit"
    spec = tmp / "fit_spec.json"
    spec.write_text(json.dumps(FIT_SPEC))
    _cli(["fit", "--trials", str(TRIAL), "--method", "cmaes", "--spec", str(spec),
          "--popsize", "4", "--generations", "2", "--lead-in", "0.5", "--seed", "0",
          "--no-plots", "--no-progress", "--out", str(out)])
    r = json.loads((out / "result.json").read_text())
    return {"params": r["params"], "loss_deg": r["loss_deg"],
            "free": {k: v["value"] for k, v in r["free"].items()},
            "trials": [{"name": t["name"], "rms_deg": t["rms_deg"], "iso": t["iso"]}
                       for t in r["trials"]]}


CASES = {"simulate": run_simulate, "tune": run_tune, "fit": run_fit}


def run_all(tmp: Path) -> dict:
    return {name: f(tmp) for name, f in CASES.items()}


if __name__ == "__main__":
    if "--write" not in sys.argv:
        sys.exit("usage: python tests/golden/cases.py --write   (re-records golden.json)")
    import jax

    jax.config.update("jax_enable_x64", True)
    with tempfile.TemporaryDirectory() as d:
        res = run_all(Path(d))
    GOLDEN.write_text(json.dumps(res, indent=0) + "\n")
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1e3:.0f} kB)")
