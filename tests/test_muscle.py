"""Tests for mjx_rider.muscle: MuJoCo 3.17's own muscle functions are the oracle.

float64 throughout (tests/conftest.py).
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_rider import muscle
from mjx_rider.muscle import HillConstants

# Jitted once at import: op-by-op (eager) dispatch compiles every primitive separately and would
# make this file several times slower. Each function is traced whole, as callers use it.
force_length = jax.jit(muscle.force_length)
force_velocity = jax.jit(muscle.force_velocity)
passive_force = jax.jit(muscle.passive_force)
fibre_state = jax.jit(muscle.fibre_state)
tendon_force = jax.jit(muscle.tendon_force)
activation_step = jax.jit(muscle.activation_step)

C = HillConstants()
A_KINK = 0.5 * (C.lmin + 1.0)  # 0.75
B_KINK = 0.5 * (1.0 + C.lmax)  # 1.3
Y_KINK = C.fvmax - 1.0  # 0.2
L_KINKS = (C.lmin, A_KINK, 1.0, B_KINK, C.lmax)
V_KINKS = (-1.0, 0.0, Y_KINK)

# MuJoCo normalisation: L0 = (lr1 - lr0)/(r1 - r0), L = r0 + (len - lr0)/L0, V = vel/(L0*vmax).
# With range = (0.75, 1.05) and lengthrange = (0.75*L0, 1.05*L0) this is L = len/L0 up to rounding.
L0 = 0.12  # m, a neck-muscle-sized optimal length
RANGE = (0.75, 1.05)
LENGTHRANGE = np.array([RANGE[0] * L0, RANGE[1] * L0])
PRM = np.array([*RANGE, 1.0, 200.0, C.lmin, C.lmax, C.vmax, C.fpmax, C.fvmax])  # force = 1 N
# Tolerance 1e-12: MuJoCo recomputes L0 from the length range and L = r0 + (len - lr0)/L0, which
# differs from len/L0 by a few ulps (~1e-16); the curves have slopes <= ~5, so the values agree to
# ~1e-15. 1e-12 leaves margin but would catch any wrong constant or branch (errors >= 1e-3).
TOL = 1e-12


def _dense(kinks, lo, hi, n=2001):
    """Uniform grid on [lo, hi] plus each kink and its immediate neighbours."""
    extra = [k + d for k in kinks for d in (-1e-9, 0.0, 1e-9)]
    return np.unique(np.concatenate([np.linspace(lo, hi, n), extra]))


# ---------------------------------------------------------------- 1. curves vs MuJoCo


def test_force_length_matches_mujoco():
    lgrid = _dense(L_KINKS, 0.0, 2.5)
    ours = np.asarray(force_length(jnp.asarray(lgrid), C.lmin, C.lmax))
    # V = 0 -> FV = 1, so -gain = force * FL.
    ref = np.array([-mujoco.mju_muscleGain(l * L0, 0.0, LENGTHRANGE, 1.0, PRM) for l in lgrid])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)
    # mju_muscleGainLength is not in the bindings; check the gain curve covers all five pieces.
    assert (ref == 0).sum() > 100 and ref.max() == pytest.approx(1.0)
    assert np.all(ours >= 0)


def test_force_length_other_limits():
    prm = PRM.copy()
    prm[4], prm[5] = 0.4, 1.9
    lgrid = _dense((0.4, 0.7, 1.0, 1.45, 1.9), 0.0, 2.5, 501)
    ours = np.asarray(force_length(jnp.asarray(lgrid), 0.4, 1.9))
    ref = np.array([-mujoco.mju_muscleGain(l * L0, 0.0, LENGTHRANGE, 1.0, prm) for l in lgrid])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)


def test_force_velocity_matches_mujoco():
    vgrid = _dense(V_KINKS, -2.0, 1.0)
    ours = np.asarray(force_velocity(jnp.asarray(vgrid), C.fvmax))
    # len = L0 -> L = 1 (to an ulp) -> FL = 1, so -gain = force * FV.
    ref = np.array(
        [-mujoco.mju_muscleGain(L0, v * L0 * C.vmax, LENGTHRANGE, 1.0, PRM) for v in vgrid]
    )
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)
    assert ref.min() == 0 and ref.max() == pytest.approx(C.fvmax)  # both flat branches hit


@pytest.mark.parametrize("vmax, fvmax", [(10.0, 1.4), (6.0, 1.8)])
def test_force_velocity_other_constants_match_mujoco(vmax, fvmax):
    # RiderParams.muscle_vmax / muscle_fvmax: the published ranges (Thelen 2003; Katz 1939)
    prm = PRM.copy()
    prm[6], prm[8] = vmax, fvmax
    vgrid = _dense((-1.0, 0.0, fvmax - 1.0), -2.0, 1.5)
    ours = np.asarray(force_velocity(jnp.asarray(vgrid), fvmax))
    ref = np.array(
        [-mujoco.mju_muscleGain(L0, v * L0 * vmax, LENGTHRANGE, 1.0, prm) for v in vgrid]
    )
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)
    assert ref.max() == pytest.approx(fvmax)


def test_plant_muscles_use_the_params_vmax_and_fvmax():
    """The plant's tendon tensions (plant.plant_step) for a RiderParams with non-default
    muscle_vmax / muscle_fvmax equal MuJoCo's muscle gain and bias with those constants, muscle
    by muscle, at lengths and velocities that reach every force-velocity branch."""
    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import plant

    model = M.load()
    st = plant.structure(model)
    n = len(model.muscle_names)
    rng = np.random.default_rng(3)
    cos_p = np.cos(st.pennation)
    l_norm = rng.uniform(0.6, 1.5, n)
    vmax, fvmax = 9.0, 1.6
    v_norm = rng.uniform(-1.2, 0.9, n)  # shortening past vmax, concentric, eccentric, plateau
    ten_len = np.zeros(model.mj.ntendon)
    ten_vel = np.zeros(model.mj.ntendon)
    ten_len[:n] = st.lts + l_norm * st.lopt * cos_p
    ten_vel[:n] = v_norm * st.lopt * vmax * cos_p
    p = rp.default_params(muscle_vmax=vmax, muscle_fvmax=fvmax, feedback=0.0)
    act = rng.uniform(0.0, 1.0, n)
    state = plant.plant_init(st, p, jnp.zeros(3), 2, jnp.float64)._replace(act=jnp.asarray(act))
    import mujoco

    kin = mujoco.MjData(model.mj)  # the neutral pose: the chin is off the chest
    mujoco.mj_kinematics(model.mj, kin)
    sens = plant.read_sensors(st, kin, ten_len, ten_vel, model.mj.qpos0, np.zeros(model.mj.nv))
    ref = plant.Reference(jnp.zeros(4), jnp.zeros(4), jnp.zeros(4), jnp.zeros(2), jnp.zeros(2),
                          jnp.asarray(0.0))
    step = jax.jit(lambda p, s: plant.plant_step(st, plant.DEFAULTS, p, s, sens, ref))
    _, out = step(p, state)
    hill = plant.DEFAULTS.hill
    prm = np.array([*RANGE, 1.0, 200.0, hill.lmin, hill.lmax, vmax, hill.fpmax, fvmax])
    f0 = (np.asarray(p.strength) @ st.group_mask) * st.f0
    ref_f = np.array([
        f0[i] * cos_p[i] * (
            -act[i] * mujoco.mju_muscleGain(l_norm[i] * L0, v_norm[i] * L0 * vmax, LENGTHRANGE,
                                            1.0, prm)
            - mujoco.mju_muscleBias(l_norm[i] * L0, LENGTHRANGE, 1.0, prm))
        for i in range(n)])
    np.testing.assert_allclose(np.asarray(out.tension), ref_f, rtol=1e-9, atol=1e-9)
    # and the defaults' curve differs there (the parameters reach the muscles)
    _, out0 = step(rp.default_params(feedback=0.0), state)
    assert np.abs(np.asarray(out0.tension) - ref_f).max() > 1.0


def test_passive_force_matches_mujoco():
    lgrid = _dense((1.0, B_KINK, C.lmax), 0.0, 3.0)
    ours = np.asarray(passive_force(jnp.asarray(lgrid), C.lmax, C.fpmax))
    ref = np.array([-mujoco.mju_muscleBias(l * L0, LENGTHRANGE, 1.0, PRM) for l in lgrid])
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)
    assert np.all(ours >= 0)
    # MuJoCo's FP is linear above b = 1.3 and is 1.5*fpmax at lmax (fpmax itself at 1.45),
    # although fpmax is documented as "passive force generated at lmax".
    assert float(passive_force(B_KINK)) == pytest.approx(0.5 * C.fpmax, rel=1e-14)
    assert float(passive_force(1.45)) == pytest.approx(C.fpmax, rel=1e-14)
    assert float(passive_force(C.lmax)) == pytest.approx(1.5 * C.fpmax, rel=1e-14)


def test_product_matches_mujoco_gain():
    # Joint (L, V) grid: -gain = FL(L) * FV(V) for every branch pair.
    lg = _dense(L_KINKS, 0.3, 1.8, 61)
    vg = _dense(V_KINKS, -1.5, 0.6, 41)
    L, V = np.meshgrid(lg, vg)
    ours = np.asarray(force_length(jnp.asarray(L)) * force_velocity(jnp.asarray(V)))
    ref = np.vectorize(
        lambda l, v: -mujoco.mju_muscleGain(l * L0, v * L0 * C.vmax, LENGTHRANGE, 1.0, PRM)
    )(L, V)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=TOL)


# ---------------------------------------------------------------- 2. activation vs MuJoCo

ACT_PAIRS = [  # (ctrl, act): activation, deactivation, clipped ctrl, act outside [0, 1], equal
    (1.0, 0.0),
    (0.8, 0.3),
    (0.31, 0.3),
    (1.5, 0.2),
    (0.0, 1.0),
    (0.2, 0.7),
    (-0.4, 0.5),
    (0.2, 1.3),
    (0.5, 0.5),
    (0.9, 0.95),
    (0.6, -0.1),
]


@pytest.mark.parametrize("taus", [(0.01, 0.04), (0.005, 0.06)])
def test_activation_rate_matches_mujoco(taus):
    tau_act, tau_deact = taus
    prm = np.array([tau_act, tau_deact, 0.0])  # tausmooth = 0: hard switch
    ctrl = jnp.array([c for c, _ in ACT_PAIRS])
    act = jnp.array([a for _, a in ACT_PAIRS])
    ref = np.array([mujoco.mju_muscleDynamics(c, a, prm) for c, a in ACT_PAIRS])
    assert (ref > 0).any() and (ref < 0).any()

    def step(dt):
        return muscle.activation_step(act, ctrl, dt, tau_act, tau_deact)

    # Exact: d act_new / d dt at dt = 0 is (exc - act)/tau.
    rate0 = np.asarray(jax.jit(jax.jacfwd(step))(0.0))
    np.testing.assert_allclose(rate0, ref, rtol=1e-12, atol=1e-12)
    # Finite small step: (act_new - act)/dt = (exc - act)/tau * (1 - dt/(2 tau) + ...).
    dt = 1e-8
    rate = (np.asarray(step(dt)) - np.asarray(act)) / dt
    np.testing.assert_allclose(rate, ref, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------- 3. tendon force

F0, LOPT, LTS = 250.0, 0.08, 0.05


@pytest.mark.parametrize("pen", [0.0, 0.1, 0.35])
def test_tendon_force_closed_forms(pen):
    cos = np.cos(pen)
    l_mt_opt = LTS + LOPT * cos  # l_norm = 1
    ln, vn = fibre_state(l_mt_opt, 0.0, LOPT, LTS, pen, C.vmax)
    assert float(ln) == pytest.approx(1.0, abs=1e-14) and float(vn) == 0.0
    # isometric, optimal length, full activation: FL = FV = 1, FP = 0
    f = tendon_force(1.0, l_mt_opt, 0.0, F0, LOPT, LTS, pen)
    assert float(f) == pytest.approx(F0 * cos, rel=1e-13)
    # passive only, stretched to l_norm = 1.2 and 1.5 (quadratic and linear FP branches)
    for ln_ in (1.2, 1.5):
        l_mt = LTS + ln_ * LOPT * cos
        f = tendon_force(0.0, l_mt, 0.03, F0, LOPT, LTS, pen)
        assert float(f) == pytest.approx(F0 * float(passive_force(ln_)) * cos, rel=1e-12)
        assert float(f) > 0
    # velocity: v_norm = -0.5 -> FV = 0.25
    v_mt = -0.5 * LOPT * C.vmax * cos
    f = tendon_force(1.0, l_mt_opt, v_mt, F0, LOPT, LTS, pen)
    assert float(f) == pytest.approx(0.25 * F0 * cos, rel=1e-12)


def test_tendon_force_nonnegative():
    act = jnp.linspace(-0.2, 1.2, 15)[:, None, None]
    l_mt = jnp.linspace(LTS, LTS + 2.5 * LOPT, 41)[None, :, None]
    v_mt = jnp.linspace(-3 * LOPT * C.vmax, 3 * LOPT * C.vmax, 31)[None, None, :]
    f = tendon_force(act, l_mt, v_mt, F0, LOPT, LTS, 0.2)
    assert f.shape == (15, 41, 31)
    assert bool(jnp.all(f >= 0)) and bool(jnp.all(jnp.isfinite(f)))


def test_tendon_force_shortening_past_vmax_is_passive():
    l_mt = LTS + 1.4 * LOPT
    f = tendon_force(1.0, l_mt, -2.0 * LOPT * C.vmax, F0, LOPT, LTS, 0.0)
    assert float(f) == pytest.approx(F0 * float(passive_force(1.4)), rel=1e-13)


def test_tendon_force_equals_native_muscle_actuator():
    """End to end: a native <muscle> on a tendon vs a <motor tendon> driven with ctrl = -F.

    Fixed tendon = slide joint (ten_length = qpos, ten_velocity = qvel). With pennation 0,
    MuJoCo's L = r0 + (len - lr0)/L0 equals our (l_mt - lts)/lopt when L0 = lopt and
    lengthrange = lts + range*lopt; V = vel/(L0*vmax) is ours. Both actuators must give the same
    actuator_force, and it must be negative (pulling the tendon shorter).
    """
    lr = (LTS + RANGE[0] * LOPT, LTS + RANGE[1] * LOPT)
    xml = f"""<mujoco><compiler><lengthrange mode="none"/></compiler><worldbody><body>
      <joint name="j" type="slide"/><geom size=".05" mass="1"/></body></worldbody>
      <tendon><fixed name="t"><joint joint="j" coef="1"/></fixed></tendon>
      <actuator><muscle tendon="t" force="{F0}" lengthrange="{lr[0]!r} {lr[1]!r}"/>
      <motor tendon="t" gear="1"/></actuator></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    for act, ln, vn in [(0.6, 1.0, 0.0), (0.3, 0.7, -0.4), (1.0, 1.2, 0.1), (0.0, 1.5, 0.5)]:
        d.qpos[0] = LTS + ln * LOPT
        d.qvel[0] = vn * LOPT * C.vmax
        d.act[0] = act
        f = float(tendon_force(act, d.qpos[0], d.qvel[0], F0, LOPT, LTS, 0.0))
        d.ctrl[1] = -f
        mujoco.mj_forward(m, d)
        assert d.ten_length[0] == d.qpos[0] and d.ten_velocity[0] == d.qvel[0]
        assert d.actuator_force[0] == pytest.approx(-f, rel=1e-12, abs=1e-9)
        assert d.actuator_force[1] == pytest.approx(-f, rel=1e-15, abs=1e-12)
        assert f > 0 and d.qfrc_actuator[0] < 0


