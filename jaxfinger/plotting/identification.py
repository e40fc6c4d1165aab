"""Figure of an identification (matplotlib only, no computation): measured against fitted.

    fig = fit_figure(recordings, ident)            # `jf.identify` result and its recordings
    plot_fit(recordings, ident, "ident/fit.png")

One column per recording, two rows per measured signal (`q`, and `theta` when recorded): the
measured angles (points) with the identified response (lines), and below them the residuals
(fitted minus measured, mrad), so a model error shows as structure in the residuals.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from matplotlib.figure import Figure

from .style import FALLBACK_COLORS, new_figure, save_figure, styled

__all__ = ["fit_figure", "plot_fit"]


def plot_fit(recordings: Sequence, ident, path: str | os.PathLike) -> str:
    """Write `fit_figure(recordings, ident)` to `path`; returns the path."""
    return save_figure(fit_figure(recordings, ident), path)


@styled
def fit_figure(recordings: Sequence, ident) -> Figure:
    """Measured (points) and fitted (lines) angles of each recording, with the residuals.

    Args:
      recordings: the `Recording`s the fit used (their `t` and `signals()`).
      ident: the `Identification` (its `fitted` responses, in the same order).
    """
    signals = list(recordings[0].signals())
    cols = len(recordings)
    fig = new_figure(4.5 * cols, 2.6 * len(signals) * 2)
    axes = fig.subplots(2 * len(signals), cols, squeeze=False, sharex="col")
    for c, (rec, fitted) in enumerate(zip(recordings, ident.fitted, strict=True)):
        for s, sig in enumerate(signals):
            top, bottom = axes[2 * s, c], axes[2 * s + 1, c]
            measured = rec.signals()[sig]
            for j in range(measured.shape[1]):
                color = FALLBACK_COLORS[j % len(FALLBACK_COLORS)]
                top.plot(rec.t, measured[:, j], ".", ms=1.5, color=color, alpha=0.5)
                top.plot(rec.t, fitted[sig][:, j], "-", lw=1.0, color=color, label=f"{sig}_{j}")
                bottom.plot(rec.t, 1e3 * (fitted[sig][:, j] - measured[:, j]), lw=0.6, color=color)
            top.set_ylabel(f"{sig} (rad)")
            bottom.set_ylabel(f"{sig} residual (mrad)")
            top.set_title(f"{rec.name}: measured (points), identified (lines)", fontsize=8)
            top.legend(fontsize=7, loc="upper right")
        axes[-1, c].set_xlabel("t (s)")
    return fig
