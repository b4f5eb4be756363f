"""The helmet as parameters (``RiderParams.helmet_mass``, ``helmet_com``; ``mjx_rider.helmet``).

Oracles, each independent of the parameter path:

* native MuJoCo on ``rider_helmet.xml`` (the helmet as its own welded body, MuJoCo's C code
  combining it): the mass matrix and bias forces at random poses, and the head's subtree mass,
  centre of mass and inertia, against MJX on ``rider.xml`` + the helmet parameters read from that
  file; the same with an edited native model for an off-axis helmet (a rotated principal frame);
* MJX on ``rider_helmet.xml`` with no helmet parameter: a passive 0.3 s braking sled pulse gives
  the same head pitch (round-off: measured 4e-14 deg);
* the rollout before this feature (helmet code patched out): ``helmet_mass = 0`` gives the same
  bits;
* closed-form statics: the helmet's weight m g at its centre's lever arm about each hinge;
* a loop of single rollouts for a vmapped batch; numpy ``eigh`` for the principal axes;
  central finite differences (float64) for derivatives.

The rollout's derivative through a whole rollout (``test_rollout_derivative_matches_fd``) is
``slow``: its forward-mode program takes ~70 s to compile on 2 CPU cores (reverse mode ~140 s).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from _helpers import jit_rollout, strong
from mujoco import mjx

from mjx_rider import batch, helmet, plant, rollout
from mjx_rider import kinematics as K
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from mjx_rider.model import load
from tuning.spec import Free, ParamSpec, known_names

ROOT = Path(__file__).resolve().parents[1]
G = 9.80665
CFG = rollout.Settings(record_every=10)
MASS_TOL = 1e-12  # kg m^2 / N m: both sides float64, different summation order (measured ~1e-14)
PITCH_TOL_DEG = 1e-9  # passive rollout, separate helmet body vs merged (measured 4e-14 deg)


@pytest.fixture(scope="module")
def model():
    return load("rider")


@pytest.fixture(scope="module")
def hmodel():
    return load("rider_helmet")


@pytest.fixture(scope="module")
def xml_helmet(model, hmodel):
    """(mass, offset from the head's centre of mass, inertia) of rider_helmet.xml's helmet."""
    mj = hmodel.mj
    b = mj.body("helmet").id
    assert mj.body_parentid[b] == hmodel.head_body and mj.body_jntnum[b] == 0  # welded to head
    assert np.allclose(mj.body_ipos[b], 0) and np.allclose(mj.body_iquat[b], [1, 0, 0, 0])
    assert np.allclose(mj.body_ipos[hmodel.head_body], model.mj.body_ipos[model.head_body])
    off = mj.body_pos[b] - mj.body_ipos[hmodel.head_body]
    return float(mj.body_mass[b]), off, np.array(mj.body_inertia[b])


@pytest.fixture(scope="module")
def scenario(model):
    """0.1 s lead-in and 0.3 s of a 0.5 g braking sled pulse (the paper's sled, reversed)."""
    return sc.sled(model.dt, lead_in=0.1, accel_g=-0.5).truncated(0.4)


@pytest.fixture(scope="module")
def run(model):
    return jit_rollout(model, CFG)


@pytest.fixture(scope="module")
def dynamics():
    """(M(q), qfrc_bias(q, v)) of MJX on a model with a helmet of (mass, com) merged in."""

    def make(m):
        mx, hf = rollout.put_model(m), helmet.head_frame(m.mj, m.head_body)

        @jax.jit
        def f(mass, com, q, v):
            mxh = helmet.apply(mx, hf, mass, com)
            d = mjx.make_data(mxh).replace(qpos=q, qvel=v)
            d = mjx.fwd_velocity(mxh, mjx.fwd_position(mxh, d))
            return mjx.full_m(mxh, d), d.qfrc_bias, d.subtree_com[hf.body], d.ximat[hf.body]

        return f

    return make


def _native(mj, q, v):
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = q, v
    mujoco.mj_forward(mj, d)
    full = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, full)
    return full, np.array(d.qfrc_bias), d


def _moved_helmet(hmodel, mass, off):
    """rider_helmet.xml's native model with its helmet body moved to ``off`` from the head's
    centre of mass and reweighed to ``mass`` (the shell's inertia)."""
    hj = copy.deepcopy(hmodel.mj)
    hb, head = hj.body("helmet").id, hmodel.head_body
    hj.body_pos[hb] = hj.body_ipos[head] + off
    hj.body_mass[hb] = mass
    hj.body_inertia[hb] = helmet.SHELL * mass * helmet.RADIUS**2
    mujoco.mj_setConst(hj, mujoco.MjData(hj))
    return hj


def _pair_inertia(hj, d, head, hb):
    """The world-frame inertia of native head + helmet about their joint centre of mass."""
    i_world = np.zeros((3, 3))
    for b in (head, hb):
        r = d.xipos[b] - d.subtree_com[head]
        rot = d.ximat[b].reshape(3, 3)
        i_world += rot @ np.diag(hj.body_inertia[b]) @ rot.T
        i_world += hj.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return i_world


def _poses(mj, n=4, seed=0):
    rng = np.random.default_rng(seed)
    return [(mj.qpos0 + rng.normal(0, 0.3, mj.nq), rng.normal(0, 1.0, mj.nv)) for _ in range(n)]


# ---- the model the parameters give -------------------------------------------------------------


def test_defaults_are_the_helmet_variant(xml_helmet):
    mass, off, inertia = xml_helmet
    assert mass == 1.5
    # the MJCF writes positions to 6 digits: its offset is (-0.01, 0, 0.02) to 2e-8 m
    np.testing.assert_allclose(off, helmet.DEFAULT_COM, atol=1e-7)
    np.testing.assert_allclose(rp.default_params().helmet_com, helmet.DEFAULT_COM, rtol=0)
    assert float(rp.default_params().helmet_mass) == 0.0
    np.testing.assert_allclose(inertia, helmet.SHELL * mass * helmet.RADIUS**2, rtol=1e-12)


def test_parameters_give_rider_helmet_xml(model, hmodel, xml_helmet, dynamics):
    """rider.xml + helmet parameters = rider_helmet.xml (native MuJoCo): the mass matrix and bias
    forces at random poses, and the head's total mass, centre of mass and inertia."""
    mass, off, _ = xml_helmet
    f = dynamics(model)
    hj, head = hmodel.mj, hmodel.head_body
    hb = hj.body("helmet").id
    for q, v in _poses(hj):
        full, bias, d = _native(hj, q, v)
        m_x, bias_x, com_x, ximat_x = (np.asarray(a) for a in f(mass, off, q, v))
        assert np.abs(m_x - full).max() < MASS_TOL
        assert np.abs(bias_x - bias).max() < MASS_TOL
        # head + helmet as one body: mass, centre of mass and inertia about it (world frame)
        np.testing.assert_allclose(com_x, d.subtree_com[head], rtol=0, atol=1e-14)
        i_world = _pair_inertia(hj, d, head, hb)
        mxh = helmet.apply(rollout.put_model(model), helmet.head_frame(model.mj, head), mass, off)
        lam = np.asarray(mxh.body_inertia[head])
        np.testing.assert_allclose(ximat_x @ np.diag(lam) @ ximat_x.T, i_world, atol=1e-15)
    assert float(mxh.body_mass[head]) == pytest.approx(hj.body_subtreemass[head], abs=1e-12)
    np.testing.assert_allclose(mxh.body_subtreemass, hj.body_subtreemass[: model.mj.nbody],
                               atol=1e-12)


def test_off_axis_helmet_matches_edited_native_model(model, hmodel, dynamics):
    """A 2.2 kg helmet off every axis (its principal frame turns about all three axes): MJX with
    the parameters vs native MuJoCo with rider_helmet.xml's helmet body moved and reweighed."""
    mass, off = 2.2, np.array([0.03, -0.02, 0.05])
    hj = _moved_helmet(hmodel, mass, off)
    head = hmodel.head_body
    f = dynamics(model)
    mxh = helmet.apply(rollout.put_model(model), helmet.head_frame(model.mj, head), mass, off)
    quat = np.asarray(mxh.body_iquat[head])
    assert np.all(np.abs(quat[1:]) > 1e-3)  # a real 3-D rotation of the principal frame
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-14)
    for q, v in _poses(hj, seed=1):
        full, bias, _ = _native(hj, q, v)
        m_x, bias_x, *_ = (np.asarray(a) for a in f(mass, off, q, v))
        assert np.abs(m_x - full).max() < MASS_TOL
        assert np.abs(bias_x - bias).max() < MASS_TOL


