"""What the tendons did in the paper's experiments on a tendon-level finger (ours, not the paper's).

On a `TendonPlant` (`jaxfinger reproduce --plant finger_tendon`) every rollout also records
tendon tensions, slack tendons, joint-stop contacts and the commands the tension distribution
could not meet (`jaxfinger.sim.tendon_rollout.TendonTrajectory`). This table summarises them per
scenario and controller, over the noise seeds, so the claims report can say *why* a claim
survives or fails on the tendon-level finger: a controller that hits a stop or lets a tendon go
slack is not tracking the paper's flexible-joint model any more.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..sim.tendon_rollout import TendonTrajectory, limit_stats
from .formatting import Table, fmt, markdown_table
from .specs import GAUSSIAN, INITIAL_ERROR, PAPER_SPECS, SINE, STEP_SCALED, STEP_UNSCALED, Run

__all__ = ["tendon_claims_note", "tendon_markdown", "tendon_table"]

#: The scenarios summarised, in report order.
SCENARIOS = (INITIAL_ERROR, GAUSSIAN, STEP_SCALED, SINE, STEP_UNSCALED)


def _row(runs: list[Run], trajs: list[TendonTrajectory]) -> dict:
    stats = [limit_stats(t) for t in trajs]
    worst = lambda key: float(max(np.max(np.asarray(s[key])) for s in stats))  # noqa: E731
    return {
        "scenario": runs[0].scenario.label,
        "controller": runs[0].controller.label,
        "seeds": len(trajs),
        "diverged": int(sum(bool(t.diverged) for t in trajs)),
        "slack_time_s": worst("slack_time"),
        "limit_time_s": worst("limit_time"),
        "limit_entries": int(max(int(np.sum(np.asarray(s["limit_entries"]))) for s in stats)),
        "infeasible_time_s": worst("infeasible_time"),
        "min_tension_N": float(min(np.min(np.asarray(s["min_tension"])) for s in stats)),
        "peak_tension_N": float(max(np.max(np.asarray(t.tension)) for t in trajs)),
    }


def tendon_table(trajectories: Mapping[Run, object]) -> Table | None:
    """The tendon-behaviour table of the inertia-1 runs, or None when no run is a tendon one.

    Per (scenario, controller), the worst over the seeds (and over tendons / joints):
    `slack_time_s` (s a tendon carried no tension), `limit_time_s` (s a joint was past a stop),
    `limit_entries` (entries into a stop, all joints), `infeasible_time_s` (s the distribution
    met the torque command only scaled down), `min_tension_N`, `peak_tension_N`, and how many
    seeds diverged.
    """
    rows = []
    for scen in SCENARIOS:
        for spec in PAPER_SPECS:
            runs = [
                r
                for r in trajectories
                if r.scenario == scen and r.controller == spec and r.inertia_scale == 1.0
            ]
            trajs = [trajectories[r] for r in runs]
            if runs and all(isinstance(t, TendonTrajectory) for t in trajs):
                rows.append(_row(runs, trajs))
    if not rows:
        return None
    return Table.from_rows(
        "table_tendons",
        "Ours: what the tendons did (tendon-level finger; worst over seeds, tendons and joints)",
        rows,
        notes=(
            "Slack: a tendon carried no tension (it cannot push). Stop: a joint was past its "
            "range, held by the stiff, damped joint stop. Infeasible: the joint-torque command "
            "needed a tension outside [f_min, f_max] and was scaled down. None of this exists "
            "in the paper's flexible-joint model (eqs. 1-2)."
        ),
    )


def tendon_markdown(table: Table | None) -> str:
    """The `tables.md` section of `tendon_table` ("" without one)."""
    if table is None:
        return ""
    header = ["scenario", "controller", "slack s", "in stop s", "stop entries",
              "infeasible s", "min f N", "peak f N", "diverged"]  # fmt: skip
    rows = [
        [
            r["scenario"],
            r["controller"],
            fmt(r["slack_time_s"]),
            fmt(r["limit_time_s"]),
            str(r["limit_entries"]),
            fmt(r["infeasible_time_s"]),
            fmt(r["min_tension_N"]),
            fmt(r["peak_tension_N"]),
            f"{r['diverged']}/{r['seeds']}",
        ]
        for r in table.rows
    ]
    return "\n".join([f"## {table.title}", "", table.notes, "", markdown_table(header, rows), ""])


def tendon_claims_note(table: Table | None) -> str:
    """A paragraph for `claims.md`: where tendons went slack, joints hit stops or commands were
    cut, so a reader sees which verdicts rest on behaviour the paper's model cannot show."""
    if table is None:
        return ""
    lines = []
    for r in table.rows:
        events = []
        if r["slack_time_s"] > 0:
            events.append(f"a slack tendon for {fmt(r['slack_time_s'])} s")
        if r["limit_entries"] > 0:
            events.append(
                f"{r['limit_entries']} stop entr{'y' if r['limit_entries'] == 1 else 'ies'} "
                f"({fmt(r['limit_time_s'])} s in a stop)"
            )
        if r["infeasible_time_s"] > 0:
            events.append(f"commands cut for {fmt(r['infeasible_time_s'])} s")
        if r["diverged"]:
            events.append(f"{r['diverged']}/{r['seeds']} seeds diverged")
        if events:
            lines.append(f"- {r['controller']}, {r['scenario']}: {', '.join(events)}.")
    head = (
        "**Tendon-level finger.** The verdicts above were computed on a plant whose tendons "
        "only pull and whose joints have stops (`table_tendons.csv`, worst over seeds)."
    )
    if not lines:
        return f"{head} No tendon went slack, no joint reached a stop and every command was met.\n"
    return "\n".join([head, "", *lines, ""])
