"""Stability up to 15 g (issue 9): no world ends ``diverged`` or ``non-finite`` for the default
(active) and the passive parameters on the NBDL 8 g / 12 g runs (T1 input), T1 half-sine pulses
of 5-15 g frontal and 3-7 g lateral, and the paper's scenarios.

Default suite: the extremes at reduced length (15 g frontal and 7 g lateral pulses with a
0.2 s lead-in and 0.3 s after the pulse, one NBDL 12 g run), one Batch. ``-m slow``: every NBDL
run, the whole pulse set and the paper's scenarios at full length. Beside the status, the
head's pitch must stay a physical rotation (|pitch| < 180 deg: no wrap-around, the continuous
orientation of ``mjx_rider.orientation``) and every state finite.
"""

from __future__ import annotations

import numpy as np
import pytest

from mjx_rider import batch, pulses, rollout
from mjx_rider import params as rp
from mjx_rider import scenarios as sc
from mjx_rider.model import load
from mjx_rider.validation import default_nbdl_dir

NBDL = default_nbdl_dir()


def _check(model, scens):
    b = batch.make_batch(model, scens, rollout.Settings(record_every=5))
    for label, p in (("default", rp.default_params()), ("passive", rp.passive_params())):
        for s, (out, st, _) in zip(scens, b.simulate(p)):
            assert rollout.STATUS[st] == "ok", (label, s.name, rollout.STATUS[st])
            head = np.asarray(out.head)
            assert np.all(np.isfinite(head)), (label, s.name)
            assert np.abs(head[:, 0]).max() < 180.0, (label, s.name)


def test_extremes_reduced_length():
    model = load()
    scens = [pulses.frontal(model.dt, 15.0, tail=0.3, lead_in=0.2),
             pulses.lateral(model.dt, 7.0, tail=0.3, lead_in=0.2)]
    if NBDL is not None:
        scens.append(sc.get(str(sorted(NBDL.glob("nbdl_12g_frontal_*.csv"))[0]), model.dt))
    _check(model, scens)


@pytest.mark.slow
def test_every_nbdl_run_and_pulse():
    model = load()
    scens = pulses.stability_set(model.dt)
    if NBDL is not None:
        files = sorted(NBDL.glob("nbdl_*_frontal_*.csv"))
        assert len(files) == 20
        scens += [sc.get(str(f), model.dt) for f in files]
    _check(model, scens)


@pytest.mark.slow
def test_paper_scenarios():
    model = load()
    _check(model, [sc.get(n, model.dt) for n in ("sled", "circle", "braking_0.2g",
                                                 "braking_0.4g")])
