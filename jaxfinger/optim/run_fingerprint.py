"""The fingerprint of a tuning run up to a stage: what its checkpoints must match to resume."""

from __future__ import annotations

from collections.abc import Mapping

from .. import controllers as controllers_lib
from ..io import fingerprint as fingerprint_lib
from .fitness import Evaluator

__all__ = ["run_fingerprint"]


def run_fingerprint(training: Evaluator, stage_settings: Mapping[str, dict]) -> dict:
    """`{component: digest}` of what defines a tuning run up to a stage (`jf.io.fingerprint`).

    Components: `plant` (nominal), `batch` (true plants and scenarios), `objective` (kind,
    weights, window, aggregate, alpha), `config` (the resolved SimConfig), `controller` (name,
    which encodes its options, default gains, bounds), `space`, `base_gains`, `version`
    (jaxfinger), and one per stage run so far (`pso`: swarm size, iterations, params, bounds,
    key, start; `refine`: steps, rate, optimizer, gradient, smoothing, validation seeds).
    """
    from .. import __version__

    fit, data = training.fitness, training.data
    ctrl = fit.controller
    parts = dict(
        plant=training.plant,
        batch=data.batch,
        objective={**fit.objective.as_dict(), "aggregate": fit.aggregate, "alpha": fit.alpha},
        config=fit.config.as_dict(),
        controller={
            "name": ctrl.name,
            "default_gains": controllers_lib.gains_to_dict(ctrl.default_gains),
            "bounds": {k: list(b) for k, b in ctrl.bounds.items()},
        },
        space=training.space.as_dict(),
        base_gains=data.base_gains,
        **stage_settings,
        version=__version__,
    )
    return fingerprint_lib.of(**parts)
