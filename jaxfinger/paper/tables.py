"""`tables.md` and the PSO table: the reproduced tables beside the paper's values."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .analysis import Results
from .claims import pso_plateau, variants_verdict
from .formatting import Table, fmt, markdown_table
from .pso import PSOOutcome
from .rules import PSO_PAPER_ITERATIONS, PSO_PLATEAU_ITERATIONS
from .specs import NFTSM, NFTSM_PSO, PAPER_OPTIMUM, TABLE2, TABLE3, VARIANTS
from .tuned import PSO_PREFIX, tuned_status


def _paper(x) -> str:
    """A paper value for a Markdown cell, a dash where the paper has none."""
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt(x)


def pso_table(pso: PSOOutcome) -> Table:
    """Figs. 5-6 as a table: best and mean fitness and the best position per iteration."""
    rows = []
    for i, best in enumerate(pso.best_fitness_history):
        row = {
            "iteration": i + 1,
            "best_fitness": float(best),
            "mean_fitness": float(pso.mean_fitness_history[i]),
        }
        row.update({n: float(pso.position_history[i, j]) for j, n in enumerate(pso.names)})
        rows.append(row)
    return Table(
        "table_pso",
        "Figs. 5-6: PSO of NDO-NFTSM",
        ("iteration", "best_fitness", "mean_fitness", *pso.names),
        tuple(rows),
        notes=pso.description,
    )


def tables_markdown(
    res: Results, pso_status: str, pso: PSOOutcome | None = None, equal_effort: str = ""
) -> str:
    """`tables.md`: every table with its notes, the PSO-tuned rows and the PSO summary if run.

    `equal_effort`: the Markdown section of `equal_effort.markdown` (ours), placed right after
    Table 3.
    """
    s = res.settings
    t = res.tables
    lines = [
        "# Tables reproduced on jaxfinger",
        "",
        f"Plant `{s.plant}` (Jbar = {fmt(float(np.max(np.asarray(res.plant.jbar))))} kg m^2, "
        f"torque limit {fmt(float(np.max(np.asarray(res.plant.torque_limit))))} N m), "
        f"horizon {s.t_final:g} s, dt {s.dt * 1e3:g} ms, {s.integrator} x "
        f"{res.config.substeps} substep(s), seeds {list(res.seeds)}, dtype "
        f"{jnp.result_type(res.plant.jbar)}, Table 1 gains{' (quick run)' if s.quick else ''}. "
        "Paper values are Pei & Cheng (2025) Tables 2-3 on their (heavier) plant: compare "
        "trends and rankings, not absolute values.",
        "",
    ]
    tuned = res.summaries.get("tuned")
    tuned_note = f"PSO-tuned rows ({NFTSM_PSO.label}): {tuned_status(res)}."
    if tuned is not None:
        tuned_note += (
            " Same scenario, seeds and horizon as the Table 1 rows; the paper column of these "
            "rows is the paper's NDO-NFTSM, whose Table 1 gains are its PSO optimum (beta "
            f"{fmt(PAPER_OPTIMUM['beta'], 5)}, k1 {fmt(PAPER_OPTIMUM['k1'], 5)}, K "
            f"{fmt(PAPER_OPTIMUM['K'], 5)}); CSV columns `{PSO_PREFIX}*`."
        )

    def errors(r):  # MSE paper, MSE ours, MAE paper, MAE ours
        return [
            _paper(r["paper_mse"]),
            f"{fmt(r['mse_mean'])} ± {fmt(r['mse_std'], 2)}",
            _paper(r["paper_mae"]),
            f"{fmt(r['mae_mean'])} ± {fmt(r['mae_std'], 2)}",
        ]

    def row2(r, label):
        return [label, *errors(r), f"{r['n_diverged']}/{r['n_seeds']}"]

    def row3(r):
        return [
            r["controller"],
            *errors(r),
            fmt(r["chattering_index_mean_Nm"]),
            f"{r['n_diverged']}/{r['n_seeds']}",
        ]

    t2 = t[TABLE2.name]
    lines += [f"## {t2.title}", "", t2.notes, "", tuned_note, ""]
    rows = [row2(r, f"{r['inertia_scale']:g} J0") for r in t2.rows]
    if tuned is not None:
        rows += [
            row2(r, f"{r['inertia_scale']:g} J0, {NFTSM_PSO.label}") for r in tuned["table2_rows"]
        ]
    lines.append(
        markdown_table(
            ["inertia", "MSE paper", "MSE ours (rad^2)", "MAE paper", "MAE ours (rad)", "diverged"],
            rows,
        )
    )
    for key in (TABLE3.name, VARIANTS.name):
        tb = t[key]
        lines += ["", f"## {tb.title}", "", tb.notes, ""]
        if key == TABLE3.name:
            lines += [tuned_note, ""]
        rows = [row3(r) for r in tb.rows]
        if key == TABLE3.name and tuned is not None:
            rows += [row3(r) for r in tuned["table3_rows"]]
        lines.append(
            markdown_table(
                [
                    "controller",
                    "MSE paper",
                    "MSE ours (rad^2)",
                    "MAE paper",
                    "MAE ours (rad)",
                    "chattering (N m)",
                    "diverged",
                ],
                rows,
            )
        )
        if key == VARIANTS.name:
            lines += ["", variants_verdict(res)]
        if key == TABLE3.name and equal_effort:
            lines += ["", equal_effort.rstrip("\n")]
    for key in ("table_transient", "table_disturbances"):
        tb = t[key]
        lines += ["", f"## {tb.title}", "", tb.notes, ""]
        lines.append(
            markdown_table(list(tb.columns), [[fmt(r[c]) for c in tb.columns] for r in tb.rows])
        )
    lines += ["", "## PSO (paper Figs. 5-6)", "", f"PSO experiment: {pso_status}.", ""]
    if pso is not None:
        ok, improvement = pso_plateau(pso.best_fitness_history)
        table1 = NFTSM.build().default_gains
        lines.append(
            markdown_table(
                ["", *pso.names, "fitness (eq. 38)"],
                [
                    [
                        "paper (its plant)",
                        *[fmt(PAPER_OPTIMUM.get(n), 5) for n in pso.names],
                        fmt(PAPER_OPTIMUM["fitness"], 5),
                    ],
                    [
                        "ours: PSO best",
                        *[fmt(pso.best_gains[n]) for n in pso.names],
                        fmt(pso.best_fitness),
                    ],
                    [
                        "ours: Table 1 gains",
                        *[fmt(getattr(table1, n, math.nan)) for n in pso.names],
                        fmt(pso.table1_fitness),
                    ],
                ],
            )
        )
        lines += [
            "",
            f"Best fitness over the last {PSO_PLATEAU_ITERATIONS} iterations (up to "
            f"{PSO_PAPER_ITERATIONS}) improved by {improvement:.2%} "
            f"({'a plateau' if ok else 'still improving'}); per-iteration values in "
            "`table_pso.csv`, figures `fig05_pso_fitness.png`, `fig06_pso_parameters.png`.",
            "",
        ]
    return "\n".join(lines)
