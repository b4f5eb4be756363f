"""Closed-form physics of the vehicle coupling: a steady forward acceleration is tilted gravity.

In the frame of a vehicle translating with constant acceleration ``+a x`` every body feels an
extra inertial force ``-m a x``: exactly what a gravity of ``(-a, 0, -g)`` would add. So once the
transient has died out, the PASSIVE rider's head (and torso) on a vehicle accelerating at ``a``
must sit at the same equilibrium as the same rider at rest under gravity ``(-a, 0, -g)``, i.e.
gravity of magnitude ``sqrt(g^2 + a^2)`` tilted back by ``atan(a/g)`` (17 deg for a = 3 m/s^2).
Both runs use the same rollout code; the second one is an ``mjx.put_model`` of a copy of the
native model with ``opt.gravity`` changed. The vehicle does not rotate, so absolute head angles
are also angles relative to the vehicle.

Extra damping: both runs get the same extra joint damping (``dof_damping`` of 3 N m s/rad on
each lumped neck joint, integrated implicitly by Euler). A damper produces no force at rest, so
the equilibria are unchanged; it only makes the approach monotone. With the human passive neck
(issue 9: a soft neutral zone under 0.3 g of tilt lets the relaxed head sink to ~50 deg of
extension, where it is held by the stiffening end of its range) the approach is slow: 5.5 s of
hold (was 1.5 s with the old linear 28 N m/rad neck). Measured (dt = 1 ms): equilibrium head
pitch -50.213 deg in both, difference 8e-5 deg (mean of the last 0.3 s); T1 pitch -1.408 deg,
difference 4e-8 deg; residual peak-to-peak in the averaging window 1.2e-4 deg (head).

Tolerances: head pitch 0.01 deg, T1 pitch 0.002 deg: ~20x the residual oscillation left in the
window (which bounds the error of its mean), and still ~5000x below the effect itself (50 deg of
extension; a wrong sign or a missing inertial coupling would be off by degrees).
"""

from __future__ import annotations

import copy

import jax
import numpy as np
import pytest
from _helpers import strong
from mujoco import mjx

from mjx_rider import plant, rollout
from mjx_rider import scenarios as sc
from mjx_rider.model import NECK_DOFS, load
from mjx_rider.motion_formats import G0
from mjx_rider.params import passive_params

A = 3.0  # m/s^2, forward acceleration
G = G0  # m/s^2, standard gravity: the model's (one "g" everywhere, issue 9)
RAMP = 0.5  # s
DURATION = 6.0  # s: ramp 0.5 s + 5.5 s hold (settled, see the docstring)
AVERAGE = 0.3  # s, equilibrium = mean of the last AVERAGE seconds
EXTRA_DAMPING = 3.0  # N m s/rad on each lumped neck joint (both runs)
CFG = rollout.Settings(record_every=10)

TOL_PITCH_DEG = 0.01
TOL_T1_DEG = 0.002


@pytest.fixture(scope="module")
def runs():
    model = load()
    assert np.allclose(model.mj.opt.gravity, (0.0, 0.0, -G))
    damped = copy.deepcopy(model.mj)
    for j in NECK_DOFS:
        damped.dof_damping[model.vadr[j]] += EXTRA_DAMPING
    tilted = copy.deepcopy(damped)
    tilted.opt.gravity[:] = (-A, 0.0, -G)

    accel = sc.constant_acceleration(model.dt, A, duration=DURATION, lead_in=0.0, ramp=RAMP)
    rest = sc.standstill(model.dt, duration=DURATION)
    assert accel.steps == rest.steps  # one compiled rollout for both
    assert np.allclose(accel.veh_acc[-1], (A, 0, 0, 0))

    # One compiled rollout for both runs: the damped model is closed over (compile-time constants
    # run ~30x faster on CPU than an mjx.Model argument) and only its gravity is an argument.
    # The tilted run gets the gravity of the `tilted` native copy, put through mjx.put_model.
    ro = rollout.make_rollout(model, CFG)
    mx = mjx.put_model(damped)
    run = jax.jit(lambda gravity, p, drive: ro(mx.tree_replace({"opt.gravity": gravity}), p, drive))
    mx_tilted = mjx.put_model(tilted)
    differ = [
        jax.tree_util.keystr(k)
        for (k, a), (_, b) in zip(jax.tree_util.tree_leaves_with_path(mx),
                                  jax.tree_util.tree_leaves_with_path(mx_tilted), strict=True)
        if not np.array_equal(np.asarray(a), np.asarray(b))
    ]
    assert differ == [".opt.gravity"], differ  # so swapping the gravity leaf IS the tilted model
    p = strong(passive_params())
    r_acc = run(mx.opt.gravity, p, accel.drive())
    r_tilt = run(mx_tilted.opt.gravity, p, rest.drive())
    jax.block_until_ready((r_acc, r_tilt))
    return model, r_acc, r_tilt