# ---------------------------------------------------------------- 4. gradients

TF_ARGS = ("act", "l_mt", "v_mt", "f0", "lopt")
PEN = 0.15
COS = np.cos(PEN)


@jax.jit
def _tf(act, l_mt, v_mt, f0, lopt):
    return muscle.tendon_force(act, l_mt, v_mt, f0, lopt, LTS, PEN)


_TF_GRAD = jax.jit(jax.grad(_tf, argnums=(0, 1, 2, 3, 4)))
_TF_VGRAD = jax.jit(jax.vmap(_TF_GRAD))


def _tf_point(act, ln, vn):
    return (act, LTS + ln * LOPT * COS, vn * LOPT * C.vmax * COS, F0, LOPT)


def _grads(grad_fn, point):
    return [float(g) for g in grad_fn(*point)]


def _central_fd(fn, point, h=1e-6):
    out = []
    for i in range(len(point)):
        up = list(point)
        dn = list(point)
        up[i] += h
        dn[i] -= h
        out.append((float(fn(*up)) - float(fn(*dn))) / (2 * h))
    return out


def test_curve_grads_finite_at_kinks():
    kinks = np.array([*L_KINKS, *V_KINKS, 0.0, 2.0, 3.0])
    pts = jnp.asarray(np.stack([kinks - 1e-9, kinks, kinks + 1e-9]))  # (3, nk)
    for fn in (muscle.force_length, muscle.force_velocity, muscle.passive_force):
        g = np.asarray(jax.jit(jax.vmap(jax.vmap(jax.grad(fn))))(pts))
        assert np.all(np.isfinite(g)), fn.__name__
        # C1 curves: the gradient at a kink equals both one-sided limits (no jump).
        np.testing.assert_allclose(g[1], g[0], atol=1e-6)
        np.testing.assert_allclose(g[1], g[2], atol=1e-6)


