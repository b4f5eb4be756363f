"""The chin-chest contact (``mjx_rider.chin_contact``; ``RiderParams.chin_gap``,
``chin_stiffness``).

Oracles, each independent of the contact's own formulas:

* MuJoCo's own forward kinematics (``mj_kinematics``): the height against the chin point taken
  into the torso frame and set against the plane through the sternum sites' *model* positions;
  the frames the rollout's kinematics (``mjx_rider.kinematics``) gives against MuJoCo's;
* MuJoCo's point Jacobian (``mj_jac``) and central differences of ``mj_kinematics``: the
  height's gradient over the neck's joints, and the generalised force ``J^T F n``;
* the force law written out (Hunt-Crossley), its zero outside contact and at zero stiffness;
* central finite differences (float64) of the force through the rollout's kinematics, for the
  derivatives a fit takes through it;
* a rollout: the passive head in an NBDL 12 g run drives the chin through the chest plane
  without the contact and is stopped near it with the contact (one compiled program, two worlds).
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from _helpers import jit_rollout, strong
from mujoco import mjx

from mjx_rider import chin_contact as cc
from mjx_rider import kinematics, rollout
from mjx_rider import params as rp
from mjx_rider.measured_scenarios import from_csv
from mjx_rider.model import load

ROOT = Path(__file__).resolve().parents[1]
TRIAL_12G = ROOT / "experiments" / "data" / "nbdl" / "nbdl_12g_frontal_1607.csv"
POS_TOL = 1e-12  # m: two float64 evaluations of the same kinematics (measured ~1e-15)


@pytest.fixture(scope="module")
def model():
    return load("rider")


@pytest.fixture(scope="module")
def contact(model):
    return cc.contact(model.mj, tuple(model.neck_dofs))


def _poses(model, n=12, seed=0):
    rng = np.random.default_rng(seed)
    return [model.mj.qpos0 + rng.normal(0.0, 0.5, model.mj.nq) for _ in range(n)]


def _native(model, contact, qpos):
    """(MuJoCo's kinematics at ``qpos``, the contact's frames from it, the chin point's
    Jacobian over the neck dofs (3, 6) from ``mj_jac``)."""
    mj = model.mj
    d = mujoco.MjData(mj)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(mj, d)
    mujoco.mj_comPos(mj, d)
    f = cc.frames(contact, d.site_xpos, d.xmat, d.xanchor, d.xaxis)
    jacp = np.zeros((3, mj.nv))
    head = int(mj.site_bodyid[contact.chin_sites[0]])
    mujoco.mj_jac(mj, d, jacp, None, np.asarray(f.chin), head)
    vcols = [model.vadr[j] for j in model.neck_dofs]
    return d, f, jacp[:, vcols]


def test_height_matches_mujoco_kinematics(model, contact):
    """The height from the world frames equals the chin point's height in the torso frame above
    the plane through the sternum sites' model positions; the rollout's kinematics gives
    MuJoCo's frames."""
    mj = model.mj
    mx = mjx.put_model(mj)
    kin = jax.jit(lambda q: kinematics.kinematics(mx, mjx.make_data(mx).replace(qpos=q)))
    sternum_local = mj.site_pos[contact.sternum_sites].mean(axis=0)
    for q in _poses(model):
        d, f, _ = _native(model, contact, q)
        rt, xt = d.xmat[contact.torso_body].reshape(3, 3), d.xpos[contact.torso_body]
        chin_local = rt.T @ (d.site_xpos[contact.chin_sites].mean(axis=0) - xt)
        want = contact.normal @ (chin_local - sternum_local)
        assert float(cc.distance(f)) == pytest.approx(want, abs=POS_TOL)
        dx = kin(jnp.asarray(q))
        fx = cc.frames(contact, dx.site_xpos, dx.xmat, dx.xanchor, dx.xaxis)
        for a, b in zip(fx, f):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=POS_TOL)


def test_height_gradient_and_force_match_mj_jac(model, contact):
    """grad d = n_world^T J_chin (the torso does not move with the neck's joints), also against
    central differences of mj_kinematics; the generalised force of a normal force F is
    J^T (F n_world)."""
    gap, k = 0.2, 3e5  # a gap larger than any height here: every pose is in contact
    qadr = [model.qadr[j] for j in model.neck_dofs]
    for q in _poses(model, seed=1):
        _, f, jac = _native(model, contact, q)
        grad = np.asarray(cc.gradient(f))
        np.testing.assert_allclose(grad, np.asarray(f.normal) @ jac, rtol=0, atol=1e-12)
        for i, a in enumerate(qadr):
            e = np.zeros(model.mj.nq)
            e[a] = 1e-6
            fd = (
                cc.height_native(model.mj, contact, q + e)
                - cc.height_native(model.mj, contact, q - e)
            ) / 2e-6
            assert grad[i] == pytest.approx(fd, abs=1e-8)
        tau, force, d = cc.generalised_force(f, jnp.zeros(6), gap, k)
        assert float(force) == pytest.approx(k * (gap - float(d)) ** 1.5, rel=1e-12)
        np.testing.assert_allclose(
            np.asarray(tau), jac.T @ (float(force) * np.asarray(f.normal)), atol=1e-9
        )


