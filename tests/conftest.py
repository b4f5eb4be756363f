"""Test-wide JAX settings.

* float64 everywhere: the oracles (native MuJoCo, central finite differences) are float64, and a
  float32 mismatch would hide real errors behind rounding.
* JAX's persistent compilation cache (``.jax_cache/`` at the repository root, or
  ``$MJX_RIDER_JAX_CACHE``): the second run of the suite skips most XLA compilation; commands
  run by the tests use the same cache.
"""

import os
from pathlib import Path

import jax
import pytest

jax.config.update("jax_enable_x64", True)
_root = Path(__file__).resolve().parents[1]
_cache = os.environ.get("MJX_RIDER_JAX_CACHE", str(_root / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", _cache)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


@pytest.fixture(autouse=True)
def _suite_cache(monkeypatch):
    """The commands (``cli.main``) point JAX's cache at ``$MJX_RIDER_JAX_CACHE`` (default
    ``~/.cache/mjx_rider/jax``): keep the suite's, so what one test compiled the next reuses."""
    monkeypatch.setenv("MJX_RIDER_JAX_CACHE", _cache)
