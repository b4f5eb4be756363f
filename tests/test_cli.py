"""The ``mjx-rider`` command line: simulate writes its outputs; bad input is one line, exit 2."""

from __future__ import annotations

import json
import signal

import jax
import numpy as np
import pytest

from mjx_rider.csvio import write_table
from tuning import cli


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("mjx-rider: error:")]
    assert len(lines) == 1, err
    return lines[0]


def test_simulate_standstill_writes_summary_csv_npz_png(tmp_path, capsys):
    out = tmp_path / "sim"
    rc = cli.main(["simulate", "--scenario", "standstill", "--duration", "0.3", "--out", str(out)])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)  # stdout is the JSON summary, nothing else
    summary = json.loads((out / "summary.json").read_text())
    assert printed["scenario"] == summary["scenario"] == "standstill"
    assert summary["active"]["status"] == summary["passive"]["status"] == "ok"
    assert set(summary["params"]) >= {"flexor", "extensor", "roll", "delay"}
    for name in ("active", "passive"):
        assert np.isfinite(summary[name]["peak_pitch_deg"])
        rows = [r for r in (out / f"{name}.csv").read_text().splitlines()
                if not r.startswith("#")]
        header = rows[0].split(",")
        assert header[0] == "time_s" and "head_pitch_deg" in header and "act_flexor" in header
        n = 300 // 20  # 0.3 s at 1 ms, every 20th step recorded
        assert len(rows) == 1 + n
        data = np.loadtxt(rows[1:], delimiter=",")
        assert data.shape == (n, len(header)) and np.isfinite(data).all()
        with np.load(out / f"{name}.npz") as z:
            assert z["head_pitch_deg"].shape == (n,) and z["time_s"].shape == (n,)
            assert int(z["status"]) == 0
    png = (out / "standstill.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000


def test_simulate_passive_run_keeps_the_params_files_plant(tmp_path, capsys):
    """`simulate --params X`: the passive run beside the active one is X's own plant with the
    reflex and tone off (``rp.passive_of``; until 2026-12-24 it was ``passive_params()``,
    the code's default plant): its file matches a direct rollout of ``passive_params`` with
    X's plant fields, and not the default passive neck."""
    from mjx_rider import params as rp
    from mjx_rider import scenarios as sc
    from mjx_rider import simulate
    from mjx_rider.model import load

    plant = dict(passive_stiffness=np.array([0.6, 0.6, 0.6, 0.6]), passive_damping=0.7)
    f = tmp_path / "x.json"
    rp.save(f, rp.default_params(**plant))
    out = tmp_path / "sim"
    args = ["simulate", "--scenario", "standstill", "--duration", "0.3", "--params", str(f)]
    assert cli.main([*args, "--out", str(out)]) == 0
    capsys.readouterr()
    with np.load(out / "passive.npz") as z:
        got = z["head_pitch_deg"]
    model = load()
    scen = sc.get("standstill", model.dt).truncated(0.3)

    def pitch(p):
        sim = simulate.simulate(model, scen, p, compare_passive=False)
        return sim.tables["active"]["head_pitch_deg"].values

    want = pitch(rp.passive_params(**plant))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    # the default passive neck differs by ~0.01 deg here: 10^4 x the tolerance of the match
    assert np.max(np.abs(want - pitch(rp.passive_params()))) > 1e-3


def test_unknown_scenario(tmp_path, capsys):
    rc = cli.main(["simulate", "--scenario", "wheelie", "--out", str(tmp_path)])
    assert rc == 2
    line = _error_line(capsys)
    assert "unknown scenario 'wheelie'" in line and "standstill" in line


def test_params_file_with_unknown_key(tmp_path, capsys):
    bad = tmp_path / "gains.json"
    bad.write_text(json.dumps({"extensor": {"kp": 1.0}, "extensr_kd": 0.2}))
    rc = cli.main(["simulate", "--scenario", "standstill", "--params", str(bad), "--out",
                   str(tmp_path / "o")])
    assert rc == 2
    line = _error_line(capsys)
    assert str(bad) in line and "'extensr_kd'" in line


def test_params_file_with_unknown_pid_field(tmp_path, capsys):
    bad = tmp_path / "gains.json"
    bad.write_text(json.dumps({"params": {"roll": {"kp": 1.0, "kq": 2.0}}}))
    rc = cli.main(["simulate", "--scenario", "standstill", "--params", str(bad), "--out",
                   str(tmp_path / "o")])
    assert rc == 2
    line = _error_line(capsys)
    assert str(bad) in line and "roll" in line and "kq" in line


def _trial_file(path, rows, header="time_s,sled_ax_mps2,head_pitch_deg"):
    path.write_text("# source: test\n" + header + "\n" + "\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize(
    "header, rows, where",
    [
        # a non-numeric cell: named by file, row (line 4: metadata, header, 1st row) and column
        ("time_s,sled_ax_mps2,head_pitch_deg", ["0,0,0", "0.01,0,abc", "0.02,0,0"],
         ["row 4", "head_pitch_deg", "abc"]),
        # no measured output
        ("time_s,sled_ax_mps2", [f"{k * 0.01:.2f},0" for k in range(30)],
         ["head_pitch_deg"]),
        # inputs of two kinds
        ("time_s,sled_ax_mps2,x_m,head_pitch_deg", [f"{k * 0.01:.2f},0,0,0" for k in range(30)],
         ["sled_ax_mps2", "x_m"]),
        # sampled too slowly (a 50 ms gap)
        ("time_s,sled_ax_mps2,head_pitch_deg", ["0,0,0", "0.05,0,0", "0.3,0,0"],
         ["time_s", "gap"]),
    ],
)
def test_fit_malformed_trial(tmp_path, capsys, header, rows, where):
    bad = _trial_file(tmp_path / "S01_bad.csv", rows, header)
    rc = cli.main(["fit", "--trials", str(bad), "--out", str(tmp_path / "run")])
    assert rc == 2
    line = _error_line(capsys)
    assert str(bad) in line
    for w in where:
        assert w in line
    assert not (tmp_path / "run").exists()


def test_fit_unknown_holdout_and_empty_dir(tmp_path, capsys):
    t = np.arange(0, 0.5, 0.01)
    write_table(tmp_path / "S02_ok.csv", {"time_s": t, "sled_ax_mps2": 0 * t,
                                          "head_pitch_deg": 0 * t})
    rc = cli.main(["fit", "--trials", str(tmp_path), "--holdout", "S02_okk", "--out",
                   str(tmp_path / "run")])
    assert rc == 2
    line = _error_line(capsys)
    assert "'S02_okk'" in line and "did you mean 'S02_ok'" in line
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli.main(["fit", "--trials", str(empty), "--out", str(tmp_path / "r2")]) == 2
    assert str(empty) in _error_line(capsys)


def test_fit_lm_refuses_other_terms_and_a_jacobian_without_lm(tmp_path, capsys):
    """fit --method lm with a term that is not least squares, --jacobian forward with another
    method and --autodiff forward with one other than gradient: one error line each, nothing
    written, nothing compiled."""
    t = np.arange(0, 0.5, 0.01)
    write_table(tmp_path / "S02_ok.csv", {"time_s": t, "sled_ax_mps2": 0 * t,
                                          "head_pitch_deg": 0 * t})
    base = ["fit", "--trials", str(tmp_path / "S02_ok.csv"), "--out", str(tmp_path / "run")]
    assert cli.main([*base, "--method", "lm", "--objective",
                     "tracking_rms=1,activation_ripple=30"]) == 2
    line = _error_line(capsys)
    assert "method lm" in line and "activation_ripple=30" in line
    assert cli.main([*base, "--method", "cmaes", "--jacobian", "forward"]) == 2
    assert "jacobian=forward is an option of method lm" in _error_line(capsys)
    assert cli.main([*base, "--method", "cmaes", "--autodiff", "forward"]) == 2
    assert "autodiff=forward is an option of method gradient" in _error_line(capsys)
    assert not (tmp_path / "run").exists()


def test_fit_with_relative_angles_notes_the_unseen_onset(tmp_path, capsys):
    """--relative-angles without onset_tilt in the loss: a note says what the loss cannot see
    (the run then stops at its contradictory --force --resume, before anything is compiled);
    with the term, no note."""
    t = np.arange(0, 0.5, 0.01)
    write_table(tmp_path / "S02_ok.csv", {"time_s": t, "sled_ax_mps2": 0 * t,
                                          "head_pitch_deg": 0 * t})
    for obj, noted in (("tracking_rms=1", True), ("tracking_rms=1,onset_tilt=1", False)):
        rc = cli.main(["fit", "--trials", str(tmp_path / "S02_ok.csv"), "--relative-angles",
                       "--objective", obj, "--out", str(tmp_path / "run"), "--force",
                       "--resume", "--no-progress"])
        assert rc == 2
        err = capsys.readouterr().err
        assert ("note: --relative-angles" in err and "onset_tilt=1" in err) is noted, err


def test_fit_objective_needs_a_tracking_term(tmp_path, capsys):
    t = np.arange(0, 0.5, 0.01)
    write_table(tmp_path / "S02_ok.csv", {"time_s": t, "sled_ax_mps2": 0 * t,
                                          "head_pitch_deg": 0 * t})
    for obj, where in (("activation_ripple=30", ["--objective", "tracking"]),
                       ("onset_tilt=1", ["--objective", "tracking"]),  # reads, but tracks nothing
                       ("tracking_rms=1,ripple=3", ["unknown term 'ripple'"])):
        rc = cli.main(["fit", "--trials", str(tmp_path), "--objective", obj, "--out",
                       str(tmp_path / "run")])
        assert rc == 2
        line = _error_line(capsys)
        assert all(w in line for w in where), line
        assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "args, where",
    [
        (["--objective", "upright_rms=1,wobble=2"], ["unknown term 'wobble'"]),
        (["--objective", "upright_rms=lots"], ["upright_rms", "lots"]),
        (["--objective", "tracking_rms=1"], ["tracking", "fit"]),
        (["--scenarios", "sled,moon_landing"], ["moon_landing"]),
        (["--spec", "gains.txt"], ["gains.txt"]),
        (["--scenarios", "braking_0.4g", "--duration", "0.5"], ["braking_0.4g", "lead-in"]),
        (["--scenarios", "braking_0.4g", "--duration", "1.1", "--t-from", "0.5"],
         ["braking_0.4g", "window"]),
    ],
)
def test_tune_bad_arguments(tmp_path, capsys, args, where):
    rc = cli.main(["tune", "--method", "cmaes", *args, "--out", str(tmp_path / "run")])
    assert rc == 2
    line = _error_line(capsys)
    for w in where:
        assert w in line


