"""Simulation: configuration, scenarios and batches, the closed-loop scan, metrics, costs."""

from . import batch, config, cost, metrics, objective, rollout, scan, scenarios, trajectory
from .batch import ScenarioBatch
from .config import SimConfig
from .cost import BoundCost, make_cost
from .objective import Objective
from .rollout import run, simulate, simulate_batch
from .scenarios import Scenario
from .trajectory import Trajectory

__all__ = [
    "BoundCost",
    "Objective",
    "Scenario",
    "ScenarioBatch",
    "SimConfig",
    "Trajectory",
    "batch",
    "config",
    "cost",
    "make_cost",
    "metrics",
    "objective",
    "rollout",
    "run",
    "scan",
    "scenarios",
    "simulate",
    "simulate_batch",
    "trajectory",
]