def _tail_mean(x, model):
    n = round(AVERAGE / (CFG.record_every * model.dt))
    x = np.asarray(x)[-n:]
    return x.mean(axis=0), np.ptp(x, axis=0)


def test_both_ok(runs):
    _, r_acc, r_tilt = runs
    assert rollout.status_names([r_acc.status, r_tilt.status]) == ["ok", "ok"]
    for r in (r_acc, r_tilt):
        assert np.all(np.isfinite(np.asarray(r.out.head)))


def test_head_pitch_equilibrium_equals_tilted_gravity(runs):
    model, r_acc, r_tilt = runs
    acc, acc_ptp = _tail_mean(r_acc.out.head[:, 0], model)
    tilt, tilt_ptp = _tail_mean(r_tilt.out.head[:, 0], model)
    print(f"\nhead pitch equilibrium: accelerating {acc:.5f} deg, tilted gravity {tilt:.5f} deg, "
          f"difference {acc - tilt:.2e} deg (residual ptp {acc_ptp:.1e} / {tilt_ptp:.1e})")
    # the load is real: a forward acceleration extends the head (negative pitch) by degrees
    assert acc < -2.0
    # settled: the residual oscillation is well below the tolerance
    assert acc_ptp < TOL_PITCH_DEG and tilt_ptp < TOL_PITCH_DEG
    assert abs(acc - tilt) < TOL_PITCH_DEG
    # the whole neck posture agrees too (lumped joint angles, deg)
    neck_acc, _ = _tail_mean(r_acc.out.neck_angles, model)
    neck_tilt, _ = _tail_mean(r_tilt.out.neck_angles, model)
    np.testing.assert_allclose(neck_acc, neck_tilt, atol=TOL_PITCH_DEG)


def test_t1_pitch_equilibrium_equals_tilted_gravity(runs):
    model, r_acc, r_tilt = runs
    acc, _ = _tail_mean(r_acc.out.t1[:, 0], model)
    tilt, _ = _tail_mean(r_tilt.out.t1[:, 0], model)
    print(f"\nT1 pitch equilibrium: accelerating {acc:.5f} deg, tilted gravity {tilt:.5f} deg, "
          f"difference {acc - tilt:.2e} deg")
    assert acc < -0.1  # the torso leans back on its restraint
    assert abs(acc - tilt) < TOL_T1_DEG


def test_vehicle_tracking(runs):
    model, r_acc, r_tilt = runs
    err = np.asarray(r_acc.out.vehicle_error)
    print(f"\nvehicle tracking error, accelerating: max {err.max() * 1e3:.4f} mm")
    assert err.max() < 1e-3  # m
    # Closed form for the drive's PD (feed-forward m*a on x, none for gravity's x component):
    # at rest under the tilted gravity the vehicle sags back by a / w^2, w = 2 pi drive_hz.
    w = 2 * np.pi * plant.DEFAULTS.drive_hz
    sag, _ = _tail_mean(r_tilt.out.vehicle_error, model)
    assert sag == pytest.approx(A / w**2, rel=0.01)
