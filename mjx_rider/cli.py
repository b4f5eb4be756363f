"""The simulator's subcommands (``simulate``, ``validate``, ``render``) and what every command
shares.

The ``mjx-rider`` entry point (``tuning.cli.main``) composes these with the tuning commands;
this module imports nothing from ``tuning``. Shared behaviour (:func:`run_command`): bad input
ends with one line ``mjx-rider: error: ...`` naming the file/field/value and exit code 2;
Ctrl-C (or SIGTERM) stops cleanly with exit code 130 and, for a resumable command, the line to
resume it, also inside a long compiled call (:class:`StopWatchdog`: a hard stop after a grace
period); JSON results go to stdout, progress and logs to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
from pathlib import Path

CACHE_ENV = "MJX_RIDER_JAX_CACHE"
DEFAULT_CACHE = Path.home() / ".cache" / "mjx_rider" / "jax"
PROG = "mjx-rider"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after every option's help; descriptions and examples kept as written."""


def log(msg: str) -> None:
    """Progress and notes: stderr (stdout carries only the JSON result)."""
    print(msg, file=sys.stderr, flush=True)


def setup_jax(x64: bool) -> None:
    """float64 or float32, and JAX's persistent compilation cache (``$MJX_RIDER_JAX_CACHE``,
    default ``~/.cache/mjx_rider/jax``): a second run of a command skips most compiling."""
    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ.get(CACHE_ENV, str(DEFAULT_CACHE)))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    if x64:
        jax.config.update("jax_enable_x64", True)


def add_model_args(p: argparse.ArgumentParser) -> None:
    """The model options every simulating command takes."""
    p.add_argument(
        "--model",
        default="rider",
        metavar="NAME|FILE.xml",
        help="rider model: rider, rider_helmet (1.5 kg helmet) or an MJCF file",
    )
    p.add_argument(
        "--timestep",
        type=float,
        default=None,
        metavar="S",
        help="override the model's time step (s; e.g. 0.0005); default: the MJCF's (1 ms)",
    )


def cmd_simulate(a: argparse.Namespace) -> int:
    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import scenarios as sc
    from mjx_rider import simulate
    from mjx_rider.provenance import check_out_dir

    check_out_dir(a.out, a.force)
    m = M.load(a.model, timestep=a.timestep)
    scen = sc.get(a.scenario, m.dt)
    if a.duration is not None:
        scen = scen.truncated(a.duration)
    p = rp.load(a.params) if a.params else rp.default_params()
    s = simulate.run(
        m,
        scen,
        p,
        Path(a.out),
        passive=a.passive,
        compare_passive=not a.no_compare,
        log=log,
        force=a.force,
    )
    print(json.dumps({k: s[k] for k in s if k not in ("params", "environment")}, indent=1))
    log(f"wrote {a.out}/ (summary.json, active/passive .csv and .npz, {scen.name}.png)")
    return 0


def fitted_set(fitted: str | None, params: str | None, model: str):
    """``validate --fitted``: ``(parameters, source)`` of the ``fitted`` rows, or ``(None, None)``.
    Unset, it is ``fitted_params()`` for the shipped rider with its own defaults (no --params,
    --model rider) and nothing otherwise (that fit belongs to the shipped neck); ``none``: nothing;
    else the file (a parameter JSON or a fit's result.json)."""
    from mjx_rider import params as rp

    if fitted is None:
        if params is None and model == "rider":
            return rp.fitted_params(), "fitted_params()"
        return None, None
    if fitted == "none":
        return None, None
    return rp.load(fitted), fitted


def cmd_validate(a: argparse.Namespace) -> int:
    from mjx_rider import model as M
    from mjx_rider import params as rp
    from mjx_rider import validation
    from mjx_rider.provenance import check_out_dir

    check_out_dir(a.out, a.force)
    m = M.load(a.model, timestep=a.timestep)
    p = rp.load(a.params) if a.params else rp.default_params()
    fitted, fitted_source = fitted_set(a.fitted, a.params, a.model)
    cfg = validation.Config(
        quick=a.quick,
        nbdl=Path(a.nbdl) if a.nbdl else None,
        params_source=a.params or "default_params()",
        fitted=fitted,
        fitted_source=fitted_source or "",
    )
    s = validation.run(m, p, Path(a.out), cfg, log=log, force=a.force)
    print(json.dumps(s, indent=1))
    log(
        f"wrote {a.out}/ (validation.md, validation.json, figures): {s['passed']} of "
        f"{s['rated']} rated rows pass"
    )
    return 0


def cmd_render(a: argparse.Namespace) -> int:
    from mjx_rider import render

    print(json.dumps(render.run_from_args(a, log=log), indent=1))
    return 0


