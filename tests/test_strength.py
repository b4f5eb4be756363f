"""All-joint isometric strength (``mjx_rider.strength``): native MuJoCo, a hand-solved chain and
brute-force vertex enumeration as oracles (no JAX compilation; runs in seconds)."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest
from _helpers import isometric_moments

from mjx_rider import strength
from mjx_rider.model import load


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def geo(model):
    return strength.geometry(model.mj, model.meta)


def _residual(model, geo, sol, load, ref, point="head_com"):
    """Native MuJoCo: muscle forces as actuator controls + the load on the head, no gravity.

    Returns the generalised-force residual on the neck dofs (must be 0 in equilibrium) and the
    moment of the applied load about ``ref`` computed from the load alone.
    """
    m = mujoco.MjModel.from_xml_path(str(model.path))
    m.opt.gravity[:] = 0.0
    d = mujoco.MjData(m)
    d.ctrl[: len(geo.names)] = -sol.muscle_force  # tension pulls the tendon shorter
    mujoco.mj_forward(m, d)
    head = m.body("head").id
    com = np.array(d.xipos[head])
    if load == "moment":
        force, torque = np.zeros(3), sol.load[:3]
    else:
        force = _force_vector(geo, load, ref, point, sol)
        torque = np.cross(geo.points[point] - com, force)
        if load == "wrench":
            torque = torque + sol.load[3:]
    d.xfrc_applied[head, :3] = force
    d.xfrc_applied[head, 3:] = torque
    mujoco.mj_forward(m, d)
    res = d.qfrc_smooth[geo.dof_idx]
    # moment of the applied load about ref: torque about the COM + (com - ref) x force
    m_ref = torque + np.cross(com - np.asarray(ref), force)
    return res, m_ref


def _axis(direction):
    _, ax, sg = next(x for x in strength.DIRECTIONS if x[0] == direction)
    e = np.zeros(3)
    e[ax] = sg
    return e


def _force_vector(geo, load, ref, point, sol):
    r = geo.points[point] - np.asarray(ref)
    if load == "force":
        n = np.cross(_axis(sol.direction), r)
        return n / np.linalg.norm(n) * sol.load[0]
    return sol.load[:3]


@pytest.mark.parametrize("direction", [x[0] for x in strength.DIRECTIONS])
def test_moment_solution_in_equilibrium_in_native_mujoco(model, geo, direction):
    sol = strength.max_moment(geo, direction, strength.LoadOptions(load="moment"))
    assert sol.status == "optimal" and sol.moment > 1.0
    assert np.all(sol.activation >= -1e-9) and np.all(sol.activation <= 1 + 1e-9)
    res, m_ref = _residual(model, geo, sol, "moment", np.zeros(3))
    assert np.abs(res).max() < 1e-7 * sol.moment, res
    # the reported moment is the one the muscles exert: minus the load's, along the direction
    e = _axis(direction)
    assert -(e @ m_ref) == pytest.approx(sol.moment, rel=1e-9)
    # and it is a pure moment (no off-axis component)
    assert np.linalg.norm(m_ref + sol.moment * e) < 1e-7 * sol.moment


@pytest.mark.parametrize("direction", ["flexion", "extension"])
@pytest.mark.parametrize("ref", ["c7_t1", "occipital_condyles"])
def test_force_solution_in_equilibrium_in_native_mujoco(model, geo, direction, ref):
    d = mujoco.MjData(model.mj)
    mujoco.mj_forward(model.mj, d)
    refp = strength.reference_point(model.meta, model.mj, d, ref)
    force = strength.LoadOptions(load="force", point="head_com")
    sol = strength.max_moment(geo, direction, force, ref_point=refp)
    res, m_ref = _residual(model, geo, sol, "force", refp)
    assert np.abs(res).max() < 1e-7 * max(sol.moment, 1.0), res
    assert -(_axis(direction) @ m_ref) == pytest.approx(sol.moment, rel=1e-9)


def test_reference_points_are_hyoid_joint_centres(model):
    d = mujoco.MjData(model.mj)
    mujoco.mj_forward(model.mj, d)
    c7t1 = strength.reference_point(model.meta, model.mj, d, "c7_t1")
    np.testing.assert_allclose(c7t1, d.site_xpos[model.mj.site("t1").id], atol=1e-9)
    oc = strength.reference_point(model.meta, model.mj, d, "occipital_condyles")
    # the condyles sit above C7-T1 and below the head's centre of mass
    assert c7t1[2] < oc[2] < d.xipos[model.head_body][2]


def test_all_joint_at_most_one_joint(model, geo):
    """Dropping equilibrium rows can only raise the maximum; the helper's sum bounds both."""
    lower = [k for k in geo.dofs if k.startswith("neck_")]
    helper = isometric_moments(model)
    for name, _, _ in strength.DIRECTIONS:
        full = strength.max_moment(geo, name).moment
        one = strength.max_moment(geo, name, strength.LoadOptions(balance=lower)).moment
        assert full <= one + 1e-9
        assert one <= helper[name] + 1e-9
    # and the difference is not cosmetic for axial rotation (the upper joint limits it)
    assert (
        strength.max_moment(geo, "axial_left").moment
        < 0.6 * strength.max_moment(geo, "axial_left", strength.LoadOptions(balance=lower)).moment
    )


