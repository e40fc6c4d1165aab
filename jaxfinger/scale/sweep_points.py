"""One sweep point's data and the compiled program it runs.

    plant_i = concrete(plant, {"tendon_stiffness": column}, i)   # the swept fields of point i
    programs, row_program, substeps, stable = static_groups(pts, axes, plant, scen, config, n)

`static_groups` resolves each distinct (static values, true plant) of a sweep once: with
`substeps` automatic every point gets its own count (its nominal and true plant's, as
`SimConfig.resolve_for` resolves a single evaluation), and points of one resolved configuration
share a program; with `substeps` given, a point it integrates unstably is marked (-1) with the
least stable count. `with_point` sets one swept value inside the compiled program.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import numpy as np

from ..dynamics import models, stability, tendons
from ..dynamics import plants as plants_mod
from ..dynamics.checks import UnstableError
from ..sim.config import SimConfig

__all__ = ["cast", "concrete", "resolve_point", "set_path", "stable_substeps", "static_groups",
           "with_point"]  # fmt: skip


def set_path(tree, path: Sequence[str], value):
    head, *rest = path
    if not rest:
        return tree._replace(**{head: value})
    return tree._replace(**{head: set_path(getattr(tree, head), rest, value)})


def cast(base, dtype):
    """`base` (a NamedTuple pytree) as NumPy leaves of `dtype` (integer leaves keep theirs)."""

    def leaf(x):
        x = np.asarray(x)
        return x if x.dtype.kind in "ui" else x.astype(dtype)

    return jax.tree.map(leaf, base)


def with_point(base, path: Sequence[str], value):
    """`base` with the field at `path` set to the scalar `value`, broadcast over its shape
    (over the joints); traceable, so it runs inside the vmapped program."""
    old = base
    for p in path:
        old = getattr(old, p)
    new = jax.numpy.broadcast_to(jax.numpy.asarray(value, old.dtype), old.shape)
    return set_path(base, path, new)


def concrete(base, values: dict, row: int):
    """`base` with the swept fields of one point (numbers broadcast over joints)."""
    out = base
    for path, column in values.items():
        old = out
        for p in path.split("."):
            old = getattr(old, p)
        new = np.broadcast_to(np.asarray(column[row], np.asarray(old).dtype), np.shape(old))
        out = set_path(out, path.split("."), jax.numpy.asarray(new))
    return out


def resolve_point(cfg: SimConfig, point_plants, axes, pts, row) -> SimConfig:
    """`cfg.resolve(*point_plants)`; a refusal other than instability names the point."""
    try:
        return cfg.resolve(*point_plants)
    except UnstableError:
        raise
    except ValueError as err:
        at = ", ".join(f"{a.name}={pts[a.name][row]}" for a in axes)
        raise ValueError(f"the point {at}: {' '.join(str(err).split())}") from None


def stable_substeps(cfg: SimConfig, plant) -> int:
    """A substep count that integrates `plant` stably (tendon plants: the recommended one,
    not searched down to the least)."""
    if models.is_tendon(plant):
        return tendons.recommended_substeps(plant, cfg.dt, cfg.integrator)
    rigid = cfg.model == "rigid" or (cfg.model == "auto" and plants_mod.is_rigid(plant))
    least = cfg.substeps or 1
    return stability.minimum_stable_substeps(plant, cfg.dt, cfg.integrator, rigid, least)


def static_groups(pts, axes, plant, scenario, config, n_points):
    """Resolve each distinct (static values, true plant) once.

    Returns `(programs, row_program, substeps, stable)`: the distinct resolved configs, the
    per-point index into them (-1: unstable), the substeps per point (used, or asked for an
    unstable point) and the stable substep count of each unstable point (0 elsewhere).
    """
    static = [a for a in axes if a.static]
    plant_axes = {
        models.field_path(plant, a.field): pts[a.name] for a in axes if a.group == "plant"
    }
    scale = pts.get("scenario.inertia_scale")
    scale = np.full(n_points, float(np.asarray(scenario.inertia_scale))) if scale is None else scale
    static_keys = list(zip(*(pts[a.name] for a in static), strict=True)) if static else None
    plant_cols = [*plant_axes.values(), scale]
    plant_keys = list(zip(*(np.asarray(c, float).tolist() for c in plant_cols), strict=True))
    keys = plant_keys if static_keys is None else list(zip(static_keys, plant_keys, strict=True))
    first: dict = {}  # key -> first row with it
    for row, key in enumerate(keys):
        first.setdefault(key, row)
    resolved_of: dict = {}  # key -> (asked config, resolved config | None, stable substeps)
    for key, row in first.items():
        cfg = config.replace(**{a.field: pts[a.name][row] for a in static}) if static else config
        # The point's nominal plant and, at an inertia scale other than 1, its true plant, as
        # `SimConfig.resolve_for` resolves a single evaluation of the point.
        point_plant = concrete(plant, plant_axes, row)
        point_plants = [point_plant]
        if scale[row] != 1.0:
            point_plants.append(models.scale_inertia(point_plant, scale[row]))
        try:
            resolved_of[key] = (cfg, resolve_point(cfg, point_plants, axes, pts, row), 0)
        except UnstableError:  # any other ValueError is the user's: raised, naming the point
            n = max(stable_substeps(cfg, p) for p in point_plants)
            resolved_of[key] = (cfg, None, n)
    # Automatic substeps: each point at its own count, as `jf.simulate` and `jf.make_cost` run
    # it; points with the same count share one program.
    programs, program_of = [], {}
    for key, (cfg, resolved, n) in resolved_of.items():
        if resolved is None:
            program_of[key] = (-1, cfg.substeps, n)
            continue
        if resolved not in programs:
            programs.append(resolved)
        program_of[key] = (programs.index(resolved), resolved.substeps, 0)
    table = np.asarray([program_of[key] for key in keys], dtype=np.int64).reshape(-1, 3)
    return programs, table[:, 0], table[:, 1], table[:, 2]
