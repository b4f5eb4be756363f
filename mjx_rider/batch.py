"""The one batch layer: N parameter sets x M scenarios in, per-world results and statuses out.

Every caller that runs more than one rollout (simulate, the evaluator and gradient loss of
``tuning``, the Ziegler-Nichols sweep, fit reports, benchmarks, experiments) goes through a
:class:`Batch`, which owns:

* **padding and stacking**: scenarios of different lengths are padded to one length
  (``Scenario.padded``: the last state held) and stacked, so one program serves them all;
  ``cut`` gives each scenario back its own recorded samples;
* **the padded-tail rule**: a world that fails only in the padding (at or after its own
  scenario's last step) counts as ok (:func:`effective_status`);
* **reduction inside the program**: ``reduce(m, outputs_m, status_m, aux_m)`` (an objective, a
  metrics dict, ...) runs per world inside the compiled call, so a batch of 10,000 worlds does
  not ship 10,000 time series back to the host;
* **the CPU-vs-accelerator choice** (``mode``): on an accelerator, N x M worlds are ``vmap``-ed
  in chunks with the chunk's N axis sharded over all devices (:func:`batch_devices`: the local
  ones; every process's after :func:`mjx_rider.distributed.initialize`, each process then
  getting the full results back); on the CPU the parameter sets run one per call and the M
  scenarios of a set one after the other (``lax.map``): one small program, compiled once for
  every N. ``mode="vmap"`` forces the sharded path on CPU devices too, and
  ``$MJX_RIDER_BATCH_MODE=vmap`` makes ``auto`` mean it for every command. Since
  ``mjx_rider.kinematics`` removed the CPU's fused quaternion chains, ``vmap`` is faster per
  world on a CPU too: on the 2-core CPU 8 and 24 sets run 3.1x and 1.9x faster vmapped, for
  15-20 s more compile per batch shape (``benchmarks/cpu_batch_mode.py``, 2026-12-22). So
  ``vmap`` pays off for long searches and ``loop`` for a few rollouts; ``auto`` still loops
  on a CPU.
  In both the ``mjx.Model`` is closed over, not passed as an argument: XLA folds its index
  arrays into the program;
* **chunking** from a memory estimate (:func:`estimate_world_bytes`; ``$MJX_RIDER_EVAL_MEMORY``
  bytes, default half the accelerator's memory or 2 GiB on CPU; ``$MJX_RIDER_CHUNK_SIZE`` or
  ``chunk_size`` fixes it) with one compiled shape (the last chunk padded), and a progress bar;
* **the compile cache**: :func:`use_compile_cache` points JAX's persistent cache at a folder.

Results are NumPy arrays with leading axes ``(N, M)``; ``status`` is per world (0 ok, 1
diverged, 2 non-finite; ``rollout.STATUS``). Nothing here raises for a failed world.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from mujoco import mjx

from mjx_rider import distributed, plant, rollout
from mjx_rider import scenarios as sc
from mjx_rider.csvio import InputError
from mjx_rider.model import RiderModel
from mjx_rider.params import RiderParams, default_params
from mjx_rider.scenarios import Scenario

CHUNK_ENV = "MJX_RIDER_CHUNK_SIZE"
MODE_ENV = "MJX_RIDER_BATCH_MODE"  # what mode="auto" means: auto (default), vmap or loop
MEMORY_ENV = "MJX_RIDER_EVAL_MEMORY"
CPU_BUDGET = 2 * 1024**3  # bytes, default memory budget on CPU
MODES = ("auto", "vmap", "loop")


def use_compile_cache(path: str | os.PathLike, min_compile_s: float = 1.0) -> None:
    """JAX's persistent compilation cache in ``path``: a later process with the same program
    (model, shapes, settings) loads it instead of compiling (tens of seconds on a CPU)."""
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_s))


def on_cpu() -> bool:
    return jax.default_backend() == "cpu"


def batch_devices(devices: Sequence | None = None) -> list:
    """The devices a ``vmap``-mode batch shards its chunks over: ``devices``, else all of them:
    the local devices in one process, every process's (``jax.devices()``) in a multi-process
    program (:mod:`mjx_rider.distributed`)."""
    if devices is not None:
        return list(devices)
    return list(jax.devices() if distributed.multiprocess() else jax.local_devices())


def local_split_devices(devices: Sequence | None = None) -> list:
    """The devices a single-process program splits a leading axis over (the batched gradient's
    sets, a gradient fit's starts): :func:`batch_devices`, where there are two or more and this
    is one process; ``[]`` otherwise (a multi-process program's arrays would have to be
    assembled from every process's part: not done there)."""
    devs = batch_devices(devices)
    return devs if len(devs) >= 2 and jax.process_count() == 1 else []


def split_shardings(devices: Sequence) -> tuple[NamedSharding, NamedSharding]:
    """``(split, replicated)`` over a 1-D mesh of ``devices``: an array's leading axis (the
    parameter sets, or a gradient fit's starts) divided among them, and an array copied to all
    (the batch layer's chunks, the batched gradient, the fit's starts all use these)."""
    mesh = Mesh(np.array(list(devices)), ("n",))
    return NamedSharding(mesh, PartitionSpec("n")), NamedSharding(mesh, PartitionSpec())


# ------------------------------------------------------------------------------------------------
# parameter batches
# ------------------------------------------------------------------------------------------------
def stack_params(params: Sequence[RiderParams]) -> RiderParams:
    """Stack parameter sets along a new leading axis (N, ...) on every leaf."""
    params = list(params)
    if not params:
        raise InputError("stack_params: empty list")
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(a) for a in x]), *params)