@pytest.mark.slow
def test_tune_cmaes_end_to_end_against_direct_rollouts(tmp_path):
    """`mjx-rider tune` (tiny CMA-ES, 3-gain ZN grid, 1.3 s of braking) writes its run folder;
    the comparison's objectives equal the objective of plain single rollouts of the reported
    ZN and tuned parameters, and the ZN gains follow the classic rule from the reported Ku/Tu.
    ~5-10 min on 2 CPU cores (the evaluator passes the model as an argument: slow on CPU)."""
    from _helpers import jit_rollout

    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.model import load
    from tuning.objectives import Objective
    from tuning.zn import zn_gains

    base = tmp_path / "plant.json"
    rp.save(base, rp.default_params(delay=0.025, tau_act=0.01, tau_deact=0.04))
    out = tmp_path / "tune"
    args = ["tune", "--method", "cmaes", "--scenarios", "braking_0.4g", "--duration", "1.3",
            "--base", str(base), "--objective", "upright_rms=1,effort=0.1,activation_rate=0.1",
            "--popsize", "4", "--generations", "2", "--zn-points", "3", "--zn-duration", "0.4",
            "--no-progress", "--out", str(out)]
    assert cli.main(args) == 0
    for f in ("manifest.json", "zn.json", "result.json", "comparison.json", "comparison.md",
              "comparison.png"):
        assert (out / f).is_file(), f
    comp = json.loads((out / "comparison.json").read_text())
    result = json.loads((out / "result.json").read_text())
    zn = json.loads((out / "zn.json").read_text())
    for loop in ("flexor", "extensor", "roll"):
        lp = zn["loops"][loop]
        if lp["found"]:
            kp, ki, kd = zn_gains(lp["ku"], lp["tu"])
            assert zn["params"][loop] == pytest.approx({"kp": kp, "ki": ki, "kd": kd}, rel=1e-6)
    m = load()
    s = sc.get("braking_0.4g", m.dt).truncated(1.3)
    settings = rollout.Settings(record_every=10)
    f = jit_rollout(m, settings)
    obj = Objective({"upright_rms": 1.0, "effort": 0.1, "activation_rate": 0.1}, t_from=0.0)
    for key, d in (("zn", zn["params"]), ("ours", result["params"])):
        r = f(rp.from_dict(d), s.drive())
        want = float(obj(r.out, r.status, t_offset=s.t[0], smooth=False))
        assert comp["scenarios"]["braking_0.4g"][key]["objective"] == pytest.approx(want, rel=1e-6)
    assert cli.main([*args, "--resume"]) == 0  # a finished run resumes to the same result
    again = json.loads((out / "result.json").read_text())
    assert again["params"] == result["params"]