def test_tendon_force_grads_finite_on_grid_with_kinks():
    ln = jnp.array([0.0, 0.3, *L_KINKS, 0.9, 1.1, 2.0])
    vn = jnp.array([-2.0, *V_KINKS, -0.5, 0.1, 1.0])
    act = jnp.array([0.0, 0.5, 1.0])
    A, LN, VN = (x.ravel() for x in jnp.meshgrid(act, ln, vn, indexing="ij"))
    l_mt = LTS + LN * LOPT * COS
    v_mt = VN * LOPT * C.vmax * COS
    f0 = jnp.full_like(A, F0)
    lopt = jnp.full_like(A, LOPT)
    g = _TF_VGRAD(A, l_mt, v_mt, f0, lopt)
    for name, gi in zip(TF_ARGS, g, strict=True):
        assert bool(jnp.all(jnp.isfinite(gi))), name
    # and the exact kinks of the curves themselves (lopt = 1, lts = 0: l_norm = l_mt exactly)
    kinks = jnp.array(L_KINKS)
    one = jnp.ones_like(kinks)
    gk = jax.jit(jax.vmap(jax.grad(muscle.tendon_force, argnums=(0, 1, 2, 3, 4))))(
        one, kinks, 0 * one, F0 * one, one, 0 * one, 0 * one
    )
    for gi in gk:
        assert bool(jnp.all(jnp.isfinite(gi)))
    # float32 (the MJX setting) as well
    g32 = _TF_VGRAD(*(x.astype(jnp.float32) for x in (A, l_mt, v_mt, f0, lopt)))
    for name, gi in zip(TF_ARGS, g32, strict=True):
        assert gi.dtype == jnp.float32 and bool(jnp.all(jnp.isfinite(gi))), name


