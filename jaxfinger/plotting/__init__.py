"""Figures (matplotlib only, no computation): trajectories, and tuning histories.

Importing this package imports matplotlib (with the Agg backend when no display is set); the rest
of jaxfinger never does.
"""

from .trajectories import (
    controller_color,
    disturbance_figure,
    pso_fitness_figure,
    pso_parameters_figure,
    save_figure,
    torque_figure,
    tracking_figure,
    trajectory_figure,
)
from .tuning import (
    fitness_figure,
    parameters_figure,
    plot_fitness,
    plot_parameters,
    plot_refinement,
    refinement_figure,
)

__all__ = [
    "controller_color",
    "disturbance_figure",
    "fitness_figure",
    "parameters_figure",
    "plot_fitness",
    "plot_parameters",
    "plot_refinement",
    "pso_fitness_figure",
    "pso_parameters_figure",
    "refinement_figure",
    "save_figure",
    "torque_figure",
    "tracking_figure",
    "trajectory_figure",
]