def test_tune_rate_rates_the_given_gains_beside_zn(tmp_path, capsys):
    """`mjx-rider tune --method rate` (no search) writes the comparison of the --base gains and
    a given ZN set; its objectives equal those of plain single rollouts of the two sets, and
    its steady swing (validate's oscillation measure) equals numpy's detrended peak to peak of
    the same rollout's activations over the scenario's steady windows."""
    from _helpers import jit_rollout, swing_numpy

    from mjx_rider import params as rp
    from mjx_rider import rollout
    from mjx_rider import scenarios as sc
    from mjx_rider.model import load
    from tuning.objectives import Objective

    ours = rp.default_params(flexor=rp.PID(20.0, 40.0, 1.0), roll=rp.PID(3.0, 10.0, 0.3))
    zn = rp.default_params(flexor=rp.PID(60.0, 150.0, 0.5), extensor=rp.PID(60.0, 150.0, 0.5))
    base, zn_file = tmp_path / "gains.json", tmp_path / "zn.json"
    rp.save(base, ours)
    zn_file.write_text(json.dumps({"params": rp.to_dict(zn)}))
    out = tmp_path / "rate"
    objective = "upright_rms=1,effort=0.1,activation_swing=100"
    args = ["tune", "--method", "rate", "--scenarios", "braking_0.4g", "--duration", "1.8",
            "--base", str(base), "--zn", str(zn_file), "--objective", objective,
            "--no-progress", "--no-plots", "--out", str(out)]
    assert cli.main(args) == 0
    err = capsys.readouterr().err
    assert "the given gains" in err and "search/" not in err  # no search, none claimed
    assert not (out / "search").exists()
    result = json.loads((out / "result.json").read_text())
    comp = json.loads((out / "comparison.json").read_text())
    assert result["params"] == json.loads(json.dumps(rp.to_dict(ours)))
    text = (out / "comparison.md").read_text()
    assert text.startswith("# The given parameters (no search") and "steady swing ours" in text
    m = load()
    s = sc.get("braking_0.4g", m.dt).truncated(1.8)
    win = [(a, b) for a, b, _ in sc.steady_windows(s)]
    f = jit_rollout(m, rollout.Settings(record_every=10))
    obj = Objective({"upright_rms": 1.0, "effort": 0.1, "activation_swing": 100.0}, t_from=0.0)
    for key, p in (("zn", zn), ("ours", ours)):
        r = f(p, s.drive())
        want = float(obj(r.out, r.status, t_offset=s.t[0], smooth=False, windows=win))
        row = comp["scenarios"]["braking_0.4g"][key]
        assert row["objective"] == pytest.approx(want, rel=1e-6)
        t = np.asarray(r.out.t) + s.t[0]
        acts = np.concatenate([r.out.activation, r.out.activation_side], axis=1)
        swing = max(swing_numpy(t, acts[:, c], a, b, 0.5) for a, b in win
                    for c in range(acts.shape[1]))
        assert swing > 1e-6 and row["steady_swing"] == pytest.approx(swing, rel=1e-6)
    # rate with --start-from-zn would rate ZN's gains: refused before any rollout
    assert cli.main([*args, "--start-from-zn", "--force"]) == 2
    assert "start-from-zn" in _error_line(capsys)


