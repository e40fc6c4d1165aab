"""Publication-quality figures of trajectories (matplotlib only; no computation here).

Every function returns a `matplotlib.figure.Figure` in the house style (`style`); a notebook
displays it, `style.save_figure` writes it atomically as a 200 dpi PNG. Controllers keep one
colour everywhere (`style.CONTROLLER_COLORS`); axes carry SI units.

Whatever needs computing (metrics, smoothed signals, chattering indices) is computed by the
caller (e.g. `jaxfinger.paper.report`) and passed in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from ..sim.rollout import Trajectory
from .style import REFERENCE_STYLE, controller_color, new_figure, styled

__all__ = [
    "disturbance_figure",
    "torque_figure",
    "tracking_figure",
    "trajectory_figure",
]


def _colors(labels: Sequence[str], colors: Mapping[str, str] | None) -> dict[str, str]:
    colors = dict(colors or {})
    return {lab: colors.get(lab, controller_color(lab)) for lab in labels}


def _joint_suffix(traj: Trajectory, joint: int) -> str:
    return "" if np.shape(traj.q)[-1] == 1 else f"_{joint + 1}"


def _reference_symbol(sub: str) -> str:
    """`$q_r$`, or `$q_{r,1}$` for joint 1 of several (`q_r_1` is a double subscript)."""
    return f"$q_{{r{sub.replace('_', ',')}}}$"


@styled
def tracking_figure(
    trajectories: Mapping[str, Trajectory],
    *,
    title: str = "",
    colors: Mapping[str, str] | None = None,
    joint: int = 0,
    inset_window: tuple[float, float] | None = (0.0, 0.5),
    inset_loc: str = "upper right",
) -> Figure:
    """Paper Fig. 7: `q_r` and `q` of several controllers, a zoomed inset, and `|e|` (log).

    Args:
      trajectories: label -> `Trajectory` (the reference is taken from the first one).
      title: figure title.
      colors: label -> colour (default `controller_color(label)`).
      joint: which joint to draw.
      inset_window: `(t0, t1)` s of the zoomed inset, or None for no inset.
      inset_loc: `"upper right"`, `"lower right"`, `"upper left"` or `"lower left"`.
    """
    labels = list(trajectories)
    col = _colors(labels, colors)
    first = trajectories[labels[0]]
    sub = _joint_suffix(first, joint)
    fig = new_figure(8.0, 5.6)
    ax, ax_e = fig.subplots(2, 1, sharex=True, height_ratios=(2.0, 1.2))
    ax.plot(
        first.t,
        first.q_ref[:, joint],
        label=f"reference {_reference_symbol(sub)}",
        **REFERENCE_STYLE,
    )
    for lab in labels:
        tr = trajectories[lab]
        ax.plot(tr.t, tr.q[:, joint], color=col[lab], linewidth=1.1, label=lab)
        ax_e.semilogy(tr.t, np.abs(tr.e[:, joint]) + 1e-12, color=col[lab], linewidth=0.8)
    ax.set_ylabel(f"joint angle $q{sub}$ (rad)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    if title:
        ax.set_title(title)
    ax_e.set_xlabel("time $t$ (s)")
    ax_e.set_ylabel(r"$|e| = |q_r - q|$ (rad)")
    ax_e.set_ylim(1e-5, 2.0)
    ax_e.set_xlim(float(first.t[0]), float(first.t[-1]))
    if inset_window is not None:
        t0, t1 = inset_window
        vert, horiz = inset_loc.split()
        x0 = 0.56 if horiz == "right" else 0.06
        y0 = 0.52 if vert == "upper" else 0.08
        ins = ax.inset_axes([x0, y0, 0.4, 0.42])
        t = np.asarray(first.t)
        sel = (t >= t0) & (t <= t1)
        ins.plot(t[sel], first.q_ref[sel, joint], **REFERENCE_STYLE)
        for lab in labels:
            tr = trajectories[lab]
            ins.plot(tr.t[sel], tr.q[sel, joint], color=col[lab], linewidth=1.0)
        ins.set_xlim(t0, t1)
        ins.set_title(f"first {t1 - t0:g} s", fontsize=8)
        ins.tick_params(labelsize=7)
        ins.grid(True, alpha=0.3)
        ax.axvspan(t0, t1, color="0.9", zorder=0, label="_zoomed window")
    return fig


@styled
def disturbance_figure(
    traj: Trajectory,
    *,
    title: str = "",
    label: str = "NDO-NFTSM",
    color: str | None = None,
    joint: int = 0,
    smoothed: Mapping[str, np.ndarray] | None = None,
    caption: str | None = None,
) -> Figure:
    """Paper Figs. 8-10: tracking, error, and the observer's `d_hat` over the true `d`.

    Args:
      traj: one trajectory.
      title: figure title.
      label: controller label.
      color: its colour.
      joint: which joint to draw.
      smoothed: optional label -> (N, n) arrays drawn in the disturbance panel (e.g. moving
        averages of `d` and `d_hat` computed by the caller); the first is drawn black, the
        second in the controller colour.
      caption: optional text under the figure (e.g. how the disturbance was scaled).
    """
    color = color or controller_color(label)
    sub = _joint_suffix(traj, joint)
    fig = new_figure(8.0, 6.6)
    ax_q, ax_e, ax_d = fig.subplots(3, 1, sharex=True, height_ratios=(1.3, 1.0, 1.5))
    ax_q.plot(
        traj.t, traj.q_ref[:, joint], label=f"reference {_reference_symbol(sub)}", **REFERENCE_STYLE
    )
    ax_q.plot(traj.t, traj.q[:, joint], color=color, linewidth=1.1, label=label)
    ax_q.set_ylabel(f"$q{sub}$ (rad)")
    ax_q.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    ax_e.plot(traj.t, 1e3 * np.asarray(traj.e)[:, joint], color=color, linewidth=0.9)
    ax_e.set_ylabel(r"$e = q_r - q$ (mrad)")
    ax_d.plot(
        traj.t,
        traj.d[:, joint],
        color="0.75",
        linewidth=0.5,
        label="true lumped $d$\n(eq. 4)",
    )
    ax_d.plot(
        traj.t, traj.d_hat[:, joint], color=color, alpha=0.35, linewidth=0.5, label=r"$\hat d$"
    )
    for i, (lab, arr) in enumerate((smoothed or {}).items()):
        ax_d.plot(
            traj.t,
            np.asarray(arr)[:, joint],
            color="black" if i == 0 else color,
            linewidth=1.4 if i == 0 else 1.2,
            linestyle="-" if i == 0 else "--",
            label=lab,
        )
    ax_d.plot(
        traj.t,
        np.asarray(traj.tau_d)[:, 0, joint],
        color="#ff7f0e",
        linewidth=1.0,
        linestyle=":",
        label=r"external $\tau_d$",
    )
    ax_d.set_ylabel("disturbance (N m)")
    ax_d.set_xlabel("time $t$ (s)")
    ax_d.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9)
    ax_d.set_xlim(float(traj.t[0]), float(traj.t[-1]))
    if title:
        ax_q.set_title(title)
    if caption:
        fig.supxlabel(caption, fontsize=8, wrap=True)
    return fig


@styled
def torque_figure(
    trajectories: Mapping[str, Trajectory],
    *,
    title: str = "",
    colors: Mapping[str, str] | None = None,
    legend_suffix: Mapping[str, str] | None = None,
    limit: float | None = None,
    joint: int = 0,
) -> Figure:
    """Paper Fig. 11: one torque panel per controller (shared axes), limits dotted.

    Args:
      trajectories: label -> `Trajectory`.
      title: figure title.
      colors: label -> colour.
      legend_suffix: label -> text appended to its legend entry (e.g. the chattering index).
      limit: actuator torque limit, N m (drawn as dotted lines), or None.
      joint: which joint to draw.
    """
    labels = list(trajectories)
    col = _colors(labels, colors)
    suffix = dict(legend_suffix or {})
    fig = new_figure(7.0, 1.5 + 1.35 * len(labels))
    axes = np.atleast_1d(fig.subplots(len(labels), 1, sharex=True, sharey=True))
    sub = _joint_suffix(trajectories[labels[0]], joint)
    for ax, lab in zip(axes, labels, strict=True):
        tr = trajectories[lab]
        text = f"{lab}: {suffix[lab]}" if lab in suffix else lab
        ax.plot(tr.t, tr.tau[:, joint], color=col[lab], linewidth=0.6, label=text)
        if limit is not None:
            for sgn in (-1, 1):
                ax.axhline(sgn * limit, color="0.4", linestyle=":", linewidth=0.8)
        ax.set_ylabel(rf"$\tau{sub}$ (N m)")
        ax.legend(loc="upper right", framealpha=0.9)
    axes[-1].set_xlabel("time $t$ (s)")
    first = trajectories[labels[0]]
    axes[-1].set_xlim(float(first.t[0]), float(first.t[-1]))
    if title:
        axes[0].set_title(title + ("" if limit is None else f" (dotted: ±{limit:g} N m limit)"))
    return fig


@styled
def trajectory_figure(traj: Trajectory, *, title: str = "", label: str = "", color=None) -> Figure:
    """Overview of one rollout (the `jaxfinger simulate --plot` figure): q, e, tau, d."""
    color = color or controller_color(label or "x")
    n = np.shape(traj.q)[-1]
    fig = new_figure(7.0, 7.0)
    ax_q, ax_e, ax_t, ax_d = fig.subplots(4, 1, sharex=True)
    for j in range(n):
        sub = "" if n == 1 else f"_{j + 1}"
        alpha = 1.0 if j == 0 else 0.7
        ax_q.plot(traj.t, traj.q_ref[:, j], **REFERENCE_STYLE, alpha=alpha)
        ax_q.plot(traj.t, traj.q[:, j], color=color, alpha=alpha, linewidth=1.0, label=f"$q{sub}$")
        ax_e.plot(traj.t, np.asarray(traj.e)[:, j], color=color, alpha=alpha, linewidth=0.8)
        ax_t.plot(traj.t, traj.tau[:, j], color=color, alpha=alpha, linewidth=0.6)
        ax_d.plot(traj.t, traj.d[:, j], color="0.7", linewidth=0.5)
        ax_d.plot(traj.t, traj.d_hat[:, j], color=color, alpha=alpha, linewidth=0.8)
    ax_q.set_ylabel("$q$, $q_r$ (rad)")
    ax_e.set_ylabel("$e$ (rad)")
    ax_t.set_ylabel(r"$\tau$ (N m)")
    ax_d.set_ylabel(r"$d$ (grey), $\hat d$ (N m)")
    ax_d.set_xlabel("time $t$ (s)")
    ax_d.set_xlim(float(traj.t[0]), float(traj.t[-1]))
    if title:
        ax_q.set_title(title)
    return fig
