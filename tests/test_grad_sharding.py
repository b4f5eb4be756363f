"""The gradient paths spread over a process's devices: the batched gradient
(``Evaluator.value_and_grad_batch``) and the gradient fit's starts (``tuning.gradient.spread``).

A subprocess (``tests/_grad_sharding_worker.py``) with 2 CPU devices
(``--xla_force_host_platform_device_count=2``) computes ``value_and_grad`` of a short sled
objective for 3 parameter sets: with the sets spread over both devices (``jax.sharding``; 3
padded to 4, the padding cut off), exported by ``mjx_rider.aot`` with its shardings; again from
that saved export in a new evaluator; and on one device. All three must agree to float64
round-off, the spread ones must report 2 devices and hold their results on both, and the
statuses must be the same; the same sets by forward mode (``autodiff="forward"``) spread over
both devices must agree too. ~3.5 min on 2 cores (two reverse-mode compiles, one forward): slow.

The fit's starts (``tests/_spread_worker.py``, a quadratic, no rider: ~5 s, default suite): 4
starts for 6 Adam steps spread over 2 CPU devices end where the same steps on one device end,
and stay spread over both.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

WORKER = Path(__file__).with_name("_grad_sharding_worker.py")
ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_value_and_grad_batch_spread_over_two_devices_equals_one(tmp_path):
    r = _run_worker(WORKER, tmp_path / "grads.npz", 900)
    assert int(r["two_devices"]) == 2 and int(r["one_devices"]) == 1
    assert int(r["two_spread"]) == 2 and int(r["again_spread"]) == 2 and int(r["one_spread"]) == 1
    assert str(r["two_how"]) == "exported" and str(r["again_how"]) == "loaded"
    np.testing.assert_array_equal(r["again_values"], r["two_values"])
    np.testing.assert_array_equal(r["again_grads"], r["two_grads"])
    assert r["two_values"].shape == (3,) and r["two_grads"].shape == (3, 2)
    np.testing.assert_array_equal(r["two_status"], r["one_status"])
    np.testing.assert_allclose(r["two_values"], r["one_values"], rtol=1e-10)
    np.testing.assert_allclose(r["two_grads"], r["one_grads"], rtol=1e-8, atol=1e-12)
    assert np.all(np.isfinite(r["two_grads"])) and np.any(r["two_grads"] != 0)
    # forward mode (jax.jacfwd) spread over both devices: the same values and derivative
    assert int(r["fwd_spread"]) == 2 and str(r["fwd_how"]) == "exported"
    np.testing.assert_allclose(r["fwd_values"], r["one_values"], rtol=1e-10)
    np.testing.assert_allclose(r["fwd_grads"], r["one_grads"], rtol=1e-8, atol=1e-12)


def _run_worker(worker: Path, out: Path, timeout: int):
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT),
           "XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    run = subprocess.run([sys.executable, str(worker), str(out)], env=env, cwd=out.parent,
                         capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, run.stderr[-3000:]
    return np.load(out)


def test_gradient_fit_starts_spread_over_two_devices(tmp_path):
    r = _run_worker(WORKER.with_name("_spread_worker.py"), tmp_path / "spread.npz", 300)
    assert int(r["spread_devices"]) == 2 and int(r["one_devices"]) == 1
    np.testing.assert_allclose(r["spread"], r["one"], rtol=1e-12, atol=1e-14)
    assert not np.allclose(r["spread"][0], 0.0)  # the steps moved the starts
