"""Figures of tendon-level rollouts (`jaxfinger.sim.tendon_rollout.TendonTrajectory`)."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from .style import controller_color, new_figure, styled

__all__ = ["tension_figure"]


@styled
def tension_figure(
    trajectories: Mapping[str, object],
    *,
    f_min: float,
    f_max: float,
    q_min: float | None = None,
    q_max: float | None = None,
    title: str = "",
    colors: Mapping[str, str] | None = None,
    joint: int = 0,
) -> Figure:
    """Tendon tensions (N) and the joint angle against its stops, one row per controller.

    Left: every tendon's tension `f_j(t)`, with the distribution's `[f_min, f_max]` dotted and
    the instants a tendon is slack (`f = 0`) marked below the axis. Right: `q(t)` of `joint` and
    its reference, the stops `q_min`, `q_max` (rad) dashed.

    Args:
      trajectories: label -> `TendonTrajectory` (NumPy or JAX arrays).
      f_min, f_max: tension bounds, N.
      q_min, q_max: the joint's range, rad (None: not drawn).
      title: figure title; colors: label -> colour (default: by controller name).
    """
    labels = list(trajectories)
    colors = dict(colors or {})
    fig = new_figure(9.0, 1.4 + 1.5 * len(labels))
    axes = np.atleast_2d(fig.subplots(len(labels), 2, sharex=True, squeeze=False))
    for (ax_f, ax_q), lab in zip(axes, labels, strict=True):
        tr = trajectories[lab]
        t = np.asarray(tr.t)
        color = colors.get(lab) or controller_color(lab)
        tension = np.asarray(tr.tension)
        for j in range(tension.shape[1]):
            ax_f.plot(t, tension[:, j], linewidth=0.7, color=color, alpha=1.0 - 0.5 * (j > 0),
                      linestyle="-" if j == 0 else "--", label=f"tendon {j + 1}")  # fmt: skip
        for level in (f_min, f_max):
            ax_f.axhline(level, color="0.4", linestyle=":", linewidth=0.8)
        slack = np.any(np.asarray(tr.slack), axis=1)
        if np.any(slack):
            ax_f.plot(t[slack], np.zeros(int(slack.sum())), "|", color="crimson", markersize=4,
                      label="a tendon slack")  # fmt: skip
        ax_f.set_ylabel(f"{lab}\ntension (N)")
        ax_f.legend(loc="upper right", framealpha=0.9, fontsize="small")
        ax_q.plot(t, np.asarray(tr.q_ref)[:, joint], color="0.3", linewidth=0.8, label="$q_r$")
        ax_q.plot(t, np.asarray(tr.q)[:, joint], color=color, linewidth=0.8, label="$q$")
        for stop in (q_min, q_max):
            if stop is not None:
                ax_q.axhline(stop, color="0.4", linestyle="--", linewidth=0.8)
        ax_q.set_ylabel("$q$ (rad)")
        ax_q.legend(loc="upper right", framealpha=0.9, fontsize="small")
    for ax in axes[-1]:
        ax.set_xlabel("time $t$ (s)")
    if title:
        fig.suptitle(title + " (dotted: f_min, f_max; dashed: joint stops)")
    return fig
