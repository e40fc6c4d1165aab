"""The house style of every figure: controller colours, rc settings, new figures, saving.

Figures are built with `matplotlib.figure.Figure` directly (no pyplot, so no global figure
manager: no leaks in long runs, no GUI backend needed) and written atomically by `save_figure`.
"""

from __future__ import annotations

import functools
import os

from matplotlib.figure import Figure

from ..io import files

DPI = 200
# One colour per controller (matplotlib's tab10, colour-blind safe ordering); variants are a
# darker shade of their base controller.
CONTROLLER_COLORS = {
    "ndo_nftsm": "#d62728",
    "ndo_nftsm_tanh": "#8c1515",
    "ndo_erlsmc": "#1f77b4",
    "na_smc": "#2ca02c",
    "na_smc_multiply": "#165016",
    "ndo_pid": "#9467bd",
}
# Colours of anything else (other controllers, one panel per tuned gain), in order.
FALLBACK_COLORS = ("#ff7f0e", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2}
RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
}


def controller_color(name: str) -> str:
    """The colour of a controller by registry name (`"ndo_nftsm"`) or label (`"NDO-NFTSM"`)."""
    key = name.lower().replace("-", "_").replace(" ", "_")
    if key in CONTROLLER_COLORS:
        return CONTROLLER_COLORS[key]
    return FALLBACK_COLORS[sum(map(ord, key)) % len(FALLBACK_COLORS)]


def styled(fn):
    """Decorator: build the figure under the house rc settings (read when artists are created)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import matplotlib as mpl

        with mpl.rc_context(RC):
            return fn(*args, **kwargs)

    return wrapper


def new_figure(width: float, height: float) -> Figure:
    """An empty figure of `width` x `height` inches with the constrained layout."""
    return Figure(figsize=(width, height), layout="constrained")


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = DPI) -> str:
    """Write `fig` to `path` (PNG unless the suffix says otherwise) atomically, `dpi` dpi."""
    path = os.fspath(path)
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=os.path.splitext(path)[1][1:] or "png")
    return path
