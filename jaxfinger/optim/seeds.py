"""The three disjoint noise-key streams of a tuning run: training, validation, held out.

    jf.Seeds()                                   # 8 training, validation when refining, 16 held out
    jf.Seeds(train=8, validation=8, holdout=16)
    jf.Seeds.single()                            # the paper's single-realisation tuning

A single noisy `Scenario` is expanded to `train` realisations (seed 0 is the scenario itself);
validation and held-out realisations come from their own key streams (`jf.optim.holdout`),
checked disjoint from the training keys. A list of scenarios or a `ScenarioBatch` is its own
training batch (`train` must then be None).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import holdout as holdout_lib

__all__ = ["DEFAULT_HOLDOUT", "DEFAULT_TRAIN", "DEFAULT_VALIDATION", "MAX_SEEDS", "Seeds"]

#: Training realisations of a single noisy Scenario. Measured (docs/tuning.md): 8 seeds cost
#: about 3-4x the wall time of one on 2 CPU cores and remove most single-seed overfitting.
DEFAULT_TRAIN = 8
#: Validation realisations on which refinement accepts its iterate (when refining a noisy problem).
DEFAULT_VALIDATION = 8
#: Held-out realisations (never used in tuning) on which every result is reported.
DEFAULT_HOLDOUT = 16


#: The most realisations one stream may hold: each is a scenario built on the host and a
#: rollout per evaluation (100,000 x a 6 s rollout is hours of work per PSO iteration).
MAX_SEEDS = 100_000


def _count(name: str, value, minimum: int, allow_none: bool) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not (
        isinstance(value, int | np.integer) and minimum <= value <= MAX_SEEDS
    ):
        none = "None or " if allow_none else ""
        raise ValueError(
            f"Seeds: {name} must be {none}an integer in [{minimum}, {MAX_SEEDS}], got {value!r}"
        )


@dataclasses.dataclass(frozen=True)
class Seeds:
    """How many noise realisations each stream holds.

    Attributes:
      train: training realisations of a single noisy Scenario (None: `DEFAULT_TRAIN` = 8; a
        list or `ScenarioBatch` is used as given and needs None).
      validation: realisations on which refinement accepts its iterate (None: 8 when a `Refine`
        stage runs on a noisy problem, else 0: judged on the training batch).
      holdout: held-out realisations for the report (0: none).
    """

    train: int | None = None
    validation: int | None = None
    holdout: int = DEFAULT_HOLDOUT

    def __post_init__(self):
        _count("train", self.train, 1, True)
        _count("validation", self.validation, 0, True)
        _count("holdout", self.holdout, 0, False)

    @classmethod
    def single(cls, holdout: int = DEFAULT_HOLDOUT) -> Seeds:
        """The paper's tuning on the scenario's one realisation (no validation stream)."""
        return cls(train=1, validation=0, holdout=holdout)

    def batches(self, plant, scenario, *, refining: bool):
        """`(train, validation | None, holdout | None)` batches, checked disjoint.

        Without noise every realisation gives the same rollout: one copy is the whole stream.
        """
        from ..sim.scenarios import Scenario

        train_n = self.train
        if isinstance(scenario, Scenario) and train_n is None:
            train_n = DEFAULT_TRAIN
        train = holdout_lib.training_batch(plant, scenario, train_n)
        noisy = bool(holdout_lib.has_noise(train).any())
        n_val = self.validation_count(noisy, refining)
        val = (
            holdout_lib.stream_batch(plant, scenario, n_val if noisy else 1, "validation")
            if n_val > 0 and refining
            else None
        )
        hold = (
            holdout_lib.stream_batch(plant, scenario, self.holdout if noisy else 1, "holdout")
            if self.holdout > 0
            else None
        )
        holdout_lib.check_disjoint(training=train, validation=val, holdout=hold)
        return train, val, hold

    def validation_count(self, noisy: bool, refining: bool) -> int:
        """The validation realisations asked for (before a noiseless problem makes them one)."""
        if self.validation is not None:
            return int(self.validation)
        return DEFAULT_VALIDATION if (refining and noisy) else 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)
