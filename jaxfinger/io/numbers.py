"""Range checks of the numbers a user gives (seeds, memory), shared by the CLI and the API.

The messages name the parameter and the allowed range; the CLI passes the option's name
(`--seed`), the API the argument's (`seed`), so both say the same thing.
"""

from __future__ import annotations

import numbers
import operator

import jax
import numpy as np

__all__ = ["MAX_SEED", "MAX_TRAJECTORY_BYTES", "check_seed", "check_seeds", "trajectory_bytes"]

#: Seeds are `0 <= seed < 2**32`: `jax.random.PRNGKey` keeps 32 bits of a seed (without x64
#: `PRNGKey(2**40)` equals `PRNGKey(0)`), so a larger seed would silently repeat a smaller one.
MAX_SEED = 2**32

#: `simulate` keeps the whole trajectory in memory; above this it refuses (bytes).
MAX_TRAJECTORY_BYTES = 2 * 1024**3


def check_seed(value, name: str = "seed") -> int:
    """`value` as an int if `0 <= value < 2**32`; ValueError naming `name` otherwise.

    A traced value (inside jit/vmap) is returned unchecked.
    """
    if isinstance(value, jax.core.Tracer):
        return value
    try:
        if isinstance(value, bool | float | np.floating):
            raise TypeError
        number = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer in [0, 2**32), got {value!r}") from None
    if not 0 <= number < MAX_SEED:
        raise ValueError(f"{name} must be an integer in [0, 2**32 = {MAX_SEED}), got {number}")
    return number


def check_seeds(first, count, name: str = "seed", count_name: str = "seeds") -> tuple[int, int]:
    """Seeds `first, ..., first + count - 1` all in `[0, 2**32)`, `count >= 1`."""
    first = check_seed(first, name)
    if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1:
        raise ValueError(f"{count_name} must be an integer >= 1, got {count!r}")
    if first + int(count) - 1 >= MAX_SEED:
        raise ValueError(
            f"{name} + {count_name} - 1 = {first + int(count) - 1} must be < 2**32 = {MAX_SEED}"
        )
    return first, int(count)


def trajectory_bytes(n_steps: int, n_joints: int, substeps: int, dtype) -> int:
    """Bytes of a `Trajectory` of `n_steps` rows: `t` (N,), 12 arrays (N, n) and `tau_d`
    (N, substeps, n)."""
    itemsize = np.dtype(dtype).itemsize
    return int(n_steps) * (1 + 12 * int(n_joints) + int(substeps) * int(n_joints)) * itemsize