def test_left_right_symmetry_and_linearity(model, geo):
    t = strength.strength_table(model.mj, model.meta)
    dd = t["directions"]
    assert dd["lateral_left"] == pytest.approx(dd["lateral_right"], rel=0.02)
    assert dd["axial_left"] == pytest.approx(dd["axial_right"], rel=0.03)
    # with no passive terms the LP is homogeneous: scaling every muscle scales the moment
    t2 = strength.strength_table(model.mj, model.meta, strength.LoadOptions(scales=0.5))
    for k in dd:
        assert t2["directions"][k] == pytest.approx(0.5 * dd[k], rel=1e-6)
    # a group scale of 0 removes the group: without the pure flexors nothing flexes the upper
    # joint (SCM and the scalenes cross it behind its axis or not at all)
    t0 = strength.strength_table(model.mj, model.meta, strength.LoadOptions(scales={"flexor": 0.0}))
    assert t0["directions"]["flexion"] == pytest.approx(0.0, abs=1e-9)
    assert t0["directions"]["extension"] <= dd["extension"] + 1e-9


# --- a chain small enough to solve by hand -------------------------------------------------

CHAIN = """
<mujoco>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="torso">
      <site name="a0" pos="0.02 0 -0.05"/><site name="b0" pos="0.03 0 -0.05"/>
      <site name="p0" pos="-0.04 0 -0.05"/>
      <geom type="sphere" size="0.05" mass="10" contype="0" conaffinity="0"/>
      <body name="neck">
        <joint name="neck_pitch" type="hinge" axis="0 1 0" pos="0 0 0"/>
        <geom type="sphere" size="0.02" pos="0 0 0.05" mass="1" contype="0" conaffinity="0"/>
        <site name="b1" pos="0.03 0 0.05"/><site name="c0" pos="0.01 0 0.05"/>
        <body name="head">
          <joint name="head_pitch" type="hinge" axis="0 1 0" pos="0 0 0.1"/>
          <geom type="sphere" size="0.05" pos="0 0 0.2" mass="4" contype="0" conaffinity="0"/>
          <site name="a1" pos="0.02 0 0.2"/><site name="c1" pos="0.01 0 0.15"/>
          <site name="p1" pos="-0.04 0 0.2"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="A"><site site="a0"/><site site="a1"/></spatial>
    <spatial name="B"><site site="b0"/><site site="b1"/></spatial>
    <spatial name="C"><site site="c0"/><site site="c1"/></spatial>
    <spatial name="P"><site site="p0"/><site site="p1"/></spatial>
  </tendon>
  <actuator>
    <motor tendon="A"/><motor tendon="B"/><motor tendon="C"/><motor tendon="P"/>
  </actuator>
</mujoco>
"""


def _chain():
    m = mujoco.MjModel.from_xml_string(CHAIN)
    lengths = {"A": 0.25, "B": 0.10, "C": 0.10, "P": 0.25}  # straight vertical lines
    f0 = {"A": 100.0, "B": 100.0, "C": 100.0, "P": 300.0}
    mus = [
        {"name": k, "f0": f0[k], "lopt": 0.05, "lts": lengths[k] - 0.05, "pennation": 0.0,
         "group": "flexor" if k != "P" else "extensor"}
        for k in ("A", "B", "C", "P")
    ]  # fmt: skip
    return m, {"muscles": mus, "levels": {}}


