"""Planning and batched execution: experiments -> unique runs -> one compiled call per controller.

`plan` expands experiments into `Run`s (without duplicates), `execute` simulates all runs of one
controller in ONE compiled, `jax.vmap`-ed call (`jaxfinger.sim.rollout.simulate_batch`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..dynamics.plants import Plant
from ..sim import rollout
from ..sim.rollout import Trajectory
from .specs import ControllerSpec, Experiment, Run


def experiment_runs(exp: Experiment, seeds: Sequence[int]) -> list[Run]:
    """All runs an experiment needs (the first seed only unless `exp.seeded`)."""
    use = tuple(seeds) if exp.seeded else tuple(seeds[:1])
    return [
        Run(c, s, float(f), int(k))
        for c in exp.controllers
        for s in exp.scenarios
        for f in exp.inertia_scales
        for k in use
    ]


def plan(exps: Sequence[Experiment], seeds: Sequence[int]) -> dict[ControllerSpec, list[Run]]:
    """Unique runs of all experiments, grouped by controller (one compiled call each)."""
    groups: dict[ControllerSpec, list[Run]] = {}
    for exp in exps:
        for run in experiment_runs(exp, seeds):
            group = groups.setdefault(run.controller, [])
            if run not in group:
                group.append(run)
    return groups


def unbatch(batch: Trajectory) -> list[Trajectory]:
    """Split a batched `Trajectory` (or `TendonTrajectory`) into NumPy ones, one per element."""
    arrays = [np.asarray(x) for x in batch]
    return [type(batch)(*[a[i] for a in arrays]) for i in range(arrays[0].shape[0])]


def execute(
    plant: Plant,
    groups: Mapping[ControllerSpec, Sequence[Run]],
    cfg: rollout.SimConfig,
    *,
    gains: Mapping[ControllerSpec, Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[Run, Trajectory], dict[str, float]]:
    """Simulate every run, one compiled call per controller.

    Args:
      plant: nominal plant.
      groups: runs by controller, from `plan`.
      cfg: from `jaxfinger.sim.rollout.simulation_config`.
      gains: gains pytree per controller; a controller not in it runs its Table 1 gains.
      log: where the progress lines go (none if None).

    Returns:
      `(trajectories by run, wall time per controller in s)`.
    """
    gains = {} if gains is None else gains
    out: dict[Run, Trajectory] = {}
    times: dict[str, float] = {}
    for i, (spec, runs) in enumerate(groups.items()):
        t0 = time.perf_counter()
        ctrl = spec.build()
        scens = [r.scenario.build(plant, seed=r.seed, inertia_scale=r.inertia_scale) for r in runs]
        batch = rollout.simulate_batch(plant, ctrl, gains.get(spec, ctrl.default_gains), scens, cfg)
        for run, traj in zip(runs, unbatch(batch), strict=True):
            out[run] = traj
        times[f"simulate {spec.label}"] = elapsed = time.perf_counter() - t0
        if log is not None:
            log(
                f"[{i + 1}/{len(groups)}] simulate {spec.label}: {len(runs)} rollouts in one "
                f"compiled call, {elapsed:.1f} s"
            )
    return out, times
