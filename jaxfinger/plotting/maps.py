"""Figures of sweeps and sensitivities (matplotlib only, no computation).

    fig = sweep_figure(result, "mse")          # 1 axis: lines; 2 axes: one heat map per controller
    fig = tornado_figure(sensitivity_report)   # which physical parameter matters most

Diverged points are red crosses, unstable static values (integration unstable at the requested
substeps) grey squares, so a stability map shows its boundary at a glance.
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.figure import Figure

from .style import controller_color, new_figure, save_figure, styled

__all__ = ["plot_sweep", "plot_tornado", "sweep_figure", "tornado_figure"]

DIVERGED = {"marker": "x", "color": "#d62728", "linewidths": 1.2}
UNSTABLE = {"marker": "s", "color": "#7f7f7f"}


def plot_sweep(result, metric: str, path: str | os.PathLike, **kwargs) -> str:
    """Write `sweep_figure(result, metric, **kwargs)` to `path`; returns the path."""
    return save_figure(sweep_figure(result, metric, **kwargs), path)


def _labels(values) -> list[str]:
    out = []
    for v in values:
        if isinstance(v, str):
            out.append(v)
        elif v is None:
            out.append("auto")
        else:
            out.append(f"{float(v):.3g}")
    return out


def _ticks(ax_set, labels, axis: str) -> None:
    n = len(labels)
    step = max(1, math.ceil(n / 8))
    idx = list(range(0, n, step))
    getattr(ax_set, f"set_{axis}ticks")(idx)
    getattr(ax_set, f"set_{axis}ticklabels")([labels[i] for i in idx])


@styled
def sweep_figure(result, metric: str, *, title: str | None = None, log: bool = True) -> Figure:
    """A line figure (one axis) or heat maps (two axes, one panel per controller) of `metric`.

    `result` is a `jf.sweep` result with `sample="grid"` and one or two axes (a random or
    Sobol sample of two axes is drawn as a scatter). `log`: colour / y on a log10 scale.
    """
    axes = result.axes
    if len(axes) not in (1, 2):
        raise ValueError(f"sweep_figure draws 1 or 2 axes, the sweep has {len(axes)}")
    cols = result.columns
    title = title or f"{metric} sweep"
    if len(axes) == 1:
        return _line_figure(result, metric, title, log)
    ctrls = result.controllers
    ncols = len(ctrls) if len(ctrls) <= 2 else 2
    nrows = math.ceil(len(ctrls) / ncols)
    fig = new_figure(3.6 * ncols + 0.6, 3.0 * nrows + 0.3)
    panels = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for extra in panels[len(ctrls) :]:
        extra.set_visible(False)
    panels = panels[: len(ctrls)]
    finite = cols[metric][np.isfinite(cols[metric])]
    positive = finite[finite > 0]
    use_log = log and positive.size > 0
    if finite.size:
        lo, hi = (positive.min(), positive.max()) if use_log else (finite.min(), finite.max())
    else:
        lo, hi = 0.0, 1.0
    vmin, vmax = (np.log10(lo), np.log10(hi)) if use_log else (lo, hi)
    image = None
    for ax, name in zip(panels, ctrls, strict=True):
        rows = cols["controller"] == name
        status = cols["status"][rows]
        value = cols[metric][rows].astype(float)
        shown = np.where(np.isfinite(value), value, np.nan)
        if use_log:
            with np.errstate(divide="ignore", invalid="ignore"):
                shown = np.log10(shown)
        if result.sample == "grid":
            shape = [len(a.values) for a in axes]
            grid = shown.reshape(shape)
            image = ax.imshow(
                grid.T,
                origin="lower",
                aspect="auto",
                vmin=vmin,
                vmax=vmax,
                cmap="viridis",
                interpolation="nearest",
            )
            ii, jj = np.unravel_index(np.arange(rows.sum()), shape)
            _ticks(ax, _labels(axes[0].values), "x")
            _ticks(ax, _labels(axes[1].values), "y")
            ax.grid(False)
        else:
            ii = cols[axes[0].name][rows].astype(float)
            jj = cols[axes[1].name][rows].astype(float)
            image = ax.scatter(ii, jj, c=shown, vmin=vmin, vmax=vmax, cmap="viridis", s=12)
            for a, setter in ((axes[0], ax.set_xscale), (axes[1], ax.set_yscale)):
                if a.scale == "log":
                    setter("log")
        div, bad = status == "diverged", status == "unstable"
        if div.any():
            ax.scatter(ii[div], jj[div], label="diverged", **DIVERGED)
        if bad.any():
            ax.scatter(ii[bad], jj[bad], label="unstable integration", **UNSTABLE)
        if div.any() or bad.any():
            ax.legend(loc="upper right", framealpha=0.8)
        ax.set_xlabel(axes[0].name)
        ax.set_ylabel(axes[1].name)
        ax.set_title(name)
    if image is not None:
        label = f"log10 {metric}" if use_log else metric
        fig.colorbar(image, ax=list(panels), label=label, shrink=0.9)
    fig.suptitle(title)
    return fig


def _line_figure(result, metric: str, title: str, log: bool) -> Figure:
    axis = result.axes[0]
    cols = result.columns
    fig = new_figure(5.0, 3.2)
    ax = fig.subplots()
    categorical = not axis.numeric or (axis.static and axis.field == "substeps")
    for name in result.controllers:
        rows = cols["controller"] == name
        x = np.arange(rows.sum()) if categorical else cols[axis.name][rows].astype(float)
        y = cols[metric][rows].astype(float)
        order = np.argsort(x, kind="stable")
        x, y, status = x[order], y[order], cols["status"][rows][order]
        ax.plot(
            x,
            np.where(np.isfinite(y), y, np.nan),
            marker=".",
            label=name,
            color=controller_color(name),
        )
        top = (
            np.nanmax(np.where(np.isfinite(cols[metric]), cols[metric], np.nan))
            if np.isfinite(cols[metric]).any()
            else 1.0
        )
        for kind, style in (("diverged", DIVERGED), ("unstable", UNSTABLE)):
            mask = status == kind
            if mask.any():
                ax.scatter(x[mask], np.full(mask.sum(), top), label=f"{name}: {kind}", **style)
    if categorical:
        _ticks(ax, _labels(axis.values), "x")
    elif axis.scale == "log":
        ax.set_xscale("log")
    finite = cols[metric][np.isfinite(cols[metric])]
    if log and finite.size and np.all(finite > 0):
        ax.set_yscale("log")
    ax.set_xlabel(axis.name)
    ax.set_ylabel(metric)
    ax.set_title(title)
    ax.legend()
    return fig


def plot_tornado(report, path: str | os.PathLike, **kwargs) -> str:
    """Write `tornado_figure(report, **kwargs)` to `path`; returns the path."""
    return save_figure(tornado_figure(report, **kwargs), path)


@styled
def tornado_figure(report, *, top: int = 12, title: str | None = None) -> Figure:
    """Horizontal bars of the elasticities `(p / J) dJ/dp` (a 1 % change of the parameter
    changes the metric by that many %), largest first; untrustworthy estimates are hatched.

    `report`: a `jf.sensitivity` result (`names`, `elasticity`, `trusted`, `metric`).
    """
    names = list(report.names)
    value = np.asarray(report.elasticity, dtype=float)
    trusted = np.asarray(report.trusted, dtype=bool)
    order = np.argsort(-np.where(np.isfinite(value), np.abs(value), -1.0))[:top][::-1]
    fig = new_figure(5.2, 0.3 * len(order) + 1.2)
    ax = fig.subplots()
    for y, i in enumerate(order):
        v = value[i] if np.isfinite(value[i]) else 0.0
        ax.barh(
            y,
            v,
            color="#1f77b4" if v >= 0 else "#d62728",
            hatch=None if trusted[i] else "///",
            edgecolor="black",
            linewidth=0.5,
        )
    ax.set_yticks(range(len(order)))
    ax.set_yticklabels([names[i] + ("" if trusted[i] else " (?)") for i in order])
    ax.axvline(0.0, color="black", linewidth=0.8)
    ax.set_xlabel(f"elasticity of {report.metric}: % change per 1 % of the parameter")
    ax.set_title(title or f"sensitivity of {report.metric} ({report.controller})")
    return fig