def test_static_moment_is_m_g_d(model, dynamics):
    """At rest in neutral, a helmet adds its weight m g at its centre's lever arm about every
    hinge (gravity is the whole bias force at zero velocity): closed form from the kinematics."""
    mass, off = 1.7, np.array([-0.02, 0.01, 0.03])
    f = dynamics(model)
    q, v = model.mj.qpos0, np.zeros(model.mj.nv)
    dbias = np.asarray(f(mass, off, q, v)[1]) - np.asarray(f(0.0, off, q, v)[1])
    d = mujoco.MjData(model.mj)
    mujoco.mj_kinematics(model.mj, d)
    head = model.head_body
    c = d.xpos[head] + d.xmat[head].reshape(3, 3) @ (model.mj.body_ipos[head] + off)
    weight = np.array([0.0, 0.0, -mass * G])
    for j in range(model.mj.njnt):
        dof = model.mj.jnt_dofadr[j]
        if model.mj.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            moment = np.cross(c - d.xanchor[j], weight) @ d.xaxis[j]
        else:  # slide
            moment = weight @ d.xaxis[j]
        # qfrc_bias is what must be applied to hold the pose: minus the weight's moment
        assert dbias[dof] == pytest.approx(-moment, abs=1e-12), model.mj.joint(j).name
    lower = model.vadr["neck_pitch"]
    print(f"\n1.7 kg helmet: extra static moment about the lower neck pitch joint "
          f"{-dbias[lower]:+.4f} N m (+ = flexion)")


