"""mjx_rider.aot: traced programs saved with jax.export and loaded in a later run.

Oracles: the plain jit of the same function (same outputs, bit for bit on the CPU); the file
system (a program is saved once, then loaded; another constant, shape or tag gives another
file); a damaged file is exported afresh, not trusted."""

import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_rider import aot


def _program(scale):
    def fn(x, y):
        v, g = jax.value_and_grad(lambda x: jnp.sum(jnp.sin(scale * x) * y))(x)
        return v, g

    def forward(x, y):
        return jnp.sum(jnp.sin(scale * x) * y)

    return fn, forward


def test_saved_program_is_loaded_and_equals_plain_jit(tmp_path):
    fn, forward = _program(1.5)
    args = (jnp.linspace(0.0, 1.0, 7), jnp.arange(7.0))
    p1, how1 = aot.cached(fn, args, key_fn=forward, tag="t", directory=tmp_path)
    files = list(tmp_path.glob("t-*.jaxexport"))
    assert how1 == "exported" and len(files) == 1
    p2, how2 = aot.cached(fn, args, key_fn=forward, tag="t", directory=tmp_path)
    assert how2 == "loaded" and list(tmp_path.glob("t-*.jaxexport")) == files
    ref = jax.jit(fn)(*args)
    for out in (p1(*args), p2(*args)):
        for a, b in zip(out, ref, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # other arguments of the same shape: the loaded program is a function, not a stored result
    other = (jnp.linspace(-1.0, 2.0, 7), jnp.ones(7))
    np.testing.assert_array_equal(np.asarray(p2(*other)[1]), np.asarray(jax.jit(fn)(*other)[1]))


def test_key_changes_with_constants_shapes_and_tag(tmp_path):
    fn, forward = _program(1.5)
    x, y = jnp.linspace(0.0, 1.0, 7), jnp.arange(7.0)
    keys = {
        aot.digest(forward, (x, y)),
        aot.digest(_program(2.5)[1], (x, y)),  # a closed-over constant changed
        aot.digest(forward, (x[:6], y[:6])),  # another shape
        aot.digest(forward, (x, y), tag="other"),
    }
    assert len(keys) == 4
    assert aot.digest(forward, (x, y)) == aot.digest(_program(1.5)[1], (x + 1.0, y))
    aot.cached(fn, (x, y), key_fn=forward, tag="t", directory=tmp_path)
    fn2, forward2 = _program(2.5)
    _, how = aot.cached(fn2, (x, y), key_fn=forward2, tag="t", directory=tmp_path)
    assert how == "exported" and len(list(tmp_path.glob("t-*.jaxexport"))) == 2


def test_damaged_file_is_exported_again(tmp_path, caplog):
    fn, forward = _program(1.5)
    args = (jnp.linspace(0.0, 1.0, 7), jnp.arange(7.0))
    aot.cached(fn, args, key_fn=forward, tag="t", directory=tmp_path)
    (path,) = tmp_path.glob("t-*.jaxexport")
    path.write_bytes(b"not a program")
    with caplog.at_level(logging.WARNING, logger="mjx_rider.aot"):
        p, how = aot.cached(fn, args, key_fn=forward, tag="t", directory=tmp_path)
    assert how == "exported" and "unreadable" in caplog.text and str(path) in caplog.text
    np.testing.assert_array_equal(np.asarray(p(*args)[1]), np.asarray(jax.jit(fn)(*args)[1]))
    assert aot.cached(fn, args, key_fn=forward, tag="t", directory=tmp_path)[1] == "loaded"


def test_no_cache_directory_means_plain_jit(monkeypatch):
    fn, forward = _program(1.5)
    monkeypatch.setattr(aot, "export_dir", lambda: None)
    p, how = aot.cached(fn, (jnp.ones(3), jnp.ones(3)), key_fn=forward)
    assert how == "jit"
    assert float(p(jnp.ones(3), jnp.ones(3))[0]) == pytest.approx(3 * np.sin(1.5), rel=1e-6)
