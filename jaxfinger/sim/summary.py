"""Per-rollout summaries without the trajectory: the cost integrals plus peaks and divergence.

    s = summary_terms(plant, ctrl, gains, scenario, resolved_config)     # pure, vmap-able
    metric_values(s, ("paper", "mse", "peak_torque"), n_joints=1)        # {name: ()}

The same scan as the cost path (`jaxfinger.sim.cost.cost_terms`, the same `CostTerms.add`; the
tests check that the objectives agree to 1e-12), accumulating in addition the peak `|tau|`, the
peak `|e|` over the window and the time the rollout diverged. A sweep
(`jf.sweep`) evaluates it for every point.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..controllers.base import Controller
from ..dynamics.plants import Plant
from .config import SimConfig
from .metrics import window_mask
from .objective import KINDS, CostTerms, Objective
from .scan import closed_loop
from .scenarios import Scenario

__all__ = ["METRICS", "Summary", "metric_values", "summary_terms"]

#: Metrics a summary gives: the objective kinds, `effort` (integral |tau|, N m s),
#: `peak_torque` (max |tau|, N m) and `max_error` (max |e|, rad), all over the window.
METRICS = (*KINDS, "effort", "peak_torque", "max_error")


class Summary(NamedTuple):
    """What one rollout is summarised by."""

    terms: CostTerms  # the cost integrals (jf.Objective turns them into a scalar)
    peak_torque: jax.Array  # () N m, max over the window and joints of |tau|
    max_error: jax.Array  # () rad, max over the window and joints of |q_ref - q|
    t_diverged: jax.Array  # () s, when the rollout diverged (inf if it did not)


def summary_terms(
    plant: Plant,
    controller: Controller,
    gains,
    scenario: Scenario,
    config: SimConfig,
    window=(0.0, None),
) -> Summary:
    """Scan the closed loop over `config` (resolved) and summarise it over `window` (pure).

    Out-of-range gains (`controller.valid`) are reported as diverged at `t = 0` (every metric
    `inf`), as in `jaxfinger.sim.cost.cost_terms`.
    """
    gains, valid = controller.guard(gains)
    carry0, body, dtype = closed_loop(plant, controller, gains, scenario, config)
    zero = jnp.zeros((), dtype)

    def summary_body(carry, k):
        sim_carry, terms, peak, max_e = carry
        sim_carry, rec = body(sim_carry, k)
        inside = window_mask(rec.t, *window)
        e = rec.ref[0] - rec.state.q
        terms = terms.add(rec.t, e, rec.tau, inside * config.dt, sim_carry.diverged)
        peak = jnp.where(inside, jnp.maximum(peak, jnp.max(jnp.abs(rec.tau))), peak)
        max_e = jnp.where(inside, jnp.maximum(max_e, jnp.max(jnp.abs(e))), max_e)
        return (sim_carry, terms, peak, max_e), None

    steps = jnp.arange(config.n_steps, dtype=jnp.int32)
    init = (carry0, CostTerms.zeros(dtype), zero, zero)
    (sim_carry, terms, peak, max_e), _ = jax.lax.scan(summary_body, init, steps)
    terms = terms._replace(diverged=terms.diverged | ~valid)
    t_diverged = jnp.where(valid, sim_carry.t_diverged, jnp.zeros_like(sim_carry.t_diverged))
    return Summary(terms, peak, max_e, t_diverged)


def metric_values(
    summary: Summary,
    metrics: Sequence[str],
    n_joints: int,
    weights=(0.999, 0.001),
) -> dict[str, jax.Array]:
    """`{metric: value}` of a summary (any batch shape); every metric is `inf` when diverged.

    The objective kinds equal `jf.Objective(kind, weights).value(summary.terms, n_joints)`.
    """
    out = {}
    terms = summary.terms
    for name in metrics:
        if name in KINDS:
            out[name] = Objective(name, weights).value(terms, n_joints)
            continue
        value = {
            "effort": terms.effort_abs,
            "peak_torque": summary.peak_torque,
            "max_error": summary.max_error,
        }.get(name)
        if value is None:
            raise ValueError(f"unknown metric {name!r}; valid: {list(METRICS)}")
        out[name] = jnp.where(terms.diverged, jnp.inf, value)
    return out
