"""Controllers: a registry of `Controller`s (pure `init`/`step` over a gains pytree).

ctrl = jf.controllers.get("ndo_nftsm")            # also ndo_erlsmc, na_smc, ndo_pid
ctrl = jf.controllers.get("ndo_nftsm", surface="tanh")   # the paper's literal eq. (16)
ctrl = jf.controllers.get("na_smc", adaptation="multiply")
"""

from __future__ import annotations

import functools

from . import na_smc, ndo_erlsmc, ndo_nftsm, ndo_pid
from .base import (
    Bound,
    Controller,
    ControlOutput,
    Nominal,
    Observation,
    SearchRange,
    gains_from_dict,
    gains_to_dict,
)
from .na_smc import NASMCGains
from .ndo_erlsmc import ERLSMCGains
from .ndo_nftsm import NFTSMGains
from .ndo_pid import PIDGains

_FACTORIES = {
    "ndo_nftsm": ndo_nftsm.make,
    "ndo_erlsmc": ndo_erlsmc.make,
    "na_smc": na_smc.make,
    "ndo_pid": ndo_pid.make,
}

# The four controllers the paper compares, in its order (Table 3).
PAPER_CONTROLLERS = ("ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid")
NAMES = tuple(_FACTORIES)


@functools.cache
def get(name: str, **options) -> Controller:
    """The controller `name` (same object for the same options, so jit caches hit).

    Options: `surface="sig"|"tanh"` for `ndo_nftsm`; `adaptation="divide"|"multiply"` for
    `na_smc`.
    """
    if name not in _FACTORIES:
        raise ValueError(f"unknown controller {name!r}; valid names: {list(_FACTORIES)}")
    try:
        return _FACTORIES[name](**options)
    except TypeError as err:
        raise ValueError(f"invalid options {options} for controller {name!r}: {err}") from None


def as_controller(controller, name: str = "controller") -> Controller:
    """`controller` itself, or the registry's controller of that name (`"ndo_nftsm"`).

    Raises:
      TypeError: naming `name` and what was expected, for anything else (e.g. a plant passed
        where the controller goes).
      ValueError: an unknown controller name (the valid names listed).
    """
    if isinstance(controller, str):
        return get(controller)
    if not isinstance(controller, Controller):
        raise TypeError(
            f"{name} must be a Controller or a registry name ({list(_FACTORIES)}), got "
            f"{type(controller).__name__}"
        )
    return controller


__all__ = [
    "as_controller",
    "Bound",
    "ControlOutput",
    "Controller",
    "ERLSMCGains",
    "NAMES",
    "NASMCGains",
    "NFTSMGains",
    "Nominal",
    "Observation",
    "PAPER_CONTROLLERS",
    "PIDGains",
    "SearchRange",
    "gains_from_dict",
    "gains_to_dict",
    "get",
]
