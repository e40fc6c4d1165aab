"""Shared pytest configuration and fixtures for the jaxfinger tests.

Precision: the test session runs in float64. `pytest_configure` enables `jax_enable_x64` before
any test module is imported, so module-level arrays and every test are float64 unless a test
asks for the `float32` fixture, which switches JAX back to its default (float32) for that test
only. Subprocesses started by a test get their own JAX configuration.

Compilation cache: `import jaxfinger` turns on JAX's persistent compilation cache
(`jaxfinger.io.compile_cache`). The session points it at a temporary folder of its own (unless
`JAXFINGER_CACHE_DIR` is set), shared by the test process and the processes it starts, and
deletes it at the end, so the tests never write into the user's `~/.cache`. Under pytest-xdist
(`-n N`) each worker has a subfolder of it.

Markers: `slow` marks the tests left out of the fast subset (`python -m pytest -m "not slow"`);
the full suite (`python -m pytest`) runs them all.
"""

import os
import shutil
import tempfile

import jax
import pytest

# Before any test module imports jaxfinger (which reads it); children inherit it.
_CACHE = None
_SESSION_ENV = "_JAXFINGER_TEST_CACHE"  # the session's folder, for the pytest-xdist workers
if not os.environ.get("JAXFINGER_CACHE_DIR"):
    _CACHE = tempfile.mkdtemp(prefix="jaxfinger-test-cache-")
    os.environ["JAXFINGER_CACHE_DIR"] = os.environ[_SESSION_ENV] = _CACHE
elif os.environ.get("PYTEST_XDIST_WORKER") and (
    os.environ["JAXFINGER_CACHE_DIR"] == os.environ.get(_SESSION_ENV)
):
    # A worker of `pytest -n N`: a subfolder of its own, as JAX writes an entry in place (not
    # atomically) and another worker could read it half written. Deleted with the session's.
    _worker = os.path.join(os.environ[_SESSION_ENV], os.environ["PYTEST_XDIST_WORKER"])
    os.makedirs(_worker, exist_ok=True)
    os.environ["JAXFINGER_CACHE_DIR"] = _worker


def pytest_configure(config):
    jax.config.update("jax_enable_x64", True)


def pytest_unconfigure(config):
    if _CACHE is not None:
        shutil.rmtree(_CACHE, ignore_errors=True)


@pytest.fixture
def float32():
    """Run the test in JAX's default float32 (x64 disabled), restoring float64 afterwards."""
    with jax.enable_x64(False):
        yield


@pytest.fixture
def key():
    """A fixed PRNG key; tests split it explicitly (no hidden global randomness)."""
    return jax.random.PRNGKey(0)
