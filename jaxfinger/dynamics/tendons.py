"""The tendon-space finger, `jf.tendons`: its model, its stability and its presets.

One public module for what lives in three: the model (`TendonPlant`, `TendonState`, tension,
dynamics, checks: `tendon_plant`), the linearisations and the substep rule
(`tendon_stability`) and the presets (`finger_tendon`, `finger3_tendon`: `tendon_presets`).
The equations are in `tendon_plant`'s docstring.
"""

from __future__ import annotations

from .models import is_tendon as is_tendon_plant
from .tendon_plant import (
    TendonPlant,
    TendonState,
    acceleration,
    check,
    distribute,
    energy,
    motor_command,
    n_tendons,
    one_sided,
    reflected_motor_inertia,
    rest_state,
    scale_inertia,
    stop_torque,
    stretch,
    tension,
)
from .tendon_presets import (
    PRESETS,
    finger3_tendon,
    finger_tendon,
    get,
)
from .tendon_stability import (
    plant_eigenvalues,
    recommended_substeps,
    resolve_config,
)

__all__ = [
    "PRESETS",
    "TendonPlant",
    "TendonState",
    "acceleration",
    "check",
    "distribute",
    "energy",
    "finger3_tendon",
    "finger_tendon",
    "get",
    "is_tendon_plant",
    "motor_command",
    "n_tendons",
    "one_sided",
    "plant_eigenvalues",
    "recommended_substeps",
    "reflected_motor_inertia",
    "resolve_config",
    "rest_state",
    "scale_inertia",
    "stop_torque",
    "stretch",
    "tension",
]
