"""mjx_rider.control on its own (no MuJoCo): the derivative filter against SciPy's lfilter of
its transfer function, and the delay line's interpolation artefact that the filter removes."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.signal import lfilter

from mjx_rider import control
from mjx_rider import params as rp

DT = 0.001


def _scan(p, pitch, delay_steps=0, start=(0.0, 0.0)):
    """(channel outputs, flexor and extensor integrators) after each step of a head-pitch
    sequence (rad), roll = yaw = 0, from the integrator values ``start``."""
    angles = jnp.stack([jnp.asarray(pitch), jnp.zeros(len(pitch)), jnp.zeros(len(pitch))], 1)
    st = control.controller_init(delay_steps, angles[0])
    st = st._replace(integ=st.integ.at[:2].set(jnp.asarray(start, st.integ.dtype)))

    def step(st, a):
        st, out = control.controller_update(p, st, a, DT)
        return st, (out, st.integ[:2])

    _, (outs, integ) = jax.lax.scan(step, st, angles)
    return np.asarray(outs), np.asarray(integ)


def _run(p, pitch, delay_steps=0):
    """Flexor and extensor outputs for a head-pitch sequence (rad), roll = yaw = 0."""
    return _scan(p, pitch, delay_steps)[0]


def _d_only(kd, tau_d, delay=0.0):
    zero = rp.PID(0.0, 0.0, 0.0)
    return rp.default_params(flexor=rp.PID(0.0, 0.0, kd), extensor=zero, roll=zero, yaw=zero,
                             tau_d=tau_d, delay=delay, antiwindup=0.0)


@pytest.mark.parametrize("tau_d", [0.0, 0.004])
def test_derivative_filter_is_the_backward_euler_filter(tau_d):
    """Flexor output = its D term (kp = ki = 0) = lfilter of kd s / (tau_d s + 1) on -pitch."""
    t = np.arange(400) * DT
    pitch = -(0.1 * t + 0.0005 * np.sin(2 * np.pi * 15 * t))  # error e = -pitch: rising, wiggly
    kd = 2.0
    out = _run(_d_only(kd, tau_d), pitch)[:, 0]
    e = -pitch
    a = DT / (tau_d + DT)
    # D_k = (1 - a) D_{k-1} + a kd (e_k - e_{k-1}) / dt, with e_{-1} = 0 (controller_init)
    x = np.concatenate([[e[0]], np.diff(e)]) * kd / DT
    ref = lfilter([a], [1.0, -(1.0 - a)], x)
    ok = (ref > 0) & (ref < 1)  # inside the [0, 1] saturation of the flexor channel
    assert ok[1:].mean() > 0.9
    np.testing.assert_allclose(out[ok], ref[ok], rtol=1e-10, atol=1e-12)
    # tau_d = 0 is the plain one-step difference x (the filter is then the identity)
    np.testing.assert_allclose(_run(_d_only(kd, 0.0), pitch)[ok, 0], x[ok], rtol=1e-10)


def test_filter_removes_the_sub_step_delay_artefact():
    """Linear interpolation in the delay line low-passes the delayed signal by an amount set by
    the fractional part of delay/dt; the unfiltered D term passes that on, so its RMS zigzags in
    the delay with period dt. Measure the zigzag as the midpoint defect: at delays 10.5 and 11.5
    ms, the RMS's distance from the mean of its whole-ms neighbours (a smooth function has ~0).
    A 200 Hz component carries the artefact (measured: 11.8 % raw, 0.7 % with tau_d = 5 ms)."""
    t = np.arange(300) * DT
    pitch = -(0.004 + 0.002 * np.sin(2 * np.pi * 3 * t) + 2e-5 * np.sin(2 * np.pi * 200 * t))

    def defect(tau_d):
        r = []
        for d in (0.010, 0.0105, 0.011, 0.0115, 0.012):
            out = _run(_d_only(0.05, tau_d, delay=d), pitch, delay_steps=15)[100:, 0]
            r.append(np.sqrt(np.mean(out**2)))
        r = np.asarray(r)
        return np.max(np.abs(r[[1, 3]] - 0.5 * (r[[0, 2]] + r[[2, 4]]))) / r.mean()

    raw, filt = defect(0.0), defect(0.005)
    assert raw > 0.05  # the artefact: > 5 % within one step of delay
    assert filt < raw / 10


def _pair(antiwindup, kf=(0.5, 20.0, 0.0), ke=(0.8, 30.0, 0.0)):
    kf, ke, zero = rp.PID(*kf), rp.PID(*ke), rp.PID(0.0, 0.0, 0.0)
    return rp.default_params(flexor=kf, extensor=ke, roll=zero, yaw=zero, delay=0.0,
                             antiwindup=antiwindup, tau_d=0.0)


@pytest.mark.parametrize("antiwindup", [0.0, 10.0])
def test_antagonist_pair_cannot_ratchet_its_co_contraction(antiwindup):
    """The flexor and extensor PIDs share one pitch integrator s (control's docstring): their
    outputs are ``clip(kp_f e + ki_f s)`` and ``clip(-kp_e e - ki_e s)`` with e = -pitch and s
    the running sum of e dt, through clipping at 0 (checked against that closed form). A swing
    of the head through upright that clips each output at 0 half the time (the old separate
    integrators' back-calculation ratcheted both up there: the NBDL fit held 0.9 / 0.35 at
    rest) leaves the pair where it started: after whole periods s is back at its start."""
    p = _pair(antiwindup)
    t = np.arange(2000) * DT
    pitch = 0.2 * np.sin(2 * np.pi * 2.0 * t)  # 4 whole periods; outputs < 1 throughout
    out, integ = _scan(p, pitch, start=(0.01, 0.0))
    e = -pitch
    s = 0.01 + np.cumsum(e) * DT
    np.testing.assert_allclose(integ[:, 0], s, atol=1e-12)
    s_in = np.concatenate([[0.01], s[:-1]])  # each step's output reads s before its update
    np.testing.assert_allclose(out[:, 0], np.clip(0.5 * e + 20.0 * s_in, 0, 1), atol=1e-12)
    np.testing.assert_allclose(out[:, 1], np.clip(-0.8 * e - 30.0 * s_in, 0, 1), atol=1e-12)
    assert (out[:, 0] == 0).mean() > 0.3 and (out[:, 1] == 0).mean() > 0.3  # both clip at 0
    assert out.max() < 1.0
    assert abs(integ[-1, 0] - 0.01) < 1e-9  # no drift: the rest level is the start's


def test_back_calculation_holds_a_saturated_output_at_its_limit():
    """A held extension (pitch -0.3 rad) drives the flexor to its upper limit 1. Without
    anti-windup s grows without bound (ki_f s = 20 x 0.3 x 2 s = 12 after 2 s), so the flexor
    stays on long after the head comes back; with back-calculation at gain aw the flexor's raw
    output settles where ``e + aw (1 - raw) / ki_f = 0``, i.e. ``raw = 1 + ki_f e / aw``. The
    extensor's integral term is -ki_e s throughout: the shared state."""
    t = np.arange(2000) * DT
    pitch = np.full_like(t, -0.3)
    e = 0.3
    _, free = _scan(_pair(0.0), pitch)
    np.testing.assert_allclose(free[-1, 0], 0.3 * 2.0, rtol=1e-9)
    out, integ = _scan(_pair(50.0), pitch)
    raw_f = 0.5 * e + 20.0 * integ[-2, 0]  # the last output's s
    np.testing.assert_allclose(raw_f, 1 + 20.0 * e / 50.0, rtol=1e-6)
    assert out[-1, 0] == 1.0 and out[-1, 1] == 0.0
    # back to upright: the wound-back flexor lets go within ~0.1 s, the unwound one does not
    back = np.concatenate([pitch, np.zeros(300)])
    on_aw = _scan(_pair(50.0), back)[0][2000:, 0]
    on_free = _scan(_pair(0.0), back)[0][2000:, 0]
    assert on_aw[-1] < 1.0 and on_free[-1] == 1.0


def test_an_output_saturated_by_its_proportional_term_does_not_pump_the_antagonist():
    """The sled's braking: the head thrown forward (pitch +0.8 rad, e = -0.8) saturates the
    extensors through kp_e alone while s is still positive from the extension before (the
    flexors' integral). Back-calculation of the extensor's excess would raise s, and so the
    flexors, towards 1 (the first shared-integrator form did: both groups at 1 from 3.3 s to
    the end of the sled). It acts only on the integral's own share, so s follows the plain
    integral of e until it reaches 0 (closed form), the flexors fall off, and s never rises."""
    p = _pair(50.0, ke=(40.0, 30.0, 0.0))
    pitch = np.full(200, 0.8)
    out, integ = _scan(p, pitch, start=(0.05, 0.0))
    s = 0.05 + np.cumsum(-pitch) * DT
    s_in = np.concatenate([[0.05], integ[:-1, 0]])
    assert np.all(-40.0 * -0.8 - 30.0 * s_in[:10] > 1.0)  # the extensor saturated by its P term
    pos = s > 0  # the flexor's raw output 20 s - 0.4 < 1 here: only the extensor saturates
    np.testing.assert_allclose(integ[pos, 0], s[pos], atol=1e-12)  # no pumping while s > 0
    assert np.all(np.diff(integ[:, 0]) < 0)  # s only falls
    assert out[-1, 0] == 0.0 and out[-1, 1] == 1.0


def test_rest_activation_script_writes_its_table(tmp_path):
    """experiments/rest_activation.py on a 1 s standstill: the file it writes has a row per set
    and case, and with the reflex off sets of one plant and tone rest where that plant puts
    them, two plants apart."""
    from _helpers import load_experiment

    mod = load_experiment("rest_activation")
    out = tmp_path / "t.md"
    assert mod.main(["--duration", "1", "--out", str(out)]) == 0
    rows = [r for r in out.read_text().splitlines() if r.startswith("| ") and "---" not in r]
    body = [r.split(" | ") for r in rows[1:]]
    sets = mod.load_sets()
    assert len(body) == 3 * len(sets)
    off = {r[0].lstrip("| "): float(r[3]) for r in body if r[1] == "feedback = 0"}  # pitch, end
    assert set(off) == set(sets)

    def plant(p):  # what holds the head with the reflex off: passive neck, tone, chin contact
        return np.concatenate([np.ravel(np.asarray(x)) for x in (
            p.cocontraction, p.passive_stiffness, p.chin_gap, p.chin_stiffness,
            p.tau_act, p.tau_deact)])

    groups = []  # [plant, rests]: default_params() is its fit rounded to 4 digits
    for label, p in sets.items():
        g = next((g for g in groups if np.allclose(g[0], plant(p), rtol=1e-3)), None)
        if g is None:
            groups.append(g := [plant(p), set()])
        g[1].add(off[label])
    assert all(len(g[1]) == 1 for g in groups), groups
    assert len({g[1].pop() for g in groups}) == len(groups)  # another plant, another rest
    # the reflex held the head: without it the head rests where the passive neck and the tone
    # put it, away from the reflex's posture (>= 1.6 deg for the set with the least tone)
    held = {r[0].lstrip("| "): float(r[3]) for r in body if r[1] == "as fitted"}
    assert all(abs(off[k] - held[k]) > 1.0 for k in off), (off, held)
    assert all(r[2] == "ok" for r in body)


def test_rest_activation_named_sets_load_the_files_they_name(tmp_path):
    """``rest_activation.py --params LABEL=FILE`` (``rp.load_named``): each label carries the
    parameters of its file (a bare params JSON, a result.json with a ``params`` entry, or
    ``default``); a pair without a label, without ``=`` or naming a missing file raises an
    error that names the argument or the file."""
    from _helpers import load_experiment

    mod = load_experiment("rest_activation")
    a = rp.default_params()
    b = a._replace(delay=np.asarray(0.031), cocontraction=np.asarray(a.cocontraction) * 0.5)
    rp.save(tmp_path / "a.json", a)
    (tmp_path / "b.json").write_text(json.dumps({"method": "cmaes", "params": rp.to_dict(b)}))
    sets = mod.load_sets(
        [f"first={tmp_path / 'b.json'}", f"second={tmp_path / 'a.json'}", "third=default"]
    )
    assert list(sets) == ["first", "second", "third"]
    for want, got in ((b, sets["first"]), (a, sets["second"]), (a, sets["third"])):
        for x, y in zip(jax.tree.leaves(want), jax.tree.leaves(got), strict=True):
            np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-12)
    for bad, names in ((str(tmp_path / "a.json"), "--params"), ("=default", "--params"),
                       (f"x={tmp_path / 'missing.json'}", "missing.json")):
        with pytest.raises(rp.InputError, match=names):
            mod.load_sets([bad])


