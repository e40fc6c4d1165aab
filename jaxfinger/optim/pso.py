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
stall stopping, a progress line and atomic checkpoints that resume bitwise exactly; its options
are objects (:class:`Swarm`, :class:`Stopping`, ``jf.LoopControl``)::

    res = pso.minimize(f, lower, upper, key=key, swarm=pso.Swarm(n_particles=40, n_iterations=100),
                       stop=pso.Stopping(ftol=1e-9), run=jf.LoopControl(checkpoint="pso.npz"))

Log-scale search: coordinates flagged in ``scale`` are searched in ``log10`` space, so a gain
in ``[1e-6, 1]`` is explored uniformly over its six decades. The state (positions, velocities,
bests) lives in that internal space; :func:`ask` and the results are in the user's linear space.

Reproducibility: a run is a deterministic function of its key. :func:`minimize`, a resumed
:func:`minimize`, :func:`run` and :func:`minimize_batch` agree bit for bit (on one platform
and JAX version) because initialisation and iterations are compiled separately in each; fusing
them into one jitted program may change the last bits of the rounding.

Failed evaluations: non-finite fitness (NaN, +-inf, e.g. a diverged simulation) is treated as
``+inf``, so it never becomes a personal or global best.

The pieces, one concept a module: :mod:`~jaxfinger.optim.pso_types` (hyperparameters, state,
history, result), :mod:`~jaxfinger.optim.pso_checks` (argument checks),
:mod:`~jaxfinger.optim.pso_ask_tell` (init / ask / tell), :mod:`~jaxfinger.optim.pso_scan`
(one iteration, :func:`run`), :mod:`~jaxfinger.optim.pso_options` (:class:`Swarm`,
:class:`Stopping`), :mod:`~jaxfinger.optim.pso_step` (the host loop's compiled
iteration), :mod:`~jaxfinger.optim.pso_checkpoint`, :mod:`~jaxfinger.optim.pso_minimize`
and :mod:`~jaxfinger.optim.pso_batch`; import their public names from here.
"""

from __future__ import annotations

# Private names that tests and other modules use from this path.
from .pso_ask_tell import _apply_bounds as _apply_bounds
from .pso_ask_tell import ask, best_position, init, tell
from .pso_batch import minimize_batch
from .pso_checks import _check_bounds_mode as _check_bounds_mode
from .pso_checks import _check_params as _check_params
from .pso_minimize import minimize
from .pso_options import Stopping, Swarm
from .pso_scan import run
from .pso_types import (
    BOUNDS_MODES,
    CONSTRICTION_PARAMS,
    DEFAULT_PARAMS,
    PAPER_PARAMS,
    PSOHistory,
    PSOParams,
    PSOResult,
    PSOState,
)

__all__ = [
    "BOUNDS_MODES",
    "PSOParams",
    "PSOState",
    "PSOHistory",
    "PSOResult",
    "Swarm",
    "Stopping",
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
