"""Shared pytest configuration and fixtures for the jaxfinger tests.

Precision: the test session runs in float64. `pytest_configure` enables `jax_enable_x64` before
any test module is imported, so module-level arrays and every test are float64 unless a test
asks for the `float32` fixture, which switches JAX back to its default (float32) for that test
only. Subprocesses started by a test get their own JAX configuration.

Compilation cache: the session shares one JAX persistent compilation cache in a fresh temporary
folder (removed at exit), so a program compiled once - by any jit object, in this process or in
a subprocess the tests start (they inherit `JAXFINGER_CACHE_DIR`) - is loaded, not compiled
again. Every run starts cold: no result depends on an earlier run, and the user's own cache
(~/.cache/jaxfinger/jax) is neither read nor written. `JAXFINGER_TEST_CACHE_DIR=<folder>` keeps
the cache in that folder instead (kept between runs: a second run loads what the first
compiled); `JAXFINGER_TEST_CACHE_DIR=off` runs without a cache.

Markers: `slow` marks the tests left out of the fast subset (`python -m pytest -m "not slow"`);
the full suite (`python -m pytest`) runs them all.
"""

import atexit
import os
import shutil
import tempfile

import jax
import pytest


def _session_cache() -> str | None:
    chosen = os.environ.get("JAXFINGER_TEST_CACHE_DIR", "")
    if chosen.lower() == "off":
        return None
    if chosen:
        os.makedirs(chosen, exist_ok=True)
        return os.path.abspath(chosen)
    folder = tempfile.mkdtemp(prefix="jaxfinger-test-cache-")
    atexit.register(shutil.rmtree, folder, ignore_errors=True)
    return folder


# Set before any test imports jaxfinger (the environment variable: jaxfinger's own cache switch,
# inherited by subprocesses) and on JAX directly (this process, whatever jaxfinger does).
_CACHE = _session_cache()
if _CACHE is not None:
    os.environ["JAXFINGER_CACHE_DIR"] = _CACHE
    os.environ.pop("JAXFINGER_NO_CACHE", None)
    jax.config.update("jax_compilation_cache_dir", _CACHE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def pytest_configure(config):
    jax.config.update("jax_enable_x64", True)


@pytest.fixture
def float32():
    """Run the test in JAX's default float32 (x64 disabled), restoring float64 afterwards."""
    with jax.enable_x64(False):
        yield


@pytest.fixture
def key():
    """A fixed PRNG key; tests split it explicitly (no hidden global randomness)."""
    return jax.random.PRNGKey(0)
