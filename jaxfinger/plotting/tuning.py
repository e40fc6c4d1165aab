"""Figures of a tuning run (matplotlib only, no computation): paper Figs. 5-6, refinement.

Uses `matplotlib.figure.Figure` directly (no pyplot, so no global backend or figure state) and
writes every file atomically (`jaxfinger.io.files.atomic_path`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ..io.files import atomic_path

__all__ = [
    "fitness_figure",
    "parameters_figure",
    "plot_fitness",
    "plot_parameters",
    "plot_refinement",
    "refinement_figure",
]


def _save(fig: Figure, path: str | os.PathLike) -> str:
    path = os.fspath(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    return path


def _log_if_wide(ax, values) -> None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size and v.max() / v.min() > 20.0:
        ax.set_yscale("log")


def plot_fitness(best, mean, path, **kwargs) -> str:
    """Write `fitness_figure(best, mean, **kwargs)` to `path`; returns the path."""
    return _save(fitness_figure(best, mean, **kwargs), path)


def fitness_figure(best, mean, *, title: str = "PSO fitness (paper Fig. 5)") -> Figure:
    """Best (and mean) swarm fitness per iteration.

    Args:
      best: (n_iterations,) global best fitness after each iteration.
      mean: (n_iterations,) mean finite fitness of the swarm at each iteration (NaN: none).
      title: axes title.

    Returns:
      The figure.
    """
    best = np.asarray(best, dtype=float)
    mean = np.asarray(mean, dtype=float)
    it = np.arange(1, best.shape[0] + 1)
    fig = Figure(figsize=(6.0, 3.8), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(it, best, "o-", ms=3, label="best so far")
    ax.plot(it, mean, "--", color="0.5", label="swarm mean")
    _log_if_wide(ax, np.concatenate([best, mean]))
    ax.set_xlabel("iteration")
    ax.set_ylabel("fitness J (eq. 38)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def plot_parameters(names, best_position, path, **kwargs) -> str:
    """Write `parameters_figure(names, best_position, **kwargs)` to `path`; returns the path."""
    return _save(parameters_figure(names, best_position, **kwargs), path)


def parameters_figure(
    names: Sequence[str],
    best_position,
    *,
    reference: Mapping[str, float] | None = None,
    title: str = "PSO parameter convergence (paper Fig. 6)",
) -> str:
    """Best position per iteration, one panel per tuned gain.

    Args:
      names: (dim,) gain names.
      best_position: (n_iterations, dim) best position after each iteration.
      reference: optional `{name: value}` drawn as dashed lines (e.g. the paper's optimum).
      title: figure title.

    Returns:
      The figure.
    """
    pos = np.asarray(best_position, dtype=float).reshape(-1, len(names))
    it = np.arange(1, pos.shape[0] + 1)
    fig = Figure(figsize=(3.2 * len(names), 3.4), layout="constrained")
    for i, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), i + 1)
        ax.plot(it, pos[:, i], "o-", ms=3, label="PSO best")
        if reference is not None and name in reference:
            ax.axhline(reference[name], ls="--", color="C3", label=f"paper {reference[name]:g}")
        _log_if_wide(ax, pos[:, i])
        ax.set_xlabel("iteration")
        ax.set_title(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(title)
    return fig


def plot_refinement(history, true_cost_before, true_cost_after, path, **kwargs) -> str:
    """Write `refinement_figure(...)` to `path`; returns the path."""
    return _save(refinement_figure(history, true_cost_before, true_cost_after, **kwargs), path)


def refinement_figure(
    history,
    true_cost_before: float,
    true_cost_after: float,
    *,
    t=None,
    error_before=None,
    error_after=None,
) -> str:
    """Before/after gradient refinement: cost per step, and optionally the tracking errors.

    Args:
      history: a `jf.refine.RefineHistory` (fields `cost`, `true_cost`, ... (n_steps,)).
      true_cost_before: true cost of the start (PSO optimum).
      true_cost_after: true cost of the returned gains.
      t: optional (N,) s, time of the error traces.
      error_before: optional (N,) rad, tracking error with the start gains.
      error_after: optional (N,) rad, tracking error with the refined gains.

    Returns:
      The figure.
    """
    with_traces = t is not None and error_before is not None and error_after is not None
    fig = Figure(figsize=(11.0 if with_traces else 6.0, 3.8), layout="constrained")
    ax = fig.add_subplot(1, 2 if with_traces else 1, 1)
    steps = np.arange(np.asarray(history.true_cost).shape[0])
    smoothed = np.asarray(history.smoothing, dtype=float)
    if np.any(np.isfinite(smoothed)):
        ax.plot(steps, history.cost, color="0.6", label="smoothed cost (optimised)")
    ax.plot(steps, history.true_cost, color="C0", label="true cost")
    ax.axhline(true_cost_before, ls="--", color="C3", label=f"start {true_cost_before:.4g}")
    ax.axhline(true_cost_after, ls=":", color="C2", label=f"returned {true_cost_after:.4g}")
    ax.set_xlabel("gradient step")
    ax.set_ylabel("cost")
    ax.set_title("gradient refinement")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    if with_traces:
        ax2 = fig.add_subplot(1, 2, 2)
        ax2.plot(t, np.abs(np.asarray(error_before)), color="C3", lw=0.8, label="before (PSO)")
        ax2.plot(t, np.abs(np.asarray(error_after)), color="C2", lw=0.8, label="after")
        ax2.set_yscale("log")
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("|e| (rad)")
        ax2.set_title("tracking error, first scenario")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize="small")
    return fig
