"""Behaviour unchanged: three recorded command-line runs (``tests/golden/cases.py``) reproduce.

``golden.json`` was recorded before the batch-layer / metrics refactor; a refactor must give the
same numbers to floating-point tolerance (float64 on the CPU: 1e-9 relative). A change that is
meant to change the physics re-records it (``python tests/golden/cases.py --write``) and says
so in its commit. ~2-3 min on 2 cores with a cold compilation cache (the tune case under
``-m slow``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import cases

RTOL, ATOL = 1e-9, 1e-9


def _compare(got, want, where=""):
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), where
        for k in want:
            _compare(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list) and want and isinstance(want[0], (dict, str)):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _compare(g, w, f"{where}[{i}]")
    elif isinstance(want, str) or want is None:
        assert got == want, where
    else:
        np.testing.assert_allclose(np.asarray(got, float), np.asarray(want, float), rtol=RTOL,
                                   atol=ATOL, err_msg=where)


# the tune case (45 s on 2 cores, cold cache) runs with ``-m slow``: ``tune`` is also run end to
# end by tests/test_cli.py (its outputs and the Ctrl-C resume); simulate and fit stay default
SLOW_CASES = {"tune"}


@pytest.mark.parametrize("case", [pytest.param(c, marks=pytest.mark.slow) if c in SLOW_CASES
                                  else c for c in cases.CASES])
def test_recorded_run_reproduces(case, tmp_path):
    want = json.loads(cases.GOLDEN.read_text())[case]
    got = json.loads(json.dumps(cases.CASES[case](tmp_path)))
    _compare(got, want, case)
