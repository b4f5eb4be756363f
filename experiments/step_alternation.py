"""Does the activation alternate from one time step to the next (a period-2 mode of the
discrete loop), and does a smaller time step remove it? (issue 10, the smoothness rows.)

For ``default_params()`` on one scenario at a given time step, float64, every step recorded: per
activation channel (the five groups, then the left and right rollers) over each window, the
amplitude of the period-2 component, ``max |a[k+1] - 2 a[k] + a[k-1]| / 4``, and the share of
steps whose step-to-step change flips sign (1.0: a pure alternation; a smooth signal flips
rarely).

    python experiments/step_alternation.py --dt 0.001 --scenario sled --windows -0.5:0 4.5:5
    python experiments/step_alternation.py --dt 0.0005 --scenario sled --windows -0.5:0 4.5:5
"""

from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from mjx_rider import model as M  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider import rollout  # noqa: E402
from mjx_rider import scenarios as sc  # noqa: E402
from mjx_rider import simulate as S  # noqa: E402
from mjx_rider.metrics import CHANNELS  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dt", type=float, default=0.001, help="time step (s)")
    ap.add_argument("--scenario", default="sled")
    ap.add_argument("--windows", nargs="+", default=["-0.5:0", "4.5:5"],
                    help="scenario-time windows START:END (s)")
    a = ap.parse_args(argv)
    m = M.load(timestep=a.dt)
    s = sc.get(a.scenario, m.dt)
    sim = S.simulate(m, s, rp.default_params(), compare_passive=False,
                     settings=rollout.Settings(record_every=1), log=lambda *x: None)
    out = sim.runs["active"].out
    t = s.t[0] + np.asarray(out.t)
    act = np.concatenate([np.asarray(out.activation), np.asarray(out.activation_side)], 1)
    print("| scenario | dt (ms) | window (s) | channel | period-2 amplitude | sign-flip share |")
    print("|---|---|---|---|---|---|")
    for w in a.windows:
        lo, hi = map(float, w.split(":"))
        x = act[(t >= lo) & (t < hi)]
        amp = np.abs(x[2:] - 2 * x[1:-1] + x[:-2]).max(0) / 4
        flips = np.abs(np.diff(np.sign(np.diff(x, axis=0)), axis=0)).mean(0) / 2
        for c, am, fl in zip(CHANNELS, amp, flips):
            if am > 0 or fl > 0:
                print(f"| {a.scenario} | {1e3 * a.dt:g} | {lo:g}..{hi:g} | {c} | {am:.4f} "
                      f"| {fl:.2f} |")


if __name__ == "__main__":
    main()