SIMULATE_EXAMPLES = """examples:
  mjx-rider simulate --scenario sled --out out/sled
  mjx-rider simulate --scenario circle --params runs/tune1/result.json --out out/circle
  mjx-rider simulate --scenario experiments/data/t1_example.csv --duration 1.5 --out out/t1
  mjx-rider formats          (the input file formats)
"""


VALIDATE_EXAMPLES = """examples:
  mjx-rider validate --out out/validate
  mjx-rider validate --params runs/fit1/result.json --out out/validate_fit1
  mjx-rider validate --params runs/tune1/result.json --fitted runs/fit1/result.json
  mjx-rider validate --quick --out out/validate_quick
"""


def add_subcommands(sub) -> None:
    """Register the simulator's subcommands on ``sub`` (argparse subparsers)."""
    _add_simulate(sub)
    _add_validate(sub)
    _add_render(sub)


def _add_simulate(sub) -> None:
    s = sub.add_parser(
        "simulate",
        help="run one scenario, active rider beside the passive one",
        description="Simulate one scenario: the active rider (PID-controlled neck muscles) "
        "and, beside it, the passive one; write the series (CSV, NPZ), a figure "
        "and summary.json, and print the summary as JSON on stdout.",
        epilog=SIMULATE_EXAMPLES,
        formatter_class=HelpFormatter,
    )
    s.add_argument(
        "--scenario",
        default="sled",
        metavar="NAME|FILE.csv",
        help="sled (1.7 g, 9 s), circle (0.8 g, 8 s), braking_0.2g, braking_0.4g, "
        "standstill, or an input CSV (vehicle trajectory, sled pulse or T1 "
        "motion: see `mjx-rider formats`)",
    )
    s.add_argument("--passive", action="store_true", help="only the passive rider")
    s.add_argument("--no-compare", action="store_true", help="skip the passive comparison run")
    s.add_argument(
        "--params",
        default=None,
        metavar="FILE.json",
        help="parameters (gains, delay, ...): a params JSON or a tune/fit "
        "result.json; default: the built-in default_params()",
    )
    add_model_args(s)
    s.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulate only the first S seconds, the 1 s settling lead-in included "
        "(e.g. 2.5); default: the whole scenario",
    )
    s.add_argument("--out", default="out/simulate", metavar="DIR", help="output folder")
    s.add_argument("--force", action="store_true", help="replace --out if it already holds files")
    s.set_defaults(func=cmd_simulate)


def _add_validate(sub) -> None:
    v = sub.add_parser(
        "validate",
        help="rate the model against every published calibration/validation target",
        description="Run every calibration and validation case on the model and parameters "
        "(strength, passive ranges of motion, passive yaw response, the NBDL 8 g / 12 g runs, "
        "the paper's scenarios, stability under impact pulses); write validation.md, "
        "validation.json and figures into --out; print the summary as JSON. Runs in float64.",
        epilog=VALIDATE_EXAMPLES,
        formatter_class=HelpFormatter,
    )
    v.add_argument(
        "--params",
        default=None,
        metavar="FILE.json",
        help="parameters (a params JSON or a tune/fit result.json); default: default_params()",
    )
    v.add_argument(
        "--fitted",
        default=None,
        metavar="FILE.json",
        help="parameters rated on the NBDL runs and T1 pulses as `fitted` rows (an NBDL fit's "
        "result.json: its own reflex); default: fitted_params() when neither --params nor "
        "--model is given, else none; 'none': no such rows",
    )
    add_model_args(v)
    v.add_argument(
        "--nbdl",
        default=None,
        metavar="DIR",
        help="folder of the NBDL runs (nbdl_<8g|12g>_frontal_*.csv); default: "
        "$MJX_RIDER_NBDL or shared/data/nbdl beside the repository",
    )
    v.add_argument(
        "--quick",
        action="store_true",
        help="reduced: one NBDL run per severity, two pulses, the paper's scenarios "
        "truncated and not rated, coarse statics (tests)",
    )
    v.add_argument("--out", default="out/validate", metavar="DIR", help="output folder")
    v.add_argument("--force", action="store_true", help="replace --out if it already holds files")
    v.set_defaults(func=cmd_validate)


