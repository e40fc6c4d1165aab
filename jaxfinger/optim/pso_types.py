"""The data of PSO: hyperparameters (:class:`PSOParams` and its presets), the swarm's state,
the per-iteration history and the result of a run, and the bound-handling modes.

All are NamedTuples of arrays (or of scalars), so they can be traced, vmapped and checkpointed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax

Array = jax.Array

#: Bound-handling modes accepted by :func:`tell`, :func:`run` and :func:`minimize`.
#: ``"reflect"`` (default): a coordinate that leaves ``[lower, upper]`` is mirrored back at the
#: wall and its velocity changes sign, so the particle keeps its speed but moves inward (no
#: pile-up of particles on the walls, unlike clipping). ``"clip"``: the coordinate is set to the
#: nearest bound and its velocity to zero (absorbing wall). ``"random"``: the coordinate is
#: re-sampled uniformly in the (internal) range and its velocity set to zero.
BOUNDS_MODES = ("reflect", "clip", "random")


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
