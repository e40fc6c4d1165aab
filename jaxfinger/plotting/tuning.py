"""Figures of a tuning run (matplotlib only, no computation): paper Figs. 5-6, refinement.

House style and atomic writes as every figure (`style`); the `plot_*` helpers build a figure
and write it with `style.save_figure`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from .style import FALLBACK_COLORS, new_figure, save_figure, styled

__all__ = [
    "fitness_figure",
    "parameters_figure",
    "plot_fitness",
    "plot_parameters",
    "plot_refinement",
    "refinement_figure",
]


def plot_fitness(best, mean, path: str | os.PathLike, **kwargs) -> str:
    """Write `fitness_figure(best, mean, **kwargs)` to `path`; returns the path."""
    return save_figure(fitness_figure(best, mean, **kwargs), path)


@styled
def fitness_figure(
    best,
    mean=None,
    *,
    title: str = "PSO fitness (paper Fig. 5)",
    ylabel: str = "fitness J (eq. 38)",
) -> Figure:
    """Paper Fig. 5: best (and mean) swarm fitness per iteration (log scale when positive).

    Args:
      best: (n_iterations,) global best fitness after each iteration.
      mean: optional (n_iterations,) mean finite fitness of the swarm (NaN: none finite).
      title: axes title.
      ylabel: y-axis label (the objective).

    Returns:
      The figure.
    """
    best = np.asarray(best, dtype=float)
    it = np.arange(1, best.size + 1)
    fig = new_figure(6.0, 3.6)
    ax = fig.subplots()
    ax.plot(it, best, color="#d62728", marker="o", markersize=3, label="best")
    if mean is not None:
        ax.plot(it, np.asarray(mean, dtype=float), color="0.5", linewidth=1.0, label="swarm mean")
    finite = np.isfinite(best)
    if np.all(best[finite] > 0):
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.legend()
    if title:
        ax.set_title(title)
    return fig


def plot_parameters(names, best_position, path: str | os.PathLike, **kwargs) -> str:
    """Write `parameters_figure(names, best_position, **kwargs)` to `path`; returns the path."""
    return save_figure(parameters_figure(names, best_position, **kwargs), path)


@styled
def parameters_figure(
    names: Sequence[str],
    best_position,
    *,
    reference: Mapping[str, float] | None = None,
    title: str = "PSO parameter convergence (paper Fig. 6)",
    labels: Mapping[str, str] | None = None,
    reference_label: str = "paper's optimum",
) -> Figure:
    """Paper Fig. 6: the best position per iteration, one panel per tuned gain.

    Args:
      names: (dim,) gain names.
      best_position: (n_iterations, dim) best position after each iteration.
      reference: optional `{name: value}` drawn as dashed lines (e.g. the paper's optimum);
        names not in `names` are ignored.
      title: title over the first panel.
      labels: name -> axis label with units (default: the name).
      reference_label: legend text of the reference lines.

    Returns:
      The figure.
    """
    pos = np.asarray(best_position, dtype=float).reshape(-1, len(names))
    labels = dict(labels or {})
    reference = dict(reference or {})
    it = np.arange(1, pos.shape[0] + 1)
    fig = new_figure(6.0, 1.2 + 1.3 * len(names))
    axes = np.atleast_1d(fig.subplots(len(names), 1, sharex=True))
    for i, (ax, name) in enumerate(zip(axes, names, strict=True)):
        color = FALLBACK_COLORS[i % len(FALLBACK_COLORS)]
        ax.plot(it, pos[:, i], color=color, marker=".", label="best")
        if name in reference:
            ax.axhline(
                reference[name], color="0.3", linestyle="--", linewidth=1.0, label=reference_label
            )
            ax.legend(loc="best", fontsize=7)
        ax.set_ylabel(labels.get(name, name))
    axes[-1].set_xlabel("iteration")
    if title:
        axes[0].set_title(title)
    return fig


def plot_refinement(history, true_cost_before, true_cost_after, path, **kwargs) -> str:
    """Write `refinement_figure(...)` to `path`; returns the path."""
    return save_figure(
        refinement_figure(history, true_cost_before, true_cost_after, **kwargs), path
    )


@styled
def refinement_figure(
    history,
    true_cost_before: float,
    true_cost_after: float,
    *,
    t=None,
    error_before=None,
    error_after=None,
) -> Figure:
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
    fig = new_figure(11.0 if with_traces else 6.0, 3.8)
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