def _add_render(sub) -> None:
    from mjx_rider import render  # NumPy only at import: MuJoCo and GL load when it renders

    r = sub.add_parser(
        "render",
        help="animation (MP4, GIF) of a run: side and front views, active beside passive",
        description="Write DIR/render.mp4: each rider (active beside passive) from the side and "
        "the front, the muscles coloured by activation, head pitch/roll and the "
        "time on every frame; print what was written as JSON on stdout. Renders "
        "headless (MUJOCO_GL=egl unless set).",
        epilog=render.EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    render.add_arguments(r)
    r.set_defaults(func=cmd_render)


def _resume_line(argv: list[str]) -> str:
    args = [x for x in argv if x != "--force"]
    if "--resume" not in args:
        args.append("--resume")
    return f"{PROG} {shlex.join(args)}"


def _interrupt(signum, frame):  # SIGTERM -> the same clean stop as Ctrl-C
    raise KeyboardInterrupt


def _unraisable_interrupt(hook):
    """A ``sys.unraisablehook`` for a command's run: a Ctrl-C whose ``KeyboardInterrupt`` landed
    in a callback Python cannot raise from (JAX's garbage-collection callback: it printed a
    traceback and the interrupt was lost) is delivered again to the main thread, so the command
    stops with its one-line message; any other unraisable exception goes to ``hook``."""
    import _thread

    def quiet(unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            _thread.interrupt_main()
            return
        hook(unraisable)

    return quiet


STOP_GRACE_ENV = "MJX_RIDER_STOP_GRACE"


class StopWatchdog:
    """Makes Ctrl-C / SIGTERM stop a process that is inside a long compiled call.

    Python runs a signal handler only between bytecodes, so a signal that arrives while XLA
    compiles or runs (a one-call ``jacfwd``, a long batch) waits until that call returns: a
    sensitivity run sent SIGTERM ran on for over an hour (2026-12-15). A thread learns of the
    signal at the C level (:func:`signal.set_wakeup_fd`); if the process has not stopped cleanly
    ``grace`` seconds later (``$MJX_RIDER_STOP_GRACE``, default 10), or at a second signal, it
    prints ``message`` and exits at once with code 130 (``os._exit``). The commands write their
    files and checkpoints atomically (a temporary file, then a rename), so a hard stop loses at
    most the generation or chunk in flight. Use as a context manager, from the main thread.
    """

    STOPS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, message: str, grace: float | None = None):
        self.message = message
        self.grace = float(os.environ.get(STOP_GRACE_ENV, 10.0) if grace is None else grace)

    def __enter__(self):
        import threading

        self._r, self._w = os.pipe()
        os.set_blocking(self._w, False)
        self._old_fd = signal.set_wakeup_fd(self._w, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="mjx-rider-stop", daemon=True)
        self._thread.start()
        return self

    def _watch(self) -> None:
        import select
        import time

        while True:  # the wakeup fd carries every caught signal's number: wait for a stop
            b = os.read(self._r, 1)
            if not b:  # EOF: the command ended
                return
            if b[0] in self.STOPS:
                break
        end = time.monotonic() + self.grace
        while (left := end - time.monotonic()) > 0:
            if select.select([self._r], [], [], left)[0]:
                b = os.read(self._r, 1)
                if not b:
                    return  # ended within the grace period
                if b[0] in self.STOPS:
                    break  # a second Ctrl-C: stop now
        sys.stderr.write(
            f"{self.message} (stopped inside a compiled call, which does not "
            f"return to Python before it ends)\n"
        )
        sys.stderr.flush()
        os._exit(130)

    def __exit__(self, *exc):
        signal.set_wakeup_fd(self._old_fd)  # -1 if there was none
        os.close(self._w)  # the watcher reads EOF and returns
        self._thread.join(timeout=1.0)
        os.close(self._r)
        return False


def run_command(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> int:
    """Parse ``argv``, run the chosen subcommand, turn input errors and interrupts into one
    line on stderr and an exit code (0 ok, 2 bad input, 130 interrupted)."""
    from mjx_rider.csvio import InputError

    argv = list(sys.argv[1:] if argv is None else argv)
    a = parser.parse_args(argv)
    setup_jax(a.x64)
    old = signal.signal(signal.SIGTERM, _interrupt)
    old_hook, sys.unraisablehook = sys.unraisablehook, _unraisable_interrupt(sys.unraisablehook)
    if getattr(a, "resumable", False):
        msg = (
            f"{PROG}: interrupted; the run in {a.out} is checkpointed, continue it with:\n  "
            + _resume_line(argv)
        )
    else:
        msg = f"{PROG}: interrupted; nothing was written"
    try:
        with StopWatchdog(msg):
            return a.func(a)
    except InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(msg, file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
        sys.unraisablehook = old_hook


def build_parser() -> argparse.ArgumentParser:
    """The simulator-only parser (``python -m mjx_rider.cli``); ``tuning.cli`` adds the rest."""
    ap = argparse.ArgumentParser(
        prog=PROG, description=__doc__.splitlines()[0], formatter_class=HelpFormatter
    )
    ap.add_argument("--x64", action="store_true", help="float64 (default float32)")
    sub = ap.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    add_subcommands(sub)
    return ap


def main(argv=None) -> int:
    return run_command(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
