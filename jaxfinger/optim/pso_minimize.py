"""PSO's convenient front end, :func:`minimize`: a host loop around one jitted iteration, with
stall stopping, a progress line, a callback and atomic checkpoints that resume bitwise exactly.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from ..io import checkpoint
from ..io import progress as progress_lib
from . import driver
from .pso_ask_tell import best_position, init
from .pso_checkpoint import _empty_row, _load_checkpoint, _run_meta, _save, _stack_history
from .pso_checks import _check_bounds_mode, _check_params, _check_positive_int
from .pso_step import _compile_split_step, _place_for_step, _split_step, _step, _uses_devices
from .pso_types import Array, PSOHistory, PSOParams, PSOResult, PSOState


def _stalled(best_trace: list[float], ftol: float | None, window: int) -> bool:
    if ftol is None or len(best_trace) <= window:
        return False
    # inf - inf is NaN and compares False: a swarm with no finite fitness yet is not "stalled".
    return bool(best_trace[-1 - window] - best_trace[-1] < ftol)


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
    _check_functions(f, data, evaluate)
    n_particles = _check_positive_int("n_particles", n_particles)
    n_iterations = _check_positive_int("n_iterations", n_iterations)
    stall_window = _check_positive_int("stall_window", stall_window)
    _check_bounds_mode(bounds)
    if ftol is not None and not (np.isfinite(ftol) and ftol >= 0):
        raise ValueError(f"ftol must be None or a finite number >= 0, got {ftol!r}")
    checkpoint_every = _check_checkpointing(checkpoint_path, checkpoint_every, resume, fingerprint)
    stop_after = _check_stop_after(stop_after, n_iterations)
    params = _scalar_params(params)
    f_static = None if evaluate is not None else f  # f is unused then: keep the cache key small

    state = init(key, lower, upper, n_particles, params, scale, n_iterations=n_iterations, x0=x0)
    meta = _run_meta(
        state,
        key,
        n_particles=n_particles,
        n_iterations=n_iterations,
        bounds=bounds,
        params=params,
        x0=x0,
        fingerprint=fingerprint,
    )
    empty_row = _empty_row(state)
    prior: PSOHistory | None = None
    if resume and os.path.exists(checkpoint_path):
        state, prior = _load_checkpoint(checkpoint_path, state, empty_row, meta)
    loop = _HostLoop(
        state,
        params,
        data,
        f=f_static,
        evaluate=evaluate,
        bounds=bounds,
        prior=prior,
        empty_row=empty_row,
        record=ftol is not None or progress or callback is not None,
    )
    stop = n_iterations if stop_after is None else stop_after
    compile_time_s = loop.compile(stop)
    run_time_s = _drive(
        loop,
        stop=stop,
        n_iterations=n_iterations,
        stalled=lambda: _stalled(loop.best_trace, ftol, stall_window),
        progress=progress,
        callback=callback,
        save=None if checkpoint_path is None else lambda: loop.save(checkpoint_path, meta),
        every=checkpoint_every,
    )
    if checkpoint_path is not None:
        loop.save(checkpoint_path, meta)
    _warn_if_nothing_finite(loop.state, n_particles)
    return loop.result(compile_time_s, run_time_s)


def _check_functions(f: Callable | None, data: tuple, evaluate: Callable | None) -> None:
    """`f` (or `evaluate`) callable, `data` a tuple."""
    if evaluate is None and not callable(f):
        raise ValueError("f must be callable (or pass evaluate)")
    if not isinstance(data, tuple):
        raise ValueError(f"data must be a tuple of f's extra arguments, got {type(data).__name__}")
    if evaluate is not None and not callable(evaluate):
        raise ValueError("evaluate must be callable: (n, dim) positions -> (n,) fitness")


def _check_checkpointing(checkpoint_path, checkpoint_every, resume, fingerprint) -> int | None:
    """Checks the checkpoint arguments (the path before any work); `checkpoint_every` as int."""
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
    return checkpoint_every


def _check_stop_after(stop_after, n_iterations: int) -> int | None:
    if stop_after is not None:
        stop_after = _check_positive_int("stop_after", stop_after)
        if stop_after > n_iterations:
            raise ValueError(
                f"stop_after must be in [1, n_iterations={n_iterations}], got {stop_after}"
            )
    return stop_after


def _scalar_params(params: PSOParams | None) -> PSOParams:
    """The hyperparameters (default `PSOParams()`), checked, every field a scalar."""
    params = PSOParams() if params is None else params
    _check_params(params)
    if any(np.ndim(p) != 0 for p in params):
        raise ValueError("params fields must be scalars in minimize (use minimize_batch)")
    return params


class _HostLoop:
    """The state of one :func:`minimize` host loop: the swarm, the history rows run since
    `start` (after any `prior` rows loaded from a checkpoint), and the best-fitness trace.
    """

    def __init__(self, state, params, data, *, f, evaluate, bounds, prior, empty_row, record: bool):
        self.state: PSOState = state
        self.params, self.data = params, data
        self.static = dict(evaluate=evaluate, bounds=bounds)
        self.f = f
        self.prior: PSOHistory | None = prior
        self.empty_row = empty_row
        self.start = int(state.iteration)
        self.best_trace = (
            [] if prior is None else [float(b) for b in np.asarray(prior.best_fitness)]
        )
        self.rows: list[PSOHistory] = []
        self.stopped_early = False
        self.record = record  # whether the host needs the best trace (stall, progress, callback)
        self.split = _uses_devices(evaluate)

    def compile(self, stop: int) -> float:
        """Compiles the iteration (when any is to run); the seconds it took."""
        t0 = time.perf_counter()
        if self.start < stop and self.split:
            _compile_split_step(self.state, self.params, self.data, **self.static)
        if self.start < stop and not self.split:
            self.state = _place_for_step(
                self.state, self.params, self.data, f=self.f, **self.static
            )
        return time.perf_counter() - t0

    def step(self, _: int) -> bool:
        if self.split:
            out = _split_step(self.state, self.params, self.data, **self.static)
        else:
            out = _step(self.state, self.params, self.data, f=self.f, **self.static)
        self.rows.append(out[1])
        self.state = out[0]
        if self.record:
            self.best_trace.append(float(out[1].best_fitness))
        return False

    def save(self, path, meta: dict) -> None:
        # The state's counter is the truth: an interrupt between `rows.append` and the state
        # assignment in `step` leaves one surplus row, which is dropped here.
        n_new = int(self.state.iteration) - self.start
        history = _stack_history(self.prior, self.rows[:n_new], self.empty_row)
        _save(path, self.state, history, meta, self.stopped_early)

    def result(self, compile_time_s: float, run_time_s: float) -> PSOResult:
        state = self.state
        return PSOResult(
            best_position=best_position(state),
            best_fitness=state.global_best_fitness,
            history=_stack_history(self.prior, self.rows, self.empty_row),
            state=state,
            n_iterations_run=int(state.iteration),
            stopped_early=self.stopped_early,
            compile_time_s=compile_time_s,
            run_time_s=run_time_s,
        )


def _drive(loop: _HostLoop, *, stop, n_iterations, stalled, progress, callback, save, every):
    """Runs the loop's iterations up to `stop` (progress line, callback, checkpoints, stall
    stopping); sets `loop.stopped_early`; the seconds spent iterating."""
    bar = progress_lib.Progress(total=n_iterations, start=loop.start) if progress else None

    def report(it: int) -> None:
        if bar is not None:
            bar.update(it, loop.best_trace[-1], float(loop.rows[-1].mean_fitness))
        if callback is not None:
            callback(it, loop.state, loop.rows[-1])

    t0 = time.perf_counter()
    try:
        it, stopped_early = driver.run_loop(
            loop.step,
            start=loop.start,
            stop=stop,
            save=save,
            every=every,
            report=report if (progress or callback is not None) else None,
            should_stop=stalled,
        )
        # A run that used its whole budget did not stop early, even if it was stalled.
        if not stopped_early and it < n_iterations and stalled():
            stopped_early = True
        loop.stopped_early = stopped_early
        jax.block_until_ready(loop.state)
    finally:
        if bar is not None:
            bar.close()
    return time.perf_counter() - t0


def _warn_if_nothing_finite(state: PSOState, n_particles: int) -> None:
    if not bool(np.isfinite(np.asarray(state.global_best_fitness))):
        warnings.warn(
            f"pso.minimize: no finite fitness in {int(state.iteration)} iterations x "
            f"{n_particles} particles (is f NaN or inf everywhere, e.g. every rollout "
            "diverged?); best_fitness is inf and best_position is not a minimum",
            RuntimeWarning,
            stacklevel=3,  # minimize's caller
        )
