"""The tuning bases of issue 10 from a fit of the active neck to the NBDL runs.

    python experiments/nbdl_fit/controllers.py FIT_RESULT.json paper|recruit|physio OUT.json

The fitted neck (passive and active properties: strength, passive scales, co-contraction,
activation dynamics) stays fixed; what changes is the controller the paper's scenarios are
tuned with:

* ``paper``: the paper's controller: its three PIDs drive only the paper's groups (the pure
  flexors, the pure extensors, the rollers: ``recruit`` = 0) with no neural delay and one
  constant gain (``reflex_boost`` = 0);
* ``recruit``: the same, with the fitted recruitment of the other extensor groups by the
  extensor PID kept (a documented option beyond the paper, reported separately);
* ``physio``: the physiological controller: the fitted delay, recruitment and reflex boost
  kept.

The PID gains are then free in ``mjx-rider tune --spec pid --base OUT.json``.

``--activation TAU_ACT,TAU_DEACT`` (s) replaces the fitted activation dynamics (the paper ignored
them: SCIENCE.md; MuJoCo's / Millard's first-order defaults are 0.01,0.04), and ``--roll SET`` (a
params JSON, a fit's or tune's result.json, or ``default``) takes the roll PID from SET instead of
the fit: for a tune of the two pitch PIDs alone
(``spec_tune_pitch.json``, ``run.sh tune-paper-pitch``), the roll loop as it was tuned before.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mjx_rider import params as rp

VARIANTS = ("paper", "recruit", "physio")


def controller(fitted: rp.RiderParams, variant: str, roll=None, activation=None) -> rp.RiderParams:
    """``fitted`` with the controller of ``variant`` (module docstring); ``roll``: a PID that
    replaces the fit's roll PID; ``activation``: (tau_act, tau_deact) replacing the fit's."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    p = fitted if roll is None else fitted._replace(roll=roll)
    if activation is not None:
        p = p._replace(tau_act=np.asarray(float(activation[0])),
                       tau_deact=np.asarray(float(activation[1])))
    if variant == "physio":
        return p
    p = p._replace(delay=np.asarray(0.0), reflex_boost=np.asarray(0.0))
    if variant == "paper":
        p = p._replace(recruit=np.zeros_like(np.asarray(fitted.recruit)))
    return p


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fit_result", type=Path, help="result.json of mjx-rider fit")
    ap.add_argument("variant", choices=VARIANTS)
    ap.add_argument("out", type=Path)
    ap.add_argument("--roll", metavar="SET",
                    help="take the roll PID from SET (params JSON, result.json or 'default')")
    ap.add_argument("--activation", metavar="TAU_ACT,TAU_DEACT",
                    help="activation / deactivation time constants (s) instead of the fit's")
    a = ap.parse_args(argv)
    act = None
    if a.activation:
        try:
            act = tuple(float(x) for x in a.activation.split(","))
        except ValueError:
            act = ()
        if len(act) != 2 or not all(0 < x <= 1 for x in act):
            ap.error(f"--activation {a.activation!r}: two time constants in (0, 1] s, "
                     "comma-separated")
    roll = rp.load_set(a.roll).roll if a.roll else None
    p = controller(rp.load(a.fit_result), a.variant, roll, act)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    rp.save(a.out, p)
    print(f"wrote {a.out} ({a.variant} controller on the neck of {a.fit_result})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