SMOOTH_TF = [  # (act, l_norm, v_norm) away from every kink, covering every branch
    (0.7, 0.6, -0.6),
    (0.3, 0.86, -0.2),
    (0.95, 0.97, 0.05),
    (0.55, 1.12, 0.13),
    (0.9, 1.2, -0.35),
    (0.4, 1.45, 0.5),
    (0.8, 1.75, 0.1),
    (0.6, 0.4, -1.3),
    (0.2, 1.05, -1.4),
]


@pytest.mark.parametrize("act,ln,vn", SMOOTH_TF)
def test_tendon_force_grads_match_fd(act, ln, vn):
    point = _tf_point(act, ln, vn)
    ad = _grads(_TF_GRAD, point)
    fd = _central_fd(_tf, point)
    for name, a, d in zip(TF_ARGS, ad, fd, strict=True):
        assert a == pytest.approx(d, rel=1e-5, abs=1e-6), name


@jax.jit
def _act(act, exc, tau_act, tau_deact):
    return muscle.activation_step(act, exc, 2e-3, tau_act, tau_deact)


_ACT_GRAD = jax.jit(jax.grad(_act, argnums=(0, 1, 2, 3)))


def test_activation_grads_finite_everywhere():
    act = jnp.array([-0.1, 0.0, 0.3, 0.5, 1.0, 1.1])
    exc = jnp.array([-0.5, 0.0, 0.3, 0.5, 1.0, 1.5])
    taus = jnp.array([0.0, 1e-12, 1e-6, 1e-3, 0.01, 0.04])
    dts = jnp.array([0.0, 1e-5, 1e-3, 0.1])
    grids = jnp.meshgrid(act, exc, taus, taus, dts, indexing="ij")
    a, e, ta, td, dt = (x.ravel() for x in grids)
    vgrad = jax.jit(jax.vmap(jax.grad(muscle.activation_step, argnums=(0, 1, 2, 3, 4))))
    g = vgrad(a, e, dt, ta, td)
    for gi in g:
        assert bool(jnp.all(jnp.isfinite(gi)))
    out = activation_step(a, e, dt, ta, td)
    assert bool(jnp.all(jnp.isfinite(out)))
    g32 = vgrad(*(x.astype(jnp.float32) for x in (a, e, dt, ta, td)))
    for gi in g32:
        assert bool(jnp.all(jnp.isfinite(gi)))


