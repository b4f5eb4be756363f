"""Nonlinear passive neck (``mjx_rider.passive``, ``mjx_rider.passive_statics``).

Oracles: the closed form of the curve at its defining points, JAX autodiff against the module's
own analytic stiffness and central finite differences, native MuJoCo (statics with the muscles'
parallel elastic forces, and a released-head simulation against the matrix-exponential solution
of the linearised equations), Nightingale et al.'s segment data and Ferrario et al.'s ROM.
"""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_rider import passive
from mjx_rider import passive_statics as ps
from mjx_rider.model import NECK_DOFS, load

ROOT = Path(__file__).resolve().parents[1]


def _p(n=1, **kw):
    base = dict(
        k0=jnp.full(n, 2.0),
        theta_pos=jnp.full(n, 0.8),
        theta_neg=jnp.full(n, 0.6),
        beta_pos=jnp.full(n, 5.0),
        beta_neg=jnp.full(n, 8.0),
        damping=jnp.full(n, 0.3),
    )
    base.update(kw)
    return passive.PassiveParams(**base)


def test_end_of_range_angle_and_neutral_slope():
    p = _p()
    m_pos = passive.elastic_moment(jnp.array([0.8]), p)
    m_neg = passive.elastic_moment(jnp.array([-0.6]), p)
    assert float(m_pos[0]) == pytest.approx(passive.M_END, rel=1e-12)
    assert float(m_neg[0]) == pytest.approx(-passive.M_END, rel=1e-12)
    assert float(passive.stiffness(jnp.array([0.0]), p)[0]) == pytest.approx(2.0)
    # odd around neutral with the same slope on both sides, zero at zero
    assert float(passive.elastic_moment(jnp.array([0.0]), p)[0]) == 0.0
    h = 1e-7
    sl_p = float(passive.elastic_moment(jnp.array([h]), p)[0]) / h
    sl_n = float(passive.elastic_moment(jnp.array([-h]), p)[0]) / -h
    assert sl_p == pytest.approx(2.0, rel=1e-5) and sl_n == pytest.approx(2.0, rel=1e-5)


def test_c1_at_the_cap_and_finite_far_beyond():
    p = _p()
    xp, xn = (float(x[0]) for x in passive.cap_angles(p))
    assert xp > 0.8 and xn > 0.6
    m_at_cap = float(passive.elastic_moment(jnp.array([xp]), p)[0])
    assert m_at_cap == pytest.approx(passive.M_CAP, rel=0.05)  # the cap is where M ~ m_cap
    k = passive.stiffness
    for x in (xp, -xn):
        left = float(k(jnp.array([x - 1e-6]), p)[0])
        right = float(k(jnp.array([x + 1e-6]), p)[0])
        assert right == pytest.approx(left, rel=1e-4)  # C1 at the cap
    q = jnp.array([-50.0, -5.0, 5.0, 50.0, 1e4])
    pn = _p(5)
    m = passive.elastic_moment(q, pn)
    g = jax.vmap(jax.grad(lambda x: passive.elastic_moment(x[None], _p())[0]))(q)
    assert np.all(np.isfinite(np.asarray(m))) and np.all(np.isfinite(np.asarray(g)))
    # float32: no overflow either
    m32 = passive.elastic_moment(q.astype(jnp.float32), jax.tree_util.tree_map(
        lambda a: jnp.asarray(a, jnp.float32), pn))  # fmt: skip
    assert m32.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(m32)))


