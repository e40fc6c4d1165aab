"""What `jf.sweep` checks before any work: its options, its size, its base data, its folder.

Every check raises a one-line `ValueError` (`TypeError` for a wrong type) naming the parameter
and its allowed range, before anything is allocated, compiled or written:

- axes and controllers (`check_axes`, `controllers_of`, `base_gains_of`): every value of an
  axis the sweep can run (a gain the controller has, inside its range; a plant or scenario
  value their checks accept; a static value its config takes), the controllers named once;
- options: `n` an integer >= 1 (random / Sobol), `seed` in `[0, 2**32)`, `resume=True` only
  with `out`, `out` a non-empty path;
- size: at most `MAX_ROWS` rows (points x controllers), counted from the axes alone;
- base data: the base plant and scenario against the base config (and every `config.dt` /
  `config.model` value of the axes): the noise hold a whole number of control periods, the
  joint model meaningful for the plant (`rigid` has no meaning for a tendon plant; `flexible`
  none for a rigid preset such as `liu`);
- folder: `out/spec.json` readable (a damaged one is named), no other command's results (the
  `manifest.json` of `tune` / `reproduce`), no `sweep.csv` / `sweep.npz` this sweep did not
  write;
- chunks: each chunk file carries a digest of the rows it holds (`rows_digest`), so a chunk
  copied over another is refused on `resume` instead of being read as the other's rows.
"""

from __future__ import annotations

import hashlib
import json
import math
import os

import numpy as np

from .. import controllers as controllers_mod
from ..controllers.base import Controller
from ..dynamics import models
from ..io import manifest
from ..sim import scenarios as scenarios_mod
from . import sweep_points

__all__ = [
    "MAX_ROWS",
    "base_gains_of",
    "check_axes",
    "check_base",
    "check_folder",
    "check_run",
    "check_size",
    "controllers_of",
    "read_spec",
    "rows_digest",
]

#: Most rows (points x controllers) a sweep runs: its columns and points stay in memory
#: (about 100 bytes a row), and more rows would run for days.
MAX_ROWS = 10_000_000

#: Files a sweep writes in `out` (beside `chunks/`).
OUTPUTS = ("sweep.csv", "sweep.npz")


def check_run(out, resume, chunk_size) -> None:
    """`out`, `resume` and `chunk_size` of a `SweepRun` (one line each)."""
    if out is not None and not str(os.fspath(out)).strip():
        raise ValueError(f"out must be a folder path (not empty), got {out!r}")
    if not isinstance(resume, bool):
        raise TypeError(f"resume must be True or False, got {resume!r}")
    if resume and out is None:
        raise ValueError("resume=True needs out (the folder of the sweep to continue)")
    if isinstance(chunk_size, bool) or not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")


def check_size(axes, sample: str, n, n_controllers: int) -> int:
    """The number of rows; ValueError, with the size it would have been, above `MAX_ROWS`."""
    if sample == "grid" or n is None:
        points = math.prod(len(a.values) for a in axes) if axes else 1
        how = " x ".join(str(len(a.values)) for a in axes) or "1"
        how = f"a grid of {how} points"
    else:
        points = int(n)
        how = f"n={points} points"
    rows = points * n_controllers
    if rows > MAX_ROWS:
        raise ValueError(
            f"the sweep would have {rows:,} rows ({how} x {n_controllers} controller(s)), more "
            f"than the {MAX_ROWS:,} allowed: use fewer points (a coarser grid, a smaller n) or "
            "several sweeps"
        )
    return rows


def _check_model(plant, model: str) -> None:
    if model == "rigid" and models.is_tendon(plant):
        raise ValueError(
            "config.model='rigid' has no meaning for a tendon plant (its tendons are elastic); "
            "valid: 'auto' or 'flexible'"
        )
    if model == "flexible" and models.is_rigid(plant):
        raise ValueError(
            "config.model='flexible' needs a finite tendon_stiffness, but this plant is rigid "
            "(tendon_stiffness = inf, e.g. the liu preset); valid: 'auto' or 'rigid'"
        )


def check_base(axes, plant, scenario, config) -> None:
    """The base plant and scenario against the base config and every config axis value.

    A field that an axis sweeps is checked by the axis (`_check_axes`), so here only the
    combinations: each `config.model` with the plant, each `dt` with each noise hold.
    """
    by_name = {a.name: a for a in axes}
    model_axis = by_name.get("config.model")
    plant_swept = {a.field for a in axes if a.group == "plant"}
    for model in model_axis.values if model_axis else (config.model,):
        where = "axis 'config.model'" if model_axis else "config.model"
        if plant_swept & {"tendon_stiffness"} and model == "flexible":
            continue  # the points' own stiffness decides; resolved per point
        try:
            _check_model(plant, model)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None
    dt_axis = by_name.get("config.dt")
    hold_axis = by_name.get("scenario.disturbance.noise_hold")
    holds = hold_axis.values if hold_axis else (None,)
    for dt in dt_axis.values if dt_axis else (config.dt,):
        for hold in holds:
            scen = scenario
            if hold is not None:
                scen = scenario._replace(disturbance=scenario.disturbance._replace(noise_hold=hold))
            try:
                scenarios_mod.check(scen, dt)
            except ValueError as err:
                if not dt_axis:  # the message names the field (and dt where it matters)
                    raise
                where = f"axis 'config.dt' value {dt:g}"
                raise ValueError(f"{where}: {' '.join(str(err).split())}") from None


