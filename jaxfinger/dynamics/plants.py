"""The flexible-joint finger, `jf.plants`: its model and presets, and every preset by name.

One public module for what lives in three: the model (`Plant`, `PlantState`, paper eqs. 1-2:
`joint_plant`), the presets (`finger`, `finger3`, `liu`: `joint_presets`) and `get`, which
serves the presets of either model (`models.get`: `get("finger_tendon")` is a `TendonPlant`);
`to_mjcf` writes any of them as a MuJoCo model (`mjcf`).

    plant = jf.plants.finger()               # 1-joint finger-scale preset (the default)
    plant3 = jf.plants.finger3()             # 3-joint planar finger (MCP, PIP, DIP)
    tendon = jf.plants.get("finger_tendon")  # a tendon-space preset
    plant = jf.plants.load("ident/plant.json")  # a plant file (`jf.plants.save`, identify)
"""

from __future__ import annotations

from .joint_plant import (
    Plant,
    PlantState,
    acceleration,
    check,
    coriolis_matrix,
    coriolis_vector,
    energy,
    gravity_torque,
    inertia_matrix,
    is_rigid,
    n_joints,
    nominal_inertia,
    passive_link_torque,
    potential_gravity,
    rest_state,
    scale_inertia,
    tendon_torque,
)
from .joint_presets import (
    PRESETS,
    finger,
    finger3,
    liu,
)
from .mjcf import to_mjcf
from .models import TENDON_PRESETS, get
from .plant_files import load, save

__all__ = [
    "PRESETS",
    "Plant",
    "PlantState",
    "TENDON_PRESETS",
    "acceleration",
    "check",
    "coriolis_matrix",
    "coriolis_vector",
    "energy",
    "finger",
    "finger3",
    "get",
    "gravity_torque",
    "inertia_matrix",
    "is_rigid",
    "liu",
    "load",
    "n_joints",
    "nominal_inertia",
    "passive_link_torque",
    "potential_gravity",
    "rest_state",
    "save",
    "scale_inertia",
    "tendon_torque",
    "to_mjcf",
]
