"""Old keyword arguments of functions whose options became objects (deprecated, this version).

    run = _legacy.group("pso.minimize", legacy, "run", run, LoopControl, "jf.LoopControl",
                        {"progress": "progress", "checkpoint_path": "checkpoint"})
    _legacy.refuse_rest("pso.minimize", legacy)

A function takes `**legacy`, not the old keywords themselves, so its signature shows only the
new form; each group of old keywords becomes its option object with a `DeprecationWarning`
naming the new form, and any other keyword is the usual TypeError.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable


def group(
    func: str,
    legacy: dict,
    param: str,
    given,
    build: Callable,
    new_name: str,
    names: dict[str, str],
    *,
    base: dict | None = None,
):
    """The option object of the old keywords `names` (`{old: new field}`) popped from `legacy`.

    Returns `given` where none of them is in `legacy`; else `build(**base, **fields)` after a
    DeprecationWarning (stack level: the caller of `func`). TypeError when `given` (the new
    `param`) is passed too.
    """
    old = {k: legacy.pop(k) for k in list(legacy) if k in names}
    if not old:
        return given
    if given is not None:
        raise TypeError(f"{func}: pass {', '.join(old)} inside {param}={new_name}(...), not both")
    fields = ", ".join(f"{names[k]}=..." for k in old)
    warnings.warn(
        f"{func}({', '.join(f'{k}=...' for k in old)}) is deprecated; use "
        f"{func}(..., {param}={new_name}({fields}))",
        DeprecationWarning,
        stacklevel=4,
    )
    try:
        return build(**(base or {}), **{names[k]: v for k, v in old.items()})
    except (TypeError, ValueError) as err:  # name the old keywords too: the caller used them
        renamed = ", ".join(f"{k} is {v}" for k, v in names.items() if k != v)
        raise type(err)(f"{err} (old keywords: {renamed})" if renamed else str(err)) from None


def refuse_rest(func: str, legacy: dict) -> None:
    """TypeError naming the first keyword `func` does not know (none left: nothing)."""
    if legacy:
        raise TypeError(f"{func}() got an unexpected keyword argument {next(iter(legacy))!r}")
