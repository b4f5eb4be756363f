"""``mjx-rider render``: what the frames show, checked against things the renderer does not know.

* Geometry: native MuJoCo kinematics say where a pitched / rolled head goes; the drawn head (its
  pixels, found by MuJoCo's segmentation render) must go there, and its drawn face must turn by
  the angle set in qpos.
* Colour: each muscle's pixels (segmentation) must decode to the activation it was given. The
  colour map is linear blue -> red, and white light scales a colour or adds grey, so
  ``(r - g) / ((r - g) + (b - g))`` of a lit pixel is the activation whatever the shading.
* Files: the MP4 written by the CLI is read back with imageio (size, frame count); the NPZ state
  it came from agrees with the rollout's own outputs (group means, head angles by native MuJoCo).
"""

from __future__ import annotations

import json

import jax
import mujoco
import numpy as np
import pytest

from mjx_rider import render
from mjx_rider.model import GROUPS, load
from tuning import cli  # the mjx-rider entry point

W, H = 200, 240  # one view (px): small and fast, big enough for a head of ~50 px


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def views(model):
    with render.ViewRenderer(model, W, H) as vr:
        yield vr


@pytest.fixture(scope="module")
def crisp(model):
    """Views without anti-aliasing: each pixel is one object's colour, as segmentation says."""
    with render.ViewRenderer(model, W, H, antialias=False) as vr:
        yield vr




