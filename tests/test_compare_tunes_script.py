"""experiments/nbdl_fit/compare_tunes.py reads a tune's comparison.json and validate's
validation.json (hand-written here with known numbers) into one table row: the wins over ZN
counted per scenario, the worst swing picked among the smoothness rows, the rows counted."""

import json

import pytest
from _helpers import load_experiment


def _row(case, quantity, value, passed, params="default"):
    return {"case": case, "quantity": quantity, "params": params, "value": value,
            "target": "t", "rating": "r", "passed": passed, "source": "s"}


def _files(tmp_path, comp_extra):
    tune, val = tmp_path / "tune", tmp_path / "val"
    tune.mkdir()
    val.mkdir()
    sc = {"sled": {"ours": {"objective": 50.0}, "zn": {"objective": 40.0}},
          "circle": {"ours": {"objective": 4.0}, "zn": {"objective": 5.0}},
          "braking_0.4g": {"ours": {"objective": 2.0}, "zn": {"objective": 3.0}}}
    (tune / "comparison.json").write_text(json.dumps(
        {"scenarios": sc, "scenario_weights": [0.1, 1.0, 1.0], **comp_extra}))
    rows = [_row("circle 0.8 g", "max roll (deg)", 4.25, True),
            _row("braking 0.4 g", "max abs(pitch) (deg)", 0.5, True),
            _row("smoothness: sled", "activation oscillation (p-p about the window's straight "
                 "line), rest and steady phases; worst: cruise, flexor", 0.03, True),
            _row("smoothness: circle", "activation oscillation (p-p about the window's "
                 "straight line), rest and steady phases; worst: at rest before, roll_left",
                 0.07, False),
            _row("smoothness: circle", "activation ripple (p-p), rest and steady phases; "
                 "worst: at rest before, flexor", 0.5, False),
            _row("at rest (sled lead-in)", "activation held over the last 0.5 s", 0.04, True),
            _row("circle 0.8 g", "max roll (deg)", 30.0, None, "passive")]
    (val / "validation.json").write_text(json.dumps({"rows": rows}))
    return tune, val


@pytest.mark.parametrize(("extra", "combine"), [({}, "mean"), ({"combine": "beat"}, "beat"),
                                                ({"worst": True}, "worst")])
def test_row_reads_the_files(tmp_path, extra, combine):
    mod = load_experiment("nbdl_fit/compare_tunes")
    tune, val = _files(tmp_path, extra)
    cells = [c.strip() for c in mod.row("x", tune, val).strip("|").split("|")]
    assert cells == ["x", combine, "2 / 3", "50.0 / 40.0", "4.25", "0.50",
                     "0.070 (circle, at rest before, roll_left)", "0.040", "4 / 6"]


def test_bad_argument_names_the_missing_file(tmp_path):
    mod = load_experiment("nbdl_fit/compare_tunes")
    with pytest.raises(SystemExit, match=r"comparison\.json: no such file"):
        mod.main([f"a={tmp_path}:{tmp_path}"])
    with pytest.raises(SystemExit, match="is not NAME=TUNE_DIR:VALIDATE_DIR"):
        mod.main([str(tmp_path)])