@pytest.mark.parametrize(
    "act,exc",
    # exc strictly inside (0, 1): the excitation clip is a kink at 0 and 1
    [(0.2, 0.9), (0.6, 0.65), (0.8, 0.1), (0.5, 0.3), (0.05, 0.01), (0.3, 0.99)],
)
def test_activation_grads_match_fd(act, exc):
    point = (act, exc, 0.01, 0.04)
    ad = _grads(_ACT_GRAD, point)
    fd = _central_fd(_act, point)
    for name, a, d in zip(("act", "exc", "tau_act", "tau_deact"), ad, fd, strict=True):
        assert a == pytest.approx(d, rel=1e-5, abs=1e-9), name


# ---------------------------------------------------------------- 5. activation behaviour


def test_activation_tau_zero_is_instant():
    act = jnp.array([0.0, 0.3, 1.0, 0.7, 0.2, 0.9])
    exc = jnp.array([1.0, 0.8, 0.0, 0.1, -0.3, 1.7])
    for dt in (1e-3, 2e-3, 0.01):
        out = activation_step(act, exc, dt, 0.0, 0.0)
        np.testing.assert_array_equal(np.asarray(out), np.clip(np.asarray(exc), 0, 1))


def test_activation_converges_and_stays_bounded():
    exc = jnp.array([0.0, 0.25, 0.6, 1.0, 1.4])
    act0 = jnp.array([1.0, 0.9, 0.0, 0.1, 0.5])

    def body(a, _):
        a = muscle.activation_step(a, exc, 0.01, 0.01, 0.04)
        return a, a

    # 200 steps of 10 ms = 2 s >> the slowest time constant, tau_deact/0.5 = 80 ms
    final, traj = jax.jit(lambda a0: jax.lax.scan(body, a0, None, length=200))(act0)
    np.testing.assert_allclose(np.asarray(final), np.clip(np.asarray(exc), 0, 1), atol=1e-9)
    assert bool(jnp.all((traj >= 0) & (traj <= 1)))
    # monotone approach, no overshoot even with dt >> tau
    big = activation_step(act0, exc, 1.0, 0.01, 0.04)
    lo = jnp.minimum(act0, jnp.clip(exc, 0, 1))
    hi = jnp.maximum(act0, jnp.clip(exc, 0, 1))
    assert bool(jnp.all((big >= lo) & (big <= hi)))


