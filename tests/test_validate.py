"""``mjx-rider validate --quick`` end to end: it writes its table (Markdown + JSON) and figures
atomically, every row names its target and source, and the parameter-free calibration rows
(strength, passive range of motion, passive yaw response) and the stability rows pass for the
shipped model. The NBDL rows appear when the data are there (``shared/data/nbdl``)."""

from __future__ import annotations

import json

import pytest

from mjx_rider.validation import default_nbdl_dir
from tuning import cli


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("validate") / "v"
    assert cli.main(["validate", "--quick", "--out", str(out)]) == 0
    return out


def test_writes_table_json_and_figures(result):
    names = {p.name for p in result.iterdir()}
    assert {"validation.md", "validation.json", "strength.png", "passive_rom.png",
            "passive_yaw_response.png", "pulses.png", "paper_scenarios.png"} <= names
    assert not [p for p in result.parent.iterdir() if p.name.startswith(".v.partial")]
    md = (result / "validation.md").read_text()
    assert "| case | quantity | params | model | target | rating | pass | source |" in md
    doc = json.loads((result / "validation.json").read_text())
    assert doc["meta"]["quick"] is True and doc["meta"]["environment"]["devices"]["x64"]
    rows = doc["rows"]
    assert all(r["target"] and r["source"] for r in rows)
    assert {r["passed"] for r in rows} <= {True, False, None}
    # every row of the main table has its 8 cells (a "|" inside a cell would split it)
    table = md[md.index("| case |"):].split("\n\n")[0].splitlines()
    assert all(line.count("|") == 9 for line in table), [x for x in table if x.count("|") != 9]
    # the table's pass marks are the JSON's
    assert md.count("| PASS |") == sum(r["passed"] is True for r in rows)
    assert md.count("| FAIL |") == sum(r["passed"] is False for r in rows)


def test_calibration_and_stability_rows_pass(result):
    rows = json.loads((result / "validation.json").read_text())["rows"]
    by_case = {}
    for r in rows:
        by_case.setdefault(r["case"], []).append(r)
    for case in ("strength", "passive ROM", "passive dynamics", "stability"):
        rated = [r for r in by_case[case] if r["passed"] is not None]
        assert rated and all(r["passed"] for r in rated), [r for r in rated if not r["passed"]]
    assert len([r for r in by_case["strength"] if r["passed"] is not None]) == 4
    assert len(by_case["passive ROM"]) == 3


@pytest.mark.skipif(default_nbdl_dir() is None, reason="NBDL data not available")
def test_nbdl_rows_and_figure(result):
    doc = json.loads((result / "validation.json").read_text())
    cases = {r["case"] for r in doc["rows"]}
    assert {"NBDL 8g frontal (1 runs)", "NBDL 12g frontal (1 runs)"} <= cases
    assert (result / "nbdl_head_pitch.png").exists()
    for run in doc["details"]["nbdl"].values():
        assert 0.0 <= run["iso18571"] <= 1.0 and run["peak_deg"] > 20.0
