"""Worker of tests/test_moving_origin.py (float32: run in its own process, x64 off).

Prints one JSON line: the largest differences between rollouts of one scenario as given and
with its whole vehicle path moved by a constant offset."""

from __future__ import annotations

import json
import sys

import jax
import numpy as np

from mjx_rider import rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import load
from mjx_rider.params import default_params

assert not jax.config.jax_enable_x64
name, shift = sys.argv[1], np.array([float(v) for v in sys.argv[2].split(",")])
m = load()
mx = rollout.put_model(m)
base = sc.get(name, m.dt).truncated(float(sys.argv[3]))
moved = sc.Scenario(**{**base.__dict__, "veh_pos": base.veh_pos + np.r_[shift, 0.0]})
ro = rollout.make_rollout(m, rollout.Settings(record_every=10, record_state=True))
run = jax.jit(lambda d: ro(mx, default_params(), d))
a, b = (run(jax.tree_util.tree_map(lambda x: x[0], sc.stack([s]))) for s in (base, moved))
q = np.asarray(b.out.qpos, np.float64) - np.asarray(a.out.qpos, np.float64)
veh = [m.qadr[j] for j in ("veh_x", "veh_y", "veh_z")]
print(
    json.dumps(
        {
            "dtype": str(a.out.head.dtype),
            "status": [int(a.status), int(b.status)],
            "head_deg": float(np.max(np.abs(np.asarray(b.out.head) - np.asarray(a.out.head)))),
            "activation": float(
                np.max(np.abs(np.asarray(b.out.activation) - np.asarray(a.out.activation)))
            ),
            "vehicle_error_m": float(
                np.max(np.abs(np.asarray(b.out.vehicle_error) - np.asarray(a.out.vehicle_error)))
            ),
            "qpos_shift_m": float(np.max(np.abs(q[:, veh] - shift))),
            "travel_m": float(np.max(np.abs(base.veh_pos[:, :3]))),
        }
    )
)