def test_stiffness_is_the_derivative_and_gradients_match_fd():
    p = _p(k_tone=jnp.array([1.5]), theta_tone=jnp.array([0.2]), bias=jnp.array([0.3]))
    qs = np.array([-1.5, -0.6, -0.2, -1e-3, 0.0, 1e-3, 0.3, 0.8, 1.4])
    auto = jax.vmap(jax.grad(lambda x: passive.elastic_moment(x[None], p)[0]))(jnp.asarray(qs))
    toned = _p(9, k_tone=jnp.full(9, 1.5), theta_tone=jnp.full(9, 0.2))
    ana = passive.stiffness(jnp.asarray(qs), toned)
    np.testing.assert_allclose(np.asarray(auto), np.asarray(ana), rtol=1e-9)
    # gradient of the torque w.r.t. every parameter, central differences
    q, qd = jnp.array([0.7]), jnp.array([0.4])

    def f(theta_pos, beta_pos, k0, damping):
        pp = p._replace(theta_pos=theta_pos, beta_pos=beta_pos, k0=k0, damping=damping)
        return passive.passive_torque(q, qd, pp)[0]

    args = (jnp.array([0.8]), jnp.array([5.0]), jnp.array([2.0]), jnp.array([0.3]))
    grads = jax.grad(f, argnums=(0, 1, 2, 3))(*args)
    for i, g in enumerate(grads):
        a_p = list(args)
        a_m = list(args)
        a_p[i] = args[i] + 1e-6
        a_m[i] = args[i] - 1e-6
        fd = (float(f(*a_p)) - float(f(*a_m))) / 2e-6
        assert float(g[0]) == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_torque_signs_bias_and_damping():
    p = _p(bias=jnp.array([0.5]))
    assert float(passive.passive_torque(jnp.array([0.3]), jnp.array([0.0]), p)[0]) < 0.5
    assert float(passive.passive_torque(jnp.array([-0.3]), jnp.array([0.0]), p)[0]) > 0.5
    t = passive.passive_torque(jnp.array([0.0]), jnp.array([2.0]), p)
    assert float(t[0]) == pytest.approx(0.5 - 0.3 * 2.0)


def test_scaled_directions():
    dofs = ("neck_pitch", "neck_roll", "head_yaw")
    p = _p(3)
    # rom scale 1.5 on lateral: the roll curve stretches exactly along the angle
    s = passive.scaled(p, dofs, rom_scale=[1.0, 1.0, 1.5, 1.0])
    q = jnp.array([0.0, 0.5, 0.0])
    np.testing.assert_allclose(
        float(passive.elastic_moment(q * 1.5, s)[1]),
        float(passive.elastic_moment(q, p)[1]),
        rtol=1e-12,
    )
    # stiffness scale 2 on flexion doubles the stiffening part of pitch + only
    s2 = passive.scaled(p, dofs, stiffness_scale=[2.0, 1.0, 1.0, 1.0])
    a = float(passive.elastic_moment(jnp.array([0.8, 0, 0]), p)[0])
    b = float(passive.elastic_moment(jnp.array([0.8, 0, 0]), s2)[0])
    assert b - 2.0 * 0.8 == pytest.approx(2 * (a - 2.0 * 0.8))
    c = float(passive.elastic_moment(jnp.array([-0.6, 0, 0]), s2)[0])
    assert c == pytest.approx(float(passive.elastic_moment(jnp.array([-0.6, 0, 0]), p)[0]))
    with pytest.raises(ValueError):
        passive.direction_index(["neck_twist"])


def test_diverged_rule():
    p = _p(2)
    xp, _ = passive.cap_angles(p)
    ok = jnp.array([0.5, -0.4])
    assert not bool(passive.diverged(ok, jnp.zeros(2), p))
    assert bool(passive.diverged(jnp.array([float(xp[0]) + 0.4, 0.0]), jnp.zeros(2), p))
    assert bool(passive.diverged(ok, jnp.array([0.0, 200.0]), p))
    assert bool(passive.diverged(jnp.array([jnp.nan, 0.0]), jnp.zeros(2), p))
    # a head at 100 deg of flexion spread over the joints inside their range is not a run-away
    cal = passive.load_params(dofs=NECK_DOFS)
    i, j = NECK_DOFS.index("neck_pitch"), NECK_DOFS.index("head_pitch")
    q = jnp.zeros(6).at[i].set(np.deg2rad(65)).at[j].set(np.deg2rad(35))
    assert not bool(passive.diverged(q, jnp.zeros(6), cal))


# --- calibrated parameters against their sources --------------------------------------------


@pytest.fixture(scope="module")
def neck():
    model = load()
    return ps.Neck.from_model(model.mj, model.meta, NECK_DOFS)


@pytest.fixture(scope="module")
def cal():
    return passive.load_params(dofs=NECK_DOFS)


