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

from .. import _legacy
from ..io import checkpoint
from ..io import progress as progress_lib
from . import driver
from .loop_control import LEGACY_KEYWORDS, LoopControl
from .pso_ask_tell import best_position, init
from .pso_checkpoint import _empty_row, _load_checkpoint, _run_meta, _save, _stack_history
from .pso_checks import _check_params, _check_positive_int
from .pso_options import Stopping, Swarm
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
    swarm: Swarm | None = None,
    scale: Any = None,
    x0: Any = None,
    evaluate: Callable | None = None,
    stop: Stopping | None = None,
    run: LoopControl | None = None,
    **legacy,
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
        swarm: :class:`Swarm` (size, iterations, hyperparameters, bound handling; default
            ``Swarm()``: 20 particles, 30 iterations, :data:`DEFAULT_PARAMS`, "reflect").
        scale: optional (dim,) bool; True searches that coordinate in log10 space.
        x0: optional (dim,) start inside the box (user space), evaluated as particle 0 of the
            first iteration (see :func:`init`), so the result is never worse than it.
        evaluate: optional batched fitness, ``evaluate(x, *data)``: (n, dim) positions -> (n,)
            fitness, used instead of ``vmap(f)``. Must be traceable; it runs inside the jitted
            iteration, except an evaluator of :func:`jaxfinger.scale.sharding.shard_evaluate`,
            which is called eagerly between the jitted ask and tell (no collective; the same
            bits for any device count).
        stop: :class:`Stopping` (stall stopping, a time slice; default: neither).
        run: ``jf.LoopControl``: progress line, ``callback(iteration, state, row)`` (1-based
            count, new state, this iteration's history row), a checkpoint file, ``resume``
            and a ``fingerprint``. A resumed run is bitwise equal to the uninterrupted one;
            the checkpoint must come from the same key, bounds, scale, swarm and x0, else a
            ``ValueError`` names what differs.
        **legacy: the keywords of the previous version (``n_particles``, ``n_iterations``,
            ``params``, ``bounds``; ``ftol``, ``stall_window``, ``stop_after``; ``progress``,
            ``checkpoint_path``, ``checkpoint_every``, ``resume``, ``callback``,
            ``fingerprint``), deprecated: each group becomes its object with a
            ``DeprecationWarning``.

    Returns:
        A :class:`PSOResult`. If no evaluation was finite (e.g. ``f`` is NaN everywhere),
        ``best_fitness`` is ``inf`` and a ``RuntimeWarning`` says so.

    Raises:
        ValueError: on invalid arguments (the message names the parameter) or a checkpoint
            that does not match the run.
        TypeError: an unknown keyword.
        KeyboardInterrupt: re-raised after checkpointing.
    """
    swarm, stop, run = _options(swarm, stop, run, legacy)
    n_particles, n_iterations, bounds = swarm.n_particles, swarm.n_iterations, swarm.bounds
    ftol, stall_window = stop.ftol, stop.stall_window
    progress, callback, checkpoint_path = run.progress, run.callback, run.checkpoint
    checkpoint_every, resume, fingerprint = run.every, run.resume, run.fingerprint
    _check_functions(f, data, evaluate)
    if checkpoint_path is not None:
        checkpoint.check_path(checkpoint_path)  # a folder in its place fails before any work
    stop_after = _check_stop_after(stop.stop_after, n_iterations)
    params = _scalar_params(swarm.params)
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
    last = n_iterations if stop_after is None else stop_after
    compile_time_s = loop.compile(last)
    run_time_s = _drive(
        loop,
        stop=last,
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


#: The previous version's keywords of each option object: `{old keyword: field}`.
_SWARM = {k: k for k in ("n_particles", "n_iterations", "params", "bounds")}
_STOPPING = {k: k for k in ("ftol", "stall_window", "stop_after")}


def _options(swarm, stop, run, legacy: dict) -> tuple[Swarm, Stopping, LoopControl]:
    """The option objects (built from the deprecated keywords where given), checked."""
    name = "pso.minimize"
    swarm = _legacy.group(name, legacy, "swarm", swarm, Swarm, "pso.Swarm", _SWARM)
    stop = _legacy.group(name, legacy, "stop", stop, Stopping, "pso.Stopping", _STOPPING)
    run = _legacy.group(name, legacy, "run", run, LoopControl, "jf.LoopControl", LEGACY_KEYWORDS)
    _legacy.refuse_rest(name, legacy)
    for value, kind, param in ((swarm, Swarm, "swarm"), (stop, Stopping, "stop"),
                               (run, LoopControl, "run")):  # fmt: skip
        if value is not None and not isinstance(value, kind):
            raise TypeError(f"{param} must be a {kind.__name__}, got {type(value).__name__}")
    return swarm or Swarm(), stop or Stopping(), run or LoopControl()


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
