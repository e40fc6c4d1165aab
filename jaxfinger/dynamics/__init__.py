"""Dynamics: the finger plants, fixed-step integrators, and the stability of the time stepping."""

from . import integrators, plants, stability
from .plants import Plant, PlantState

__all__ = ["Plant", "PlantState", "integrators", "plants", "stability"]