def test_fit_reproduces_the_nightingale_series():
    sys.path.insert(0, str(ROOT / "models"))
    from calibrate_passive_steps import M_GRID, fit_joint, read_segments, series_curves

    model = load()
    series, r23 = series_curves(read_segments(), model.meta)
    assert r23 == pytest.approx(0.110 / 0.165, rel=0.01)  # HYOID's C3-C2 / C4-C3 pitch shares
    for joint in ("lower", "upper"):
        f = fit_joint(series, joint)
        for dr, th_key, b_key in (("flexion", "theta_pos", "beta_pos"),
                                  ("extension", "theta_neg", "beta_neg")):  # fmt: skip
            th = np.deg2rad(series[(joint, dr)][0])
            m = passive.side_moment(jnp.asarray(th), f["k0"], f[th_key], f[b_key])
            err = np.abs(np.asarray(m) - M_GRID)
            assert err.max() < 0.25, (joint, dr, err)


def _arc(neck, p, axis, comp, m_rom=10.0, steps=20):
    Ms = np.linspace(0, m_rom, steps + 1)
    a = ps.pure_moment_path(neck, p, axis, 1.0, Ms)
    b = ps.pure_moment_path(neck, p, axis, -1.0, Ms)
    assert all(x["converged"] for x in a + b)
    return a[-1]["angles"][comp] - b[-1]["angles"][comp]


def test_whole_neck_rom_flexion_extension_and_lateral_within_ferrario(neck, cal):
    # Ferrario et al. 2002 (men): 130 and 77 deg full arcs; +-20 / +-12 day-to-day variation
    assert abs(_arc(neck, cal, 1, 0) - 130.0) <= 20.0
    assert abs(_arc(neck, cal, 0, 1) - 77.0) <= 12.0


def test_whole_neck_rom_axial_within_ferrario(neck, cal):
    # failed before issue 9's phase 2 (102.6 deg): trapezius, SCM and levator stretched at
    # neutral resisted rotation; fixed by the neutral tendon slack rule (models/README.md)
    assert abs(_arc(neck, cal, 2, 2) - 155.0) <= 14.0


def test_upright_neutral_is_a_stable_passive_equilibrium(neck, cal):
    tau, _, _ = ps.generalized_passive(neck, np.zeros(6), cal, gravity=True)
    assert np.abs(tau).max() < 1e-9
    _, K, _ = ps.linear_modes(neck, cal, np.zeros(6))
    assert np.linalg.eigvalsh(0.5 * (K + K.T)).min() > 0.5


def test_release_matches_the_linearised_model_in_native_mujoco(neck, cal):
    """A 0.5 deg release simulated by MuJoCo against expm of the linear model (torso locked)."""
    dq0 = np.deg2rad(0.5) * np.array([0.3, 0.2, 0.5, 0.6, 0.1, 1.0])
    modes, K, M = ps.linear_modes(neck, cal, np.zeros(6))
    t, q = ps.step_response(neck, cal, np.zeros(6), dq0, t_end=1.5)
    ql = ps.linear_response(K, M, np.asarray(cal.damping), dq0, t)
    assert np.abs(q - ql).max() < 0.05 * np.abs(dq0).max()
    del modes


def test_trunk_yaw_response_peaks_as_peng(neck, cal):
    """Peng, Hain & Peterson 1996 (abstract): the reflex-free head driven by trunk rotation is
    a 2nd-order underdamped system with a 5.2 dB resonant peak at 2.1 Hz (the calibration's
    target); and the linear response equals the modal sum of the same model (oracle for
    ``base_yaw_response``: the transfer function at 0 Hz is 1, the head follows the trunk)."""
    f, db = ps.response_peak(neck, cal, np.zeros(6))
    assert f == pytest.approx(2.1, abs=0.02)
    assert db == pytest.approx(5.2, abs=0.05)
    h0 = ps.base_yaw_response(neck, cal, np.zeros(6), [1e-4])[0]
    assert abs(h0 - 1.0) < 1e-4
    fn, zeta = ps.second_order_from_peak(5.2, 2.1)
    r = ps.transmissibility(np.linspace(0.5, 5, 2000), fn, zeta)
    assert 20 * np.log10(r.max()) == pytest.approx(5.2, abs=1e-3)


def test_damping_is_stable_with_the_models_euler_step(neck, cal):
    """Explicit damping in qfrc_applied: semi-implicit Euler needs dt * eig(M^-1 C) < 2."""
    _, _, M = ps.linear_modes(neck, cal, np.zeros(6))
    lam = np.abs(np.linalg.eigvals(np.linalg.solve(M, np.diag(np.asarray(cal.damping))))).max()
    assert neck.m.opt.timestep * lam < 2.0