def test_simulate_refuses_a_folder_holding_files_unless_force(tmp_path, capsys):
    out = tmp_path / "old"
    out.mkdir()
    (out / "active.csv").write_text("old run\n")
    rc = cli.main(["simulate", "--scenario", "standstill", "--duration", "0.3", "--out",
                   str(out)])
    assert rc == 2
    line = _error_line(capsys)
    assert str(out) in line and "--force" in line and "active.csv" in line
    assert (out / "active.csv").read_text() == "old run\n"  # untouched
    rc = cli.main(["simulate", "--scenario", "standstill", "--duration", "0.3", "--out",
                   str(out), "--force"])
    assert rc == 0
    assert (out / "summary.json").exists() and "old run" not in (out / "active.csv").read_text()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left


def test_every_option_has_help_with_default_and_every_command_examples():
    import argparse

    ap = cli.build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        text = p.format_help()
        if name != "formats":
            assert "examples:" in text, name
        for act in p._actions:
            if act.help is None or act.help == argparse.SUPPRESS:
                raise AssertionError(f"{name} {act.option_strings}: no help")
            takes_value = act.nargs != 0 and act.option_strings and not isinstance(
                act, argparse._HelpAction)
            if takes_value and not act.required:
                assert "(default:" in p._get_formatter()._get_help_string(act), (
                    f"{name} {act.option_strings}: no default shown")


