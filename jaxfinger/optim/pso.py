"""Particle swarm optimisation (PSO) as pure functions over arrays.

Global-best PSO (Kennedy & Eberhart 1995) with a linearly decreasing inertia weight
(Shi & Eberhart 1998), as used to tune the controller gains in Pei & Cheng 2025, Symmetry
17(4):560, Sec. 4. For particle ``i`` at iteration ``t`` (0-based) of ``T``::

    w_t   = w_start + (w_end - w_start) * t / (T - 1)
    v_i  <- w_t v_i + c1 r1 (p_i - x_i) + c2 r2 (g - x_i),   r1, r2 ~ U(0, 1) per coordinate
    v_i  <- clip(v_i, -v_max, v_max),                        v_max = v_max_frac (upper - lower)
    x_i  <- x_i + v_i, then the bound handling (reflect, clip or random)

where ``p_i`` is the particle's best position so far and ``g`` the swarm's.

Hyperparameters: ``PSOParams()`` (= :data:`DEFAULT_PARAMS`) is the general-purpose default,
``w`` 0.9 -> 0.4, ``c1 = c2 = 1.49618``, ``v_max_frac = 0.2``: it had the best mean rank of 9
PSO settings and libraries on 18 test problems (6 functions x dims 2, 10, 30, 10 seeds,
``benchmarks/pso_functions.py``, ``docs/tuning.md``) and beat the paper's values on 12 of 18.
:data:`PAPER_PARAMS` are the paper's (Sec. 4: ``c1 = 0.8``, ``c2 = 0.5``, same inertia
schedule), used wherever the paper is reproduced; :data:`CONSTRICTION_PARAMS` are Clerc &
Kennedy's (2002) ``w = 0.7298``, ``c1 = c2 = 1.49618`` (the best measured at 30 dimensions).

The API follows optax / evosax: hyperparameters are data (:class:`PSOParams`), the optimiser
state is a NamedTuple of arrays (:class:`PSOState`), and the algorithm is three pure functions::

    state = pso.init(key, lower, upper, n_particles, params, n_iterations=T)
    for _ in range(T):
        x = pso.ask(state)                     # (n_particles, dim), user (linear) space
        state = pso.tell(state, jax.vmap(f)(x), params)

:func:`run` does the same in one ``lax.scan``; because it is a pure function of
``(state, params)`` it can be vmapped over independent swarms (different keys and/or
hyperparameters), which is what :func:`minimize_batch` does::

    states = jax.vmap(lambda k: pso.init(k, lower, upper, 20, n_iterations=30))(keys)
    final, history = jax.vmap(lambda s: pso.run(f, s, pso.PSOParams(), 30))(states)

:func:`minimize` is the convenient front end: a host loop around one jitted iteration, with
stall stopping, a progress line and atomic checkpoints that resume bitwise exactly.

Log-scale search: coordinates flagged in ``scale`` are searched in ``log10`` space, so a gain
in ``[1e-6, 1]`` is explored uniformly over its six decades. The state (positions, velocities,
bests) lives in that internal space; :func:`ask` and the results are in the user's linear space.

Reproducibility: a run is a deterministic function of its key. :func:`minimize`, a resumed
:func:`minimize`, :func:`run` and :func:`minimize_batch` agree bit for bit (on one platform
and JAX version) because initialisation and iterations are compiled separately in each; fusing
them into one jitted program may change the last bits of the rounding.

Failed evaluations: non-finite fitness (NaN, +-inf, e.g. a diverged simulation) is treated as
``+inf``, so it never becomes a personal or global best.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..io import checkpoint
from ..io import progress as progress_lib
from . import driver
from .space import to_internal, to_user

__all__ = [
    "BOUNDS_MODES",
    "PSOParams",
    "PSOState",
    "PSOHistory",
    "PSOResult",
    "DEFAULT_PARAMS",
    "PAPER_PARAMS",
    "CONSTRICTION_PARAMS",
    "init",
    "ask",
    "tell",
    "best_position",
    "run",
    "minimize",
    "minimize_batch",
]

Array = jax.Array

#: Bound-handling modes accepted by :func:`tell`, :func:`run` and :func:`minimize`.
#: ``"reflect"`` (default): a coordinate that leaves ``[lower, upper]`` is mirrored back at the
#: wall and its velocity changes sign, so the particle keeps its speed but moves inward (no
#: pile-up of particles on the walls, unlike clipping). ``"clip"``: the coordinate is set to the
#: nearest bound and its velocity to zero (absorbing wall). ``"random"``: the coordinate is
#: re-sampled uniformly in the (internal) range and its velocity set to zero.
BOUNDS_MODES = ("reflect", "clip", "random")

_CHECKPOINT_FORMAT = "jaxfinger.pso/1"


class PSOParams(NamedTuple):
    """PSO hyperparameters (data, so they can be traced, vmapped and checkpointed).

    Every field is a scalar, or under :func:`jax.vmap` / :func:`minimize_batch` an array with
    one value per swarm.

    Attributes:
        w_start: inertia weight at the first iteration, in ``[0, 1.2]``.
        w_end: inertia weight at the last iteration, in ``[0, 1.2]``; the weight moves linearly
            from ``w_start`` to ``w_end`` over the state's ``n_iterations``.
        c1: cognitive coefficient (pull to the particle's own best), ``>= 0``.
        c2: social coefficient (pull to the swarm's best), ``>= 0``.
        v_max_frac: velocity clamp per coordinate as a fraction of the (internal) search range
            ``upper - lower``; ``> 0``, ``inf`` disables clamping. 0.2 keeps a particle from
            crossing the domain in fewer than five iterations, which stops the early, high-
            inertia iterations from just bouncing between the walls.
    """

    w_start: float | Array = 0.9
    w_end: float | Array = 0.4
    c1: float | Array = 1.49618
    c2: float | Array = 1.49618
    v_max_frac: float | Array = 0.2


#: General-purpose defaults, ``PSOParams()``: inertia 0.9 -> 0.4, ``c1 = c2 = 1.49618``,
#: clamp 0.2 (measured best on standard test functions, see the module docstring). An
#: immutable NamedTuple, safe as a default argument.
DEFAULT_PARAMS = PSOParams()

#: The paper's hyperparameters (Pei & Cheng 2025, Sec. 4): inertia 0.9 -> 0.4, ``c1 = 0.8``,
#: ``c2 = 0.5``; the velocity clamp 0.2 is ours (the paper gives none). Pass them to
#: reproduce the paper (``jaxfinger.paper`` and ``jaxfinger tune --single-seed`` do).
PAPER_PARAMS = PSOParams(w_start=0.9, w_end=0.4, c1=0.8, c2=0.5, v_max_frac=0.2)

#: Clerc & Kennedy (2002) constriction: constant ``w = 0.7298``, ``c1 = c2 = 1.49618``, clamp
#: 0.2 (the usual setting of other PSO libraries; best measured at 30 dimensions).
CONSTRICTION_PARAMS = PSOParams(
    w_start=0.7298, w_end=0.7298, c1=1.49618, c2=1.49618, v_max_frac=0.2
)


class PSOState(NamedTuple):
    """State of one swarm. Positions and velocities are in the internal search space.

    ``n`` is the number of particles, ``dim`` the number of coordinates; ``float`` is the
    dtype of ``lower``/``upper`` (float64 with ``jax_enable_x64``).
    """

    position: Array  # (n, dim) float: current positions (log10 where `scale`)
    velocity: Array  # (n, dim) float: velocities, internal units per iteration
    best_position: Array  # (n, dim) float: personal best positions, internal space
    best_fitness: Array  # (n,) float: personal best fitness; +inf until a finite one is seen
    global_best_position: Array  # (dim,) float: swarm best position, internal space
    global_best_fitness: Array  # () float: swarm best fitness; +inf until a finite one is seen
    lower: Array  # (dim,) float: lower bounds, user (linear) space
    upper: Array  # (dim,) float: upper bounds, user (linear) space
    scale: Array  # (dim,) bool: True where the coordinate is searched in log10 space
    key: Array  # PRNG key (raw uint32 (2,) or typed ()), split on every tell
    iteration: Array  # () int32: number of tells so far
    n_iterations: Array  # () int32: horizon of the inertia schedule (total iterations planned)


class PSOHistory(NamedTuple):
    """Per-iteration record (leading axis: iterations), all in user (linear) space."""

    best_fitness: Array  # (n_iter,) float: global best fitness after each iteration
    mean_fitness: Array  # (n_iter,) float: mean finite fitness of the swarm evaluated (NaN: none)
    best_position: Array  # (n_iter, dim) float: global best position after each iteration
    positions: Array  # (n_iter, n, dim) float: positions evaluated at each iteration


class PSOResult(NamedTuple):
    """Result of :func:`minimize` (or, with a leading swarm axis, :func:`minimize_batch`).

    Attributes:
        best_position: (dim,) best position found, user space.
        best_fitness: () its fitness (``inf`` if no evaluation was finite).
        history: :class:`PSOHistory` over the ``n_iterations_run`` iterations.
        state: final :class:`PSOState` (continue with :func:`tell` or :func:`run`).
        n_iterations_run: iterations run in total (including any resumed from a checkpoint).
        stopped_early: True if stall stopping (``ftol``) ended the run.
        compile_time_s: seconds spent tracing and compiling the iteration (~0 when cached).
        run_time_s: seconds spent iterating (excluding compilation).
    """

    best_position: Array
    best_fitness: Array
    history: PSOHistory
    state: PSOState
    n_iterations_run: int
    stopped_early: bool
    compile_time_s: float
    run_time_s: float


# ----------------------------------------------------------------------------------------------
# Validation (only on concrete values: under jit/vmap the checks were done by the caller).


def _is_concrete(x: Any) -> bool:
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(x))


def _check_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    return int(value)


def _check_bounds_mode(bounds: str) -> None:
    if bounds not in BOUNDS_MODES:
        raise ValueError(f"bounds must be one of {BOUNDS_MODES}, got {bounds!r}")


def _check_params(params: PSOParams) -> None:
    if not isinstance(params, PSOParams):
        raise ValueError(f"params must be a PSOParams, got {type(params).__name__}")
    if not _is_concrete(params):
        return
    ranges = {
        "w_start": (0.0, 1.2, "in [0, 1.2]"),
        "w_end": (0.0, 1.2, "in [0, 1.2]"),
        "c1": (0.0, np.inf, ">= 0"),
        "c2": (0.0, np.inf, ">= 0"),
    }
    for name, (lo, hi, text) in ranges.items():
        v = np.asarray(getattr(params, name), dtype=float)
        if not (np.all(v >= lo) and np.all(v <= hi)):
            raise ValueError(f"PSOParams.{name} must be {text}, got {v}")
    v = np.asarray(params.v_max_frac, dtype=float)
    if not np.all(v > 0):
        raise ValueError(f"PSOParams.v_max_frac must be > 0 (inf disables clamping), got {v}")


def _prepare_bounds(lower, upper, scale) -> tuple[Array, Array, Array]:
    """Converts and validates bounds; returns ``lower, upper`` (dim,) float, ``scale`` bool."""
    lower = jnp.asarray(lower)
    upper = jnp.asarray(upper)
    dtype = jnp.result_type(lower.dtype, upper.dtype, float)
    if lower.ndim > 1 or upper.ndim > 1:
        raise ValueError(
            f"lower and upper must be scalars or 1-D (dim,) arrays, got shapes {lower.shape} "
            f"and {upper.shape}"
        )
    try:
        lower, upper = jnp.broadcast_arrays(jnp.atleast_1d(lower), jnp.atleast_1d(upper))
    except ValueError:
        raise ValueError(
            f"lower and upper must have the same shape (dim,), got {lower.shape} and {upper.shape}"
        ) from None
    lower = lower.astype(dtype)
    upper = upper.astype(dtype)
    dim = lower.shape[0]
    if scale is None:
        scale = jnp.zeros((dim,), dtype=bool)
    else:
        scale = jnp.asarray(scale)
        if scale.dtype != bool or scale.ndim > 1 or scale.size not in (1, dim):
            raise ValueError(
                f"scale must be a boolean array of shape ({dim},) (True: log10 search), got "
                f"dtype {scale.dtype} shape {scale.shape}"
            )
        scale = jnp.broadcast_to(scale, (dim,))
    if _is_concrete((lower, upper, scale)):
        lo, hi, sc = np.asarray(lower), np.asarray(upper), np.asarray(scale)
        for i in range(dim):
            if not (np.isfinite(lo[i]) and np.isfinite(hi[i])):
                raise ValueError(
                    f"lower and upper must be finite; lower[{i}] = {lo[i]}, upper[{i}] = {hi[i]}"
                )
            if not lo[i] < hi[i]:
                raise ValueError(
                    f"lower must be < upper elementwise; lower[{i}] = {lo[i]} >= "
                    f"upper[{i}] = {hi[i]}"
                )
            if sc[i] and not lo[i] > 0:
                raise ValueError(
                    f"scale[{i}] is True (log10 search) but lower[{i}] = {lo[i]} is not > 0; "
                    "log-scale coordinates need 0 < lower < upper"
                )
    return lower, upper, scale


# ----------------------------------------------------------------------------------------------
# Spaces.


def _internal_bounds(state: PSOState) -> tuple[Array, Array]:
    return to_internal(state.lower, state.scale), to_internal(state.upper, state.scale)


# ----------------------------------------------------------------------------------------------
# init / ask / tell.


def init(
    key: Array,
    lower: Any,
    upper: Any,
    n_particles: int,
    params: PSOParams = DEFAULT_PARAMS,
    scale: Any = None,
    *,
    n_iterations: int = 30,
    x0: Any = None,
) -> PSOState:
    """Initialises a swarm uniformly in the box (log-uniformly on log-scale coordinates).

    Args:
        key: PRNG key (``jax.random.key`` or ``jax.random.PRNGKey``).
        lower: (dim,) lower bounds, user space (a scalar is broadcast against ``upper``).
        upper: (dim,) upper bounds, ``lower < upper`` elementwise.
        n_particles: number of particles ``n >= 1`` (static).
        params: hyperparameters; ``v_max_frac`` sets the initial velocities, uniform in
            ``[-v_max, v_max]`` (capped at the range).
        scale: optional (dim,) bool; True searches that coordinate in log10 space (its bounds
            must then be > 0).
        n_iterations: total iterations planned; the inertia weight decreases linearly over
            them. Stored in the state so that a resumed run keeps the same schedule.
        x0: optional (dim,) start inside the box (user space), e.g. the current gains: it
            replaces particle 0's initial position (its velocity stays random), so the start is
            always evaluated and the result is never worse than it. ``None``: all particles
            random (the same state as without the argument).

    Returns:
        The initial :class:`PSOState` (iteration 0, bests at +inf).

    Raises:
        ValueError: on invalid ``n_particles``, ``n_iterations``, bounds, scale, params or x0.
    """
    n = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    _check_params(params)
    lower, upper, scale = _prepare_bounds(lower, upper, scale)
    if x0 is not None:
        x0 = _check_x0(x0, lower, upper)
    return _init(key, lower, upper, scale, params, n_iterations, x0, n_particles=n)


def _check_x0(x0: Any, lower: Array, upper: Array) -> Array:
    """`x0` as a (dim,) array of the bounds' dtype, checked to lie in `[lower, upper]`."""
    x = jnp.asarray(x0, dtype=lower.dtype)
    if x.shape != lower.shape:
        raise ValueError(f"x0 must have shape {lower.shape} (dim,), got {x.shape}")
    if _is_concrete(x):
        xv, lo, hi = np.asarray(x), np.asarray(lower), np.asarray(upper)
        bad = np.flatnonzero(~(np.isfinite(xv) & (xv >= lo) & (xv <= hi)))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"x0[{i}] = {xv[i]} must be finite and inside [lower, upper] = "
                f"[{lo[i]}, {hi[i]}] (clip the start into the box)"
            )
    return x


# Always compiled (also when called eagerly) so that every path initialises bit for bit alike:
# eager op-by-op execution rounds `lo + u * (hi - lo)` differently from XLA's fused code.
# n_iterations is traced (it only fills a state field): one compilation serves every budget.
@partial(jax.jit, static_argnames=("n_particles",))
def _init(key, lower, upper, scale, params, n_iterations, x0=None, *, n_particles) -> PSOState:
    n = n_particles
    dtype = lower.dtype
    dim = lower.shape[0]
    lo, hi = to_internal(lower, scale), to_internal(upper, scale)
    k_state, k_pos, k_vel = jax.random.split(key, 3)
    u = jax.random.uniform(k_pos, (n, dim), dtype=dtype)
    position = jnp.clip(lo + u * (hi - lo), lo, hi)
    if x0 is not None:  # a pytree None: a separate, static branch of the trace
        position = position.at[0].set(jnp.clip(to_internal(x0, scale), lo, hi))
    v0 = jnp.minimum(params.v_max_frac * (hi - lo), hi - lo)
    velocity = jax.random.uniform(k_vel, (n, dim), dtype=dtype, minval=-1.0, maxval=1.0) * v0
    return PSOState(
        position=position,
        velocity=velocity,
        best_position=position,
        best_fitness=jnp.full((n,), jnp.inf, dtype=dtype),
        global_best_position=position[0],
        global_best_fitness=jnp.asarray(jnp.inf, dtype=dtype),
        lower=lower,
        upper=upper,
        scale=scale,
        key=k_state,
        iteration=jnp.asarray(0, dtype=jnp.int32),
        n_iterations=jnp.asarray(n_iterations, dtype=jnp.int32),
    )


@jax.jit
def ask(state: PSOState) -> Array:
    """Returns the positions to evaluate next.

    Args:
        state: current state.

    Returns:
        (n, dim) positions in user (linear) space, inside ``[lower, upper]``.
    """
    return to_user(state.position, state.scale, state.lower, state.upper)


def _inertia(state: PSOState, params: PSOParams) -> Array:
    dtype = state.position.dtype
    t = state.iteration.astype(dtype)
    span = jnp.maximum(state.n_iterations - 1, 1).astype(dtype)
    # Clamped so that tells beyond the horizon keep w_end instead of extrapolating.
    frac = jnp.clip(t / span, 0.0, 1.0)
    return params.w_start + (params.w_end - params.w_start) * frac


def _apply_bounds(x, v, lo, hi, mode: str, key):
    """Brings positions back into ``[lo, hi]`` (internal space); see :data:`BOUNDS_MODES`."""
    out = (x < lo) | (x > hi)
    width = hi - lo
    if mode == "clip":
        return jnp.clip(x, lo, hi), jnp.where(out, 0.0, v)
    if mode == "reflect":
        # Fold onto [lo, hi] with a triangle wave: exact mirror images for any overshoot,
        # including several widths (possible only when v_max_frac > 1).
        s = (x - lo) / width
        y = jnp.mod(x - lo, 2.0 * width)
        y = jnp.where(y > width, 2.0 * width - y, y)
        folded = jnp.clip(lo + y, lo, hi)
        odd = jnp.mod(jnp.floor(s), 2.0) == 1.0  # odd number of wall hits: velocity reversed
        return jnp.where(out, folded, x), jnp.where(out & odd, -v, v)
    if mode == "random":
        u = jax.random.uniform(key, x.shape, dtype=x.dtype)
        return jnp.where(out, jnp.clip(lo + u * width, lo, hi), x), jnp.where(out, 0.0, v)
    _check_bounds_mode(mode)
    raise AssertionError("unreachable")


@partial(jax.jit, static_argnames=("bounds",))
def tell(
    state: PSOState, fitness: Array, params: PSOParams = DEFAULT_PARAMS, *, bounds: str = "reflect"
) -> PSOState:
    """Updates the bests with the fitness of :func:`ask`'s positions, then moves the swarm.

    Args:
        state: state whose positions were evaluated.
        fitness: (n,) fitness of ``ask(state)`` (lower is better). Non-finite values (NaN,
            +-inf) are treated as ``+inf`` and never become a best.
        params: hyperparameters (may be traced; see :class:`PSOParams`).
        bounds: bound handling, one of :data:`BOUNDS_MODES` (static).

    Returns:
        The next state: bests updated, positions and velocities moved, key split, iteration
        counter incremented.

    Raises:
        ValueError: if ``fitness`` does not have shape (n,) or ``bounds`` is unknown.
    """
    _check_bounds_mode(bounds)
    fitness = jnp.asarray(fitness)
    if fitness.shape != state.best_fitness.shape:
        raise ValueError(
            f"fitness must have shape (n_particles,) = {state.best_fitness.shape}, got "
            f"{fitness.shape} (does f return a scalar?)"
        )
    dtype = state.position.dtype
    fitness = fitness.astype(dtype)
    fitness = jnp.where(jnp.isfinite(fitness), fitness, jnp.inf)

    # Strict `<`: ties and +inf never replace an existing best.
    improved = fitness < state.best_fitness
    best_fitness = jnp.where(improved, fitness, state.best_fitness)
    best_position = jnp.where(improved[:, None], state.position, state.best_position)
    i_best = jnp.argmin(best_fitness)
    g_improved = best_fitness[i_best] < state.global_best_fitness
    global_best_fitness = jnp.where(g_improved, best_fitness[i_best], state.global_best_fitness)
    global_best_position = jnp.where(g_improved, best_position[i_best], state.global_best_position)

    key, k_r1, k_r2, k_bounds = jax.random.split(state.key, 4)
    shape = state.position.shape
    r1 = jax.random.uniform(k_r1, shape, dtype=dtype)
    r2 = jax.random.uniform(k_r2, shape, dtype=dtype)
    x = state.position
    w = _inertia(state, params)
    v = (
        w * state.velocity
        + params.c1 * r1 * (best_position - x)
        + params.c2 * r2 * (global_best_position[None, :] - x)
    )
    lo, hi = _internal_bounds(state)
    v_max = params.v_max_frac * (hi - lo)
    v = jnp.clip(v, -v_max, v_max).astype(dtype)
    x, v = _apply_bounds(x + v, v, lo, hi, bounds, k_bounds)

    return state._replace(
        position=x.astype(dtype),
        velocity=v.astype(dtype),
        best_position=best_position,
        best_fitness=best_fitness,
        global_best_position=global_best_position,
        global_best_fitness=global_best_fitness,
        key=key,
        iteration=state.iteration + 1,
    )


@jax.jit
def best_position(state: PSOState) -> Array:
    """Returns the swarm's best position so far, (dim,), in user space."""
    return to_user(state.global_best_position, state.scale, state.lower, state.upper)


# ----------------------------------------------------------------------------------------------
# One iteration, and many in a scan.


def _iteration(
    state: PSOState,
    params: PSOParams,
    data: tuple,
    *,
    f: Callable | None,
    evaluate: Callable | None,
    bounds: str,
) -> tuple[PSOState, PSOHistory]:
    """ask -> evaluate -> tell, plus the history row of this iteration."""
    positions = ask(state)
    if evaluate is not None:
        fitness = evaluate(positions, *data)
    else:
        fitness = jax.vmap(f, in_axes=(0, *(None for _ in data)))(positions, *data)
    return _tell_row(state, positions, fitness, params, bounds=bounds, batched=evaluate is not None)


def _tell_row(
    state: PSOState, positions: Array, fitness: Array, params: PSOParams, *, bounds: str, batched
) -> tuple[PSOState, PSOHistory]:
    """tell, plus the history row of the iteration that evaluated ``positions``."""
    fitness = jnp.asarray(fitness)
    if fitness.shape != state.best_fitness.shape:
        what = "evaluate must return (n,)" if batched else "f must return a scalar"
        raise ValueError(
            f"{what}: fitness of the swarm has shape {fitness.shape}, expected "
            f"{state.best_fitness.shape}"
        )
    new_state = tell(state, fitness, params, bounds=bounds)
    dtype = state.position.dtype
    finite = jnp.isfinite(fitness)
    count = jnp.sum(finite)
    total = jnp.sum(jnp.where(finite, fitness, 0.0).astype(dtype))
    mean = jnp.where(count > 0, total / jnp.maximum(count, 1), jnp.nan).astype(dtype)
    row = PSOHistory(
        best_fitness=new_state.global_best_fitness,
        mean_fitness=mean,
        best_position=best_position(new_state),
        positions=positions,
    )
    return new_state, row


# The host loop of `minimize` calls this; f / evaluate / bounds are static, so the same function
# objects hit the compilation cache on every iteration and on every later call.
_step = jax.jit(_iteration, static_argnames=("f", "evaluate", "bounds"))
_tell_step = jax.jit(_tell_row, static_argnames=("bounds", "batched"))


def _uses_devices(evaluate: Callable | None) -> bool:
    """True for an evaluator of `jaxfinger.scale.sharding.shard_evaluate` (it has a ``mesh``).

    Such an evaluator is called eagerly between a jitted ask and a jitted tell, with the
    positions and the fitness passing through the host: that program then holds no
    collective (see `jaxfinger.scale.sharding`), and a sharded run is bit-identical to a
    one-device run.
    """
    return isinstance(getattr(evaluate, "mesh", None), jax.sharding.Mesh)


def _split_step(state: PSOState, params: PSOParams, data: tuple, *, evaluate, bounds: str):
    """One iteration as ask (jit) -> ``evaluate`` (eager, on every device) -> tell (jit)."""
    positions = ask(state)
    fitness = np.asarray(evaluate(np.asarray(positions), *data), dtype=state.best_fitness.dtype)
    return _tell_step(state, positions, fitness, params, bounds=bounds, batched=True)


def _compile_split_step(state: PSOState, params: PSOParams, data: tuple, *, evaluate, bounds):
    """Compiles the three programs of :func:`_split_step` without evaluating anything."""
    positions = ask(state)
    if callable(getattr(evaluate, "compile", None)):
        evaluate.compile(np.asarray(positions), *data)
    fitness = jax.ShapeDtypeStruct(state.best_fitness.shape, state.best_fitness.dtype)
    _tell_step.lower(state, positions, fitness, params, bounds=bounds, batched=True).compile()


def run(
    f: Callable | None,
    state: PSOState,
    params: PSOParams,
    n_iterations: int,
    *,
    data: tuple = (),
    bounds: str = "reflect",
    evaluate: Callable | None = None,
) -> tuple[PSOState, PSOHistory]:
    """Runs ``n_iterations`` PSO iterations in one ``lax.scan`` (pure; jit- and vmap-able).

    Args:
        f: fitness of ONE position, ``f(x, *data)``, (dim,) -> (); vmapped over the swarm. May
            be ``None`` when ``evaluate`` is given.
        state: initial state (e.g. from :func:`init`, or a previous run to continue it).
        params: hyperparameters (may be traced / batched).
        n_iterations: number of iterations to scan (static). The inertia schedule follows the
            state's ``n_iterations`` horizon, not this number, so a run split into pieces
            equals the run in one piece.
        data: extra arguments of ``f`` (a tuple of pytrees, traced, shared by every particle).
        bounds: bound handling, one of :data:`BOUNDS_MODES`.
        evaluate: optional batched fitness, ``evaluate(x, *data)``, (n, dim) -> (n,), used
            instead of ``vmap(f)``.

    Returns:
        ``(final_state, history)`` with history arrays of leading size ``n_iterations``.
    """
    _check_positive_int("n_iterations", n_iterations)
    _check_bounds_mode(bounds)
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    if _is_concrete(params):
        _check_params(params)

    def body(s, _):
        return _iteration(s, params, data, f=f, evaluate=evaluate, bounds=bounds)

    return lax.scan(body, state, None, length=n_iterations)


# ----------------------------------------------------------------------------------------------
# minimize: host loop, stall stopping, progress, checkpoints.


def _stalled(best_trace: list[float], ftol: float | None, window: int) -> bool:
    if ftol is None or len(best_trace) <= window:
        return False
    # inf - inf is NaN and compares False: a swarm with no finite fitness yet is not "stalled".
    return bool(best_trace[-1 - window] - best_trace[-1] < ftol)


def _stack_history(prior: PSOHistory | None, rows: list[PSOHistory], like: PSOHistory):
    """Concatenates a loaded history block and per-iteration rows into one PSOHistory."""
    fields = []
    for name in PSOHistory._fields:
        parts = [] if prior is None else [getattr(prior, name)]
        if rows:
            parts.append(jnp.stack([getattr(r, name) for r in rows]))
        if not parts:
            ref = getattr(like, name)
            parts.append(jnp.zeros((0, *ref.shape), ref.dtype))
        fields.append(parts[0] if len(parts) == 1 else jnp.concatenate(parts))
    return PSOHistory(*fields)


def _params_meta(params: PSOParams) -> dict:
    return {k: float(np.asarray(v)) for k, v in params._asdict().items()}


def _key_meta(key) -> list[int]:
    data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    return [int(v) for v in np.asarray(data).ravel()]


def minimize(
    f: Callable | None,
    lower: Any,
    upper: Any,
    *,
    key: Array,
    data: tuple = (),
    n_particles: int = 20,
    n_iterations: int = 30,
    params: PSOParams | None = None,
    scale: Any = None,
    bounds: str = "reflect",
    ftol: float | None = None,
    stall_window: int = 10,
    progress: bool = False,
    checkpoint_path: str | os.PathLike | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    evaluate: Callable | None = None,
    callback: Callable[[int, PSOState, PSOHistory], Any] | None = None,
    stop_after: int | None = None,
    x0: Any = None,
    fingerprint: dict | None = None,
) -> PSOResult:
    """Minimises ``f`` over the box ``[lower, upper]`` with PSO.

    Each iteration (evaluate the swarm, then :func:`tell`) is one jitted function called from
    a Python loop, compiled once per shape and per ``(f, evaluate, bounds)``. ``f`` is static
    (a module-level function, or a cached cost such as ``jf.make_cost(ctrl, config)`` or a
    tuning ``Fitness``); everything it is evaluated on goes in ``data``, an argument of the
    compiled program, so new data of the same shapes never recompiles.

    Args:
        f: fitness of ONE position, ``f(x, *data)``, (dim,) -> () (lower is better), vmapped
            over the swarm. Ignored (may be ``None``) when ``evaluate`` is given.
        lower: (dim,) lower bounds (user space).
        upper: (dim,) upper bounds, ``lower < upper``.
        key: PRNG key; the run is a deterministic function of it.
        data: extra arguments of ``f`` (a tuple of pytrees: plant, scenarios, base gains...),
            passed to the compiled iteration as data, so one compilation serves every data of
            the same shapes.
        n_particles: swarm size ``>= 1``.
        n_iterations: total iterations ``>= 1``; also the horizon of the inertia schedule.
        params: hyperparameters (default :data:`DEFAULT_PARAMS`, the general-purpose values;
            :data:`PAPER_PARAMS` for the paper's).
        scale: optional (dim,) bool; True searches that coordinate in log10 space.
        bounds: bound handling, one of :data:`BOUNDS_MODES` (default ``"reflect"``).
        ftol: stall stopping: stop when the global best improved by less than ``ftol``
            (absolute) over the last ``stall_window`` iterations. ``None`` disables it.
        stall_window: iterations over which the improvement is measured (``>= 1``).
        progress: print a progress line (see :mod:`jaxfinger.progress`) to stderr.
        checkpoint_path: file for atomic checkpoints (``.npz``) of the state, history and
            settings. Written every ``checkpoint_every`` iterations, at the end, and on
            ``KeyboardInterrupt`` (which is then re-raised).
        checkpoint_every: checkpoint period in iterations (``None``: only at the end and on
            interrupt). Needs ``checkpoint_path``.
        resume: continue from ``checkpoint_path`` if it exists (start fresh if it does not, so
            a preemptible job can always pass ``resume=True``). The result is bitwise equal to
            the uninterrupted run. The checkpoint must come from the same key, bounds, scale,
            swarm size, ``n_iterations``, params and bounds mode (else ``ValueError``).
        evaluate: optional batched fitness, ``evaluate(x, *data)``: (n, dim) positions -> (n,)
            fitness, used instead of ``vmap(f)``. Must be traceable; it runs inside the jitted
            iteration, except an evaluator of :func:`jaxfinger.scale.sharding.shard_evaluate`,
            which is called eagerly between the jitted ask and tell (no collective; the same
            bits for any device count).
        callback: optional ``callback(iteration, state, row)`` called on the host after every
            iteration (1-based count, new state, this iteration's history row). Raising
            ``KeyboardInterrupt`` in it acts like Ctrl-C.
        stop_after: stop once this many iterations (in total) have run, without changing the
            inertia schedule (which spans ``n_iterations``); with ``checkpoint_path`` a later
            ``resume=True`` call continues exactly. For time-sliced jobs.
        x0: optional (dim,) start inside the box (user space), evaluated as particle 0 of the
            first iteration (see :func:`init`), so the result is never worse than it.
        fingerprint: optional ``{component: digest}`` of what defines the problem (e.g.
            :func:`jaxfinger.io.fingerprint.of` of the plant, data and objective), stored in
            the checkpoint; resuming with any component different is a ``ValueError`` naming it.

    Returns:
        A :class:`PSOResult`. If no evaluation was finite (e.g. ``f`` is NaN everywhere),
        ``best_fitness`` is ``inf`` and a ``RuntimeWarning`` says so.

    Raises:
        ValueError: on invalid arguments (the message names the parameter) or a checkpoint
            that does not match the run.
        KeyboardInterrupt: re-raised after checkpointing.
    """
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    if not isinstance(data, tuple):
        raise ValueError(f"data must be a tuple of f's extra arguments, got {type(data).__name__}")
    if evaluate is not None and not callable(evaluate):
        raise ValueError("evaluate must be callable: (n, dim) positions -> (n,) fitness")
    n_particles = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    stall_window = _check_positive_int("stall_window", stall_window)
    _check_bounds_mode(bounds)
    if ftol is not None and not (np.isfinite(ftol) and ftol >= 0):
        raise ValueError(f"ftol must be None or a finite number >= 0, got {ftol!r}")
    if checkpoint_every is not None:
        checkpoint_every = _check_positive_int("checkpoint_every", checkpoint_every)
        if checkpoint_path is None:
            raise ValueError("checkpoint_every requires checkpoint_path")
    if resume and checkpoint_path is None:
        raise ValueError("resume=True requires checkpoint_path")
    if checkpoint_path is not None:
        checkpoint.check_path(checkpoint_path)  # a folder in its place fails before any work
    if fingerprint is not None and not isinstance(fingerprint, dict):
        raise ValueError(f"fingerprint must be None or a dict, got {type(fingerprint).__name__}")
    if stop_after is not None:
        stop_after = _check_positive_int("stop_after", stop_after)
        if stop_after > n_iterations:
            raise ValueError(
                f"stop_after must be in [1, n_iterations={n_iterations}], got {stop_after}"
            )
    params = PSOParams() if params is None else params
    _check_params(params)
    if any(np.ndim(p) != 0 for p in params):
        raise ValueError("params fields must be scalars in minimize (use minimize_batch)")
    f_static = None if evaluate is not None else f  # f is unused then: keep the cache key small

    state = init(key, lower, upper, n_particles, params, scale, n_iterations=n_iterations, x0=x0)
    dim = state.lower.shape[0]
    meta = {
        "format": _CHECKPOINT_FORMAT,
        "n_particles": n_particles,
        "dim": dim,
        "n_iterations": n_iterations,
        "bounds": bounds,
        "params": _params_meta(params),
        "init_key": _key_meta(key),
        "dtype": str(state.position.dtype),
    }
    if x0 is not None:
        meta["x0"] = [float(v) for v in np.asarray(x0, dtype=float).ravel()]
    if fingerprint is not None:
        meta["fingerprint"] = dict(fingerprint)
    empty_row = PSOHistory(
        best_fitness=state.global_best_fitness,
        mean_fitness=state.global_best_fitness,
        best_position=state.lower,
        positions=state.position,
    )

    prior: PSOHistory | None = None
    if resume and os.path.exists(checkpoint_path):
        state, prior = _load_checkpoint(checkpoint_path, state, empty_row, meta)
    start = int(state.iteration)
    best_trace = [] if prior is None else [float(b) for b in np.asarray(prior.best_fitness)]
    stop = n_iterations if stop_after is None else stop_after
    rows: list[PSOHistory] = []
    stopped_early = False
    need_host = ftol is not None or progress or callback is not None

    def save(current_state: PSOState) -> None:
        # The state's counter is the truth: an interrupt between `rows.append` and the state
        # assignment below leaves one surplus row, which is dropped here.
        n_new = int(current_state.iteration) - start
        history = _stack_history(prior, rows[:n_new], empty_row)
        checkpoint.save(
            checkpoint_path,
            {"state": current_state, "history": history},
            metadata={
                **meta,
                "iteration": int(current_state.iteration),
                "stopped_early": stopped_early,
                "jax_version": jax.__version__,
            },
        )

    split = _uses_devices(evaluate)
    t0 = time.perf_counter()
    if start < stop and split:
        _compile_split_step(state, params, data, evaluate=evaluate, bounds=bounds)
    if start < stop and not split:
        state = _place_for_step(state, params, data, f=f_static, evaluate=evaluate, bounds=bounds)
    compile_time_s = time.perf_counter() - t0

    bar = progress_lib.Progress(total=n_iterations, start=start) if progress else None

    def step(_: int) -> bool:
        nonlocal state
        if split:
            out = _split_step(state, params, data, evaluate=evaluate, bounds=bounds)
        else:
            out = _step(state, params, data, f=f_static, evaluate=evaluate, bounds=bounds)
        rows.append(out[1])
        state = out[0]
        if need_host:
            best_trace.append(float(out[1].best_fitness))
        return False

    def report(it: int) -> None:
        if bar is not None:
            bar.update(it, best_trace[-1], float(rows[-1].mean_fitness))
        if callback is not None:
            callback(it, state, rows[-1])

    t0 = time.perf_counter()
    try:
        it, stopped_early = driver.run_loop(
            step,
            start=start,
            stop=stop,
            save=None if checkpoint_path is None else lambda: save(state),
            every=checkpoint_every,
            report=report if (progress or callback is not None) else None,
            should_stop=lambda: _stalled(best_trace, ftol, stall_window),
        )
        # A run that used its whole budget did not stop early, even if it was stalled.
        if not stopped_early and it < n_iterations and _stalled(best_trace, ftol, stall_window):
            stopped_early = True
        jax.block_until_ready(state)
    finally:
        if bar is not None:
            bar.close()
    run_time_s = time.perf_counter() - t0
    if checkpoint_path is not None:
        save(state)
    if not bool(np.isfinite(np.asarray(state.global_best_fitness))):
        warnings.warn(
            f"pso.minimize: no finite fitness in {int(state.iteration)} iterations x "
            f"{n_particles} particles (is f NaN or inf everywhere, e.g. every rollout "
            "diverged?); best_fitness is inf and best_position is not a minimum",
            RuntimeWarning,
            stacklevel=2,
        )

    return PSOResult(
        best_position=best_position(state),
        best_fitness=state.global_best_fitness,
        history=_stack_history(prior, rows, empty_row),
        state=state,
        n_iterations_run=int(state.iteration),
        stopped_early=stopped_early,
        compile_time_s=compile_time_s,
        run_time_s=run_time_s,
    )


def _place_for_step(state: PSOState, params: PSOParams, data: tuple, **static) -> PSOState:
    """Compiles the iteration and places ``state`` where the iteration puts its output.

    An evaluator that shards over a device mesh makes the iteration return the state on that
    mesh, while :func:`init` leaves it on one device; the jit cache keys on placement, so the
    second iteration would retrace and recompile. Placing the initial state like the output
    up front keeps it to one compilation per placement.
    """
    mesh = getattr(static["evaluate"], "mesh", None)  # set by sharding.shard_evaluate
    if isinstance(mesh, jax.sharding.Mesh):
        replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
        state = jax.device_put(state, replicated)
    compiled = _step.lower(state, params, data, **static).compile()
    out_shardings = compiled.output_shardings[0]
    same = jax.tree.map(lambda a, s: a.sharding == s, state, out_shardings)
    if not all(jax.tree.leaves(same)):
        state = jax.device_put(state, out_shardings)
        _step.lower(state, params, data, **static).compile()
    return state


def _load_checkpoint(path, state: PSOState, empty_row: PSOHistory, meta: dict):
    """Loads a minimize checkpoint after checking it belongs to this run."""
    saved = driver.check_resume(path, meta, "PSO")
    k = int(saved["iteration"])
    like_history = jax.tree.map(lambda a: jnp.zeros((k, *a.shape), a.dtype), empty_row)
    tree, _ = checkpoint.load(path, {"state": state, "history": like_history})
    loaded: PSOState = tree["state"]
    for name in ("lower", "upper", "scale"):
        if not np.array_equal(np.asarray(getattr(loaded, name)), np.asarray(getattr(state, name))):
            raise ValueError(
                f"checkpoint {os.fspath(path)!r} was written for different {name!r} bounds "
                f"({np.asarray(getattr(loaded, name))} vs {np.asarray(getattr(state, name))})"
            )
    return loaded, tree["history"]


# ----------------------------------------------------------------------------------------------
# Several independent swarms in one computation.


@partial(jax.jit, static_argnames=("n_particles", "n_iterations", "param_axes"))
def _init_batch(keys, lower, upper, scale, params, *, n_particles, n_iterations, param_axes):
    def one(key, p):
        return _init(key, lower, upper, scale, p, n_iterations, n_particles=n_particles)

    return jax.vmap(one, in_axes=(0, param_axes))(keys, params)


# Initialisation and iterations are compiled separately on purpose, as in `minimize`: in one
# program XLA may simplify them together (e.g. fold the now-constant schedule horizon), and the
# batch would then differ from the swarms run one by one in the last bits.
@partial(jax.jit, static_argnames=("f", "evaluate", "bounds", "n_iterations", "param_axes"))
def _run_batch(states, params, data, *, f, evaluate, bounds, n_iterations, param_axes):
    def one(state, p):
        return run(f, state, p, n_iterations, data=data, bounds=bounds, evaluate=evaluate)

    return jax.vmap(one, in_axes=(0, param_axes))(states, params)


def minimize_batch(
    f: Callable | None,
    lower: Any,
    upper: Any,
    *,
    keys: Array,
    data: tuple = (),
    n_particles: int = 20,
    n_iterations: int = 30,
    params: PSOParams | None = None,
    scale: Any = None,
    bounds: str = "reflect",
    evaluate: Callable | None = None,
) -> PSOResult:
    """Runs ``n_swarms`` independent swarms as one vmapped, jitted computation.

    Swarm ``s`` equals ``minimize(f, lower, upper, key=keys[s], params=params_s, ...)``
    (``params_s``: swarm ``s``'s hyperparameters); all swarms run the full budget (no stall
    stopping, no checkpoints: the computation is a single ``lax.scan``).

    Args:
        f: fitness of ONE position, ``f(x, *data)``, (dim,) -> ().
        lower: (dim,) lower bounds, shared by all swarms.
        upper: (dim,) upper bounds.
        data: extra arguments of ``f``, shared by every swarm.
        keys: (n_swarms,) typed keys or (n_swarms, 2) raw keys, one per swarm (e.g.
            ``jax.random.split(key, n_swarms)``).
        n_particles: particles per swarm.
        n_iterations: iterations per swarm.
        params: :class:`PSOParams` whose fields are scalars (shared) or (n_swarms,) arrays
            (one value per swarm), e.g. to compare hyperparameters in one run.
        scale: optional (dim,) bool log-scale flags.
        bounds: bound handling, one of :data:`BOUNDS_MODES`.
        evaluate: optional batched fitness (n, dim) -> (n,) per swarm; it is vmapped over
            swarms.

    Returns:
        A :class:`PSOResult` whose arrays (best_position (n_swarms, dim), best_fitness
        (n_swarms,), history with leading (n_swarms, n_iterations), state) carry a leading
        swarm axis.
    """
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    n_particles = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    _check_bounds_mode(bounds)
    params = PSOParams() if params is None else params
    _check_params(params)
    lower, upper, scale = _prepare_bounds(lower, upper, scale)
    keys = jnp.asarray(keys) if not hasattr(keys, "dtype") else keys
    is_typed = jnp.issubdtype(keys.dtype, jax.dtypes.prng_key)
    if keys.ndim != (1 if is_typed else 2):
        raise ValueError(
            f"keys must be (n_swarms,) typed or (n_swarms, 2) raw keys, got shape {keys.shape}"
        )
    n_swarms = keys.shape[0]
    for name, p in params._asdict().items():
        if np.ndim(p) not in (0,) and np.shape(p) != (n_swarms,):
            raise ValueError(
                f"params.{name} must be a scalar or have shape ({n_swarms},), got "
                f"shape {np.shape(p)}"
            )
    param_axes = PSOParams(*[None if np.ndim(p) == 0 else 0 for p in params])
    params = PSOParams(*[jnp.asarray(p) for p in params])
    t0 = time.perf_counter()
    states = _init_batch(
        keys,
        lower,
        upper,
        scale,
        params,
        n_particles=n_particles,
        n_iterations=n_iterations,
        param_axes=param_axes,
    )
    kwargs = dict(
        f=None if evaluate is not None else f,
        evaluate=evaluate,
        bounds=bounds,
        n_iterations=n_iterations,
        param_axes=param_axes,
    )
    _run_batch.lower(states, params, data, **kwargs).compile()
    compile_time_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    state, history = jax.block_until_ready(_run_batch(states, params, data, **kwargs))
    run_time_s = time.perf_counter() - t0
    return PSOResult(
        best_position=jax.vmap(best_position)(state),
        best_fitness=state.global_best_fitness,
        history=history,
        state=state,
        n_iterations_run=n_iterations,
        stopped_early=False,
        compile_time_s=compile_time_s,
        run_time_s=run_time_s,
    )