def test_reflex_boost_follows_the_seat_acceleration_in_closed_form():
    """A flexor P term held at kp e (constant pitch, ki = kd = 0) under a seat acceleration
    pulse of height A from step n0 to n1, through a delay of D whole steps: the boost's state
    (``boost_series``) is z = A^2 / (A^2 + a_half^2) from step n0 + D on, and after the pulse
    (from step n1 + D) it decays as exp(-k dt / tau); the output is kp e (1 + boost z). A delay
    between whole steps reads the acceleration linearly interpolated, as the delay line reads
    the angles. With reflex_boost = 0 the outputs equal the controller's without any boost,
    bit for bit."""
    zero = rp.PID(0.0, 0.0, 0.0)
    kp, e, A, a_half, tau, boost, D = 2.0, 0.1, 30.0, 15.0, 0.05, 1.5, 7
    p = rp.default_params(flexor=rp.PID(kp, 0.0, 0.0), extensor=zero, roll=zero, yaw=zero,
                          delay=D * DT, reflex_boost=boost, boost_accel=a_half,
                          boost_release=tau)
    n, n0, n1 = 400, 50, 150
    acc = np.zeros(n)
    acc[n0:n1] = A
    angles = jnp.asarray(np.stack([np.full(n, -e), np.zeros(n), np.zeros(n)], 1))

    def run(p, z):
        st = control.controller_init(D, angles[0])

        def step(st, x):
            st, out = control.controller_update(p, st, x[0], DT, x[1])
            return st, out[0]

        _, u = jax.lax.scan(step, st, (angles, jnp.asarray(z)))
        return np.asarray(u)

    z = np.asarray(control.boost_series(p, jnp.asarray(acc), DT, D))
    k = np.arange(n)
    zc = np.where(k < n0 + D, 0.0, A**2 / (A**2 + a_half**2))
    after = k >= n1 + D
    zc[after] = zc[n1 + D - 1] * np.exp(-(k[after] - (n1 + D - 1)) * DT / tau)
    np.testing.assert_allclose(z, zc, rtol=1e-12, atol=1e-15)
    u = run(p, z)
    np.testing.assert_allclose(u, np.clip(kp * e * (1 + boost * zc), 0, 1), rtol=1e-12)
    assert u[n0 + D + 5] > 1.5 * u[n0]  # the premise: the boost is seen
    # half a step more delay: the onset step reads the pulse's edge half-way
    zh = np.asarray(control.boost_series(p._replace(delay=jnp.asarray((D + 0.5) * DT)),
                                         jnp.asarray(acc), DT, D + 1))
    share = (A / 2) ** 2 / ((A / 2) ** 2 + a_half**2)
    np.testing.assert_allclose(zh[n0 + D], share, rtol=1e-12)
    np.testing.assert_allclose(zh[n0 + D + 1], zc[n0 + D], rtol=1e-12)
    # a delay beyond the line's history is clipped to it, as the angles' delay line does
    zl = np.asarray(control.boost_series(p._replace(delay=jnp.asarray(1.0)), jnp.asarray(acc),
                                         DT, D))
    np.testing.assert_array_equal(zl, z)
    # boost 0: the state changes nothing
    off = p._replace(reflex_boost=jnp.asarray(0.0))
    np.testing.assert_array_equal(run(off, z), run(off, np.zeros(n)))
    np.testing.assert_array_equal(run(off, z), np.full(n, kp * e))