def test_formats_prints_every_input_format(capsys):
    assert cli.main(["formats"]) == 0
    text = capsys.readouterr().out
    for needle in ("sled_ax_mps2", "t1_pitch_deg", "heading_deg", "head_pitch_deg",
                   "# Parameter files", "flexor", "Spec files", "lo"):
        assert needle in text, needle
    assert cli.main(["formats", "trial"]) == 0
    assert "head_roll_deg" in capsys.readouterr().out


# The child installs Python's own Ctrl-C handler before it runs the CLI: a suite started in the
# background (`cmd &`, nohup) hands its children SIGINT ignored, and Python then installs none
# (a fresh-clone CI run launched that way failed both tests, 2026-12-15). A launcher line does
# it, not ``preexec_fn``: that runs Python between fork and exec in a multithreaded (JAX) parent.
_LAUNCH = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
           "from tuning.cli import main; sys.exit(main(sys.argv[1:]))")


def _run_and_interrupt(args, tmp_path, ready, what: str, timeout=400, *, code=_LAUNCH,
                       sig=None, env=None, settle=0.0, wait=120):
    """Start ``python -c CODE ARGS`` (default: `mjx-rider ARGS`) in a subprocess; once
    ``ready(stderr_text)`` holds, wait ``settle`` s and send ``sig`` (default SIGINT). Returns
    the exit code, the stderr text and the seconds from the signal to the exit."""
    import os
    import signal
    import subprocess
    import sys
    import time

    sig = signal.SIGINT if sig is None else sig
    env = {**os.environ, "MJX_RIDER_JAX_CACHE": jax.config.jax_compilation_cache_dir,
           **(env or {})}
    log = tmp_path / "stderr.txt"
    with open(log, "w") as err:
        proc = subprocess.Popen([sys.executable, "-c", code, *args], stderr=err,
                                stdout=subprocess.PIPE, env=env, text=True)
        t0 = time.time()
        while not ready(log.read_text()):
            if proc.poll() is not None or time.time() - t0 > timeout:
                proc.kill()
                raise AssertionError(f"never saw {what}: {log.read_text()}")
            time.sleep(0.2)
        time.sleep(settle)
        t_sig = time.time()
        proc.send_signal(sig)
        try:
            proc.wait(timeout=wait)
        except subprocess.TimeoutExpired as exc:
            proc.kill()
            msg = f"still running {wait} s after {sig!r}: {log.read_text()}"
            raise AssertionError(msg) from exc
        waited = time.time() - t_sig
    return proc.returncode, log.read_text(), waited


