"""Robust tuning data: batches of scenario variants, and aggregates of their costs.

The cost of one gains vector is the aggregate of its costs over a batch of (true plant,
scenario) pairs (`jf.sim.batch.ScenarioBatch`), evaluated as one `jax.vmap` over the batch:
the mean, the worst case, or the conditional value at risk CVaR_alpha. The batch is data of the
objective, the same for every particle and iteration (common random numbers).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from ..dynamics.plants import Plant
from ..sim import scenarios
from ..sim.batch import ScenarioBatch, batch_size, index, stack_batch

__all__ = [
    "AGGREGATES",
    "DISTURBANCE_KINDS",
    "aggregate_costs",
    "cvar_weights",
    "describe_batch",
    "robust_batch",
]

AGGREGATES = ("mean", "worst", "cvar")


def _step_value_default(plant: Plant) -> float:
    # A step of 1/9 of the torque limit: the paper's -5 N m exceeds the finger's 0.9 N m limit
    # (ASSUMPTION: a finger-scale analogue of Fig. 8).
    return -float(np.min(np.asarray(plant.torque_limit))) / 9.0


DISTURBANCE_KINDS = ("noise", "step", "sine")


def robust_batch(
    plant: Plant,
    n_noise_seeds: int = 4,
    inertia: Sequence[float] = (0.8, 1.0, 1.2),
    *,
    tendon_stiffness: Sequence[float] = (1.0,),
    disturbances: Sequence[str] = ("noise",),
    seed: int = 0,
    variance: float = 0.01,
    hold: float = 0.1,
    step_value: float | None = None,
    sine_amplitude: float = 0.05,
    initial_error: float = 0.0,
    plants: Sequence[Plant] | None = None,
) -> ScenarioBatch:
    """The standard robust-tuning batch: the product of plants, inertias, stiffnesses, kinds and
    seeds.

    Every scenario tracks `sin(t)` under the Table 3 Gaussian torque noise (variance `variance`
    N^2 m^2 held `hold` s) plus, by kind: `"noise"` nothing else, `"step"` a constant
    `step_value` N m (default: -torque_limit / 9, a finger-scale analogue of Fig. 8's -5 N m,
    ASSUMPTION), `"sine"` `sine_amplitude sin(t)` N m (Fig. 9). Noise seed `i` uses key
    `PRNGKey(seed + i)` in every variant (common random numbers across variants as well).

    Args:
      plant: the nominal plant (its `jbar` stays the controllers' model).
      n_noise_seeds: noise realisations per variant (>= 1).
      inertia: true/nominal inertia scales (Table 2: 0.8, 1.0, 1.2).
      tendon_stiffness: scales of the true tendon stiffness Ks (a batch of plants).
      disturbances: kinds from `DISTURBANCE_KINDS`.
      seed: first noise seed.
      variance, hold: the Gaussian noise (N^2 m^2, s).
      step_value: N m, the `"step"` kind's constant.
      sine_amplitude: N m, the `"sine"` kind's amplitude.
      initial_error: rad, `e(0)` of every scenario (0: start on the reference, as Table 3).
      plants: true plants, each scaled by every inertia and stiffness (default `(plant,)`), e.g.
        `jf.identify.draw_plants(ident, key, n)`: plants drawn from an identification's
        uncertainty. `plant` stays the controllers' nominal model.

    Returns:
      A `ScenarioBatch` of `len(plants) * len(inertia) * len(tendon_stiffness) *
      len(disturbances) * n_noise_seeds` scenarios, ordered with the seed varying fastest.
    """
    if not (isinstance(n_noise_seeds, int) and n_noise_seeds >= 1):
        raise ValueError(f"n_noise_seeds must be an integer >= 1, got {n_noise_seeds!r}")
    for name, values in (("inertia", inertia), ("tendon_stiffness", tendon_stiffness)):
        if len(values) == 0 or any(not (float(v) > 0 and math.isfinite(float(v))) for v in values):
            raise ValueError(f"{name} scales must be a non-empty list of numbers > 0, got {values}")
    unknown = [d for d in disturbances if d not in DISTURBANCE_KINDS]
    if unknown or not disturbances:
        raise ValueError(f"unknown disturbance kind(s) {unknown}; valid: {list(DISTURBANCE_KINDS)}")
    step_value = _step_value_default(plant) if step_value is None else float(step_value)
    noise = scenarios.gaussian(variance, hold=hold)
    extra = {
        "noise": scenarios.no_disturbance(),
        "step": scenarios.constant(step_value),
        "sine": scenarios.sinusoid(sine_amplitude),
    }
    plants = (plant,) if plants is None else tuple(plants)
    if not plants:
        raise ValueError("plants must be None or a non-empty list of plants")
    plant_list, scenario_list = [], []
    for base, j_scale in ((b, j) for b in plants for j in inertia):
        for k_scale in tendon_stiffness:
            true_plant = base._replace(tendon_stiffness=base.tendon_stiffness * float(k_scale))
            for kind in disturbances:
                dist = scenarios.combine(noise, extra[kind])
                for i in range(n_noise_seeds):
                    plant_list.append(true_plant)
                    scenario_list.append(
                        scenarios.scenario(
                            scenarios.sine(),
                            dist,
                            initial_error=initial_error,
                            inertia_scale=float(j_scale),
                            seed=seed + i,
                        )
                    )
    return stack_batch(plant_list, scenario_list)


def describe_batch(plant: Plant, batch: ScenarioBatch) -> list[str]:
    """One human-readable label per scenario of a batch (from the data itself)."""
    labels = []
    ks0 = np.asarray(plant.tendon_stiffness)
    for i in range(batch_size(batch)):
        p, s = index(batch.plant, i), index(batch.scenario, i)
        d = s.disturbance
        parts = [f"J x{float(s.inertia_scale):g}"]
        ks = np.asarray(p.tendon_stiffness)
        if np.all(np.isfinite(ks0)) and not np.allclose(ks, ks0):
            parts.append(f"Ks x{float(np.mean(ks / ks0)):.3g}")
        if np.any(np.asarray(d.constant)):
            parts.append(f"step {float(np.max(d.constant)):.3g} N m")
        if np.any(np.asarray(d.sine_amplitude)):
            parts.append(f"sine {float(np.max(d.sine_amplitude)):.3g} N m")
        if np.any(np.asarray(d.noise_std)):
            key = np.asarray(s.key).ravel().tolist()
            parts.append(f"noise var {float(np.max(d.noise_std)) ** 2:.3g} key {key}")
        if np.any(np.asarray(s.initial_error)):
            parts.append(f"e0 {float(np.max(s.initial_error)):.3g} rad")
        labels.append(", ".join(parts))
    return labels


def aggregate_costs(costs, aggregate: str = "mean", alpha: float = 0.2):
    """Aggregate per-scenario costs (..., B) over the last axis.

    `"mean"`; `"worst"` (max); `"cvar"`: CVaR_alpha, the mean of the worst `alpha` fraction of
    the B equally likely scenarios (Rockafellar & Uryasev 2000): with `m = alpha B`, the
    `floor(m)` largest costs get weight `1/m` and the next one the remaining `(m - floor(m))/m`.
    So `alpha = 1` is the mean and `alpha <= 1/B` the worst case. NaN costs count as `inf`
    (a failed rollout is never a good one).

    Args:
      costs: (..., B) per-scenario costs.
      aggregate: one of `AGGREGATES`.
      alpha: tail fraction in (0, 1] for `"cvar"`.

    Returns:
      (...) aggregate.
    """
    if aggregate not in AGGREGATES:
        raise ValueError(f"unknown aggregate {aggregate!r}; valid: {list(AGGREGATES)}")
    costs = jnp.asarray(costs)
    costs = jnp.where(jnp.isnan(costs), jnp.inf, costs)
    if aggregate == "mean":
        return jnp.mean(costs, axis=-1)
    if aggregate == "worst":
        return jnp.max(costs, axis=-1)
    weights = cvar_weights(costs.shape[-1], alpha)
    tail = -jnp.sort(-costs, axis=-1)[..., : weights.shape[0]]  # descending, worst first
    return jnp.sum(tail * jnp.asarray(weights, costs.dtype), axis=-1)


def cvar_weights(n: int, alpha: float) -> np.ndarray:
    """Weights (k,) of the k worst of `n` equally likely costs in CVaR_alpha (all > 0, sum 1)."""
    if not (isinstance(alpha, int | float) and 0 < alpha <= 1):
        raise ValueError(f"alpha must be a number in (0, 1], got {alpha!r}")
    m = max(alpha * n, 1.0)  # below one scenario CVaR is the worst case
    full = int(math.floor(m + 1e-9))
    frac = m - full
    weights = [1.0 / m] * full
    if frac > 1e-9:
        weights.append(frac / m)
    return np.asarray(weights)