def test_peak_time_levers_grids_hold_what_their_labels_say():
    """experiments/nbdl_fit/peak_time_levers.py: every row's label is the set it runs (the
    table is read by its labels): the PID grid scales default_params()' extensor gains by the
    labelled factors and nothing else, the boost and chin grids change only their two or three
    fields of the boost fit; and ``extensors_at`` reads the extensor group's column at the
    sample nearest each time after onset."""
    import re
    import types

    from _helpers import load_experiment

    mod = load_experiment("nbdl_fit/peak_time_levers")
    fit = rp.default_params(reflex_boost=9.44, boost_accel=50.0, chin_gap=0.0424,
                            chin_stiffness=2.9e6)
    base = rp.default_params()
    fields = lambda p: {k: np.asarray(v) for k, v in rp.to_dict(p).items()}  # noqa: E731
    pid = mod.grid("pid", fit)
    assert len(pid) == 18
    first = fields(pid["default_params()"])
    assert all(np.array_equal(v, fields(base)[k]) for k, v in first.items())
    for label, p in list(pid.items())[1:]:
        kp, ki, kd = map(float, re.findall(r"x([\d.]+)", label))
        np.testing.assert_allclose([p.extensor.kp, p.extensor.ki, p.extensor.kd],
                                   [base.extensor.kp * kp, base.extensor.ki * ki,
                                    base.extensor.kd * kd], rtol=1e-12)
        same = {k for k in fields(p) if k != "extensor"}
        assert all(np.array_equal(fields(p)[k], fields(base)[k]) for k in same), label
    for label, p in mod.grid("boost", fit).items():
        if label != "boost fit":
            b, a = map(float, re.findall(r"[\d.]+", label))
            assert (float(p.reflex_boost), float(p.boost_accel)) == (b, a)
        changed = {k for k in fields(p) if not np.array_equal(fields(p)[k], fields(fit)[k])}
        assert changed <= {"reflex_boost", "boost_accel"}, label
    for label, p in mod.grid("chin", fit).items():
        if label != "boost fit":
            k, gap, b = map(float, re.fullmatch(
                r"chin stiffness x([\d.]+), gap ([\d.]+) mm, boost ([\d.]+)", label).groups())
            np.testing.assert_allclose([float(p.chin_stiffness), 1e3 * float(p.chin_gap),
                                        float(p.reflex_boost)], [2.9e6 * k, gap, b], rtol=1e-3)
        changed = {k for k in fields(p) if not np.array_equal(fields(p)[k], fields(fit)[k])}
        assert changed <= {"chin_stiffness", "chin_gap", "reflex_boost"}, label
    # extensors_at: scenario time -0.5 s at the first sample, 1 ms samples
    act = np.zeros((1000, 5))
    act[:, 1] = np.arange(1000)
    run = types.SimpleNamespace(out=types.SimpleNamespace(t=np.arange(1000) * 1e-3,
                                                          activation=act),
                                scenario=types.SimpleNamespace(t=np.array([-0.5])))
    np.testing.assert_array_equal(mod.extensors_at(run, (0.08, 0.12)), [580, 620])