def broadcast_params(p: RiderParams, n: int) -> RiderParams:
    """``n`` copies of one parameter set, as a batch (n, ...)."""
    return jax.tree_util.tree_map(
        lambda x: jnp.broadcast_to(jnp.asarray(x), (n, *jnp.shape(x))), p)


def batch_size(params_batch: RiderParams) -> int:
    """N of a batch; checks that every leaf has the base shape behind one common leading axis."""
    if not isinstance(params_batch, RiderParams):
        raise InputError(f"expected a RiderParams batch, got {type(params_batch).__name__}")
    sizes = set()
    paths = jax.tree_util.tree_flatten_with_path(params_batch)[0]
    for (path, leaf), base in zip(paths, jax.tree_util.tree_leaves(default_params()),
                                  strict=True):
        shape = jnp.shape(leaf)
        if len(shape) != jnp.ndim(base) + 1 or shape[1:] != jnp.shape(base):
            raise InputError(
                f"parameter batch: leaf {jax.tree_util.keystr(path)} has shape {shape}, "
                f"expected (N, {', '.join(map(str, jnp.shape(base)))}) (use stack_params / "
                "broadcast_params)")
        sizes.add(shape[0])
    if len(sizes) != 1:
        raise InputError(f"parameter batch: leaves disagree on N: {sorted(sizes)}")
    return sizes.pop()


def take(params_batch, idx):
    """Rows ``idx`` of a batch (any pytree with a leading axis)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[idx], params_batch)


def strong(tree):
    """Strongly typed leaves, so parameter sets built differently share one jit signature.

    Integer and boolean leaves become the default float type: every parameter is a real number,
    and ``p._replace(boost_accel=np.asarray(50))`` must run as ``50.0`` does, not fail against
    the compiled float signature."""

    def one(x):
        a = np.asarray(x)
        if a.dtype.kind in "biu":
            return jnp.asarray(a, dtype=jnp.result_type(float))
        return jnp.asarray(a)

    return jax.tree_util.tree_map(one, tree)


# ------------------------------------------------------------------------------------------------
# memory estimate
# ------------------------------------------------------------------------------------------------
def _data_floats(model: RiderModel) -> int:
    shapes = jax.eval_shape(mjx.make_data, rollout.put_model(model))
    return int(sum(math.prod(x.shape) for x in jax.tree_util.tree_leaves(shapes)))


def estimate_world_bytes(model: RiderModel, steps: int,
                         settings: rollout.Settings = rollout.Settings(),
                         differentiate: bool = False, itemsize: int | None = None) -> int:
    """Rough device bytes of one world (one scenario, one parameter set).

    Recorded outputs (``steps // record_every`` samples) + the scan carry (qpos, qvel,
    activation, delay line) + the reflex boost's series (one number a step,
    ``control.boost_series``) + a few copies of ``mjx.Data`` as step temporaries. When
    differentiating, reverse mode keeps the carry and the step's residuals (~ one ``mjx.Data``)
    for every step (every recorded block with ``settings.checkpoint``).
    """
    itemsize = itemsize or (8 if jax.config.jax_enable_x64 else 4)
    mj = model.mj
    n_rec = steps // settings.record_every
    nforce = model.nmus if settings.record_forces else 0
    nstate = mj.nq + model.nmus if settings.record_state else 0
    rec_width = 1 + 3 + 2 + 6 + 5 + 2 + nforce + nstate + 1
    delay_len = int(np.ceil(settings.max_delay / model.dt)) + 2
    carry = mj.nq + mj.nv + model.nmus + 3 * delay_len + 16
    data = _data_floats(model)
    floats = n_rec * rec_width + carry + steps + 4 * data
    if differentiate:
        kept = n_rec if settings.checkpoint else steps
        floats += kept * (carry + data)
    return int(floats * itemsize)


def memory_budget() -> int:
    """Bytes a batch may use: ``$MJX_RIDER_EVAL_MEMORY``, else half the accelerator's memory,
    else 2 GiB (CPU)."""
    env = os.environ.get(MEMORY_ENV)
    if env:
        try:
            return int(float(env))
        except ValueError:
            raise InputError(f"${MEMORY_ENV}={env!r}: expected a number of bytes") from None
    try:
        stats = jax.local_devices()[0].memory_stats() or {}
    except Exception:  # backends without memory stats
        stats = {}
    limit = stats.get("bytes_limit")
    return int(0.5 * limit) if limit else CPU_BUDGET


def _env_mode() -> str:
    """``$MJX_RIDER_BATCH_MODE`` (default ``auto``), checked."""
    mode = os.environ.get(MODE_ENV, "auto") or "auto"
    if mode not in MODES:
        raise InputError(f"${MODE_ENV}={mode!r}: use one of {', '.join(MODES)}")
    return mode


def _env_chunk() -> int | None:
    env = os.environ.get(CHUNK_ENV)
    if not env:
        return None
    try:
        c = int(env)
    except ValueError:
        raise InputError(f"${CHUNK_ENV}={env!r}: expected an integer") from None
    if c < 1:
        raise InputError(f"${CHUNK_ENV} must be >= 1, got {c}")
    return c


# ------------------------------------------------------------------------------------------------
# the batch
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs: ``mode`` (``auto``: one parameter set per call on the CPU, vmap-ed
    chunks elsewhere; ``vmap``; ``loop``), ``chunk_size`` (parameter sets per call in vmap
    mode; None: from the memory budget), ``progress`` (a tqdm bar; None: when there is more
    than one call), ``devices`` (default: :func:`batch_devices`, all local devices; every
    process's in a multi-process program)."""

    mode: str = "auto"
    chunk_size: int | None = None
    progress: bool | None = None
    devices: tuple | None = None

    @property
    def n_devices(self) -> int:
        """Devices a ``vmap``-mode chunk is sharded over (:func:`batch_devices`)."""
        return len(batch_devices(self.devices))


