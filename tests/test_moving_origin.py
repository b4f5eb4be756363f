"""The rollout's moving origin (``mjx_rider.rollout``, *Moving origin*): in float32, moving a
scenario's whole vehicle path 10 km away changes nothing but the recorded absolute position.

The rider's dynamics do not depend on where the vehicle is (no contacts, uniform gravity). With
absolute world coordinates a float32 rollout 10 km out resolves positions to 1 mm: the vehicle
drive's tracking error and every tendon length are differences of such numbers, and the head
moved by degrees (measured at the code before the change, 1.3 s of each scenario: 24 deg in the
sled, 9.6 deg in the circle). With the vehicle carried relative to its reference the two runs
must agree to float32 round-off (the circle's 10 km path differences its reference steps with
float64 rounding of ~1e-12 m, which the closed loop turns into ~0.002 deg; the same trial moved
by metres is bit-identical; how much one rounding moves the closed loop depends on the CPU:
``HEAD_TOL_DEG``), and ``record_state``'s ``qpos`` must still give the absolute position.
Run in its own process (the suite is float64).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
# One float32 ulp of the vehicle's relative position is all a far path can change. The sled's
# first 0.3 s under +1.7 g (saturating, switching activations) turns it into up to 0.032 deg of
# head pitch on one CPU (AMD EPYC, 2026-12-24: the 10 km path's reference step rounds one ulp
# off, 4.9e-8 m of vehicle error; paths up to 5 km bit-identical) and < 1e-4 deg on another
# (2026-12-23). 0.1 deg stays 240x below what the absolute coordinates gave.
HEAD_TOL_DEG = 0.1


@pytest.mark.parametrize("name,shift", [("sled", "10000,-3000,0"), ("circle", "-7000,9000,0")])
def test_a_far_away_vehicle_path_gives_the_same_float32_rollout(name, shift):
    env = {**os.environ, "JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu"}
    env["PYTHONPATH"] = os.pathsep.join([str(HERE.parent), env.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, str(HERE / "_moving_origin_worker.py"), name, shift, "1.3"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["dtype"] == "float32" and r["status"] == [0, 0], r
    # the head did not notice the 10 km: the absolute coordinates gave 24 / 9.6 deg here
    assert r["head_deg"] < HEAD_TOL_DEG, r
    assert r["activation"] < 1e-3 and r["vehicle_error_m"] < 1e-6, r
    assert r["qpos_shift_m"] < 2e-3, r  # the absolute position, to float32's 1 mm at 10 km
