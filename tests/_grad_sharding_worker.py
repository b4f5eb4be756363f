"""Worker of ``tests/test_grad_sharding.py``: one process with 2 CPU devices (set by the
parent's ``XLA_FLAGS``), float64, a compilation cache in the working directory (so the reverse
pass goes through ``mjx_rider.aot``'s export). Writes the batched gradient of 3 parameter sets
spread over both devices (exported, then again from the saved export), and the same on one
device, and by forward mode spread over both, to the ``.npz`` named by ``argv[1]``."""

from __future__ import annotations

import sys

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", "jax_cache")

import numpy as np  # noqa: E402

from mjx_rider import model as M  # noqa: E402
from mjx_rider import params as rp  # noqa: E402
from mjx_rider import rollout  # noqa: E402
from mjx_rider import scenarios as sc  # noqa: E402
from mjx_rider.batch import BatchOptions  # noqa: E402
from tuning.evaluate import make_evaluator  # noqa: E402
from tuning.objectives import Objective  # noqa: E402
from tuning.spec import Free, ParamSpec  # noqa: E402


def main(out: str) -> None:
    assert len(jax.local_devices()) == 2, jax.local_devices()
    model = M.load()
    scen = [sc.sled(model.dt, lead_in=0.05).truncated(0.12)]
    obj = Objective({"upright_rms": 1.0, "effort": 2.0}, t_from=0.0)
    spec = ParamSpec((Free("extensor.kp", 0.1, 50.0, log=True), Free("flexor.kd", 0.0, 5.0)),
                     rp.default_params(cocontraction=[0.2] * 5))
    settings = rollout.Settings(record_every=10)
    z0 = np.asarray(spec.from_params(spec.base))
    zs = z0[None] + np.array([[0.0, 0.0], [0.2, -0.1], [-0.3, 0.05]])  # 3 sets: padded to 4
    res = {}
    runs = (("two", None, "reverse"), ("again", None, "reverse"),
            ("one", (jax.local_devices()[0],), "reverse"), ("fwd", None, "forward"))
    for name, devs, autodiff in runs:
        ev = make_evaluator(model, scen, obj, settings, options=BatchOptions(devices=devs))
        f = ev.value_and_grad_batch(spec, autodiff=autodiff)
        values, grads, aux = f(zs)
        res[f"{name}_values"], res[f"{name}_grads"] = np.asarray(values), np.asarray(grads)
        res[f"{name}_status"] = np.asarray(aux.status)
        res[f"{name}_devices"] = np.asarray(f.n_devices)
        res[f"{name}_spread"] = np.asarray(len(grads.sharding.device_set))
        res[f"{name}_how"] = np.asarray(next(iter(f.programs.values()))[1])
    np.savez(out, **res)


if __name__ == "__main__":
    main(sys.argv[1])
