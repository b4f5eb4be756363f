"""experiments/nbdl_fit/split_iso.py: the NBDL ratings of a validation split by the fit's roles,
against numpy means of synthetic ratings; arguments in the wrong order stop with a message that
names the file, not a KeyError."""

import json

import numpy as np
import pytest
from _helpers import load_experiment


def _files(tmp_path, seed=0):
    rng = np.random.default_rng(seed)
    runs = [(f"nbdl_{s}_frontal_{i}", s) for s in ("8g", "12g") for i in range(4)]
    role = {n: ("holdout" if k % 4 == 3 else "fit") for k, (n, _) in enumerate(runs)}
    nbdl = {}
    for n, s in runs:
        for which in ("default", "passive", "fitted"):  # only the chosen rows count
            nbdl[f"{n} {which}"] = {"severity": s, "iso18571": float(rng.uniform(0.5, 0.9)),
                                    "peak_deg": float(rng.uniform(60, 90)),
                                    "rms_deg": float(rng.uniform(5, 15))}
    fit = tmp_path / "result.json"
    fit.write_text(json.dumps({"trials": [{"name": n, "role": role[n]} for n, _ in runs]}))
    val = tmp_path / "validation.json"
    val.write_text(json.dumps({"details": {"nbdl": nbdl}}))
    return fit, val, nbdl, role


def test_split_iso_means_by_severity_and_role(tmp_path):
    mod = load_experiment("nbdl_fit/split_iso")
    fit, val, nbdl, role = _files(tmp_path)
    rows = mod.split(val, mod.roles(fit))
    got = {(r["severity"], r["role"]): r for r in rows}
    for sev in ("8g", "12g"):
        for rl in ("fit", "holdout"):
            sel = [v for k, v in nbdl.items() if k.endswith(" default")
                   and v["severity"] == sev and role[k.rsplit(" ", 1)[0]] == rl]
            r = got[(sev, rl)]
            assert r["runs"] == len(sel) == (3 if rl == "fit" else 1)
            np.testing.assert_allclose(r["iso"], np.mean([v["iso18571"] for v in sel]))
            np.testing.assert_allclose(r["peak_deg"], np.mean([v["peak_deg"] for v in sel]))
    held = [v["iso18571"] for k, v in nbdl.items()
            if k.endswith(" default") and role[k.rsplit(" ", 1)[0]] == "holdout"]
    np.testing.assert_allclose(got[("all", "held out")]["iso"], np.mean(held))


def test_split_iso_names_the_file_when_the_arguments_are_swapped(tmp_path):
    mod = load_experiment("nbdl_fit/split_iso")
    fit, val, _, _ = _files(tmp_path)
    with pytest.raises(SystemExit, match=r"validation\.json: no trials entry"):
        mod.main([str(val), str(fit)])
    with pytest.raises(SystemExit, match=r"result\.json: no details\.nbdl entry"):
        mod.split(fit, mod.roles(fit))


def test_split_iso_rates_the_fitted_rows_when_asked(tmp_path):
    mod = load_experiment("nbdl_fit/split_iso")
    fit, val, nbdl, role = _files(tmp_path, seed=1)
    rows = mod.split(val, mod.roles(fit), "fitted")
    held = [v["iso18571"] for k, v in nbdl.items()
            if k.endswith(" fitted") and role[k.rsplit(" ", 1)[0]] == "holdout"]
    np.testing.assert_allclose(rows[-1]["iso"], np.mean(held))
    assert rows[-1]["iso"] != mod.split(val, mod.roles(fit))[-1]["iso"]
    val.write_text(json.dumps({"details": {"nbdl": {k: v for k, v in nbdl.items()
                                                    if not k.endswith(" fitted")}}}))
    with pytest.raises(SystemExit, match=r"validation\.json: no NBDL rows 'fitted'"):
        mod.split(val, mod.roles(fit), "fitted")
