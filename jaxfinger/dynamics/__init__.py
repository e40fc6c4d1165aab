"""Dynamics: the finger plants, fixed-step integrators, and the stability of the time stepping.

joint_plant       the flexible-joint model (`Plant`, paper eqs. 1-2); joint_presets its presets
tendon_plant      the tendon-space model (`TendonPlant`); tendon_presets, tendon_stability
models            the registry: every model's common functions and every preset by name, the
                  only place that dispatches on a plant's type
plants, tendons   the public modules `jf.plants` and `jf.tendons` (model, presets, `get`)
integrators, stability, limits, contact, distribution
"""

from . import integrators, plants, stability
from .plants import Plant, PlantState

__all__ = ["Plant", "PlantState", "integrators", "plants", "stability"]