def test_activation_asymmetric():
    # activating is faster than deactivating with the default time constants
    up = float(activation_step(0.0, 1.0, 5e-3)) - 0.0
    down = 1.0 - float(activation_step(1.0, 0.0, 5e-3))
    assert up > down > 0


def test_vmap_equals_loop():
    rng = np.random.default_rng(0)
    n = 7
    act = rng.uniform(0, 1, n)
    exc = rng.uniform(-0.2, 1.2, n)
    ta = rng.uniform(0.005, 0.02, n)
    td = rng.uniform(0.02, 0.08, n)
    va = jax.jit(jax.vmap(muscle.activation_step, in_axes=(0, 0, None, 0, 0)))
    vm = va(act, exc, 1e-3, ta, td)
    loop = [float(activation_step(act[i], exc[i], 1e-3, ta[i], td[i])) for i in range(n)]
    np.testing.assert_allclose(np.asarray(vm), loop, rtol=1e-14, atol=0)
    # broadcasting equals vmap too
    bc = activation_step(act, exc, 1e-3, ta, td)
    np.testing.assert_allclose(np.asarray(bc), loop, rtol=1e-14)

    l_mt = LTS + rng.uniform(0.4, 1.8, n) * LOPT
    v_mt = rng.uniform(-1, 1, n) * LOPT * C.vmax
    f0 = rng.uniform(50, 500, n)
    pen = rng.uniform(0, 0.4, n)
    tf = jax.jit(jax.vmap(muscle.tendon_force, in_axes=(0, 0, 0, 0, None, None, 0)))
    vm = tf(act, l_mt, v_mt, f0, LOPT, LTS, pen)
    loop = [
        float(tendon_force(act[i], l_mt[i], v_mt[i], f0[i], LOPT, LTS, pen[i])) for i in range(n)
    ]
    np.testing.assert_allclose(np.asarray(vm), loop, rtol=1e-14, atol=1e-12)


def test_constants_are_mujoco_defaults():
    # <muscle> defaults: lmin, lmax, vmax, fpmax, fvmax and timeconst.
    m = mujoco.MjModel.from_xml_string(
        """<mujoco><worldbody><body><joint name="j" type="slide" range="-1 1"/>
        <geom size=".1"/></body></worldbody><actuator><muscle joint="j"/></actuator></mujoco>"""
    )
    assert tuple(m.actuator_gainprm[0, 4:9]) == tuple(HillConstants())
    assert tuple(m.actuator_dynprm[0, :2]) == (0.01, 0.04)
    assert muscle.MINVAL == 1e-15
