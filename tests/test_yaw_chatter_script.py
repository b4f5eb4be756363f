"""experiments/yaw_chatter.py: the MJCF it writes for validate. No rollouts."""


import mujoco
import pytest
from _helpers import load_experiment


@pytest.fixture(scope="module")
def yc():
    return load_experiment("yaw_chatter")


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