def test_helmet_mass_zero_leaves_the_model_and_plant_unchanged(model):
    mx, hf = rollout.put_model(model), helmet.head_frame(model.mj, model.head_body)
    st = plant.structure(model)
    for off in (helmet.DEFAULT_COM, (0.1, -0.1, 0.1)):
        mx0 = helmet.apply(mx, hf, 0.0, jnp.asarray(off))
        for name in ("body_mass", "body_ipos", "body_inertia", "body_iquat", "body_subtreemass"):
            assert np.array_equal(getattr(mx0, name), getattr(mx, name)), name
        veh, t1 = plant.carried_inertia(st, rp.default_params(helmet_com=off))
        assert np.array_equal(veh, st.veh_mass) and np.array_equal(t1, st.t1_inertia)


def test_carried_inertia_is_rider_helmet_xml(model, hmodel, xml_helmet):
    """The vehicle drive's carried mass and yaw inertia and the T1 inertias (model.load: mass
    matrix at qpos0) of rider.xml + parameters are those of rider_helmet.xml."""
    mass, off, _ = xml_helmet
    st, sth = plant.structure(model), plant.structure(hmodel)
    veh, t1 = plant.carried_inertia(st, rp.default_params(helmet_mass=mass, helmet_com=off))
    np.testing.assert_allclose(veh, sth.veh_mass, rtol=1e-12)
    np.testing.assert_allclose(t1, sth.t1_inertia, rtol=1e-12)


def test_principal_axes():
    """Jacobi diagonalisation: eigenvalues of numpy's eigh, A = R diag R^T, and a diagonal
    matrix passed through bit for bit (no reordering)."""
    rng = np.random.default_rng(3)
    f = jax.jit(helmet.principal)
    for _ in range(20):
        b = rng.normal(size=(3, 3))
        a = b @ b.T + 0.1 * np.eye(3)
        lam, q = (np.asarray(x) for x in f(jnp.asarray(a)))
        r = np.asarray(helmet._quat_mat(jnp.asarray(q)))
        np.testing.assert_allclose(np.sort(lam), np.linalg.eigvalsh(a), rtol=1e-13)
        np.testing.assert_allclose(r @ np.diag(lam) @ r.T, a, atol=1e-13 * np.abs(a).max())
    diag = np.array([0.0194452, 0.021204, 0.0140703])
    lam, q = f(jnp.diag(jnp.asarray(diag)))
    assert np.array_equal(lam, diag) and np.array_equal(q, [1.0, 0.0, 0.0, 0.0])


