"""experiments/yaw_chatter.py's measures: the period-2 content of a series and the MJCF it
writes for validate. No rollouts."""


import mujoco
import numpy as np
import pytest
from _helpers import load_experiment


@pytest.fixture(scope="module")
def yc():
    return load_experiment("yaw_chatter")


def test_step_component_reads_a_period_two_oscillation(yc):
    k = np.arange(400)
    smooth = 30.0 * np.sin(2 * np.pi * 8.0 * k * 1e-3)  # 8 Hz at a 1 ms step
    chatter = 0.9 * (-1.0) ** k
    assert yc.step_component(smooth) < 30.0 * (2 * np.pi * 8e-3) ** 2  # ~ x'' dt^2 / 4
    assert yc.step_component(smooth + chatter) == pytest.approx(0.9, abs=0.02)
    both = np.stack([smooth, smooth + chatter], axis=1)
    np.testing.assert_allclose(yc.step_component(both),
                               [yc.step_component(smooth), yc.step_component(smooth + chatter)])


def test_written_model_has_the_armature_on_the_yaw_hinges_only(yc, tmp_path):
    from mjx_rider import model as M

    base = M.load("rider")
    path = yc.write_model(base, 0.003, tmp_path)
    mj = mujoco.MjModel.from_xml_path(str(path))
    for j in range(mj.njnt):
        name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_JOINT, j)
        want = 0.003 if name in yc.YAW_DOFS else base.mj.dof_armature[base.mj.jnt_dofadr[j]]
        assert mj.dof_armature[mj.jnt_dofadr[j]] == pytest.approx(want), name
    assert M.load(str(path)).muscle_names == base.muscle_names  # loads with its meta file
    moved = yc.with_armature(base, 0.01)
    assert base.mj.dof_armature.max() == 0.0  # the loaded model is left as it was
    assert moved.mj.dof_armature.max() == pytest.approx(0.01)
