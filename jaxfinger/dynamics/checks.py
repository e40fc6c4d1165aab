"""Value checks of the plant models' fields: finite where the physics needs it, never NaN.

`plants.check` and `tendons.check` (the one entry every plant passes on its way to a rollout:
`SimConfig.resolve`, `tendons.resolve_config`, `jf.sweep`, tuning) call these after their shape
and sign checks, so that an `inf` or NaN is refused with one line naming the field and its
allowed range instead of simulating to plausible numbers or reaching NumPy's eigenvalue
routine (`LinAlgError: Array must not contain infs or NaNs`) in the stability analysis.

This module imports nothing of jaxfinger: the models' modules import it.
"""

from __future__ import annotations

import jax
import numpy as np

__all__ = ["UnstableError", "plant_values", "tendon_values"]


class UnstableError(ValueError):
    """The time stepping is unstable for a plant (too few substeps for its fastest mode).

    A `ValueError` like every other refusal; `jf.sweep` catches this one alone, to report the
    point "unstable" and go on, while any other `ValueError` of a point is raised.
    """


# Tendon-plant fields that `tendons.check` requires > 0 (the others are >= 0).
_TENDON_POSITIVE = ("motor_inertia", "pulley_radius", "tendon_stiffness", "motor_torque_limit")


def _concrete(value) -> bool:
    return not isinstance(value, jax.core.Tracer)


def _range(name: str, positive: tuple[str, ...]) -> str:
    if name == "gravity":
        return "a finite number (m/s^2)"
    if name == "spring_rest":
        return "a finite angle (rad)"
    if name in ("q_min", "q_max"):
        return "finite, or -inf / inf for no limit (rad), never NaN"
    return "finite and > 0" if name in positive else "finite and >= 0"


def plant_values(plant, positive: tuple[str, ...]) -> None:
    """ValueError naming the first field of a joint plant that is NaN or wrongly infinite.

    Args:
      plant: a concrete `plants.Plant` (any NamedTuple with its fields).
      positive: the fields that must be > 0 (for the message's range).

    Rules: `tendon_stiffness` is finite for every joint or `inf` for every joint (the rigid
    transmission of the `liu` preset); `q_min`/`q_max` may be infinite (no limit); every other
    field is finite.
    """
    for name, value in plant._asdict().items():
        if not _concrete(value):
            continue
        arr = np.asarray(value, dtype=float)
        if name == "tendon_stiffness":
            inf = np.isinf(arr)
            if np.any(np.isnan(arr)) or (np.any(inf) and not np.all(inf)):
                raise ValueError(
                    "plant.tendon_stiffness must be finite and > 0 for every joint, or inf for "
                    f"every joint (a rigid transmission), got {arr.tolist()}"
                )
            continue
        if name in ("q_min", "q_max"):
            bad = np.isnan(arr)
        else:
            bad = ~np.isfinite(arr)
        if np.any(bad):
            raise ValueError(f"plant.{name} must be {_range(name, positive)}, got {arr.tolist()}")


def tendon_values(tp, fields: tuple[str, ...]) -> None:
    """ValueError naming the first of `fields` of a tendon plant that is not finite.

    The tendon plant's stops act at the link's `q_min`/`q_max` and its stability is analysed
    there, so those must be finite too.
    """
    for name in fields:
        value = getattr(tp, name)
        if _concrete(value) and not np.all(np.isfinite(np.asarray(value, dtype=float))):
            sign = "> 0" if name in _TENDON_POSITIVE else ">= 0"
            raise ValueError(
                f"tendon plant {name} must be finite values {sign}, got "
                f"{np.asarray(value).tolist()}"
            )
    for name in ("q_min", "q_max"):
        value = getattr(tp.link, name)
        if _concrete(value) and not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ValueError(
                f"tendon plant link.{name} must be finite (rad: its joint stops act there), got "
                f"{np.asarray(value).tolist()}"
            )
