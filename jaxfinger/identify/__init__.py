"""System identification, `jf.identify`: fit a finger's model to recordings, with uncertainty.

    rec = jf.identify.load("run.csv")                 # or jf.Recording(t, tau, q, theta=...)
    ident = jf.identify(plant, [rec], free=("tendon_stiffness", "tendon_damping"))
    ident.plant; ident.std; ident.correlation; ident.save("ident/")
    plant = jf.plants.load("ident/plant.json")

One concept per module: `recording` (the data and its files), `response` (the open-loop
simulation of a recording), `parameters` (the free fields, their transforms, the initial
states), `lm` (Levenberg–Marquardt), `solver` (`Solver`: the Jacobian, LM rules, progress,
shooting, starts), `shooting` (multiple shooting), `multistart` (several starts, one program),
`uncertainty` (covariance, identifiability), `fit` (`identify`), `result` (`Identification`
and its files), `excitation` (a multisine to record), `draws` (plants drawn from the fit's
covariance, for robust tuning), `mujoco_recording` (a recording simulated by MuJoCo).

`jf.identify` is this module and is also callable: `jf.identify(plant, recordings, ...)` is
`jf.identify.identify(...)` (the public contract names both the function and the module's
`load`/`excitation`).
"""

from __future__ import annotations

import sys
import types

from .draws import draw_plants
from .excitation import excitation, multisine
from .fit import identify
from .lm import Options
from .mujoco_recording import mujoco_recording
from .recording import Recording, load
from .response import angles
from .result import Identification
from .solver import Solver

__all__ = [
    "Identification",
    "Options",
    "Recording",
    "Solver",
    "angles",
    "draw_plants",
    "excitation",
    "identify",
    "load",
    "multisine",
    "mujoco_recording",
]


class _CallableModule(types.ModuleType):
    """This package, callable as `identify` (so `jf.identify(...)` and `jf.identify.load`)."""

    def __call__(self, *args, **kwargs):
        return identify(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
