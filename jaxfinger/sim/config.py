"""`SimConfig`: the static configuration of a rollout, built and checked once.

    config = jf.SimConfig(t_final=2.0)              # horizon, period, substeps, integrator, model
    resolved = config.resolve(plant)                # substeps and joint model filled in, checked

A `SimConfig` is static data (hashable, compared by value): it fixes the shapes and the program
of a rollout, so one compiled program serves every gains, plant and scenario under the same
config. `resolve` fills in `substeps=None` (the recommended count) and `model="auto"`, and
checks that the integration is stable for every plant given (e.g. every true plant of a batch).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np

from ..dynamics import integrators, models, plants, stability, tendons
from ..dynamics.checks import UnstableError
from ..dynamics.plants import Plant

__all__ = ["MODELS", "SimConfig", "is_concrete"]

MODELS = ("auto", "flexible", "rigid")
_MAX_STEPS = 2**31 - 1  # the scan's step counter is int32


def is_concrete(tree) -> bool:
    """True when no leaf of `tree` is a tracer (so values can be checked on the host)."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(tree))


def _number(value) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Time stepping of one rollout (static: fixed per compilation).

    Attributes:
      t_final: horizon, s; `n_steps = round(t_final / dt)` control steps (>= 2).
      dt: control period, s (default 1 ms, the textbook norm); the torque is held over it.
      substeps: plant substeps per control period; None: `recommended_substeps` of the plant.
      integrator: `"rk4"` (default) or `"euler"` (semi-implicit).
      model: `"flexible"` (eqs. 1-2), `"rigid"` (`theta = q`), or `"auto"` (rigid when the
        tendon stiffness is infinite).
    """

    t_final: float = 6.0
    dt: float = 1e-3
    substeps: int | None = None
    integrator: str = "rk4"
    model: str = "auto"

    def __post_init__(self):
        t_final, dt = self.t_final, self.dt
        if not (_number(t_final) and math.isfinite(t_final) and t_final > 0):
            raise ValueError(f"t_final must be a finite number > 0 s, got {t_final!r}")
        if not (_number(dt) and 0 < dt <= t_final):
            raise ValueError(f"dt must be a number in (0, t_final={t_final}] s, got {dt!r}")
        object.__setattr__(self, "t_final", float(t_final))
        object.__setattr__(self, "dt", float(dt))
        n_steps = round(self.t_final / self.dt)
        if n_steps < 2:
            raise ValueError(f"t_final={t_final} s must be at least 2 control periods (dt={dt} s)")
        if n_steps > _MAX_STEPS:
            raise ValueError(
                f"t_final / dt = {n_steps} control steps exceeds the int32 step counter "
                f"({_MAX_STEPS}); shorten t_final or lengthen dt"
            )
        if self.substeps is not None:
            if not (
                isinstance(self.substeps, int | np.integer)
                and not isinstance(self.substeps, bool)
                and self.substeps >= 1
            ):
                raise ValueError(f"substeps must be an integer >= 1, got {self.substeps!r}")
            object.__setattr__(self, "substeps", int(self.substeps))
        integrators.get(self.integrator)
        if self.model not in MODELS:
            raise ValueError(f"model must be 'auto', 'flexible' or 'rigid', got {self.model!r}")

    @property
    def n_steps(self) -> int:
        """Number of control steps, `round(t_final / dt)`."""
        return int(round(self.t_final / self.dt))

    @property
    def rigid(self) -> bool:
        """True for the rigid joint model (only meaningful once resolved)."""
        return self.model == "rigid"

    @property
    def resolved(self) -> bool:
        """True when substeps and the joint model are fixed, as a rollout needs."""
        return self.substeps is not None and self.model != "auto"

    def replace(self, **changes) -> SimConfig:
        """A copy with some fields changed (checked again)."""
        return dataclasses.replace(self, **changes)

    def resolve(self, *plant_list: Plant) -> SimConfig:
        """Fill in `substeps` and `model` for these plants and check the integration is stable.

        Args:
          *plant_list: one or more concrete plants (e.g. the nominal plant and every true plant
            of a batch); the joint model comes from the first, the substep count is the largest
            recommended over all (or the given one, checked on each). Tendon plants
            (`jf.tendons.*`) resolve with `tendons.resolve_config` (`model="flexible"`).

        Returns:
          A resolved `SimConfig`.

        Raises:
          ValueError: naming the setting and a working value, e.g. when `substeps` makes the
            integration of a plant's tendon mode unstable.
        """
        if not plant_list:
            raise ValueError("resolve needs at least one plant")
        if all(models.is_tendon(p) for p in plant_list):
            return tendons.resolve_config(self, *plant_list)
        if any(not models.is_joint(p) for p in plant_list):
            raise ValueError(
                "resolve takes plants of one model: all flexible-joint (jf.plants.*) or all "
                "tendon-space (jf.tendons.*), got "
                f"{sorted({type(p).__name__ for p in plant_list})}"
            )
        first = plant_list[0]
        concrete = is_concrete(first)
        model = self.model
        if model == "auto":
            if not concrete:
                raise ValueError("model='auto' needs a concrete plant; pass 'flexible' or 'rigid'")
            model = "rigid" if plants.is_rigid(first) else "flexible"
        rigid = model == "rigid"
        substeps = self.substeps
        if substeps is None and not concrete:
            raise ValueError("substeps=None needs a concrete plant; pass substeps explicitly")
        needed = []
        for plant in plant_list:
            if not is_concrete(plant):
                continue
            plants.check(plant)
            if not rigid and plants.is_rigid(plant):
                raise ValueError("plant has infinite tendon_stiffness: use model='rigid'")
            if self.substeps is None:
                needed.append(
                    stability.recommended_substeps(plant, self.dt, self.integrator, rigid)
                )
            else:
                self._check_stable(plant, rigid)
        if substeps is None:
            substeps = max(needed)
        return dataclasses.replace(self, substeps=int(substeps), model=model)

    def resolve_for(self, plant: Plant, scenario=None) -> SimConfig:
        """`resolve` for the nominal `plant` and, for a concrete `scenario` whose
        `inertia_scale` is not 1, its true plant (`models.scale_inertia`): the plant that is
        integrated, as tuning, `simulate_batch` and `jf.sweep` resolve (a lighter true plant
        can need more substeps than the nominal one)."""
        scale = getattr(scenario, "inertia_scale", 1.0)
        if scenario is None or not is_concrete(scale):
            return self.resolve(plant)
        value = np.asarray(scale, dtype=float)
        # A scale that is 1, or not a finite positive number (the scenario's own check names
        # it, after this), adds no plant.
        if np.all(value == 1.0) or not (np.all(np.isfinite(value)) and np.all(value > 0)):
            return self.resolve(plant)
        return self.resolve(plant, models.scale_inertia(plant, scale))

    def _check_stable(self, plant: Plant, rigid: bool) -> None:
        dt, n, integrator = self.dt, self.substeps, self.integrator
        if not stability.step_is_stable(plant, dt / n, integrator, rigid):
            radius = stability.step_spectral_radius(plant, dt / n, integrator, rigid)
            needed = stability.minimum_stable_substeps(plant, dt, integrator, rigid, n)
            recommended = stability.recommended_substeps(plant, dt, integrator, rigid)
            raise UnstableError(
                f"substeps={n} (h={dt / n:.3g} s) is unstable for this plant with integrator "
                f"{integrator!r} (spectral radius {radius:.4f} > 1 of the linearised step); use "
                f"substeps >= {needed} (h <= {dt / needed:.3g} s), or the default "
                f"substeps=None ({recommended})"
            )

    def as_dict(self) -> dict:
        """The fields and `n_steps` as a JSON-ready dict (provenance)."""
        return {**dataclasses.asdict(self), "n_steps": self.n_steps}