def test_hand_solved_chain():
    """Flexion with a pure moment: A (arm 2 cm) crosses both joints, B (3 cm) the lower and C
    (1 cm) the upper; 100 N each at optimal length. The lower joint can carry 2 + 3 = 5 N m,
    the upper 2 + 1 = 3 N m; both must carry M, so M = 3 N m with A and C fully active and B at
    1/3. Equilibrium at the lower joint only gives 5 N m. Extension: the posterior P (4 cm,
    300 N) alone crosses both joints: 12 N m."""
    m, meta = _chain()
    geo = strength.geometry(m, meta, points={"head_com": np.array([0.0, 0.0, 0.2])})
    np.testing.assert_allclose(geo.fmax, [100, 100, 100, 300])
    np.testing.assert_allclose(geo.arms[:, 0], [-0.02, -0.03, 0.0, 0.04], atol=1e-12)
    np.testing.assert_allclose(geo.arms[:, 1], [-0.02, 0.0, -0.01, 0.04], atol=1e-12)
    sol = strength.max_moment(geo, "flexion")
    assert sol.moment == pytest.approx(3.0, abs=1e-9)
    np.testing.assert_allclose(sol.activation, [1.0, 1 / 3, 1.0, 0.0], atol=1e-9)
    lower_only = strength.LoadOptions(balance=["neck_pitch"])
    assert strength.max_moment(geo, "flexion", lower_only).moment == pytest.approx(5.0)
    assert strength.max_moment(geo, "extension").moment == pytest.approx(12.0)
    # a force at the head's centre (lever 0.2 m about the base, 0.1 m about the upper joint):
    # joint moments 0.2 F (lower) and 0.1 F (upper) -> F <= min(5/0.2, 3/0.1) = 25 N: 5 N m
    # about the base pivot, 2.5 N m about the upper one for the same force
    base = np.zeros(3)
    force = strength.LoadOptions(load="force")
    f = strength.max_moment(geo, "flexion", force, ref_point=base)
    assert f.moment == pytest.approx(5.0, abs=1e-9)
    up = strength.max_moment(geo, "flexion", force, ref_point=np.array([0, 0, 0.1]))
    assert up.moment == pytest.approx(2.5, abs=1e-9)


def _brute_force(g_low, g_up):
    """max g_low.a s.t. g_low.a = g_up.a, 0 <= a <= 1, by enumerating the LP's vertices.

    One equality constraint: a vertex has at most one activation strictly inside (0, 1).
    """
    n = len(g_low)
    h = g_low - g_up
    best = -np.inf
    for free in range(-1, n):
        others = [i for i in range(n) if i != free]
        for bits in itertools.product((0.0, 1.0), repeat=len(others)):
            a = np.zeros(n)
            a[others] = bits
            if free >= 0:
                if abs(h[free]) < 1e-12:
                    continue
                a[free] = -(h[others] @ np.array(bits)) / h[free]
                if not (-1e-12 <= a[free] <= 1 + 1e-12):
                    continue
            elif abs(h @ a) > 1e-12:
                continue
            best = max(best, g_low @ a)
    return best


@pytest.mark.parametrize("seed", range(5))
def test_random_two_joint_problems_against_vertex_enumeration(seed):
    rng = np.random.default_rng(seed)
    n = 9
    arms = rng.normal(0.0, 0.02, size=(n, 2))
    fmax = rng.uniform(20, 200, n)
    geo = strength.Geometry(
        dofs=("neck_pitch", "head_pitch"),
        dof_idx=np.array([0, 1]),
        arms=arms,
        fmax=fmax,
        fpas=np.zeros(n),
        jac_head_rot=np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]]),  # both hinges about y
        jac_point={},
        points={},
        gravity=np.zeros(2),
        names=tuple(f"m{i}" for i in range(n)),
        groups=np.array(["flexor"] * n),
    )
    sol = strength.max_moment(geo, "flexion")
    g = -(arms * fmax[:, None])  # generalised force per muscle at full activation
    assert sol.moment == pytest.approx(_brute_force(g[:, 0], g[:, 1]), rel=1e-9, abs=1e-12)


def test_format_table(model):
    t = strength.strength_table(model.mj, model.meta)
    md = strength.format_table({"model": t})
    assert "| flexion |" in md and "30 +- 6" in md and "extension / flexion" in md
    z = strength.within_sd(t["principal"])
    assert set(z) == set(strength.FICE_2014)
