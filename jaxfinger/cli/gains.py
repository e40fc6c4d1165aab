"""Gains given on the command line (`--gains`): a JSON object or the path of a JSON file."""

from __future__ import annotations

import json
import os
from typing import Any

from .common import CLIError

__all__ = ["load_gains"]


def _is_numeric(value: Any) -> bool:
    """A number, or a non-empty (nested) list of numbers; booleans and null are not numbers."""
    if isinstance(value, bool) or value is None:
        return False
    if isinstance(value, int | float):
        return True
    return isinstance(value, list) and len(value) > 0 and all(_is_numeric(v) for v in value)


def load_gains(spec: str, controller, n_joints: int | None = None) -> Any:
    """Validated gains of `controller` from `--gains`: JSON overrides or a JSON file's path.

    The file may hold a flat object `{gain: value}` (as `jaxfinger tune` writes
    `best_gains.json`) or an object with a `"gains"` object (and optionally `"controller"`,
    which must then match). Values are numbers (or lists of numbers, per joint). Gains not named
    keep their defaults; `controller.gains` checks the names, the shapes (a number, or a list
    of `n_joints` numbers) and the allowed ranges.

    Raises:
      CLIError: malformed JSON, a missing file, a non-numeric value, an unknown gain name or a
        value outside the gain's allowed range.
    """
    text = spec.strip()
    if text.startswith("{"):
        source = "--gains"
    elif os.path.isfile(spec):
        source = spec
        try:
            with open(spec, encoding="utf-8") as fh:
                text = fh.read()
        except OSError as err:
            raise CLIError(f"cannot read --gains file {spec}: {err.strerror}") from None
        except UnicodeDecodeError:
            raise CLIError(
                f"--gains file {spec} is damaged or binary (not UTF-8 JSON text)"
            ) from None
    else:
        raise CLIError(f"--gains must be a JSON object or the path of a JSON file, got {spec!r}")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as err:
        raise CLIError(f"malformed JSON in {source}: {err}") from None
    if not isinstance(obj, dict):
        raise CLIError(f"{source} must hold a JSON object of gains, got {type(obj).__name__}")
    if isinstance(obj.get("gains"), dict):
        owner = obj.get("controller")
        # A variant ("ndo_nftsm_tanh") accepts the gains of its base controller ("ndo_nftsm").
        if owner is not None and not controller.name.startswith(str(owner)):
            raise CLIError(f"{source} holds gains of {owner!r}, not of {controller.name!r}")
        obj = obj["gains"]
    for name, value in obj.items():
        if not _is_numeric(value):
            raise CLIError(f"gain {name!r} in {source} must be a number, got {value!r}")
    try:
        return controller.gains(n_joints=n_joints, **obj)
    except (ValueError, TypeError) as err:
        raise CLIError(err) from None
