"""The registry of plant models and presets: what every plant model offers, whichever it is
(the flexible-joint `plants.Plant`, paper eqs. 1-2, or the tendon-space `tendons.TendonPlant`),
and every preset by name. The only place that dispatches on a plant's type.

Code that takes "a plant" (the closed loop, costs, tuning, sweeps, the paper's experiments)
calls these functions rather than one model's module, so both models work everywhere. The
dispatch is on the Python type (static), never on traced values.

    models.get("finger_tendon")         # a preset of either model by name (= jf.plants.get)
    models.is_plant(x)                  # either model
    models.is_joint(x), is_tendon(x)    # which model
    models.n_joints(plant)              # n, from the shapes
    models.scale_inertia(plant, 1.2)    # the true plant of Table 2's +20 % inertia
    models.with_nominal(plant, jbar)    # the controllers' nominal inertia replaced
    models.check(plant)                 # ValueError naming the first bad parameter
    models.field_path(tp, "mass")       # "link.mass": where a parameter lives in the pytree
    models.as_plant("finger")           # a plant, or the preset a name gives
"""

from __future__ import annotations

import jax.numpy as jnp

from . import joint_plant, joint_presets, tendon_plant, tendon_presets
from .joint_plant import Plant
from .tendon_plant import TendonPlant

__all__ = [
    "JOINT_PRESETS",
    "PLANT_TYPES",
    "TENDON_PRESETS",
    "as_plant",
    "check",
    "field_path",
    "field_names",
    "get",
    "is_joint",
    "is_plant",
    "is_rigid",
    "is_tendon",
    "n_joints",
    "scale_inertia",
    "with_nominal",
]

#: The plant models, for `isinstance` checks.
PLANT_TYPES = (Plant, TendonPlant)


def is_plant(x) -> bool:
    """Whether `x` is a plant of either model (not a list of them: both are NamedTuples)."""
    return isinstance(x, PLANT_TYPES)


def is_joint(plant) -> bool:
    """Whether `plant` is a flexible-joint `Plant` (`jf.plants.*`)."""
    return isinstance(plant, Plant)


def is_tendon(plant) -> bool:
    """Whether `plant` is a tendon-space `TendonPlant`."""
    return isinstance(plant, TendonPlant)


def n_joints(plant) -> int:
    """Number of joints `n` (static: read from the shapes)."""
    return joint_plant.n_joints(plant.link if is_tendon(plant) else plant)


def scale_inertia(plant, factor):
    """The true plant with every inertia (links, load, rotors) scaled by `factor`; `jbar` kept."""
    if is_tendon(plant):
        return tendon_plant.scale_inertia(plant, factor)
    return joint_plant.scale_inertia(plant, factor)


def with_nominal(plant, jbar):
    """The plant with the controllers' nominal inertia `jbar` (n,) kg m^2 (or batched) replaced."""
    jbar = jnp.asarray(jbar)
    if is_tendon(plant):
        return plant._replace(link=plant.link._replace(jbar=jbar))
    return plant._replace(jbar=jbar)


def is_rigid(plant) -> bool:
    """Whether a concrete plant has a rigid transmission (a tendon plant never has)."""
    return False if is_tendon(plant) else joint_plant.is_rigid(plant)


def check(plant):
    """Validate a concrete plant of either model; ValueError names the first bad parameter."""
    if is_tendon(plant):
        return tendon_plant.check(plant)
    if not isinstance(plant, Plant):
        raise TypeError(f"expected a Plant or a TendonPlant, got {type(plant).__name__}")
    return joint_plant.check(plant)


def field_names(plant) -> tuple[str, ...]:
    """The physical parameters of `plant` by name (a tendon plant's own, then its links')."""
    if is_tendon(plant):
        own = tuple(f for f in TendonPlant._fields if f not in ("link", "contact"))
        return own + tuple(f for f in Plant._fields if f not in own)
    return Plant._fields


def field_path(plant, field: str) -> str:
    """The dotted path of parameter `field` in `plant`'s pytree, e.g. `"link.mass"`.

    A tendon plant's own fields (`tendon_stiffness` in N/m, `pretension`, ...) shadow its links'
    fields of the same name; every other link field (`mass`, `q_max`, ...) lives under `link`.
    """
    if field not in field_names(plant):
        raise ValueError(
            f"{type(plant).__name__} has no parameter {field!r}; valid: {list(field_names(plant))}"
        )
    if is_tendon(plant) and field not in TendonPlant._fields:
        return f"link.{field}"
    return field


# ---------------------------------------------------------------------------------------------
# Presets of either model, by name.

#: The flexible-joint presets (`jf.plants.PRESETS`): name -> function returning a `Plant`.
JOINT_PRESETS = joint_presets.PRESETS
#: The tendon-space presets (`jf.tendons.PRESETS`), also served by `get`.
TENDON_PRESETS = tuple(tendon_presets.PRESETS)


def get(name: str) -> Plant:
    """A preset by name: one of `JOINT_PRESETS`, or of `TENDON_PRESETS` (a `TendonPlant`)."""
    if name in TENDON_PRESETS:
        return tendon_presets.get(name)
    if name not in JOINT_PRESETS:
        valid = sorted(JOINT_PRESETS) + list(TENDON_PRESETS)
        raise ValueError(f"unknown plant {name!r}; valid names: {valid}")
    return JOINT_PRESETS[name]()


def as_plant(plant, name: str = "plant"):
    """`plant` itself, or the preset it names (`"finger"`, `"finger_tendon"`, ...).

    Raises:
      TypeError: naming `name` and what was expected, for anything else (e.g. a controller
        passed where the plant goes).
      ValueError: an unknown preset name (the valid names listed).
    """
    if isinstance(plant, str):
        return get(plant)
    if not is_plant(plant):
        raise TypeError(
            f"{name} must be a Plant, a TendonPlant or a preset name "
            f"({sorted(JOINT_PRESETS) + list(TENDON_PRESETS)}), got "
            f"{type(plant).__name__}"
        )
    return plant
