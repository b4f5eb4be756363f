"""experiments/nbdl_fit/neck_structure_whatif.py's model edits, read back by MuJoCo: the head's
centre of mass moves by the asked amount along the head frame's z (and x) and nothing else of
the head moves; with a lower hinge too, neck_pitch's anchor moves down by its amount; everything
else of the model (masses, other joints) is rider.xml's."""

import mujoco
import numpy as np
from _helpers import load_experiment

from mjx_rider.model import load, models_dir


def _mj(m):
    return mujoco.MjModel.from_xml_path(str(m.path))


def test_head_com_and_lower_hinge_edits_move_only_what_they_name(tmp_path):
    mod = load_experiment("nbdl_fit/neck_structure_whatif")
    base = mujoco.MjModel.from_xml_path(str(models_dir() / "rider.xml"))
    head = base.body("head").id
    jnt = base.joint("neck_pitch").id
    for dx, dz, low in ((0.0, -0.02, None), (0.0, -0.035, -0.044), (0.0082, -0.0011, None)):
        m, label, q = mod.head_com_model(tmp_path, dz, low, dx)
        mj = _mj(m)
        assert q is None and f"{1e3 * dz:+.{0 if dx == 0 else 1}f} mm" in label
        np.testing.assert_allclose(mj.body_ipos[head], base.body_ipos[head] + [dx, 0, dz],
                                   atol=1e-7)
        others = np.arange(base.nbody) != head
        np.testing.assert_array_equal(mj.body_ipos[others], base.body_ipos[others])
        np.testing.assert_array_equal(mj.body_mass, base.body_mass)
        want = base.jnt_pos[jnt] + ([0, 0, low] if low is not None else 0.0)
        np.testing.assert_allclose(mj.jnt_pos[jnt], want, atol=1e-7)
        rest = np.arange(base.njnt) != jnt
        np.testing.assert_array_equal(mj.jnt_pos[rest], base.jnt_pos[rest])
        assert load(str(m.path)).meta == load("rider").meta  # the meta file is rider.xml's


def test_head_com_option_reads_dz_and_dx_dz_and_names_a_bad_entry():
    mod = load_experiment("nbdl_fit/neck_structure_whatif")
    assert mod._com_shifts("-0.02,0.0082:-0.0011") == [(0.0, -0.02), (0.0082, -0.0011)]
    assert mod._com_shifts("") == []
    for bad in ("0.01:0.02:0.03", "up"):
        try:
            mod._com_shifts(bad)
        except SystemExit as e:
            assert repr(bad) in str(e) and "--head-com" in str(e)
        else:
            raise AssertionError(f"{bad!r} accepted")
