"""Figures (matplotlib only, no computation): the house style, trajectories, tuning histories.

Importing this package imports matplotlib; the rest of jaxfinger never does.
"""

from .control import bode_figure, plot_bode, plot_poles, pole_figure
from .identification import fit_figure, plot_fit
from .maps import plot_sweep, plot_tornado, sweep_figure, tornado_figure
from .style import CONTROLLER_COLORS, DPI, controller_color, save_figure
from .tendons import tension_figure
from .trajectories import disturbance_figure, torque_figure, tracking_figure, trajectory_figure
from .tuning import (
    fitness_figure,
    parameters_figure,
    plot_fitness,
    plot_parameters,
    plot_refinement,
    refinement_figure,
)

__all__ = [
    "CONTROLLER_COLORS",
    "DPI",
    "bode_figure",
    "controller_color",
    "disturbance_figure",
    "fit_figure",
    "fitness_figure",
    "parameters_figure",
    "plot_bode",
    "plot_fitness",
    "plot_fit",
    "plot_parameters",
    "plot_poles",
    "plot_refinement",
    "plot_sweep",
    "plot_tornado",
    "pole_figure",
    "refinement_figure",
    "save_figure",
    "sweep_figure",
    "tension_figure",
    "torque_figure",
    "tornado_figure",
    "tracking_figure",
    "trajectory_figure",
]