def test_ctrl_c_during_simulate_leaves_nothing(tmp_path):
    out = tmp_path / "sim"
    rc, err, _ = _run_and_interrupt(["simulate", "--scenario", "sled", "--out", str(out)],
                                 tmp_path, lambda text: "compiling" in text, "'compiling'")
    assert rc == 130, err
    assert "Traceback" not in err and "mjx-rider: interrupted" in err
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# A command stuck in one long compiled call: a 2e9-trip XLA loop (tens of seconds on a CPU core),
# run by run_command as a subcommand would be, its "running" line printed just before the call.
_LONG_CALL = """
import argparse, sys
import jax, jax.numpy as jnp
from mjx_rider.cli import run_command
def long_call(a):
    f = jax.jit(lambda x: jax.lax.fori_loop(0, 2_000_000_000, lambda i, y: jnp.sin(y) + 1e-3, x))
    c = f.lower(jnp.float32(1.0)).compile()
    print("running", file=sys.stderr, flush=True)
    c(jnp.float32(1.0)).block_until_ready()
    print("the call returned", file=sys.stderr, flush=True)
    return 0
ap = argparse.ArgumentParser()
ap.add_argument("--x64", action="store_true")
ap.set_defaults(func=long_call)
sys.exit(run_command(ap, []))
"""


def test_sigterm_inside_a_long_compiled_call_stops_after_the_grace(tmp_path):
    """Python would run the SIGTERM handler only when XLA returns; the watchdog stops the
    process after its grace period (1 s here) with the clean path's message and code."""
    import signal

    rc, text, waited = _run_and_interrupt(
        [], tmp_path, lambda text: "running" in text, "'running'", timeout=120, code=_LONG_CALL,
        sig=signal.SIGTERM, env={"MJX_RIDER_STOP_GRACE": "1"}, settle=0.5, wait=60)  # inside it
    assert rc == 130, text
    assert "the call returned" not in text, text  # the loop itself would have run on
    assert "mjx-rider: interrupted; nothing was written" in text
    assert "stopped inside a compiled call" in text
    assert 0.9 < waited < 15, waited  # the grace, then at once


def test_ctrl_c_during_tune_says_how_to_resume(tmp_path):
    # interrupted between generations (after the first checkpoint), not in XLA's compile of the
    # first one, which on a loaded 2-core CI machine outlasted a 60 s wait (2026-12-15)
    out = tmp_path / "tune"
    args = ["tune", "--method", "cmaes", "--scenarios", "braking_0.4g", "--duration", "1.2",
            "--zn", "experiments/results/tune_vs_zn/zn.json", "--popsize", "4",
            "--generations", "100000", "--no-progress", "--out", str(out)]
    rc, err, _ = _run_and_interrupt(args, tmp_path, lambda _: any(out.rglob("ckpt_*.json")),
                                 "a first checkpoint")
    assert rc == 130, err
    assert "Traceback" not in err
    assert "--resume" in err and str(out) in err
    # Ctrl-C loses no work: the folder holds a checkpoint to resume from
    assert any(out.rglob("ckpt_*.json")), sorted(str(p) for p in out.rglob("*"))


def test_an_interrupt_lost_in_a_callback_is_delivered_again():
    """A Ctrl-C whose KeyboardInterrupt Python could not raise (it landed in JAX's garbage
    collection callback: CI printed that traceback on 2026-12-24) reaches the main thread
    again and prints nothing; another unraisable exception still goes to the old hook."""
    import sys
    import types

    from mjx_rider import cli

    seen = []
    hook = cli._unraisable_interrupt(seen.append)
    other = types.SimpleNamespace(exc_value=ValueError("x"))
    hook(other)
    assert seen == [other]
    # interrupt_main does nothing while SIGINT is ignored or handled elsewhere (an xdist worker,
    # or a test before this one in the process, may leave it so): Python's own handler here
    old_sigint = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            hook(types.SimpleNamespace(exc_value=KeyboardInterrupt()))
            for _ in range(10_000_000):  # the interrupt arrives at the next bytecode check
                pass
    finally:
        signal.signal(signal.SIGINT, old_sigint)
    assert seen == [other]
    assert sys.unraisablehook is not hook  # only a command's run installs it


def test_tune_method_choices_are_tunes_methods():
    """The parser spells out tune's methods (so that it imports no JAX): the same list as
    ``tuning.tune.METHODS``."""
    import argparse

    from tuning.tune import METHODS

    sub = next(a for a in cli.build_parser()._actions
               if isinstance(a, argparse._SubParsersAction))
    method = next(a for a in sub.choices["tune"]._actions if a.dest == "method")
    assert tuple(method.choices) == METHODS
