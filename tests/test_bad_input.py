"""Bad user input, case by case (issue 7): each gives one clean ``InputError`` that names the
file, the field or column and the value - never a traceback - and good input still reads.

Host side only (no rollout is compiled), except the two ``mjx-rider`` command-line cases, which
fail before compiling.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_rider import cli, csvio, measured_scenarios, motion_formats
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from tuning import trials
from tuning.spec import Free, ParamSpec, pid_spec

DT = 1e-3
SLED_ROWS = "".join(f"{k * 0.01:.2f},{-3.9 if k else 0.0}\n" for k in range(31))
TRIAL_ROWS = "".join(f"{k * 0.01:.2f},-3.9,{0.1 * k:.1f}\n" for k in range(31))


def _raises(fn, *args, **kw) -> InputError:
    with pytest.raises(InputError) as info:
        fn(*args, **kw)
    assert type(info.value) is InputError
    msg = str(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    return info.value


def _names(err: InputError, *words: str) -> None:
    msg = str(err)
    for w in words:
        assert w in msg, f"{w!r} not in: {msg}"


def _csv(tmp_path: Path, text: str | bytes, name: str = "input.csv") -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def _json(tmp_path: Path, obj, name: str = "gains.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(obj))
    return p


# ---- files that are not UTF-8 text, or not files ---------------------------------------------


def test_non_utf8_scenario_csv(tmp_path):
    p = _csv(tmp_path, b"# source: M\xfcnchen\ntime_s,sled_ax_mps2\n" + SLED_ROWS.encode())
    err = _raises(sc.get, str(p), DT)
    _names(err, str(p), "row 1", "UTF-8", "0xfc")


def test_non_utf8_after_bom_names_the_right_byte_and_row(tmp_path):
    p = _csv(tmp_path, b"\xef\xbb\xbftime_s,sled_ax_mps2\n0,0\n0.1,\xe9\n")
    err = _raises(motion_formats.load_sled_pulse, p)
    _names(err, str(p), "row 3", "0xe9")


@pytest.mark.parametrize(
    "reader",
    [
        lambda p: sc.get(str(p), DT),
        motion_formats.load_sled_pulse,
        trials.load_trial,
        lambda p: csvio.read_table(p, motion_formats.T1_MOTION_COLUMNS),
    ],
    ids=["scenarios.get", "load_sled_pulse", "load_trial", "read_table"],
)
def test_folder_named_like_a_csv(tmp_path, reader):
    p = tmp_path / "x.csv"
    p.mkdir()
    _names(_raises(reader, p), str(p), "is a directory")


@pytest.mark.parametrize(
    "reader", [rp.load, ParamSpec.load, pid_spec().warm_start], ids=["params", "spec", "warm"]
)
def test_folder_and_non_utf8_json(tmp_path, reader):
    d = tmp_path / "gains.json"
    d.mkdir()
    _names(_raises(reader, d), str(d), "is a directory")
    p = tmp_path / "latin.json"
    p.write_bytes(b'{"delay": 0.01,\n "note": "M\xfcnchen"}')
    _names(_raises(reader, p), str(p), "row 2", "UTF-8", "0xfc")
    _names(_raises(reader, tmp_path / "absent.json"), "absent.json", "no such")


def test_json_repeated_key_and_deep_nesting(tmp_path):
    p = tmp_path / "gains.json"
    p.write_text('{"delay": 0.01, "delay": 0.02}')
    _names(_raises(rp.load, p), str(p), "'delay'", "repeated")
    p.write_text("[" * 100_000 + "]" * 100_000)
    _names(_raises(rp.load, p), str(p), "nested too deeply")


# ---- BOM, metadata and the scenario kind ------------------------------------------------------

BOM = b"\xef\xbb\xbf"


def test_bom_then_metadata_is_a_good_file(tmp_path):
    text = "# source: synthetic, BOM test\n# subject: S01\ntime_s,sled_ax_mps2\n" + SLED_ROWS
    p = _csv(tmp_path, BOM + text.encode(), "bom_sled.csv")
    s = sc.get(str(p), DT)
    assert s.name == "bom_sled" and s.description == "sled pulse from bom_sled.csv"
    assert s.steps == 1000 + 301 and np.isclose(s.veh_acc[-1, 0], -3.9)
    table = motion_formats.load_sled_pulse(p)
    assert table.meta == {"source": "synthetic, BOM test", "subject": "S01"}
    tp = _csv(
        tmp_path,
        BOM
        + ("# condition: aware\r\ntime_s,sled_ax_mps2,head_pitch_deg\r\n" + TRIAL_ROWS).encode(),
        "bom_trial.csv",
    )
    tr = trials.load_trial(tp)
    assert tr.meta == {"condition": "aware"} and tr.input_kind == "sled"
    jp = tmp_path / "bom.json"
    jp.write_bytes(BOM + b'{"delay": 0.02}')
    assert float(rp.load(jp).delay) == pytest.approx(0.02)


@pytest.mark.parametrize(
    ("header", "typo", "near", "listed", "not_listed"),
    [
        ("time_s,sled_ax_mps", "sled_ax_mps", "sled_ax_mps2", "known sled pulse columns", "x_m ["),
        (
            "time_s,t1_ax_mps2,t1_az_mps2,t1_pitch",
            "t1_pitch",
            "t1_pitch_deg",
            "known T1 motion columns",
            "sled_ax_mps2",
        ),
        (
            "time_s,x_m,y_m,heading",
            "heading",
            "heading_deg",
            "known vehicle trajectory columns",
            "sled_ax_mps2",
        ),
    ],
)
def test_scenario_column_typo_is_read_as_the_closest_format(
    tmp_path, header, typo, near, listed, not_listed
):
    n = header.count(",") + 1
    rows = "".join(",".join([f"{k * 0.01:.2f}"] + ["0"] * (n - 1)) + "\n" for k in range(31))
    p = _csv(tmp_path, header + "\n" + rows, "typo.csv")
    err = _raises(sc.get, str(p), DT)
    _names(err, str(p), "row 1", f"column '{typo}'", f"did you mean '{near}'?", listed)
    assert not_listed not in str(err)
    assert err.column == typo and err.value == typo


def test_closest_format():
    fmts = {k: cols for k, (cols, _) in measured_scenarios.CSV_FORMATS.items()}
    assert csvio.closest_format(["time_s", "sled_ax_mps"], fmts) == "sled pulse"
    assert csvio.closest_format(["sled_ax_mps2", "time_s"], fmts) == "sled pulse"
    assert csvio.closest_format(["time_s", "x_m", "y_m", "heading_deg"], fmts) == (
        "vehicle trajectory"
    )
    assert csvio.closest_format(["time_s", "t1_ax_mps2", "t1_az", "pitch"], fmts) == "T1 motion"
    assert csvio.closest_format(["time_s", "a", "b"], fmts) is None
    assert csvio.closest_format([], fmts) is None


def test_scenario_header_of_no_format_lists_all_formats(tmp_path):
    p = _csv(tmp_path, "time_s,speed_kmh\n0,0\n0.1,1\n", "speed.csv")
    err = _raises(sc.get, str(p), DT)
    _names(err, str(p), "row 1", "speed_kmh", "vehicle trajectory: time_s, x_m", "sled pulse")
    p = _csv(tmp_path, "# a: b\n", "meta_only.csv")
    _names(_raises(sc.get, str(p), DT), str(p), "no header row", "T1 motion")


def test_unknown_scenario_name_suggests_a_close_one():
    _names(_raises(sc.get, "sleds", DT), "'sleds'", "did you mean 'sled'?", "standstill")


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, "1ms"])
def test_scenario_needs_a_positive_time_step(dt):
    _names(_raises(sc.get, "sled", dt), "dt", repr(dt))


def test_scenario_file_shorter_than_a_step_or_in_milliseconds(tmp_path):
    p = _csv(tmp_path, "time_s,sled_ax_mps2\n0,0\n0.0005,-1\n", "short.csv")
    _names(_raises(sc.get, str(p), DT), str(p), "column 'time_s'", "0.0005", "step")
    rows = "".join(f"{k * 10},-1\n" for k in range(400))  # 0..3990 "s": milliseconds
    p = _csv(tmp_path, "time_s,sled_ax_mps2\n" + rows, "ms.csv")
    _names(_raises(sc.get, str(p), DT), str(p), "column 'time_s'", "3990", "milliseconds")


def test_scenario_file_with_values_that_overflow(tmp_path):
    p = _csv(tmp_path, "time_s,x_m,y_m,heading_deg\n0,-1e308,0,0\n0.01,1e308,0,0\n", "huge.csv")
    err = _raises(sc.get, str(p), DT)
    _names(err, str(p), "row 2", "column 'x_m'", "-1e+308", "too large")


@pytest.mark.parametrize("cell", ["1_000", "\uff11", "0x10", "1,5"])
def test_csv_cells_must_be_plain_decimal_numbers(tmp_path, cell):
    p = _csv(tmp_path, f'time_s,sled_ax_mps2\n0,0\n0.1,"{cell}"\n')
    err = _raises(motion_formats.load_sled_pulse, p)
    _names(err, str(p), "row 3", "column 'sled_ax_mps2'", f"'{cell}' is not a number")


def test_csv_line_too_long_to_split(tmp_path):
    p = _csv(tmp_path, 'time_s,sled_ax_mps2\n0,0\n0.1,"' + "1" * 200_000 + '"\n')
    err = _raises(motion_formats.load_sled_pulse, p)
    _names(err, str(p), "row 3", "cannot split the line into cells", "field limit")


def test_plain_decimal_spellings_still_read(tmp_path):
    p = _csv(tmp_path, "time_s,sled_ax_mps2\n-.5,+1.\n0,-0\n1E-3,5e+0\n")
    t = motion_formats.load_sled_pulse(p)
    np.testing.assert_array_equal(t["time_s"], [-0.5, 0.0, 1e-3])
    np.testing.assert_array_equal(t["sled_ax_mps2"], [1.0, 0.0, 5.0])


# ---- Scenario.truncated: the duration against the lead-in --------------------------------------


@pytest.mark.parametrize(
    ("duration", "words"),
    [
        (0.5, ["0.5 s ends inside the 1 s lead-in"]),
        (1.01, ["keeps only 0.01 s of the event", "need 0.05 s"]),
        (0.0, ["duration 0 s is not a finite positive number"]),
        (-1.0, ["duration -1 s is not a finite positive number"]),
        (math.nan, ["duration nan s"]),
        (math.inf, ["duration inf s"]),
        ("fast", ["duration 'fast' is not a number"]),
    ],
)
def test_truncated_checks_the_duration(duration, words):
    s = sc.sled(DT)
    err = _raises(s.truncated, duration)
    _names(err, "scenario 'sled'", *words, "use a duration from 1.05 s to 9 s", "1 s lead-in")


def test_truncated_good_durations():
    s = sc.sled(DT)
    assert s.lead_in == pytest.approx(1.0)
    short = s.truncated(1.05)
    assert short.steps == 1050 and np.sum(short.t >= 0) == 50
    assert s.truncated(100.0).steps == s.steps  # longer than the scenario: all of it
    still = sc.standstill(DT)  # no lead-in
    assert still.lead_in == 0.0 and still.truncated(0.3).steps == 300
    _names(_raises(still.truncated, 0.01), "keeps only 0.01 s", "from 0.05 s")


def test_simulate_duration_inside_the_lead_in_fails_before_compiling(tmp_path, capsys):
    rc = cli.main(["simulate", "--scenario", "sled", "--duration", "0.5", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and "compiling" not in err
    assert "1 s lead-in" in err and "1.05 s" in err


# ---- parameter JSON: types -------------------------------------------------------------------

TYPE_CASES = {
    # JSON object: (parameter named, value shown, words)
    "kp string": ({"flexor": {"kp": "abc"}}, "flexor.kp", '"abc"', "got a string"),
    "delay string": ({"delay": "fast"}, "delay", '"fast"', "expected a number (s)"),
    "kp null": ({"flexor": {"kp": None}}, "flexor.kp", "null", "got null"),
    "delay null": ({"delay": None}, "delay", "null", "got null"),
    "delay list": ({"delay": [0.01, 0.02]}, "delay", "[0.01, 0.02]", "got shape (2,)"),
    "delay object": ({"delay": {"s": 0.01}}, "delay", '{"s": 0.01}', "got an object"),
    "delay boolean": ({"delay": True}, "delay", "true", "use 1 or 0"),
    "pid number": ({"roll": 5}, "roll", "5", '{"kp": ..., "ki": ..., "kd": ...}'),
    "pid list": ({"roll": [1, 2, 3]}, "roll", "[1, 2, 3]", "got a list"),
    "gain list": ({"roll": {"kd": [0.1]}}, "roll.kd", "[0.1]", "got shape (1,)"),
    "nested string": (
        {"cocontraction": [0.01, 0.01, "x", 0.01, 0.01]},
        "cocontraction.roll_flex",
        '"x"',
        "one per group: flexor, extensor",
    ),
    "short list": ({"cocontraction": [0.01, 0.02]}, "cocontraction", "[0.01, 0.02]", "5 numbers"),
    "ragged": ({"recruit": [[0, 0, 0, 0, 0], [0]]}, "recruit", "[[0, 0, 0, 0, 0], [0]]", "uneven"),
    "nested null": (
        {"recruit": [[0, 0, 0, 0, 0], [0, None, 0, 0, 0]]},
        "recruit.extensor.extensor",
        "null",
        "2 lists of 5 numbers",
    ),
    "huge int": ({"delay": 10**400}, "delay", "1000000", "too large"),
}


@pytest.mark.parametrize("case", list(TYPE_CASES))
def test_param_json_wrong_types(tmp_path, case):
    obj, name, shown, words = TYPE_CASES[case]
    p = _json(tmp_path, obj)
    err = _raises(rp.load, p)
    _names(err, f"{p}: parameter {name} = {shown}", words)
    assert err.path == str(p)
    # the same through a result file, from_dict, a spec's base and a warm start
    _names(_raises(rp.load, _json(tmp_path, {"params": obj}, "result.json")), "result.json", name)
    _names(_raises(rp.from_dict, obj, source="src"), f"src: parameter {name}")
    spec = _json(tmp_path, {"free": [{"name": "delay", "lo": 0, "hi": 0.1}], "base": obj}, "s.json")
    _names(_raises(ParamSpec.load, spec), f"{spec}: base: parameter {name} = {shown}")
    _names(_raises(pid_spec().warm_start, p), f"{p}: parameter {name} = {shown}")


def test_param_json_not_an_object_and_unknown_names(tmp_path):
    _names(_raises(rp.load, _json(tmp_path, [1, 2])), "gains.json", "got a list")
    _names(_raises(rp.from_dict, None, source="x.json"), "x.json", "got null")
    err = _raises(rp.load, _json(tmp_path, {"dealy": 0.01}))
    _names(err, "gains.json", "unknown parameter 'dealy'", "did you mean 'delay'?")
    err = _raises(rp.load, _json(tmp_path, {"roll": {"kq": 1.0}}))
    _names(err, "gains.json", "parameter roll", "kq", "kp, ki, kd")


# ---- parameter JSON: physical bounds ----------------------------------------------------------

BOUND_CASES = [
    # (JSON object, name in the message, value shown, range text)
    ({"flexor": {"kp": -1}}, "flexor.kp", "-1", "must be >= 0 (1/rad)"),
    ({"extensor": {"ki": -0.5}}, "extensor.ki", "-0.5", "must be >= 0 (1/(rad s))"),
    ({"yaw": {"kd": -0.1}}, "yaw.kd", "-0.1", "must be >= 0 (s/rad)"),
    ({"delay": -0.01}, "delay", "-0.01", "must be in [0, 0.15] (s)"),
    ({"delay": 0.2}, "delay", "0.2", "must be in [0, 0.15] (s)"),
    ({"tau_act": -0.01}, "tau_act", "-0.01", "must be in [0, 1] (s)"),
    ({"tau_deact": 2.0}, "tau_deact", "2", "must be in [0, 1] (s)"),
    ({"tau_d": -0.005}, "tau_d", "-0.005", "must be in [0, 1] (s)"),
    (
        {"cocontraction": [0.1, 0.1, 1.5, 0.1, 0.1]},
        "cocontraction.roll_flex",
        "1.5",
        "must be in [0, 1] (activation)",
    ),
    (
        {"recruit": [[0, 0, 0, 0, 0], [0, 0, 0, -0.2, 0]]},
        "recruit.extensor.roll_ext",
        "-0.2",
        "must be in [0, 1]",
    ),
    ({"feedback": 2}, "feedback", "2", "must be in [0, 1] (switch)"),
    ({"yaw_on": -1}, "yaw_on", "-1", "must be in [0, 1] (switch)"),
    # per-group / per-direction fields: the element is named by its label
    ({"strength": [1, 0, 1, 1, 1]}, "strength.extensor", "0", "must be > 0 (scale factor)"),
    ({"strength": 0}, "strength.flexor", "0", "must be > 0 (scale factor)"),  # one number: all
    ({"passive_stiffness": [1, 1, 1, -1]}, "passive_stiffness.axial", "-1",
     "must be > 0 (scale factor)"),
    ({"passive_rom": [1, 0, 1, 1]}, "passive_rom.extension", "0", "must be > 0 (scale factor)"),
    ({"passive_damping": -1}, "passive_damping", "-1", "must be >= 0 (scale factor)"),
    ({"antiwindup": -10}, "antiwindup", "-10", "must be >= 0 (1/s)"),
    ({"helmet_mass": -1}, "helmet_mass", "-1", "must be in [0, 2.5] (kg); 0 = no helmet"),
    ({"helmet_mass": 3}, "helmet_mass", "3", "must be in [0, 2.5] (kg)"),
    ({"helmet_com": [0, 0, 0.2]}, "helmet_com.z", "0.2", "must be in [-0.1, 0.1] (m)"),
    ({"flexor": {"kd": math.nan}}, "flexor.kd", "nan", "not a finite number"),
    ({"strength": math.inf}, "strength.flexor", "inf", "not a finite number"),
]


@pytest.mark.parametrize(("obj", "name", "shown", "rng"), BOUND_CASES)
def test_param_bounds(tmp_path, obj, name, shown, rng):
    p = tmp_path / "gains.json"
    p.write_text(json.dumps(obj, allow_nan=True))
    err = _raises(rp.load, p)
    _names(err, f"{p}: parameter {name} = {shown}: ", rng)
    assert err.value == shown
    # the same value as a Python override
    field = next(iter(obj))
    value = obj[field]
    if isinstance(value, dict):
        value = rp.default_params()._asdict()[field]._replace(**value)
    _names(_raises(rp.default_params, **{field: value}), f"parameter {name} = {shown}: ", rng)


def test_bounds_table_covers_every_field_and_admits_the_defaults():
    p = rp.default_params()
    keys = set()
    for field, leaf in p._asdict().items():
        subs = leaf._asdict().items() if isinstance(leaf, tuple) else [(None, leaf)]
        for sub, v in subs:
            keys.add(rp.bound_key(field, sub))
            assert rp.bound(field, sub).admits(np.asarray(v)).all(), (field, sub)
    assert keys == set(rp.BOUNDS), "every parameter has one BOUNDS row, and no row is stale"
    for b in rp.BOUNDS.values():
        assert b.lo < b.hi and b.unit and b.why
    assert rp.validate(p) is p and rp.validate(rp.passive_params()) is not None
    with pytest.raises(KeyError, match=r"add one in mjx_rider/params_bounds\.py"):
        rp.bound("neck_curve", "k_cubic")


def test_max_delay_is_the_rollouts_delay_line():
    from mjx_rider import rollout

    assert rp.MAX_DELAY_S == rollout.Settings().max_delay == rp.BOUNDS["delay"].hi


def test_bounds_edges_are_allowed():
    p = rp.default_params(
        delay=rp.MAX_DELAY_S,
        tau_act=0.0,
        tau_deact=1.0,
        cocontraction=np.ones(5),
        feedback=0.0,
        yaw_on=1.0,
        strength=1e-6,
        passive_stiffness=1e-6,
        passive_rom=1e-6,
        passive_k0=0.0,
        passive_tone=0.0,
        passive_damping=0.0,
        antiwindup=0.0,
        flexor=rp.PID(0.0, 0.0, 0.0),
        helmet_mass=rp.MAX_HELMET_KG,
        helmet_com=[-0.1, 0.0, 0.1],
    )
    assert float(p.delay) == pytest.approx(0.15)


def test_validate_names_the_source_and_the_batch_entry():
    batch = jax.tree_util.tree_map(lambda x: jnp.stack([x, x, -x]), rp.default_params())
    err = _raises(rp.validate, batch, "sweep.npz")
    kp = float(rp.default_params().flexor.kp)
    _names(err, f"sweep.npz: parameter flexor.kp of parameter set 2 = {-kp:g}: must be >= 0 "
                "(1/rad)")
    _names(_raises(rp.validate, {"delay": 0.0}, "x"), "x", "expected RiderParams")


def test_bounds_are_not_checked_on_traced_values():
    # inside jit/vmap/grad the check is skipped (it is host-side): tuning code keeps tracing
    f = jax.jit(lambda d: rp.validate(rp.default_params(delay=d)).delay)
    assert float(f(-1.0)) == -1.0
    spec = pid_spec()
    z = jnp.linspace(-3.0, 3.0, spec.dim)
    jitted = jax.jit(spec.to_params)(z)
    assert float(jitted.flexor.kp) == pytest.approx(float(spec.to_params(z).flexor.kp))
    g = jax.grad(lambda z: spec.to_params(z).roll.kd)(z)
    assert np.all(np.isfinite(np.asarray(g)))


# ---- parameter specs -------------------------------------------------------------------------

SPEC_CASES = {
    # a spec JSON object: words in the message
    "free not a list": ({"free": {"name": "delay"}}, ["'free' must be a list", "got an object"]),
    "entry not an object": ({"free": [5]}, ["free[0] must be an object", "5"]),
    "missing hi": ({"free": [{"name": "delay", "lo": 0}]}, ["free[0]", "missing key(s) ['hi']"]),
    "lo string": (
        {"free": [{"name": "delay", "lo": "abc", "hi": 0.1}]},
        ["free[0]", "parameter delay: lo must be a finite number, got 'abc'"],
    ),
    "hi null": (
        {"free": [{"name": "delay", "lo": 0, "hi": None}]},
        ["free[0]", "parameter delay: hi must be a finite number, got None"],
    ),
    "lo boolean": (
        {"free": [{"name": "delay", "lo": False, "hi": 0.1}]},
        ["parameter delay: lo must be a finite number, got False"],
    ),
    "init string": (
        {"free": [{"name": "delay", "lo": 0, "hi": 0.1, "init": "x"}]},
        ["parameter delay: init='x'"],
    ),
    "spread negative": (
        {"free": [{"name": "delay", "lo": 0, "hi": 0.1, "spread": -1}]},
        ["parameter delay: spread must be a finite number >= 0, got -1"],
    ),
    "spread huge int": (
        {"free": [{"name": "delay", "lo": 0, "hi": 0.1, "spread": 10**400}]},
        ["parameter delay: spread must be a finite number"],
    ),
    "log string": (
        {"free": [{"name": "strength", "lo": 0.5, "hi": 2, "log": "yes"}]},
        ["parameter strength: log must be true or false, got 'yes'"],
    ),
    "name null": ({"free": [{"name": None, "lo": 0, "hi": 1}]}, ["name must be a string"]),
    "negative gain bound": (
        {"free": [{"name": "flexor.kp", "lo": -1, "hi": 5}]},
        ["parameter flexor.kp: bounds [lo=-1, hi=5]", "must be >= 0 (1/rad)"],
    ),
    "delay beyond the line": (
        {"free": [{"name": "delay", "lo": 0, "hi": 0.3}]},
        ["parameter delay: bounds [lo=0, hi=0.3]", "must be in [0, 0.15] (s)"],
    ),
    "cocontraction above 1": (
        {"free": [{"name": "cocontraction", "lo": 0, "hi": 2}]},
        ["parameter cocontraction", "hi=2", "must be in [0, 1] (activation)"],
    ),
    "base not an object": (
        {"free": [], "base": [1]},
        ["'base' must be an object of parameters, got a list"],
    ),
    "base out of bounds": (
        {"free": [], "base": {"delay": -1}},
        ["base: parameter delay = -1: must be in [0, 0.15] (s)"],
    ),
    "unknown top-level key": ({"free": [], "bsae": {}}, ["unknown key(s) ['bsae']"]),
}


@pytest.mark.parametrize("case", list(SPEC_CASES))
def test_spec_json(tmp_path, case):
    obj, words = SPEC_CASES[case]
    p = _json(tmp_path, obj, "spec.json")
    _names(_raises(ParamSpec.load, p), f"{p}: ", *words)


def test_spec_inside_the_physical_ranges_loads(tmp_path):
    p = _json(
        tmp_path,
        {
            "free": [
                {"name": "flexor.kp", "lo": 0.1, "hi": 50, "log": True},
                {"name": "delay", "lo": 0, "hi": 0.15, "init": 0.03},
                {"name": "cocontraction", "lo": 0, "hi": 1},
                {"name": "strength.flexor", "lo": 0, "hi": 1e6},  # open at 0: never reached
            ],
            "base": {"tau_d": 0.005},
        },
        "spec.json",
    )
    s = ParamSpec.load(p)
    assert s.dim == 1 + 1 + 5 + 1 and float(s.base.tau_d) == 0.005
    rp.validate(s.to_params(s.init_z()))
    assert Free("delay", 0.0, 0.15).hi == 0.15


@pytest.mark.parametrize(
    ("obj", "words"),
    [
        ({"params": {"flexor": {"kp": "abc"}}}, ['parameter flexor.kp = "abc"']),
        ({"params": {"delay": -0.01}}, ["parameter delay = -0.01", "[0, 0.15]"]),
        ({"params": [1, 2]}, ["'params' must be an object"]),
        ([1, 2], ["expected a JSON object"]),
    ],
)
def test_warm_start_result(tmp_path, obj, words):
    p = _json(tmp_path, obj, "result.json")
    _names(_raises(pid_spec().warm_start, p), str(p), *words)
    if isinstance(obj, dict) and isinstance(obj["params"], dict):
        _names(_raises(pid_spec().warm_start, obj), "result: ", *words)


def test_simulate_bad_params_is_one_line(tmp_path, capsys):
    p = _json(tmp_path, {"flexor": {"kp": -1}})
    rc = cli.main(
        ["simulate", "--scenario", "standstill", "--params", str(p), "--out", str(tmp_path / "out")]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"{p}: parameter flexor.kp = -1: must be >= 0 (1/rad)" in err


def test_params_built_inside_jit_and_jvp():
    """default_params(**overrides) is called inside traced code (experiments/delay_zigzag.py):
    concrete overrides are checked on the host, traced ones pass through."""
    import jax
    import jax.numpy as jnp

    from mjx_rider import params as rp

    f = jax.jit(lambda d: rp.default_params(delay=0.03, tau_d=d).tau_d + 0.0)
    assert float(f(0.005)) == pytest.approx(0.005)
    val, tan = jax.jvp(lambda d: rp.default_params(delay=d, tau_act=0.01).delay,
                       (jnp.asarray(0.02),), (jnp.asarray(1.0),))
    assert float(val) == pytest.approx(0.02) and float(tan) == 1.0