def test_principal_compiles_without_exponential_fusion():
    """The compiled diagonalisation holds no fused kernel whose expression, written out per
    output element, explodes (mjx_rider.hlo): unrolled, the 15 chained rotations fused into one
    kernel of ~1e8 (CPU) to ~3e11 (H100) operations per element, and the rollout's first run
    never ended on the GPU. As a scan over sweeps the largest is ~2e3, alone and vmapped."""
    from mjx_rider.hlo import fusion_expansion

    a = jnp.asarray(np.diag([0.019, 0.021, 0.014]) + 1e-3)
    for f, x in ((helmet.principal, a), (jax.vmap(helmet.principal), jnp.stack([a] * 8))):
        text = jax.jit(f).lower(x).compile().as_text()
        worst = fusion_expansion(text, top=1)
        assert worst, "no fusion found: the HLO text format changed, fix mjx_rider.hlo"
        assert worst[0].expanded < 1e5, worst[0]


def test_fusion_expansion_counts_shared_subexpressions_once_per_use():
    """mjx_rider.hlo on a hand-written fused computation (an '=' inside metadata and a
    ``/*index=*/`` comment in a tuple type, as XLA prints them): every use of a shared
    subexpression counts its whole tree again."""
    from mjx_rider.hlo import fusion_expansion

    text = """HloModule m

%fused_computation (param_0: f32[4]) -> f32[4] {
  %param_0 = f32[4]{0} parameter(0)
  %x = f32[4]{0} multiply(%param_0, %param_0), metadata={op_name="a=b"}
  %y = f32[4]{0} add(%x, %x)
  ROOT %z = (f32[4]{0}, /*index=1*/f32[4]{0}) tuple(%y, %y)
}

ENTRY %main (p: f32[4]) -> f32[4] {
  %p = f32[4]{0} parameter(0)
  ROOT %f = f32[4]{0} fusion(%p), kind=kLoop, calls=%fused_computation
}
"""
    (f,) = fusion_expansion(text)
    # param 1; x = 1 + 2 * 1 = 3; y = 1 + 2 * 3 = 7; root = 1 + 2 * 7 = 15
    assert (f.name, f.instructions, f.expanded) == ("%fused_computation", 4, 15.0)


# slow: ~53 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_model_derivatives_match_fd(model, dynamics):
    """d(mass matrix, bias) / d(helmet_mass, helmet_com) by forward-mode AD through the
    combination and its Jacobi rotations vs central differences (float64)."""
    f = dynamics(model)
    (q, v), = _poses(model.mj, n=1, seed=2)
    mass, off = 1.5, jnp.asarray([-0.01, 0.005, 0.02])

    def out(x):
        full, bias, *_ = f(x[0], x[1:], q, v)
        return jnp.concatenate([full.ravel(), bias])

    x0 = jnp.concatenate([jnp.asarray([mass]), off])
    jac = np.asarray(jax.jacfwd(out)(x0))
    h = np.array([1e-4, 1e-5, 1e-5, 1e-5])
    for i in range(4):
        e = np.zeros(4)
        e[i] = h[i]
        fd = (np.asarray(out(x0 + e)) - np.asarray(out(x0 - e))) / (2 * h[i])
        scale = np.abs(fd).max()
        assert scale > 0
        np.testing.assert_allclose(jac[:, i], fd, atol=1e-6 * scale)