def read_spec(path: str) -> dict:
    """`out/spec.json` of an earlier sweep; ValueError naming the file when it is damaged."""
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (UnicodeDecodeError, ValueError) as err:
        raise ValueError(
            f"{path} is damaged (not a sweep's spec: {type(err).__name__}); remove the folder's "
            "sweep files or choose another out"
        ) from None
    if not (isinstance(data, dict) and isinstance(data.get("fingerprint"), str)):
        raise ValueError(
            f"{path} is damaged (not a sweep's spec: no fingerprint); remove the folder's sweep "
            "files or choose another out"
        )
    return data


def check_folder(out: str, has_spec: bool) -> None:
    """Refuse a folder of another command's results, or sweep outputs without a spec."""
    if not os.path.isdir(out):
        return
    previous = manifest.read(out)
    if previous is not None and previous.get("command") != "sweep":
        raise ValueError(
            f"out={out} holds the results of `jaxfinger {previous.get('command')}` (its "
            f"{manifest.MANIFEST}); choose another folder for the sweep"
        )
    if not has_spec:
        foreign = [name for name in OUTPUTS if os.path.exists(os.path.join(out, name))]
        if foreign:
            raise ValueError(
                f"out={out} holds {foreign[0]} but no spec.json: not written by a sweep "
                "(or its spec was removed); choose another folder or remove it"
            )


def rows_digest(controller: int, program: int, rows: np.ndarray, pts: dict) -> str:
    """A digest of the rows a chunk holds: controller, program, row indices, axis values."""
    digest = hashlib.sha256()
    digest.update(f"{controller}:{program}:".encode())
    digest.update(np.asarray(rows, np.int64).tobytes())
    for name, column in sorted(pts.items()):
        values = np.asarray(column)[np.asarray(rows, np.int64)]
        digest.update(name.encode())
        digest.update(values.tobytes() if values.dtype != object else repr(list(values)).encode())
    return digest.hexdigest()[:32]


def check_axes(axes, ctrls, plant, scenario, config) -> None:
    """One-line ValueError naming the axis for a value the sweep cannot run."""
    for axis in axes:
        try:
            if axis.group == "gains":
                for ctrl in ctrls:
                    if axis.field not in ctrl.default_gains._fields:
                        raise ValueError(
                            f"{ctrl.name} has no gain {axis.field!r} (gains: "
                            f"{list(ctrl.default_gains._fields)})"
                        )
                    bound = ctrl.bounds.get(axis.field)
                    values = np.asarray(axis.values, dtype=float)
                    if bound is None or bound.contains(values):  # all at once: fast
                        continue
                    for v in axis.values:  # the first value outside, for the message
                        if not bound.contains(np.asarray(v)):
                            raise ValueError(
                                f"{v:g} is outside the allowed range {bound.describe()} of "
                                f"{ctrl.name} gain {axis.field}"
                            )
            elif axis.group == "plant":
                for v in axis.values:
                    path = models.field_path(plant, axis.field)
                    models.check(sweep_points.concrete(plant, {path: np.asarray([v])}, 0))
            elif axis.group == "scenario":
                for v in axis.values:
                    scen = sweep_points.concrete(scenario, {axis.field: np.asarray([v])}, 0)
                    scenarios_mod.check(scen, config.dt)
            elif axis.field == "dt":
                for v in axis.values:
                    config.replace(dt=v)
                    scenarios_mod.check(scenario, v)
            else:
                for v in axis.values:
                    config.replace(**{axis.field: v})
        except ValueError as err:
            raise ValueError(f"axis {axis.name!r}: {' '.join(str(err).split())}") from None


def controllers_of(controllers) -> tuple[Controller, ...]:
    if isinstance(controllers, str | Controller):
        controllers = [controllers]
    if not isinstance(controllers, list | tuple):
        raise TypeError(
            f"controllers must be a name, a Controller or a list of them, got {controllers!r}"
        )
    out = tuple(controllers_mod.as_controller(c, "each of controllers") for c in controllers)
    if not out:
        raise ValueError("controllers must name at least one controller")
    names = [c.name for c in out]
    if len(set(names)) != len(names):
        raise ValueError(f"controllers are given twice: {names}")
    return out


def base_gains_of(gains, ctrls) -> dict:
    if gains is None:
        gains = {}
    elif not isinstance(gains, dict):
        if len(ctrls) != 1:
            raise ValueError("gains for several controllers: pass {controller name: gains}")
        gains = {ctrls[0].name: gains}
    unknown = sorted(set(gains) - {c.name for c in ctrls})
    if unknown:
        raise ValueError(f"gains given for controllers not swept: {unknown}")
    out = {}
    for c in ctrls:
        g = gains.get(c.name, c.default_gains)
        out[c.name] = c.validate(c.gains(**g) if isinstance(g, dict) else g)
    return out
