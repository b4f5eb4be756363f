"""Traced programs kept on disk between runs (``jax.export``), for the programs whose tracing
costs more than their compile is worth caching alone.

JAX's persistent compilation cache saves XLA's compile, but not the Python-side tracing and
lowering that come before it. For the reverse pass of a rollout that part is the larger:
``value_and_grad`` of a 0.5 s rider rollout traces in ~32 s on a 2-core CPU (linearize and
transpose of a ~17,000-equation step), against ~6 s for the forward trace alone; on an H100 a
1024-set gradient call still took 30.5 s before its first step with the compile cached
(``benchmarks/results/gpu_2026-12-22b.md``).

:func:`cached` saves the exported (traced and lowered) program of ``fn`` under
``<jax compilation cache dir>/exported/`` and loads it on the next run instead of tracing
again. The key is a digest of:
- the **forward** jaxpr of ``key_fn`` at the same arguments, with its constants. That trace is
  cheap. It fixes everything the program depends on: the model's constants, the spec, the
  objective, the scenarios' static structure, the code on the traced path;
- the source files of ``mjx_rider`` and ``tuning``, for rules the forward jaxpr does not show
  (e.g. a custom VJP's backward function);
- the versions of jax, jaxlib and mujoco, the backend, and the shapes and dtypes of the
  arguments.
A changed model, parameter set structure or code gives another key, never a stale program.
Without a compilation cache directory, or where export fails (a custom call that
``jax.export`` does not vouch for), ``fn`` is simply jitted; the reason is logged once.
"""

from __future__ import annotations

import hashlib
import importlib.metadata as md
import logging
import os
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

__all__ = ["cached", "digest", "export_dir"]

log = logging.getLogger(__name__)
_PACKAGES = ("mjx_rider", "tuning")
_SOURCE_DIGEST: str | None = None


def _source_digest() -> str:
    """sha256 of every .py file of the packages this code's programs are traced from."""
    global _SOURCE_DIGEST
    if _SOURCE_DIGEST is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent.parent
        for pkg in _PACKAGES:
            for p in sorted((root / pkg).rglob("*.py")):
                h.update(str(p.relative_to(root)).encode())
                h.update(p.read_bytes())
        _SOURCE_DIGEST = h.hexdigest()
    return _SOURCE_DIGEST


def _versions() -> str:
    out = [f"jax {jax.__version__}", f"backend {jax.default_backend()}"]
    for dist in ("jaxlib", "mujoco", "mujoco-mjx"):
        try:
            out.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            out.append(f"{dist} -")
    return ", ".join(out)


def digest(key_fn: Callable, args: tuple, tag: str = "") -> str:
    """The cache key of a program derived from ``key_fn`` at ``args`` (see the module text)."""
    closed = jax.make_jaxpr(key_fn)(*args)
    h = hashlib.sha256()
    for part in (
        tag,
        _versions(),
        _source_digest(),
        str(jax.config.jax_enable_x64),
        repr([(np.shape(a), str(getattr(a, "dtype", None) or np.result_type(a))) for a in args]),
        str(closed.jaxpr),
    ):
        h.update(part.encode())
        h.update(b"\0")
    for c in closed.consts:
        c = np.asarray(c)
        h.update(f"{c.shape}{c.dtype}".encode())
        h.update(c.tobytes())
    return h.hexdigest()


def export_dir() -> Path | None:
    """``<jax_compilation_cache_dir>/exported``, or None when no compilation cache is set."""
    base = jax.config.jax_compilation_cache_dir
    return None if not base else Path(base) / "exported"


def cached(
    fn: Callable,
    args: tuple,
    *,
    key_fn: Callable,
    tag: str = "",
    directory: Path | None = None,
    shardings: tuple | None = None,
) -> tuple[Callable, str]:
    """``(program, how)``: ``fn`` (flat array arguments, a tuple of arrays out) for arguments
    shaped like ``args``, loaded from its saved export (``how == "loaded"``), exported and saved
    now (``"exported"``), or plainly jitted (``"jit"``: no cache directory, or export failed).
    ``key_fn`` is the cheap forward function whose jaxpr keys the program (see the module).
    ``shardings``: ``(in_shardings, out_shardings)`` of the program (``jax.jit``'s), for a
    program spread over several devices; they and the device count enter the key."""
    ins, outs = shardings if shardings is not None else (None, None)

    def jit(f):
        return jax.jit(f) if shardings is None else jax.jit(f, in_shardings=ins, out_shardings=outs)

    directory = directory if directory is not None else export_dir()
    if directory is None:
        return jit(fn), "jit"
    name = tag or "program"
    if shardings is not None:
        tag = f"{tag}|{len(ins[0].device_set)} devices|{ins!r}|{outs!r}"
    key = digest(key_fn, args, tag)
    path = Path(directory) / f"{name}-{key[:32]}.jaxexport"
    if path.exists():
        try:
            exp = jax.export.deserialize(bytearray(path.read_bytes()))
            return jit(exp.call), "loaded"
        except Exception as e:  # a damaged or foreign file: export afresh below
            log.warning(
                "mjx_rider.aot: %s unreadable (%s: %s); exporting again", path, type(e).__name__, e
            )
    try:
        exp = jax.export.export(jit(fn))(*args)
    except Exception as e:
        log.warning(
            "mjx_rider.aot: %s not exported (%s: %s); plain jit, traced every run",
            name,
            type(e).__name__,
            str(e)[:300],
        )
        return jit(fn), "jit"
    try:
        data = exp.serialize()
    except Exception as e:  # e.g. flatbuffers missing: use this trace, save nothing
        log.warning(
            "mjx_rider.aot: %s not saved (%s: %s); traced again next run",
            name,
            type(e).__name__,
            str(e)[:300],
        )
        return jit(exp.call), "exported, not saved"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_bytes(bytes(data))
    os.replace(tmp, path)  # atomic: a concurrent reader sees the old state or the whole file
    return jit(exp.call), "exported"
