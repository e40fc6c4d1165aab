"""Shared pytest configuration and fixtures for the jaxfinger tests.

Precision: the test session runs in float64. `pytest_configure` enables `jax_enable_x64` before
any test module is imported, so module-level arrays and every test are float64 unless a test
asks for the `float32` fixture, which switches JAX back to its default (float32) for that test
only. Subprocesses started by a test get their own JAX configuration.

Markers: `slow` marks the tests left out of the fast subset (`python -m pytest -m "not slow"`);
the full suite (`python -m pytest`) runs them all.
"""

import jax
import pytest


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