class ScenarioInfo(NamedTuple):
    name: str
    steps: int  # real (unpadded) steps
    n_rec: int  # real recorded samples
    t0: float  # scenario time of the first sample


class BatchResult(NamedTuple):
    values: Any  # pytree of (N, M, ...) arrays: what ``reduce`` returned per world
    status: np.ndarray  # (N, M) int32, rollout.STATUS index (padded-tail rule applied)
    fail_step: np.ndarray  # (N, M) int32, first bad step (-1 if none)


def effective_status(status, fail_step, steps):
    """A failure at or after the scenario's own last step (in the padding) does not count."""
    late = (status != 0) & (fail_step >= steps)
    return jnp.where(late, 0, status).astype(jnp.int32)


def full_outputs(m, out, status, aux):
    """The default ``reduce``: the world's outputs, padded to the batch's length."""
    del m, status, aux
    return out


def _infos(model, scens, settings) -> tuple[ScenarioInfo, ...]:
    if not scens:
        raise InputError("batch: need at least one scenario")
    infos = []
    for s in scens:
        if not isinstance(s, Scenario):
            raise InputError(f"batch: expected Scenario objects, got {type(s).__name__}")
        if not math.isclose(s.dt, model.dt, rel_tol=1e-9):
            raise InputError(f"scenario {s.name}: built for dt={s.dt} s, the model steps "
                             f"dt={model.dt} s")
        n_rec = s.steps // settings.record_every
        if n_rec < 2:
            raise InputError(f"scenario {s.name}: {s.steps} steps give {n_rec} recorded samples "
                             f"(record_every={settings.record_every}); need >= 2")
        infos.append(ScenarioInfo(s.name, s.steps, n_rec, float(s.t[0])))
    return tuple(infos)


