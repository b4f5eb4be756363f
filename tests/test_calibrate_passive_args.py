"""models/calibrate_passive.py's output for a variant: its calibration goes beside the variant's
MJCF as ``<stem>_passive.json`` (which ``mjx_rider.model.load`` reads for that file), never over
the shipped ``passive_data/calibrated.json``; the shipped rider still writes that file, and
``--params-out`` wins over both. Run in a subprocess: the script turns on float64 at import."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

from mjx_rider.model import models_dir

ROOT = Path(__file__).resolve().parents[1]

SNIPPET = """
import json, sys
sys.path.insert(0, sys.argv[1])
import calibrate_passive as c
from mjx_rider.model import load
out = {}
for name, argv in json.loads(sys.argv[2]).items():
    a = c._parse(argv)
    out[name] = str(c.params_out(a, load(a.model)))
print(json.dumps(out))
"""


def test_a_variant_calibration_goes_beside_the_variant_not_over_the_shipped_file(tmp_path):
    variant = tmp_path / "variant.xml"
    shutil.copy(models_dir() / "rider.xml", variant)
    shutil.copy(models_dir() / "rider_meta.json", tmp_path / "variant_meta.json")
    cases = {"variant": ["--model", str(variant)], "rider": [],
             "explicit": ["--model", str(variant), "--params-out", str(tmp_path / "x.json")]}
    r = subprocess.run([sys.executable, "-c", SNIPPET, str(ROOT / "models"), json.dumps(cases)],
                       capture_output=True, text=True, cwd=ROOT, check=True)
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert Path(got["variant"]) == tmp_path / "variant_passive.json"
    assert Path(got["rider"]) == ROOT / "models" / "passive_data" / "calibrated.json"
    assert Path(got["explicit"]) == tmp_path / "x.json"