def test_kinematics_given_invariants_matches_edited_native_model(model, hmodel):
    """``mjx_rider.kinematics`` as the rollout's step runs it: the helmet-dressed model's
    invariants (``kinematics.invariants``: the bodies' inertial frames and subtree masses, which
    the rollout works out once before its loop) passed to ``fwd_position``, then
    ``fwd_velocity``, at random poses; against native MuJoCo with rider_helmet.xml's helmet
    moved off every axis and reweighed: the mass matrix, the bias forces, the head's subtree
    centre of mass and inertial frame."""
    mass, off = 2.2, np.array([0.03, -0.02, 0.05])
    hj = _moved_helmet(hmodel, mass, off)
    hb, head = hj.body("helmet").id, hmodel.head_body
    mx, hf, pl = rollout.put_model(model), helmet.head_frame(model.mj, head), K.plan(model.mj)

    @jax.jit
    def f(mass, com, q, v):
        mxh = helmet.apply(mx, hf, mass, com)
        inv = K.invariants(mxh)
        d = mjx.make_data(mxh).replace(qpos=q, qvel=v)
        d = K.fwd_velocity(mxh, K.fwd_position(mxh, d, pl, inv), pl)
        return mjx.full_m(mxh, d), d.qfrc_bias, d.subtree_com[head], d.ximat[head]

    assert K.invariants(helmet.apply(mx, hf, mass, off)).imat is not None  # a traced frame
    for q, v in _poses(hj, seed=2):
        full, bias, d = _native(hj, q, v)
        m_x, bias_x, com_x, ximat_x = (np.asarray(a) for a in f(mass, off, q, v))
        assert np.abs(m_x - full).max() < MASS_TOL
        assert np.abs(bias_x - bias).max() < MASS_TOL
        np.testing.assert_allclose(com_x, d.subtree_com[head], rtol=0, atol=1e-14)
        # the merged body's principal frame: its inertia in the world is the native pair's
        rot, lam = ximat_x, np.asarray(helmet.apply(mx, hf, mass, off).body_inertia[head])
        np.testing.assert_allclose(rot @ np.diag(lam) @ rot.T, _pair_inertia(hj, d, head, hb),
                                   atol=1e-13)


# ---- rollouts ----------------------------------------------------------------------------------


# slow: ~58 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_passive_rollout_matches_rider_helmet_xml(run, hmodel, scenario, xml_helmet):
    mass, off, _ = xml_helmet
    drive = scenario.drive()
    got = run(strong(rp.passive_params(helmet_mass=mass, helmet_com=off)), drive)
    want = jit_rollout(hmodel, CFG)(strong(rp.passive_params()), drive)
    assert rollout.status_names(got.status) == rollout.status_names(want.status) == ["ok"]
    pitch, pitch_xml = np.asarray(got.out.head)[:, 0], np.asarray(want.out.head)[:, 0]
    assert np.ptp(pitch_xml) > 5.0  # the pulse moves the head
    err = np.abs(np.asarray(got.out.head) - np.asarray(want.out.head)).max()
    print(f"\nrider.xml + helmet parameters vs rider_helmet.xml: max |d head angle| {err:.2g} deg "
          f"(pitch {pitch.min():.2f}..{pitch.max():.2f} deg)")
    assert err < PITCH_TOL_DEG
    np.testing.assert_allclose(got.out.t1, want.out.t1, rtol=0, atol=PITCH_TOL_DEG)
    np.testing.assert_allclose(got.out.vehicle_error, want.out.vehicle_error, rtol=0, atol=1e-12)


# ~38 s on 2 cores (two rollout compiles): -m slow; the default suite keeps the model- and
# plant-level check (test_helmet_mass_zero_leaves_the_model_and_plant_unchanged)
@pytest.mark.slow
def test_helmet_mass_zero_is_the_rollout_without_helmet_code(run, model, scenario, monkeypatch):
    """Default parameters (helmet_mass 0) through the rollout give the same bits as the rollout
    with the helmet code patched out (today's path before the feature: the MJCF's head, the
    plant's own carried inertias)."""
    drive = scenario.drive()
    p = strong(rp.default_params())
    got = run(p, drive)
    monkeypatch.setattr(helmet, "apply", lambda mx, hf, mass, com: mx)
    monkeypatch.setattr(plant, "carried_inertia", lambda st, p: (st.veh_mass, st.t1_inertia))
    want = jit_rollout(model, CFG)(p, drive)
    for name, a, b in zip(got.out._fields, got.out, want.out, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b)), name
    assert np.array_equal(got.status, want.status)