@dataclass(frozen=True, eq=False)
class Batch:
    """Rollouts of parameter sets on a fixed list of scenarios (module docstring)."""

    model: RiderModel
    scenarios: tuple[Scenario, ...]
    settings: rollout.Settings
    constants: plant.PlantConstants
    mode: str
    infos: tuple[ScenarioInfo, ...] = field(repr=False)
    drives: sc.Drive = field(repr=False)
    rollout: Callable = field(repr=False)
    _compiled: dict = field(default_factory=dict, repr=False)
    compile_seconds: dict = field(default_factory=dict, repr=False)  # reduce name -> s

    @property
    def n_scenarios(self) -> int:
        return len(self.scenarios)

    @property
    def steps(self) -> int:
        """Padded length of every world (steps)."""
        return int(self.drives.veh_pos.shape[1])

    @property
    def loop(self) -> bool:
        mode = _env_mode() if self.mode == "auto" else self.mode
        return mode == "loop" or (mode == "auto" and on_cpu())

    @property
    def world_bytes(self) -> int:
        return estimate_world_bytes(self.model, self.steps, self.settings)

    # --- traceable pieces ----------------------------------------------------------------------
    def worlds(self, mx, p: RiderParams, drives=None) -> rollout.Result:
        """One parameter set on the M scenarios: ``Result`` with leading axis M, statuses under
        the padded-tail rule. Pure: jit / grad / vmap it."""
        drives = self.drives if drives is None else drives
        if self.loop:  # CPU: one world after the other (module docstring)
            res = jax.lax.map(lambda d: self.rollout(mx, p, d), drives)
        else:
            res = jax.vmap(self.rollout, in_axes=(None, None, 0))(mx, p, drives)
        steps = jnp.asarray([i.steps for i in self.infos])
        return res._replace(status=effective_status(res.status, res.fail_step, steps))

    def cut(self, out, m: int):
        """Scenario ``m``'s own recorded samples of ``out`` (axis 0 = time)."""
        n = self.infos[m].n_rec
        return jax.tree_util.tree_map(lambda x: x[:n], out)

    def reduced(self, mx, p, drives, aux, reduce):
        """``reduce`` of each of the M worlds of one parameter set, stacked along axis 0."""
        res = self.worlds(mx, p, drives)
        vals = []
        for m in range(self.n_scenarios):
            out_m = jax.tree_util.tree_map(lambda x, m=m: x[m], res.out)
            if reduce is not full_outputs:
                out_m = self.cut(out_m, m)
            vals.append(reduce(m, out_m, res.status[m], None if aux is None else aux[m]))
        stacked = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *vals)
        return stacked, res.status, res.fail_step

    # --- host runners --------------------------------------------------------------------------
    def _fn(self, reduce, devices):
        """The jitted program for ``reduce``: the ``mjx.Model`` is closed over in both modes
        (its index arrays become constants: faster, and for deeper neck models the only way
        the program compiles in reasonable time; models/README.md, neck resolution)."""
        key = (reduce, None if devices is None else tuple(devices), self.loop)
        if key in self._compiled:
            return self._compiled[key]
        mx = rollout.put_model(self.model)
        if self.loop:  # one parameter set per call
            fn = jax.jit(lambda p, drives, aux: self.reduced(mx, p, drives, aux, reduce))
            out = (fn, None)
        else:
            shard, repl = split_shardings(batch_devices(devices))
            mesh = shard.mesh

            def batched(pb, drives, aux):
                return jax.vmap(lambda p: self.reduced(mx, p, drives, aux, reduce))(pb)

            fn = jax.jit(batched, in_shardings=(shard, repl, repl), out_shardings=shard)
            out = (fn, mesh)
        self._compiled[key] = out
        return out

    def _call(self, reduce, devices, fn, args, c: int):
        """Run ``fn(*args)`` through an ahead-of-time compiled executable, compiled on first use
        (its compile time lands in ``compile_seconds[reduce name]``, apart from run times)."""
        import time

        key = ("exe", reduce, None if devices is None else tuple(devices), self.loop, c)
        exe = self._compiled.get(key)
        if exe is None:
            t0 = time.perf_counter()
            exe = fn.lower(*args).compile()
            self.compile_seconds[getattr(reduce, "__name__", repr(reduce))] = (
                time.perf_counter() - t0)
            self._compiled[key] = exe
        return exe(*args)

    def chunk(self, n: int, chunk_size: int | None = None, n_devices: int = 1) -> int:
        """Parameter sets per call for a batch of ``n``: ``chunk_size``, else
        ``$MJX_RIDER_CHUNK_SIZE`` (both kept as is for every n: one compiled shape), else what
        fits the memory budget (at most n); a multiple of the device count."""
        c = chunk_size if chunk_size is not None else _env_chunk()
        if c is None:
            c = max(1, memory_budget() // max(1, self.world_bytes * self.n_scenarios))
            c = min(c, n)
        return max(n_devices, (int(c) // n_devices) * n_devices)

    def run(self, params_batch: RiderParams, reduce: Callable = full_outputs, aux=None, *,
            chunk_size: int | None = None, progress: bool | None = None,
            devices: Sequence | None = None) -> BatchResult:
        """``reduce`` of every world of ``params_batch`` (N sets) x the M scenarios.

        ``reduce(m, outputs, status, aux_m)`` (traced; ``outputs`` are scenario ``m``'s own
        samples, or the padded ones for the default :func:`full_outputs`); ``aux``: one entry
        per scenario (e.g. a measured reference) or None. ``progress``: a tqdm bar (default:
        when there is more than one call).

        Several processes (:mod:`mjx_rider.distributed`): every process calls ``run`` with the
        same batch; in ``vmap`` mode each chunk is spread over all processes' devices and every
        process gets the full result back; in ``loop`` mode every process runs the whole batch
        on its own device."""
        n = batch_size(params_batch)
        fn, mesh = self._fn(reduce, devices)
        spread = mesh is not None and any(d.process_index != jax.process_index()
                                          for d in mesh.devices.flat)
        if self.loop:
            c, calls = 1, n
        else:
            c = self.chunk(n, chunk_size, mesh.devices.size)
            if spread:  # one program on every process: the same n, the same chunk shape
                if len(set(distributed.per_process(n).tolist())) != 1:
                    raise InputError(f"batch: processes disagree on the number of parameter "
                                     f"sets: {distributed.per_process(n).tolist()}")
                c = int(distributed.per_process(c).min())  # all multiples of the device count
            calls = -(-n // c)
        bar = None
        show = (calls > 1) if progress is None else (progress and calls > 1)
        if show and jax.process_index() == 0:
            from tqdm import tqdm

            bar = tqdm(total=n, desc=f"rollouts {n}x{self.n_scenarios}", unit="set")
        shard = None if mesh is None else NamedSharding(mesh, PartitionSpec("n"))
        fixed = (self.drives, aux)
        if spread:  # global (replicated) arrays of the shared inputs
            fixed = distributed.global_put(fixed, NamedSharding(mesh, PartitionSpec()))
        parts = []
        try:
            for k in range(calls):
                lo, hi = k * c, min((k + 1) * c, n)
                if self.loop:
                    args = (strong(take(params_batch, k)), self.drives, aux)
                    res = self._call(reduce, devices, fn, args, 1)
                    res = jax.tree_util.tree_map(lambda x: np.asarray(x)[None], res)
                else:
                    idx = np.minimum(np.arange(lo, lo + c), hi - 1)  # pad with the last set
                    chunk = strong(take(params_batch, idx))
                    if spread:
                        chunk = distributed.global_put(chunk, shard)
                    else:
                        chunk = jax.device_put(chunk, shard)
                    res = self._call(reduce, devices, fn, (chunk, *fixed), c)
                    if spread:  # every process gets the whole chunk's results
                        res = distributed.gather(res)
                    res = jax.tree_util.tree_map(lambda x, k=hi - lo: np.asarray(x)[:k], res)
                parts.append(res)
                if bar is not None:
                    bar.update(hi - lo)
        finally:
            if bar is not None:
                bar.close()
        vals, status, fail = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *parts)
        return BatchResult(vals, status.astype(np.int32), fail.astype(np.int32))

    def simulate(self, p: RiderParams) -> list[tuple[rollout.Outputs, int, int]]:
        """One parameter set on every scenario: ``(outputs cut to the scenario, status,
        fail_step)`` per scenario, NumPy (for reports, plots and files)."""
        res = self.run(broadcast_params(strong(p), 1), progress=False)
        return [(self.cut(jax.tree_util.tree_map(lambda x, m=m: x[0, m], res.values), m),
                 int(res.status[0, m]), int(res.fail_step[0, m]))
                for m in range(self.n_scenarios)]


def make_batch(model: RiderModel, scens: Sequence[Scenario],
               settings: rollout.Settings = rollout.Settings(),
               constants: plant.PlantConstants = plant.DEFAULTS, *, pad_to: int | None = None,
               mode: str = "auto") -> Batch:
    """A :class:`Batch` of ``scens`` (padded to the longest, or ``pad_to`` steps if longer: a
    fixed shape shared by batches of different scenarios). ``mode``: ``auto`` (loop on the
    CPU, vmap on accelerators), ``vmap`` or ``loop``."""
    if mode not in MODES:
        raise InputError(f"batch mode {mode!r}: use one of {', '.join(MODES)}")
    _env_mode()  # a bad $MJX_RIDER_BATCH_MODE fails here, not in the first run
    scens = tuple(scens)
    infos = _infos(model, scens, settings)
    n = max(max(s.steps for s in scens), pad_to or 0)
    drives = sc.stack([s.padded(n) for s in scens])
    return Batch(model, scens, settings, constants, mode, infos, drives,
                 rollout.make_rollout(model, settings, constants))
