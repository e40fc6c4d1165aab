"""The result of `jf.tune`: the gains, their costs, what each stage did, and how to save it.

res = jf.tune(problem, key=key)
res.gains                      # the controller's gains NamedTuple
res.cost.train, res.cost.holdout, res.cost.holdout_se
res.stages["refine"].message   # what refinement did and why
res.save("out/")               # the files `jaxfinger tune` writes
res                            # in Jupyter: the summary table
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

from .fitness import Evaluator
from .space import SearchSpace

__all__ = ["Costs", "TuneResult"]


class Costs(NamedTuple):
    """Aggregate costs (floats) of a tuning result.

    Training costs come from one compiled program in the working dtype, so they compare to the
    last bit; `train_x64` is the result's training cost evaluated alone in float64; `holdout`
    is on held-out noise seeds never used in tuning (NaN without them), `holdout_se` its
    standard error (NaN with fewer than 2 seeds).
    """

    train: float  # the result's training cost
    train_x64: float  # the same, alone in float64
    holdout: float  # on the held-out seeds
    holdout_se: float  # its standard error
    start: float  # training cost of the start (base) gains
    table1: float  # training cost of the controller's default gains (Table 1)
    pso: float  # training cost of the PSO optimum (NaN without a PSO stage)


@dataclasses.dataclass(frozen=True, eq=False)
class TuneResult:
    """Result of `jf.tune`.

    Attributes:
      gains: the controller's gains NamedTuple (the result).
      cost: its `Costs` (training, float64, held out, start, Table 1, PSO).
      stages: `{name: StageReport}` in the order run: what each stage did and why.
      problem: the `jf.Problem` tuned.
      training: the fitness bound to the training batch (`evaluate`, `cost_of`, `batch`).
      selected: which candidate `gains` is ("pso", "particle i", "start", "refined", a stage).
      per_scenario_cost: (B,) training costs of `gains`.
      holdout: `{"table1"|"start"|"pso"|"finalist"|...|"final": {"cost", "se"}}` or None.
      on_face: `{gain: "lower"|"upper"}` tuned gains on a face of the box (the box stopped it).
      settings: everything needed to replay the run (JSON-ready).
      fingerprint: `{component: digest}` stored in the checkpoints.
      n_training, n_holdout: scenarios in the training and held-out batches.
      wall_s: seconds `tune` took.
    """

    gains: Any
    cost: Costs
    stages: dict
    problem: Any
    training: Evaluator
    selected: str
    per_scenario_cost: np.ndarray
    holdout: dict | None
    on_face: dict | None
    settings: dict
    fingerprint: dict | None
    n_training: int
    n_holdout: int
    wall_s: float = float("nan")

    @property
    def space(self) -> SearchSpace:
        return self.training.space

    @property
    def pso_result(self):
        """The PSO stage's `jf.pso.PSOResult` (None without one)."""
        return self._raw("pso")

    @property
    def refine_result(self):
        """The Refine stage's `jf.refine.RefineResult` (None without one)."""
        return self._raw("refine")

    @property
    def finalists(self) -> tuple:
        """`({"label", "x", "cost_x64"}, ...)`: the PSO candidates judged in float64."""
        report = self.stages.get("pso")
        return () if report is None else tuple(report.details.get("finalists", ()))

    def _raw(self, name):
        report = self.stages.get(name)
        return None if report is None else report.result

    # The flat names of the former keyword `tune` (kept: `cost` itself is now `Costs`).
    cost_pso = property(lambda self: self.cost.pso)
    cost_x64 = property(lambda self: self.cost.train_x64)
    cost_holdout = property(lambda self: self.cost.holdout)
    cost_holdout_se = property(lambda self: self.cost.holdout_se)
    cost_start = property(lambda self: self.cost.start)
    cost_default_gains = property(lambda self: self.cost.table1)

    def summary(self) -> str:
        """A short Markdown report: costs, gains, and one line per stage."""
        from . import result_files

        return result_files.short_summary(self)

    def _repr_markdown_(self) -> str:
        return self.summary()

    def __repr__(self) -> str:
        c = self.cost
        return (
            f"TuneResult({self.problem.describe()}; result {self.selected}; training cost "
            f"{c.train:.6g}, held out {c.holdout:.6g} ± {c.holdout_se:.2g}; stages "
            f"{list(self.stages)})"
        )

    def save(
        self, out, *, provenance: dict | None = None, t_start: float | None = None, reference=None
    ) -> list:
        """Write the result set of `jaxfinger tune` into the folder `out`.

        Files: `best_gains.json`, `history.csv`/`history.npz` (PSO), `refine_history.csv`,
        `fig05_pso_fitness.png`, `fig06_pso_parameters.png`, `refinement.png`, `summary.md`,
        `tune_provenance.json`, each written atomically.

        Args:
          out: the folder (created if absent).
          provenance: extra JSON-ready entries of the provenance record (the CLI's arguments).
          t_start: `time.perf_counter()` when the caller started (for the total wall time).
          reference: `{gain: value}` drawn as reference lines in fig. 6 (e.g. the paper's).

        Returns:
          The names written, relative to `out`.
        """
        from . import result_files

        return result_files.save(
            self, out, provenance=provenance, t_start=t_start, reference=reference
        )