def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("mjx-rider: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _qpos(model, **deg) -> np.ndarray:
    q = np.array(model.mj.qpos0)
    for joint, angle in deg.items():
        q[model.qadr[joint]] = np.deg2rad(angle)
    return q


def _pixels(seg, objtype, ids) -> np.ndarray:
    """(k, 2) row, column of the pixels showing objects ``ids`` of ``objtype``."""
    mask = (seg[..., 1] == int(objtype)) & np.isin(seg[..., 0], list(ids))
    return np.argwhere(mask)


def _head_geoms(vr):
    """Ids of the head's ellipsoid, its nose (the sphere furthest forward) and its eyes (the
    two spheres with a lateral offset), read from the dressed model."""
    head = vr.mj.body("head").id
    geoms = [g for g in range(vr.mj.ngeom) if vr.mj.geom_bodyid[g] == head]
    skull = [g for g in geoms if vr.mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_ELLIPSOID]
    spheres = [g for g in geoms if vr.mj.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
    nose = max(spheres, key=lambda g: vr.mj.geom_pos[g][0])
    eyes = sorted((g for g in spheres if abs(vr.mj.geom_pos[g][1]) > 0.01),
                  key=lambda g: vr.mj.geom_pos[g][1])  # right eye (y < 0) first
    assert len(skull) == 1 and len(eyes) == 2
    return skull[0], nose, eyes


def _centroid(seg, gid) -> np.ndarray:
    px = _pixels(seg, mujoco.mjtObj.mjOBJ_GEOM, [gid])
    assert len(px) > 5, f"geom {gid} not visible"
    return px.mean(0)  # (row, col)


def _head_com(model, q) -> np.ndarray:
    d = mujoco.MjData(model.mj)
    d.qpos[:] = q
    mujoco.mj_kinematics(model.mj, d)
    return np.array(d.xipos[model.head_body])


# ------------------------------------------------------------------------------------------------
# views: geometry and colour
# ------------------------------------------------------------------------------------------------
def test_side_view_head_moves_forward_down_and_turns_by_the_pitch(model, views):
    """Flexion by 30 deg (15 at each lumped neck joint): native kinematics move the head COM
    forward (+x) and down; the side view must show it right and down, and the skull->nose
    direction must turn by 30 deg (clockwise on screen), within 3 deg (perspective, pixels)."""
    zero = np.zeros(model.nmus)
    q0, q1 = _qpos(model), _qpos(model, neck_pitch=15, head_pitch=15)
    c0, c1 = _head_com(model, q0), _head_com(model, q1)
    assert c1[0] - c0[0] > 0.03 and c1[2] < c0[2]  # the physics: forward and down
    skull, nose, _ = _head_geoms(views)
    s0 = views.render(q0, zero, "side", segmentation=True)
    s1 = views.render(q1, zero, "side", segmentation=True)
    d = _centroid(s1, skull) - _centroid(s0, skull)
    assert d[1] > 3 and d[0] > 0  # image right (forward) and down (rows grow downwards)

    def face_angle(seg):  # screen angle of skull -> nose, + = clockwise (rows point down)
        v = _centroid(seg, nose) - _centroid(seg, skull)
        return np.degrees(np.arctan2(v[0], v[1]))

    assert face_angle(s1) - face_angle(s0) == pytest.approx(30.0, abs=3.0)


def test_front_view_head_rolls_to_image_left_and_eyes_tilt_by_the_roll(model, views):
    """Roll to the right (+) by 20 deg: the head COM goes to the rider's right (-y); facing the
    rider that is image left, and the line between the eyes tilts by 20 deg (rider's left eye,
    on the image right, goes up)."""
    zero = np.zeros(model.nmus)
    q0, q1 = _qpos(model), _qpos(model, neck_roll=10, head_roll=10)
    assert _head_com(model, q1)[1] < _head_com(model, q0)[1] - 0.01
    skull, _, (eye_r, eye_l) = _head_geoms(views)
    s0 = views.render(q0, zero, "front", segmentation=True)
    s1 = views.render(q1, zero, "front", segmentation=True)
    assert _centroid(s1, skull)[1] < _centroid(s0, skull)[1] - 3

    def eye_line(seg):  # + = counter-clockwise on screen
        v = _centroid(seg, eye_l) - _centroid(seg, eye_r)
        assert v[1] > 0  # rider's left eye on the image right: we face the rider
        return np.degrees(np.arctan2(-v[0], v[1]))

    assert eye_line(s1) - eye_line(s0) == pytest.approx(20.0, abs=3.0)


def _decoded_activation(img, seg, tendon):
    """Median activation decoded from the colour of one muscle's pixels (None if < 12)."""
    px = _pixels(seg, mujoco.mjtObj.mjOBJ_TENDON, [tendon])
    if len(px) < 12:
        return None
    rgb = img[px[:, 0], px[:, 1]].astype(float)
    red, blue = rgb[:, 0] - rgb[:, 1], rgb[:, 2] - rgb[:, 1]
    ok = red + blue > 20  # enough colour to read (not an edge pixel blended into grey)
    if ok.sum() < 12:
        return None
    return float(np.median(red[ok] / (red[ok] + blue[ok])))


@pytest.mark.parametrize("view", render.VIEWS)
def test_muscle_colour_is_the_activation_it_was_given(model, crisp, view):
    """Random activations (and 0 and 1 at the ends): every muscle with enough visible pixels
    decodes to its own activation within 0.03 (8-bit colour of pixels as dim as r + b = 20,
    and the see-through torso's neutral grey in front of some). A muscle drawn in another's
    colour (a wrong index, a shifted map) would be off by ~0.3 on average."""
    act = np.random.default_rng(7).uniform(0, 1, model.nmus)
    act[:3], act[3:6] = 1.0, 0.0
    q = _qpos(model)
    img = crisp.render(q, act, view)
    seg = crisp.render(q, act, view, segmentation=True)
    got = {i: _decoded_activation(img, seg, i) for i in range(model.nmus)}
    got = {i: a for i, a in got.items() if a is not None}
    assert len(got) > model.nmus // 3, f"only {len(got)} muscles visible"
    err = {model.muscle_names[i]: round(a - act[i], 3) for i, a in got.items()}
    assert max(abs(e) for e in err.values()) < 0.03, err
    # the colour bar's top colour is what activation 1 draws
    top = render.activation_rgb(1.0)
    assert np.allclose(top, render.RED) and np.allclose(render.activation_rgb(0.0), render.BLUE)


# ------------------------------------------------------------------------------------------------
# composed frames
# ------------------------------------------------------------------------------------------------
def _recording(model, label, pitch_deg, t, act_of_t):
    """A hand-set run: neck+head pitched by pitch_deg(t); every muscle at act_of_t(t)."""
    q = np.stack([_qpos(model, neck_pitch=p / 2, head_pitch=p / 2) for p in pitch_deg(t)])
    act = np.repeat(act_of_t(t)[:, None], model.nmus, 1)
    head = np.stack([pitch_deg(t), 0 * t, 0 * t], 1)
    return render.Recording(label, t, q, act, head)


def test_frames_size_not_blank_panels_differ_only_where_the_head_does(model):
    """Two riders: the same pose until t = 0.5 s, then the passive one flexes 40 deg. Frames
    have the requested size; every panel shows something; side and front panels of the two
    riders are pixel-identical while the poses agree and differ once they do not. The muscles'
    colour in the frame follows the recorded activation ramp (interpolated at the frame time)."""
    t = np.linspace(0.0, 1.0, 11)
    ramp = lambda t: t  # noqa: E731 - activation 0 -> 1 over the run
    active = _recording(model, "active", lambda t: 0 * t, t, ramp)
    passive = _recording(model, "passive", lambda t: 40.0 * (t > 0.5), t, ramp)
    opts = render.Options(width=640, height=360)
    times = np.array([0.25, 0.95])
    frames = list(render.frames(model, [active, passive], times, opts, "test"))
    lay = render.layout(640, 360, 2)
    box = lay.panels[(0, "side")]
    with render.ViewRenderer(model, box.w, box.h) as vr:
        for frame, tk in zip(frames, times):
            assert frame.shape == (360, 640, 3) and frame.dtype == np.uint8
            crops = {k: b.crop(frame) for k, b in lay.panels.items()}
            for img in crops.values():
                assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 100
            same = tk < 0.5
            for v in render.VIEWS:
                assert np.array_equal(crops[(0, v)], crops[(1, v)]) == same, (tk, v)
            # muscle colour of the active side view: activation = tk on the ramp
            q = active.qpos[0]
            seg = vr.render(q, np.full(model.nmus, tk), "side", segmentation=True)
            got = [_decoded_activation(crops[(0, "side")], seg, i) for i in range(model.nmus)]
            got = [a for a in got if a is not None]
            assert len(got) > 10 and np.median(got) == pytest.approx(tk, abs=0.05)


def test_interpolation_and_frame_times():
    t = np.array([0.0, 0.02, 0.04, 0.06])
    qpos = np.stack([1 + 2 * t, -t], 1)  # linear: interpolation is exact
    rec = render.Recording("a", t, qpos, np.stack([t / 0.06], 1), np.zeros((4, 3)))
    times = render.frame_times(0.0, 0.06, fps=50, speed=0.5)  # every 10 ms of run time
    assert times == pytest.approx(np.arange(7) * 0.01)
    s = render.at_times(rec, np.array([-1.0, 0.013, 0.05, 9.0]))
    assert s.qpos[:, 0] == pytest.approx([1.0, 1.026, 1.1, 1.12])  # held at the ends
    assert s.activation[:, 0] == pytest.approx([0.0, 0.013 / 0.06, 0.05 / 0.06, 1.0])
    assert len(render.frame_times(-1.0, 8.0, 30, 1.0)) == 271  # the 9 s sled at 30 fps


# ------------------------------------------------------------------------------------------------
# the CLI and its files
# ------------------------------------------------------------------------------------------------
def _read_mp4(path) -> list[np.ndarray]:
    """Every frame of an MP4 as imageio (its ffmpeg reader) decodes it."""
    import imageio.v2 as iio2

    reader = iio2.get_reader(path)
    try:
        return [np.asarray(f) for f in reader]
    finally:
        reader.close()


def _expected_frames(t, fps, speed=1.0) -> int:
    return int(np.floor((t[-1] - t[0]) * fps / speed + 1e-9)) + 1


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """``mjx-rider render --scenario standstill`` (0.3 s, 320x240 at 25 fps, GIF, one still)."""
    out = tmp_path_factory.mktemp("render") / "standstill"
    args = ["render", "--scenario", "standstill", "--duration", "0.3", "--fps", "25",
            "--width", "320", "--height", "240", "--gif", "--gif-width", "160",
            "--still", "0.1", "--out", str(out)]
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MJX_RIDER_JAX_CACHE", jax.config.jax_compilation_cache_dir)
        assert cli.main(args) == 0
    return out


# imageio's reader starts ffmpeg (fork + exec) after JAX's threads run: harmless, JAX warns
@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_cli_writes_an_mp4_that_reads_back(rendered, model):
    import imageio.v3 as iio

    with np.load(rendered / "active.npz") as z:
        t = z["time_s"]
    n = _expected_frames(t, 25)
    assert n == 8  # 0.28 s of records (every 20 ms) at 25 fps
    got = _read_mp4(rendered / "render.mp4")
    assert len(got) == n and all(f.shape == (240, 320, 3) for f in got)
    assert min(f.std() for f in got) > 10  # decoded frames show something
    gif = iio.imread(rendered / "render.gif", index=None)
    assert gif.shape[0] == int(np.ceil(n / round(25 / render.GIF_FPS))) and gif.shape[2] == 160
    still = iio.imread(rendered / "still_0.1s.png")
    assert still.shape == (240, 320, 3)


def test_recorded_state_agrees_with_the_rollouts_own_outputs(rendered, model):
    """The NPZ's per-muscle activations average to its per-group activations, and native
    MuJoCo's head angles of its qpos are its head angles (the state is the recorded step's)."""
    gm = model.group_mask()
    for name in ("active", "passive"):
        with np.load(rendered / f"{name}.npz") as z:
            q, a = z["qpos"], z["muscle_activation"]
            groups = np.stack([z[f"act_{g}"] for g in GROUPS], 1)
            head = np.stack([z["head_pitch_deg"], z["head_roll_deg"]], 1)
        assert q.shape == (len(head), model.mj.nq) and a.shape == (len(head), model.nmus)
        assert a @ gm.T / gm.sum(1) == pytest.approx(groups, abs=1e-12)
        d = mujoco.MjData(model.mj)
        for k in (0, len(q) - 1):
            d.qpos[:] = q[k]
            mujoco.mj_kinematics(model.mj, d)
            R = d.xmat[model.head_body].reshape(3, 3)
            u = R[:, 2]  # the head's up axis; heading 0 at standstill (models/README.md)
            pitch, roll = np.arctan2(u[0], u[2]), np.arctan2(-u[1], np.hypot(u[0], u[2]))
            assert np.degrees([pitch, roll]) == pytest.approx(head[k, :2], abs=1e-6)
    assert np.abs(np.load(rendered / "passive.npz")["muscle_activation"]).max() == 0.0


def test_record_state_off_gives_empty_columns(model):
    """Settings(record_state=False) (the default): qpos and muscle_activation are (n, 0)."""
    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc

    drive = sc.get("standstill", model.dt).truncated(0.1).drive()
    p = rp.default_params()
    for on, nq, nmus in ((False, 0, 0), (True, model.mj.nq, model.nmus)):
        f = rollout.make_rollout(model, rollout.Settings(record_state=on))
        out = jax.eval_shape(lambda p, d, f=f: f(rollout.put_model(model), p, d), p, drive).out
        assert out.qpos.shape == (5, nq) and out.muscle_activation.shape == (5, nmus)


def test_cli_renders_a_folder_from_simulate(rendered, tmp_path, capsys):
    out = tmp_path / "again"
    rc = cli.main(["render", "--from", str(rendered), "--fps", "10", "--speed", "0.5",
                   "--width", "320", "--height", "240", "--draft", "--out", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    written = json.loads(stdout[stdout.index("{"):])
    with np.load(rendered / "active.npz") as z:
        n = _expected_frames(z["time_s"], 10, speed=0.5)
    assert written["frames"] == n == 6 and (out / "render.mp4").stat().st_size > 1000


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_one_rider_folder(tmp_path, capsys, model):
    """A folder of `simulate --no-compare` (active.npz only) renders one rider: two panels."""
    _npz(tmp_path / "active.npz", model, n=11)  # 0.2 s
    rc = cli.main(["render", "--from", str(tmp_path), "--fps", "20", "--width", "320",
                   "--height", "240"])
    assert rc == 0
    got = _read_mp4(tmp_path / "render.mp4")
    assert len(got) == 5 and got[0].shape == (240, 320, 3)
    lay = render.layout(320, 240, 1)
    assert set(lay.panels) == {(0, "side"), (0, "front")}
    for b in lay.panels.values():  # the views are in the decoded frame (H.264 is lossy)
        assert b.crop(got[0]).astype(float).std() > 10
    # a second render into the same folder replaces render.mp4 only with --force
    again = ["render", "--from", str(tmp_path), "--fps", "10", "--width", "320", "--height", "240"]
    assert cli.main(again) == 2
    line = _error_line(capsys)
    assert "already holds render.mp4" in line and "--force" in line
    assert len(_read_mp4(tmp_path / "render.mp4")) == 5  # untouched
    assert cli.main([*again, "--force"]) == 0
    assert len(_read_mp4(tmp_path / "render.mp4")) == 3  # 0.2 s at 10 fps
    assert not list(tmp_path.glob(".*partial*"))  # no staged file left behind


# ------------------------------------------------------------------------------------------------
# bad input: one line naming the file / flag / value, exit 2
# ------------------------------------------------------------------------------------------------
def _npz(path, model, n=5, **override):
    t = 0.02 * np.arange(n)
    arrays = dict(time_s=t, qpos=np.tile(model.mj.qpos0, (n, 1)),
                  muscle_activation=np.zeros((n, model.nmus)), status=0)
    arrays.update({k: np.zeros(n) for k in render.HEAD_COLUMNS})
    arrays.update(override)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


@pytest.mark.parametrize(
    "override, where",
    [
        ({"qpos": None}, ["active.npz", "'qpos'"]),
        ({"muscle_activation": np.zeros((5, 0))}, ["active.npz", "'muscle_activation'", "empty"]),
        ({"qpos": np.zeros((5, 7))}, ["active.npz", "'qpos'", "(5, 7)"]),
        ({"head_roll_deg": np.full(5, np.nan)}, ["active.npz", "'head_roll_deg'", "finite"]),
        ({"head_pitch_deg": None}, ["active.npz", "'head_pitch_deg'"]),
        ({"time_s": np.array([0.0, 0.1, 0.1, 0.2, 0.3])}, ["'time_s'", "increasing"]),
    ],
)
def test_bad_npz(tmp_path, capsys, model, override, where):
    _npz(tmp_path / "active.npz", model, **override)
    rc = cli.main(["render", "--from", str(tmp_path), "--out", str(tmp_path / "o")])
    assert rc == 2
    line = _error_line(capsys)
    for w in where:
        assert w in line
    assert not (tmp_path / "o" / "render.mp4").exists()


@pytest.mark.parametrize(
    "args, where",
    [
        (["--fps", "0"], ["--fps 0", "[1, 240]"]),
        (["--fps", "fast"], ["--fps", "'fast'", "not a number"]),
        (["--speed", "-2"], ["--speed -2"]),
        (["--width", "641"], ["--width 641", "even"]),
        (["--height", "7e3"], ["--height 7e3"]),
        (["--still", "12"], ["--still 12", "outside the run"]),
        (["--start", "0.05", "--end", "0.01"], ["--end", "after --start"]),
        (["--params", "gains.json"], ["--params", "only with --scenario"]),
    ],
)
def test_bad_options(tmp_path, capsys, model, args, where):
    _npz(tmp_path / "active.npz", model)
    rc = cli.main(["render", "--from", str(tmp_path), *args, "--out", str(tmp_path / "o")])
    assert rc == 2
    line = _error_line(capsys)
    for w in where:
        assert w in line


def test_missing_folder(tmp_path, capsys):
    missing = tmp_path / "nowhere"
    assert cli.main(["render", "--from", str(missing)]) == 2
    assert str(missing) in _error_line(capsys)
    (tmp_path / "empty").mkdir()
    assert cli.main(["render", "--from", str(tmp_path / "empty")]) == 2
    assert "no active.npz or passive.npz" in _error_line(capsys)