# slow: ~63 s on the 2 CI cores, over the default suite's budget; runs under -m slow
@pytest.mark.slow
def test_batch_vmaps_over_helmets_and_heavier_flexes_more(model, run, scenario):
    """One vmapped Batch over helmet masses 0, 1, 2 kg = three single rollouts; a heavier
    helmet flexes the passive head further in a braking pulse."""
    masses = (0.0, 1.0, 2.0)
    ps = [strong(rp.passive_params(helmet_mass=m)) for m in masses]
    b = batch.make_batch(model, [scenario], CFG, mode="vmap")
    res = b.run(batch.stack_params(ps), progress=False)
    assert (res.status == 0).all()
    peaks = []
    for i, p in enumerate(ps):
        one = run(p, scenario.drive())
        np.testing.assert_allclose(res.values.head[i, 0], one.out.head, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.values.activation[i, 0], one.out.activation, atol=1e-12)
        t = np.asarray(one.out.t) + scenario.t[0]
        peaks.append(float(np.asarray(one.out.head)[t >= 0, 0].max()))
    print("\npassive peak flexion in a 0.3 s 0.5 g braking pulse: "
          + ", ".join(f"{m:g} kg {pk:.2f} deg" for m, pk in zip(masses, peaks, strict=True)))
    assert peaks[0] < peaks[1] < peaks[2]


@pytest.mark.slow
def test_rollout_derivative_matches_fd(model, run, scenario):
    """d(mean head pitch of a 0.4 s rollout) / d helmet_mass by forward-mode AD (what
    ``sensitivity --method local`` uses) vs central differences, float64 (measured: 3e-8
    relative passive, 3e-9 active; ~70 s to compile on 2 CPU cores, hence slow)."""
    ro, mx = rollout.make_rollout(model, CFG), rollout.put_model(model)
    drive = scenario.drive()
    base = strong(rp.passive_params())

    def mean_pitch(m):
        return jnp.mean(ro(mx, base._replace(helmet_mass=m), drive).out.head[:, 0])

    _, ad = jax.jit(lambda m: jax.jvp(mean_pitch, (m,), (jnp.ones_like(m),)))(jnp.float64(1.5))
    h = 1e-3

    def at(m):
        return float(jnp.mean(run(base._replace(helmet_mass=jnp.float64(m)), drive).out.head[:, 0]))

    fd = (at(1.5 + h) - at(1.5 - h)) / (2 * h)
    assert float(ad) == pytest.approx(fd, rel=1e-4)


# ---- names, bounds, specs ----------------------------------------------------------------------


def test_spec_names_and_bounds():
    names = known_names()
    assert {"helmet_mass", "helmet_com", "helmet_com.x", "helmet_com.z"} <= set(names)
    spec = ParamSpec((Free("helmet_mass", 0.0, 2.0), Free("helmet_com.z", -0.05, 0.05)),
                     base=rp.passive_params())
    assert spec.names == ("helmet_mass", "helmet_com.z")
    p = spec.from_values(jnp.asarray([1.2, 0.03]))
    assert float(p.helmet_mass) == pytest.approx(1.2)
    np.testing.assert_allclose(p.helmet_com, [-0.01, 0.0, 0.03])
    with pytest.raises(InputError, match=r"parameter helmet_mass = -1: must be in \[0, 2\.5\] "
                       r"\(kg\); 0 = no helmet"):
        rp.from_dict({"helmet_mass": -1})
    with pytest.raises(InputError, match=r"parameter helmet_com\.z = 0\.2: must be in "
                       r"\[-0\.1, 0\.1\] \(m\)"):
        rp.default_params(helmet_com=[0.0, 0.0, 0.2])
    d = rp.to_dict(rp.default_params(helmet_mass=1.5))
    assert d["helmet_mass"] == 1.5 and d["helmet_com"] == [-0.01, 0.0, 0.02]
    assert float(rp.from_dict(d).helmet_mass) == 1.5


def test_simulate_bad_helmet_is_one_line(tmp_path, capsys):
    from mjx_rider import cli

    p = tmp_path / "helmet.json"
    p.write_text(json.dumps({"helmet_mass": -1}))
    rc = cli.main(["simulate", "--scenario", "standstill", "--params", str(p),
                   "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"{p}: parameter helmet_mass = -1: must be in [0, 2.5] (kg)" in err


def test_helmet_spec_file_loads():
    spec = ParamSpec.load(ROOT / "experiments" / "spec_helmet.json")
    assert spec.names == ("helmet_mass", "helmet_com.x", "helmet_com.z")
    assert float(spec.base.helmet_mass) == 1.5
    np.testing.assert_allclose(spec.init_values(), [1.5, -0.01, 0.02])
