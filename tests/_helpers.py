"""Small helpers shared by the rollout-level tests (and reusable by benchmarks / README tables).

* :func:`strong` makes every leaf of a parameter pytree a strongly-typed float64 array, so that
  parameter sets built differently (``default_params()`` has weakly-typed leaves, overrides are
  strong) hit the SAME jit cache entry instead of recompiling the rollout (~20 s each on 2 cores).
* :func:`jit_rollout`: one world's jitted rollout with the model closed over (compile-time
  constants: on a CPU far faster runs than with the model as an argument), the independent
  reference the batch-layer tests compare against.
* :func:`moment_arms` / :func:`isometric_moments`: static muscle geometry from native MuJoCo.
* :func:`die_after_checkpoint`: a run killed right after its checkpoint of a given step (the
  resume tests).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_rider.model import NECK_DOFS, RiderModel


class Killed(Exception):
    """The process 'died' (raised by :func:`die_after_checkpoint`)."""


def die_after_checkpoint(monkeypatch, step: int):
    """Make ``RunDir.save_checkpoint`` raise :class:`Killed` once it has written the checkpoint
    of ``step`` or later; returns the function that puts the real one back (not
    ``monkeypatch.undo()``, which would also undo the suite's autouse settings)."""
    from tuning.runlog import RunDir

    real = RunDir.save_checkpoint

    def dying(self, n, state, extra=None):
        out = real(self, n, state, extra)
        if n >= step:
            raise Killed
        return out

    monkeypatch.setattr(RunDir, "save_checkpoint", dying)
    return lambda: monkeypatch.setattr(RunDir, "save_checkpoint", real)


def jit_rollout(model: RiderModel, settings):
    """``(params, drive) -> rollout.Result`` of one world, jitted, ``model`` closed over."""
    from mjx_rider import rollout

    ro, mx = rollout.make_rollout(model, settings), rollout.put_model(model)
    return jax.jit(lambda p, d: ro(mx, p, d))


def strong(tree):
    """Every leaf as a strongly-typed float64 array (one jit signature for all parameter sets)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x, np.float64)), tree)


def moment_arms(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """(ntendon, nv) d ten_length / d qpos at the state in ``d`` (``mj_forward`` already run).

    Dense copy of MuJoCo's (possibly sparse) ``ten_J``.
    """
    dense = np.zeros((m.ntendon, m.nv))
    if d.ten_J.size == m.ntendon * m.nv:  # dense Jacobian storage
        return np.array(d.ten_J).reshape(m.ntendon, m.nv)
    mujoco.mju_sparse2dense(dense, d.ten_J, m.ten_J_rownnz, m.ten_J_rowadr, m.ten_J_colind)
    return dense


def neutral_moment_arms(model: RiderModel) -> np.ndarray:
    """(nmus, nv) moment arms at the model's neutral pose ``qpos0``."""
    m = model.mj
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return moment_arms(m, d)[: model.nmus]


# Directions of isometric neck strength: (name, lumped neck axis, sign of the rotation).
# Positive pitch = flexion (head down), positive roll = to the right, positive yaw = to the left.
MOMENT_DIRECTIONS = (
    ("flexion", "pitch", +1),
    ("extension", "pitch", -1),
    ("lateral_right", "roll", +1),
    ("lateral_left", "roll", -1),
    ("axial_left", "yaw", +1),
    ("axial_right", "yaw", -1),
)


def isometric_moments(model: RiderModel) -> dict[str, float]:
    """Maximum isometric neck moments (N m) per direction at neutral, all muscles fully active.

    About the summed lower (C7-C2 lumped ``neck_*``) + upper (C2-skull: ``head_pitch``,
    ``head_roll``, and ``atlas_yaw`` for yaw) axis of each rotation, i.e. the moment arm of
    muscle i is ``r_i = sum_k dL_i/dq_k`` over the dofs turning about that axis (the moment of
    the head-neck as one segment rotated about both joints together). A muscle
    in tension ``F`` produces a moment ``-r_i F`` about that axis (tension shortens the tendon);
    in direction ``s = +-1`` only muscles with ``s * r_i < 0`` contribute::

        M_dir = sum_i  f0_i * cos(pennation_i) * max(0, -s * r_i)

    This is the ideal-agonist upper bound: optimal fibre length and no antagonist co-activation
    (the force-length factor at neutral and the antagonists are ignored, as in Vasavada et al.
    1998's "maximum moment-generating capacity").
    """
    r = neutral_moment_arms(model)
    vadr = model.vadr
    fmax = model.f0 * np.cos(model.pennation)
    out = {}
    for name, axis, sign in MOMENT_DIRECTIONS:
        dofs = [j for j in NECK_DOFS if j.endswith(f"_{axis}")]
        assert len(dofs) == 2, dofs  # one lower, one upper joint per axis
        arm = sum(r[:, vadr[j]] for j in dofs)
        out[name] = float(np.sum(fmax * np.maximum(0.0, -sign * arm)))
    return out


def format_moments(moments: dict[str, float]) -> str:
    """A small Markdown table of :func:`isometric_moments` (for README / benchmark output)."""
    rows = ["| direction | max isometric moment (N m) |", "|---|---|"]
    rows += [f"| {k.replace('_', ' ')} | {v:.1f} |" for k, v in moments.items()]
    return "\n".join(rows)


def load_experiment(name: str, module_name: str | None = None):
    """``experiments/<name>.py`` imported as a module (the scripts are not installed)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(module_name or f"experiment_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def swing_numpy(t, x, lo, hi, steady):
    """Peak to peak of x about its least-squares line over the last ``steady`` s of [lo, hi),
    by numpy: the oracle of metrics.steady_swings."""
    sel = (t >= lo - 1e-9) & (t < hi - 1e-12)
    sel &= t >= t[sel].max() - steady + 1e-9
    r = x[sel] - np.polyval(np.polyfit(t[sel], x[sel], 1), t[sel])
    return r.max() - r.min()
