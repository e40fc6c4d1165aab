"""Figures of a control analysis (matplotlib only, no computation): Bode of the loop broken at
the actuator and the closed-loop pole map, from `jaxfinger.sim.margins.analyse`.

    res = jaxfinger.sim.margins.analyse(plant, "ndo_pid", at=0.3)
    fig = bode_figure(res)        # |L| (dB) and arg L (deg) against w, crossovers marked
    fig = pole_figure(res)        # discrete poles and the unit circle
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from .style import new_figure, save_figure, styled

__all__ = ["bode_figure", "plot_bode", "plot_poles", "pole_figure"]


@styled
def bode_figure(analysis, title: str | None = None) -> Figure:
    """`|l_i|` in dB and `arg l_i` in degrees of each joint's loop against frequency (rad/s),
    the gain crossover (PM) and phase crossover (GM) marked."""
    fig = new_figure(6.0, 4.5)
    mag, phase = fig.subplots(2, 1, sharex=True)
    w = analysis.freq
    for i in range(analysis.loop_gain.shape[1]):
        loop = analysis.loop_gain[:, i]
        label = f"joint {i}" if analysis.loop_gain.shape[1] > 1 else "L"
        mag.semilogx(w, 20 * np.log10(np.abs(loop)), label=label)
        phase.semilogx(w, np.degrees(np.unwrap(np.angle(loop))), label=label)
        for freq in (analysis.phase_margin_freq[i], analysis.gain_margin_freq[i]):
            if np.isfinite(freq):
                mag.axvline(freq, color="0.6", lw=0.8, ls=":")
                phase.axvline(freq, color="0.6", lw=0.8, ls=":")
    mag.axhline(0.0, color="0.3", lw=0.8)
    for level in (-180.0, 180.0):
        phase.axhline(level, color="0.3", lw=0.8)
    mag.set_ylabel("|L| (dB)")
    phase.set_ylabel("arg L (deg)")
    phase.set_xlabel("frequency (rad/s)")
    mag.set_title(
        title
        or f"loop at the actuator: GM {20 * np.log10(analysis.gain_margin[0]):.1f} dB, "
        f"PM {analysis.phase_margin[0]:.1f} deg, Ms {analysis.ms:.2f}"
    )
    mag.legend(loc="best")
    return fig


@styled
def pole_figure(analysis, title: str | None = None) -> Figure:
    """The discrete closed-loop poles in the z-plane with the unit circle."""
    fig = new_figure(4.5, 4.5)
    ax = fig.subplots()
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(np.cos(t), np.sin(t), color="0.5", lw=0.8)
    ax.plot(analysis.poles.real, analysis.poles.imag, "x", ms=7)
    ax.set_aspect("equal")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(title or f"closed-loop poles: max |z| = {analysis.spectral_radius:.6f}")
    return fig


def plot_bode(analysis, path: str | os.PathLike, **kwargs) -> str:
    """Write `bode_figure(analysis, **kwargs)` to `path`; returns the path."""
    return save_figure(bode_figure(analysis, **kwargs), path)


def plot_poles(analysis, path: str | os.PathLike, **kwargs) -> str:
    """Write `pole_figure(analysis, **kwargs)` to `path`; returns the path."""
    return save_figure(pole_figure(analysis, **kwargs), path)
