"""Shared pytest fixtures for the jaxfinger tests.

Deliberately tiny: this file changes no global state. Each test module that compares numbers
enables float64 itself (``jax.config.update("jax_enable_x64", True)`` before any array exists);
the fixtures below only run when a test asks for them by name.
"""

import jax
import pytest


@pytest.fixture
def key():
    """A fixed PRNG key; tests split it explicitly (no hidden global randomness)."""
    return jax.random.PRNGKey(0)