def test_force_law_hunt_crossley_and_zeros(model, contact):
    _, f, _ = _native(model, contact, model.mj.qpos0)
    d0 = float(cc.distance(f))
    rates = jnp.asarray(np.linspace(-1.0, 1.0, 6))
    grad = np.asarray(cc.gradient(f))
    gap, k = d0 + 0.01, 2e5
    tau, force, _ = cc.generalised_force(f, rates, gap, k)
    pen_rate = -(grad @ np.asarray(rates))
    want = k * 0.01**1.5 * max(1.0 + 1.5 * cc.ALPHA * pen_rate, 0.0)
    assert float(force) == pytest.approx(want, rel=1e-12)
    # separating fast enough: the damping term would pull; the force stays >= 0
    _, f_pull, _ = cc.generalised_force(f, 1e3 * jnp.asarray(grad), gap, k)
    assert float(f_pull) == 0.0
    for g, kk in ((d0 - 1e-4, k), (gap, 0.0)):  # out of contact; no stiffness
        tau, force, _ = cc.generalised_force(f, rates, g, kk)
        assert float(force) == 0.0 and not np.asarray(tau).any()


def test_derivatives_match_central_differences(model, contact):
    """d(sum of the generalised force) / d(neck angles, gap, stiffness) through the rollout's
    kinematics, float64, in contact."""
    mx = mjx.put_model(model.mj)
    d0 = mjx.make_data(mx)
    qadr = np.array([model.qadr[j] for j in model.neck_dofs])
    base = np.asarray(model.mj.qpos0, float).copy()
    base[qadr] += np.array([0.6, 0.05, -0.02, 0.03, 0.5, 0.01])
    rates = jnp.asarray([2.0, 0.1, 0.0, 0.0, 1.5, 0.0])

    def fn(x):
        dx = kinematics.kinematics(mx, d0.replace(qpos=jnp.asarray(base).at[qadr].set(x[:6])))
        f = cc.frames(contact, dx.site_xpos, dx.xmat, dx.xanchor, dx.xaxis)
        tau, _, _ = cc.generalised_force(f, rates, x[6], x[7])
        return jnp.sum(tau * jnp.arange(1.0, 7.0))

    h0 = cc.height_native(model.mj, contact, base)
    x = jnp.asarray(np.concatenate([base[qadr], [h0 + 0.012, 4e5]]))
    fn = jax.jit(fn)
    g = np.asarray(jax.jit(jax.grad(fn))(x))
    h = np.array([1e-6] * 6 + [1e-7, 1.0])
    for i in range(8):
        e = np.zeros(8)
        e[i] = h[i]
        fd = (float(fn(x + e)) - float(fn(x - e))) / (2 * h[i])
        assert g[i] == pytest.approx(fd, rel=1e-5, abs=1e-6), i


def test_missing_sites_named(model):
    spec = mujoco.MjSpec.from_file(str(model.path))
    spec.delete(spec.site(cc.CHIN_SITES[0]))
    with pytest.raises(ValueError, match=cc.CHIN_SITES[0]):
        cc.contact(spec.compile(), tuple(model.neck_dofs))


def test_contact_stops_the_passive_head_at_the_chest(model, contact):
    """Passive rider, NBDL 12 g run 1607 (0.25 s after onset): without the contact the chin
    goes past the chest plane's gap by more than 3 cm; with a stiff contact (1e6 N/m^1.5) it
    goes in by less than half that and the head's flexion peak is 20 deg lower (measured:
    37.6 vs 16.0 mm in, 129.9 vs 95.6 deg)."""
    scenario = from_csv(TRIAL_12G, model.dt)
    scenario = scenario.truncated(1.0 + 0.25)  # the 1 s lead-in and 0.25 s of the pulse
    settings = rollout.Settings(record_every=2, record_state=True)
    run = jax.jit(jax.vmap(jit_rollout(model, settings), in_axes=(0, None)))
    gap = 0.04
    ps = [rp.passive_params(chin_gap=gap, chin_stiffness=k) for k in (0.0, 1e6)]
    res = run(jax.tree_util.tree_map(lambda *x: jnp.stack(x), *map(strong, ps)), scenario.drive())
    assert (np.asarray(res.status) == 0).all()
    qpos = np.asarray(res.out.qpos)
    kin = mujoco.MjData(model.mj)
    heights = np.array(
        [[cc.height_native(model.mj, contact, q, kin) for q in world] for world in qpos]
    )
    pitch = np.asarray(res.out.head)[:, :, 0]
    lo_off, lo_on = heights.min(axis=1)
    print(
        f"\nchin height min (mm): off {1e3 * lo_off:.1f}, on {1e3 * lo_on:.1f} (gap 40); "
        f"head pitch peak off {pitch[0].max():.1f}, on {pitch[1].max():.1f} deg"
    )
    assert lo_off < gap - 0.03
    assert gap - lo_on < 0.5 * (gap - lo_off)
    assert pitch[1].max() < pitch[0].max() - 20.0
