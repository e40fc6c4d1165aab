"""The PSO-tuned NDO-NFTSM rows of Tables 2 and 3 (run only after the PSO experiment).

`add_tuned_rows` simulates the PSO-best gains on the Table 2 and Table 3 scenarios over the
tables' seeds (`TUNED_EXPERIMENTS`, one compiled call) and adds them to those tables as
`pso_tuned_*` columns, beside the Table 1 gains.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..controllers.base import gains_to_dict
from ..dynamics.plants import Plant
from ..sim import rollout
from ..sim.rollout import Trajectory
from .analysis import Results, analyse_table2_rows, analyse_table3
from .formatting import Table, fmt
from .pso import PSOOutcome
from .run import execute, plan
from .specs import (
    NFTSM,
    NFTSM_PSO,
    TABLE2,
    TABLE3,
    TABLE3_PSO,
    TUNED_EXPERIMENTS,
    Run,
    Settings,
    seeds_of,
)

# Columns the tuned rows add to the Table 2 and Table 3 CSVs (only when PSO ran); a column
# rather than a row keeps `table2_inertia.csv` at one row per inertia and
# `table3_controllers.csv` at one row per Table 1 controller.
PSO_PREFIX = "pso_tuned_"
TABLE2_PSO_COLUMNS = ("mse_mean", "mse_std", "mae_mean", "mae_std", "n_diverged")
TABLE3_PSO_COLUMNS = (*TABLE2_PSO_COLUMNS[:4], "chattering_index_mean_Nm", "n_diverged")


def tuned_gains(pso: PSOOutcome):
    """NDO-NFTSM gains with the PSO-best values, the others at Table 1 (validated)."""
    return NFTSM.build().gains(**pso.best_gains)


def evaluate_tuned(
    plant: Plant,
    s: Settings,
    cfg: rollout.SimConfig,
    pso: PSOOutcome,
    *,
    log: Callable[[str], None] | None = None,
) -> tuple[dict[Run, Trajectory], dict[str, float]]:
    """Run the PSO-best NDO-NFTSM on the Table 2 and Table 3 scenarios over the tables' seeds.

    All runs of `TUNED_EXPERIMENTS` (the Table 2 scenario at every inertia scale, then the
    Table 3 scenario, every seed of `s`) go through `execute` as one compiled, vmapped batch.

    Args:
      plant: the nominal plant of the reproduction.
      s: its settings (seeds and horizon as for Tables 2 and 3).
      cfg: its `SimConfig` (the one Tables 2 and 3 ran with).
      pso: the PSO outcome whose `best_gains` are evaluated.
      log: where the progress lines go.

    Returns:
      `(trajectories by run, wall time in s)`, the runs keyed with `NFTSM_PSO`.
    """
    groups = plan(TUNED_EXPERIMENTS, seeds_of(s))
    return execute(plant, groups, cfg, gains={NFTSM_PSO: tuned_gains(pso)}, log=log)


def _with_columns(table: Table, values: Mapping[Any, Mapping[str, Any]], key, names) -> Table:
    """`table` with `PSO_PREFIX` columns `names`, filled from `values[key(row)]` (else "")."""
    columns = (*table.columns, *(PSO_PREFIX + n for n in names))
    rows = tuple(
        row | {PSO_PREFIX + n: values.get(key(row), {}).get(n, "") for n in names}
        for row in table.rows
    )
    return table._replace(columns=columns, rows=rows)


def analyse_tuned(res: Results, trajectories: Mapping[Run, Trajectory], pso: PSOOutcome) -> Results:
    """Add the PSO-tuned NDO-NFTSM to Tables 2 and 3 (columns `pso_tuned_*`) and summaries.

    Args:
      res: the results of the Table 1 gains (from `analyse`).
      trajectories: the runs of `evaluate_tuned`.
      pso: the PSO outcome the gains came from.

    Returns:
      New `Results`: tables `table2_inertia` and `table3_controllers` with the `pso_tuned_*`
      columns (Table 3: on the NDO-NFTSM row only), `summaries["tuned"]` with the gains, the
      rows and `Stats` (`table2` by inertia scale, `table3` by spec), and the trajectories.
    """
    seeds = res.seeds
    rows2, st2 = analyse_table2_rows(trajectories, seeds, NFTSM_PSO)
    rows3, st3 = analyse_table3(trajectories, seeds, TABLE3_PSO)
    tables = dict(res.tables)
    tables[TABLE2.name] = _with_columns(
        tables[TABLE2.name],
        {r["inertia_scale"]: r for r in rows2},
        lambda row: row["inertia_scale"],
        TABLE2_PSO_COLUMNS,
    )
    tables[TABLE3.name] = _with_columns(
        tables[TABLE3.name],
        {NFTSM.label: rows3[0]},
        lambda row: row["controller"],
        TABLE3_PSO_COLUMNS,
    )
    tuned = {
        "gains": {k: float(v) for k, v in pso.best_gains.items()},
        "all_gains": gains_to_dict(tuned_gains(pso)),
        "table2_rows": rows2,
        "table3_rows": rows3,
        "table2": st2,
        "table3": st3,
    }
    return res._replace(
        trajectories={**res.trajectories, **trajectories},
        tables=tables,
        summaries={**res.summaries, "tuned": tuned},
    )


def tuned_status(res: Results) -> str:
    """The PSO-tuned rows in words: "run (...)" or "not run (why)"."""
    return res.summaries.get("tuned_status", "not run (no PSO outcome)")


def add_tuned_rows(
    res: Results,
    pso: PSOOutcome | None,
    pso_status: str,
    *,
    log: Callable[[str], None] | None = None,
) -> tuple[Results, dict[str, float]]:
    """`evaluate_tuned` then `analyse_tuned` when PSO ran; else only a "not run" status.

    A failure is reported in `summaries["tuned_status"]` rather than raised, so a long PSO run
    still ends in a report.

    Returns:
      `(results, wall times in s)`.
    """
    if pso is None:
        why = pso_status.removeprefix("not run (").removesuffix(")") if pso_status else ""
        status = f"not run (no PSO outcome{'; ' + why if why else ''})"
        return res._replace(summaries={**res.summaries, "tuned_status": status}), {}
    try:
        trajs, times = evaluate_tuned(res.plant, res.settings, res.config, pso, log=log)
        res = analyse_tuned(res, trajs, pso)
    except Exception as err:  # optional rows: a failure must not sink the report
        status = f"not run (evaluation failed: {type(err).__name__}: {err})"
        return res._replace(summaries={**res.summaries, "tuned_status": status}), {}
    gains = ", ".join(f"{k}={fmt(v, 5)}" for k, v in pso.best_gains.items())
    status = (
        f"run (PSO-best {gains}, other gains Table 1; {len(res.seeds)} seeds "
        f"{list(res.seeds)}, one compiled call of {len(trajs)} rollouts)"
    )
    return res._replace(summaries={**res.summaries, "tuned_status": status}), times
