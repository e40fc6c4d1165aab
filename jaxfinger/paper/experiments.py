"""The paper's experiments as data, a batched runner, and the `reproduce` report.

Pei & Cheng (Symmetry 2025, 17(4):560), Sec. 4, reproduced on a `jaxfinger` plant:

- Fig. 7 / Fig. 11: `sin(t)` tracking by the four controllers of Table 1 from an initial error
  (scenario `initial_error`), and their torques;
- Table 2: MSE and MAE of NDO-NFTSM for the true inertia at 0.8, 1.0 and 1.2 J0 (same
  scenario, whole-run window, mean +- std over noise seeds);
- Figs. 8-10: NDO-NFTSM under a step, a sine (`0.05 sin t`) and a Gaussian disturbance;
- Table 3: MSE and MAE of the four controllers under Gaussian noise, starting on the
  trajectory (scenario `gaussian_noise`, whole-run window, mean +- std over noise seeds);
- an extra table: NA-SMC's two readings of `gamma1` and the NFTSM tanh surface on the Table 3
  scenario (PAPER_NOTES.md sec. 1-2 ask for both);
- Figs. 5-6 (PSO) through the optional hook `pso_experiment`, run only when
  `jaxfinger.tuning` exists; after it, the PSO-best NDO-NFTSM gains are run on the Table 2 and
  Table 3 scenarios over the same seeds (`TUNED_EXPERIMENTS`, one compiled call) and added to
  those tables beside the Table 1 gains.

Each experiment is an `Experiment` (plain data: controllers, scenarios, inertia scales, whether
it averages over seeds, metric window). `plan` expands experiments into `Run`s, `execute`
simulates all runs of one controller in ONE compiled, `jax.vmap`-ed call (`simulate_batch`),
and the `analyse_*` functions turn trajectories into tables and claims. PAPER_NOTES.md sec. 3
explains why Table 2 and Table 3 are two scenarios (MSE/MAE^2 of 6.3 vs 1.9).

The paper's step disturbance of -5 N m was designed for Liu's textbook plant (`J = 1/133`
kg m^2); on the finger it is 5x the 0.9 N m torque limit and no controller can hold it (the
rollout diverges, which the report states). Fig. 8 therefore uses the same disturbance
*acceleration*, `-5 Jbar / J_liu` (about -0.24 N m on `finger()`), and also runs the unscaled
value and reports that it diverges.

Claim rules (PAPER_NOTES.md sec. 4) are module constants, documented where they are defined
and printed in `claims.md`; nothing here is tuned to make a claim hold.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, TextIO

import jax
import jax.numpy as jnp
import numpy as np

from .. import controllers
from ..controllers.base import Controller, gains_to_dict
from ..dynamics import plants
from ..dynamics.plants import Plant
from ..io import files, provenance
from ..sim import metrics, rollout, scenarios
from ..sim.rollout import Trajectory
from ..sim.scenarios import Scenario

# Liu's textbook NDO plant, the paper's plant (PAPER_NOTES.md sec. 2): J = 1/133 kg m^2.
J_LIU = 1.0 / 133.0

# --- claim rules (PAPER_NOTES.md sec. 4). Written down before the results were looked at. ----
SETTLING_BAND = 0.02  # fraction of the reference amplitude (python-control's 2 % band)
CLAIM1_PAPER_S = 0.3  # s, "steady tracking ... around 0.3 s"
CLAIM1_LIMIT_S = 0.45  # s, holds if the NFTSM settling time <= 1.5 x the paper's 0.3 s
CLAIM3_MAX_RATIO = 1.25  # Table 2: holds if max/min over inertia <= 1.25 (paper: 1.17-1.20)
STEADY_START_S = 0.5  # s, start of the "after the transient" window of claim 4
CLAIM4_MAX_RMS_ERROR = 0.02  # rad, RMS tracking error after the transient (2 % of amplitude)
CLAIM4_MAX_OBSERVER_ERROR = 0.25  # relative RMS error of the smoothed d_hat vs the smoothed d
# s, centred moving average applied to d and d_hat for claim 4: its first zero (20 Hz) lies
# above the observer bandwidth K / 2 pi = 6.4 Hz and far below the sliding-mode chattering
# (hundreds of Hz), which no first-order observer can (or should) follow.
SMOOTHING_WINDOW_S = 0.05
PSO_PAPER_ITERATIONS = 30  # claim 5: converges within 30 iterations ...
PSO_PLATEAU_ITERATIONS = 10  # ... i.e. its best fitness is flat over the last 10 of them ...
PSO_PLATEAU_TOL = 1e-3  # ... to 0.1 % (relative)

# Paper values (Tables 2 and 3, Sec. 4).
PAPER_TABLE2 = {
    0.8: {"mse": 0.0523, "mae": 0.0942},
    1.0: {"mse": 0.0479, "mae": 0.0873},
    1.2: {"mse": 0.0446, "mae": 0.0784},
}
PAPER_TABLE3 = {
    "ndo_nftsm": {"mse": 1.4417e-4, "mae": 0.0088},
    "ndo_erlsmc": {"mse": 1.8118e-4, "mae": 0.0102},
    "na_smc": {"mse": 2.5063e-4, "mae": 0.0127},
    "ndo_pid": {"mse": 2.2701e-4, "mae": 0.0091},
}
PAPER_PSO = {"beta": 0.010, "k1": 15.0, "K": 40.205, "fitness": 3.988}
PSO_AXIS_LABELS = {"beta": r"$\beta$", "k1": r"$k_1$ (1/s)", "K": r"$K$ (1/s)"}


# --- experiments as data -----------------------------------------------------------------------


class ControllerSpec(NamedTuple):
    """A controller of the registry with its options, and the label the paper uses."""

    label: str  # e.g. "NDO-NFTSM"
    name: str  # registry name, `jf.controllers.get(name, **options)`
    options: tuple[tuple[str, Any], ...] = ()  # e.g. (("surface", "tanh"),)

    def build(self) -> Controller:
        """The `Controller` (cached by the registry, so jit caches hit)."""
        return controllers.get(self.name, **dict(self.options))


class ScenarioSpec(NamedTuple):
    """A preset scenario of `jf.scenarios` with keyword overrides (hashable data)."""

    label: str
    preset: str  # name in `jf.scenarios.PRESETS`
    kwargs: tuple[tuple[str, Any], ...] = ()
    # Multiply the step disturbance `value` by Jbar / J_LIU: the same disturbance acceleration
    # on this plant as on the paper's (see the module docstring).
    scale_to_plant: bool = False

    def build(self, plant: Plant, *, seed: int = 0, inertia_scale: float = 1.0) -> Scenario:
        """The concrete `Scenario` for `plant`, noise seed `seed` and an inertia scale."""
        kwargs = dict(self.kwargs)
        if self.scale_to_plant:
            kwargs["value"] = step_value_for(plant, kwargs.get("value", -5.0))
        scen = scenarios.get(self.preset, **kwargs)
        return scen._replace(key=jax.random.PRNGKey(seed), inertia_scale=inertia_scale)


class Experiment(NamedTuple):
    """One table or figure of the paper: which runs it needs and how to read them."""

    name: str  # output stem, e.g. "fig07_tracking"
    paper: str  # "Fig. 7"
    title: str
    controllers: tuple[ControllerSpec, ...]
    scenarios: tuple[ScenarioSpec, ...]
    inertia_scales: tuple[float, ...] = (1.0,)
    seeded: bool = False  # True: every noise seed (mean +- std); False: the first seed only
    window: tuple[float, float | None] = (0.0, None)  # s, metric window (None: end of run)
    description: str = ""


class Run(NamedTuple):
    """One rollout: a controller on a scenario at an inertia scale and a noise seed."""

    controller: ControllerSpec
    scenario: ScenarioSpec
    inertia_scale: float
    seed: int


NFTSM = ControllerSpec("NDO-NFTSM", "ndo_nftsm")
ERLSMC = ControllerSpec("NDO-ERLSMC", "ndo_erlsmc")
NASMC = ControllerSpec("NA-SMC", "na_smc")
PID = ControllerSpec("NDO-PID", "ndo_pid")
PAPER_SPECS = (NFTSM, ERLSMC, NASMC, PID)
NFTSM_TANH = ControllerSpec(
    "NDO-NFTSM, tanh surface (paper eq. 16)", "ndo_nftsm", (("surface", "tanh"),)
)
NASMC_MULTIPLY = ControllerSpec(
    "NA-SMC, gamma1 multiplies", "na_smc", (("adaptation", "multiply"),)
)

INITIAL_ERROR = ScenarioSpec("initial error 1 rad + Gaussian noise", "initial_error")
INITIAL_ERROR_CLEAN = ScenarioSpec(
    "initial error 1 rad, no noise", "initial_error", (("variance", 0.0),)
)
GAUSSIAN = ScenarioSpec("Gaussian noise, var 0.01 N^2 m^2, 0.1 s hold", "gaussian_noise")
STEP_SCALED = ScenarioSpec(
    "step -5 N m x Jbar/J_liu (scaled)", "step_disturbance", (("value", -5.0),), True
)
STEP_UNSCALED = ScenarioSpec(
    "step -5 N m (paper, unscaled)", "step_disturbance", (("value", -5.0),)
)
SINE = ScenarioSpec("0.05 sin(t) N m", "sine_disturbance")

FIG07 = Experiment(
    "fig07_tracking",
    "Fig. 7",
    "Tracking of sin(t) from a 1 rad initial error",
    PAPER_SPECS,
    (INITIAL_ERROR, INITIAL_ERROR_CLEAN),
    description="first seed; the noise-free run isolates the transient for claim 1",
)
TABLE2 = Experiment(
    "table2_inertia",
    "Table 2",
    "NDO-NFTSM error indicators at 0.8, 1.0, 1.2 J0",
    (NFTSM,),
    (INITIAL_ERROR,),
    inertia_scales=(0.8, 1.0, 1.2),
    seeded=True,
    description="initial-error scenario, metric window the whole run",
)
FIG08 = Experiment(
    "fig08_step_disturbance",
    "Fig. 8",
    "NDO-NFTSM under a step disturbance",
    (NFTSM,),
    (STEP_SCALED, STEP_UNSCALED),
    window=(STEADY_START_S, None),
)
FIG09 = Experiment(
    "fig09_sine_disturbance",
    "Fig. 9",
    "NDO-NFTSM under a sinusoidal disturbance",
    (NFTSM,),
    (SINE,),
    window=(STEADY_START_S, None),
)
FIG10 = Experiment(
    "fig10_gaussian_disturbance",
    "Fig. 10",
    "NDO-NFTSM under a Gaussian disturbance",
    (NFTSM,),
    (GAUSSIAN,),
    window=(STEADY_START_S, None),
)
TABLE3 = Experiment(
    "table3_controllers",
    "Table 3",
    "Error indicators of the four controllers under Gaussian noise",
    PAPER_SPECS,
    (GAUSSIAN,),
    seeded=True,
    description="starting on the trajectory, metric window the whole run",
)
FIG11 = Experiment(
    "fig11_torque",
    "Fig. 11",
    "Joint torque of the four controllers",
    PAPER_SPECS,
    (INITIAL_ERROR,),
    description="the Fig. 7 runs; chattering index = total variation of the torque",
)
VARIANTS = Experiment(
    "table_variants",
    "PAPER_NOTES sec. 1-2",
    "NA-SMC gamma1 readings and NFTSM surface forms on the Table 3 scenario",
    (NASMC, NASMC_MULTIPLY, NFTSM, NFTSM_TANH),
    (GAUSSIAN,),
    seeded=True,
)

EXPERIMENTS: tuple[Experiment, ...] = (FIG07, TABLE2, FIG08, FIG09, FIG10, TABLE3, FIG11, VARIANTS)
BY_NAME = {e.name: e for e in EXPERIMENTS}

# NDO-NFTSM with the PSO-best (beta, k1, K), the other gains at Table 1. Run only after the PSO
# experiment (its gains come from the `PSOOutcome`), so not part of `EXPERIMENTS`. Same
# scenarios, inertias and seeds as Tables 2 and 3; the paper's optimum is its Table 1 gains, so
# the paper's values for these rows are its NDO-NFTSM rows.
NFTSM_PSO = ControllerSpec("NDO-NFTSM, PSO-tuned (ours)", "ndo_nftsm")
TABLE2_PSO = TABLE2._replace(
    name="table2_inertia_pso",
    title="NDO-NFTSM, PSO-tuned, at 0.8, 1.0, 1.2 J0",
    controllers=(NFTSM_PSO,),
)
TABLE3_PSO = TABLE3._replace(
    name="table3_controllers_pso",
    title="NDO-NFTSM, PSO-tuned, under Gaussian noise",
    controllers=(NFTSM_PSO,),
)
TUNED_EXPERIMENTS: tuple[Experiment, ...] = (TABLE2_PSO, TABLE3_PSO)
# Columns the tuned rows add to the Table 2 and Table 3 CSVs (only when PSO ran); a column
# rather than a row keeps `table2_inertia.csv` at one row per inertia and
# `table3_controllers.csv` at one row per Table 1 controller.
PSO_PREFIX = "pso_tuned_"
TABLE2_PSO_COLUMNS = ("mse_mean", "mse_std", "mae_mean", "mae_std", "n_diverged")
TABLE3_PSO_COLUMNS = (*TABLE2_PSO_COLUMNS[:4], "chattering_index_mean_Nm", "n_diverged")


class Settings(NamedTuple):
    """Settings of a reproduction (all recorded in `provenance.json`)."""

    plant: str = "finger"  # preset name, `jf.plants.get`
    t_final: float = 6.0  # s (paper: 6 s)
    dt: float = 1e-3  # s, control period (textbook norm)
    integrator: str = "rk4"
    seed: int = 0  # first noise seed; seeds are seed, seed+1, ..., seed+n_seeds-1
    n_seeds: int = 10
    quick: bool = False


def settings(quick: bool = False, **overrides) -> Settings:
    """Default settings; `quick=True`: 2 s horizon and 3 seeds (what the tests run)."""
    base = Settings(t_final=2.0, n_seeds=3, quick=True) if quick else Settings()
    out = base._replace(**overrides)
    if out.n_seeds < 1:
        raise ValueError(f"n_seeds must be >= 1, got {out.n_seeds}")
    if out.seed < 0:
        raise ValueError(f"seed must be >= 0, got {out.seed}")
    if not (math.isfinite(out.t_final) and out.t_final > STEADY_START_S):
        raise ValueError(
            f"t_final must be > {STEADY_START_S:g} s (the claim-4 window starts there), "
            f"got {out.t_final}"
        )
    plants.get(out.plant)
    return out


def seeds_of(s: Settings) -> tuple[int, ...]:
    """The noise seeds of a reproduction."""
    return tuple(range(s.seed, s.seed + s.n_seeds))


def step_value_for(plant: Plant, value: float = -5.0) -> np.ndarray:
    """The paper's step disturbance scaled to `plant`: `value Jbar / J_liu`, (n,) N m."""
    return np.asarray(value * np.asarray(plant.jbar, dtype=float) / J_LIU)


# --- planning and batched execution ------------------------------------------------------------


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
    """Split a batched `Trajectory` into NumPy trajectories, one per batch element."""
    arrays = [np.asarray(x) for x in batch]
    return [Trajectory(*[a[i] for a in arrays]) for i in range(arrays[0].shape[0])]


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
      cfg: from `simulation_config`.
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


# --- metrics -----------------------------------------------------------------------------------


class Stats(NamedTuple):
    """A metric over noise seeds."""

    mean: float
    std: float  # sample std (ddof = 1); 0 for a single seed
    values: tuple[float, ...]


def stats(values: Sequence[float]) -> Stats:
    arr = np.asarray(values, dtype=float)
    std = float(np.std(arr, ddof=1)) if arr.size > 1 else 0.0
    return Stats(float(np.mean(arr)), std, tuple(float(v) for v in arr))


def first_entry_time(traj: Trajectory, band: float = SETTLING_BAND, joint: int = 0) -> float:
    """First control instant at which `|e| <= band * max|q_r|`, s (`inf` if never)."""
    scale = float(np.max(np.abs(traj.q_ref[:, joint])))
    inside = np.abs(np.asarray(traj.e)[:, joint]) <= band * scale
    idx = np.flatnonzero(inside)
    return float(traj.t[idx[0]]) if idx.size else math.inf


def moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average over `width` samples along axis 0 (shrinking at the edges)."""
    x = np.asarray(x, dtype=float)
    if width <= 1:
        return x
    kernel = np.ones(width)
    num = np.apply_along_axis(lambda c: np.convolve(c, kernel, mode="same"), 0, x)
    den = np.convolve(np.ones(x.shape[0]), kernel, mode="same")
    return num / den.reshape((-1,) + (1,) * (x.ndim - 1))


def smoothed_disturbance(traj: Trajectory, window_s: float = SMOOTHING_WINDOW_S):
    """`(d, d_hat)` smoothed by the claim-4 moving average, each (N, n) N m."""
    width = max(1, int(round(window_s / float(traj.dt))))
    return moving_average(traj.d, width), moving_average(traj.d_hat, width)


def observer_relative_error(traj: Trajectory, t_start: float = STEADY_START_S) -> float:
    """Claim 4: `rms(MA(d) - MA(d_hat)) / rms(MA(d))` over `t >= t_start` (MA: 50 ms)."""
    d_s, dh_s = smoothed_disturbance(traj)
    mask = np.asarray(traj.t) >= t_start - 1e-12
    err = np.sqrt(np.mean((d_s[mask] - dh_s[mask]) ** 2))
    ref = np.sqrt(np.mean(d_s[mask] ** 2))
    return float(err / ref) if ref > 0 else math.inf


def run_metrics(traj: Trajectory, window=(0.0, None)) -> dict[str, float]:
    """The metrics the tables use, over a window (s)."""
    t0, t1 = window
    return {
        "mse": float(metrics.mse(traj, t0, t1)),
        "mae": float(metrics.mae(traj, t0, t1)),
        "rms_error": float(np.sqrt(metrics.mse(traj, t0, t1))),
        "max_abs_error": float(_masked_max(np.abs(np.asarray(traj.e)), traj, t0, t1)),
        "chattering_index": float(metrics.chattering_index(traj, t0, t1)),
        "peak_torque": float(jnp.max(metrics.peak_torque(traj, t0, t1))),
        "paper_cost": float(metrics.paper_cost(traj, t_start=t0, t_end=t1)),
        "diverged": bool(traj.diverged),
        "t_diverged": float(traj.t_diverged),
    }


def _masked_max(x, traj, t0, t1):
    t = np.asarray(traj.t)
    mask = (t >= t0 - 1e-12) & (True if t1 is None else t <= t1 + 1e-12)
    return np.max(x[mask]) if np.any(mask) else math.nan


# --- tables ------------------------------------------------------------------------------------


class Table(NamedTuple):
    """A result table: rows of plain values (floats, strings, bools), CSV- and Markdown-ready."""

    name: str  # file stem
    title: str
    columns: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]
    notes: str = ""


def fmt(x: Any, digits: int = 3) -> str:
    """A number for a table cell (`inf`/`nan` spelled out)."""
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    if x is None:
        return ""
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e4:
        return f"{x:.{digits}g}"
    return f"{x:.{max(digits - 1, 1)}e}"


def _paper(x) -> str:
    """A paper value for a Markdown cell, a dash where the paper has none."""
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt(x)


def pm(s: Stats) -> str:
    """`mean ± std` of a `Stats`."""
    return f"{fmt(s.mean)} ± {fmt(s.std, 2)}"


def table_csv(table: Table) -> str:
    """CSV text (header + rows; full-precision numbers, `inf`/`nan` as text)."""
    lines = [",".join(table.columns)]
    for row in table.rows:
        cells = []
        for c in table.columns:
            v = row.get(c, "")
            if isinstance(v, float | np.floating) and math.isfinite(v):
                cells.append(repr(float(v)))
            else:
                cell = fmt(v) if not isinstance(v, str) else v
                cells.append(f'"{cell}"' if "," in cell else cell)
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub Markdown table; `|` inside a cell (e.g. `|e|`) is escaped."""

    def line(cells):
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), "|" + "---|" * len(header), *map(line, rows)])


# --- analysis ----------------------------------------------------------------------------------


class Results(NamedTuple):
    """Everything a reproduction computed (figures are drawn from these)."""

    settings: Settings
    plant: Plant
    config: rollout.SimConfig
    seeds: tuple[int, ...]
    trajectories: dict[Run, Trajectory]
    tables: dict[str, Table]
    summaries: dict[str, Any]  # per-experiment numbers the claims use


def analyse_transient(res_traj, s: Settings, seed: int) -> tuple[Table, dict]:
    """Fig. 7 / Fig. 11 numbers: settling, first entry, errors, chattering, peak torque."""
    rows, summary = [], {}
    for spec in FIG07.controllers:
        noisy = res_traj[Run(spec, INITIAL_ERROR, 1.0, seed)]
        clean = res_traj[Run(spec, INITIAL_ERROR_CLEAN, 1.0, seed)]
        m = run_metrics(noisy)
        row = {
            "controller": spec.label,
            "settling_time_noise_free_s": float(jnp.max(metrics.settling_time(clean))),
            "first_entry_noisy_s": first_entry_time(noisy),
            "settling_time_noisy_s": float(jnp.max(metrics.settling_time(noisy))),
            "mse": m["mse"],
            "mae": m["mae"],
            "chattering_index_Nm": m["chattering_index"],
            "peak_torque_Nm": m["peak_torque"],
            "diverged": m["diverged"],
        }
        rows.append(row)
        summary[spec.name] = row
    table = Table(
        "table_transient",
        "Fig. 7 / Fig. 11: transient from a 1 rad initial error (first seed, whole run)",
        tuple(rows[0]),
        tuple(rows),
        notes=(
            f"Settling time: last exit from the {SETTLING_BAND:.0%} band of the reference "
            "amplitude (python-control's definition), on the same run with the noise switched "
            "off; on the noisy run the noise keeps pushing |e| out of a 0.02 rad band, so its "
            "first entry into the band is also given. Chattering index: total variation of the "
            f"torque, sum |tau_k+1 - tau_k| (N m), over the whole run ({s.t_final:g} s)."
        ),
    )
    return table, summary


def analyse_table2_rows(res_traj, seeds, spec: ControllerSpec = NFTSM) -> tuple[list, dict]:
    """Table 2 rows (one per inertia scale) and their `Stats` for one controller spec."""
    rows, summary = [], {}
    for f in TABLE2.inertia_scales:
        ms = [run_metrics(res_traj[Run(spec, INITIAL_ERROR, f, k)]) for k in seeds]
        mse, mae = stats([m["mse"] for m in ms]), stats([m["mae"] for m in ms])
        paper = PAPER_TABLE2.get(f, {})
        row = {
            "inertia_scale": f,
            "mse_mean": mse.mean,
            "mse_std": mse.std,
            "mae_mean": mae.mean,
            "mae_std": mae.std,
            "paper_mse": paper.get("mse", math.nan),
            "paper_mae": paper.get("mae", math.nan),
            "n_seeds": len(seeds),
            "n_diverged": sum(m["diverged"] for m in ms),
        }
        rows.append(row)
        summary[f] = {"mse": mse, "mae": mae, "n_diverged": row["n_diverged"]}
    return rows, summary


def analyse_table2(res_traj, seeds) -> tuple[Table, dict]:
    """Table 2 of the Table 1 NDO-NFTSM gains: the table and its `Stats` by inertia scale."""
    rows, summary = analyse_table2_rows(res_traj, seeds)
    table = Table(
        TABLE2.name,
        "Table 2: NDO-NFTSM at 0.8, 1.0, 1.2 J0 (initial-error scenario)",
        tuple(rows[0]),
        tuple(rows),
        notes=(
            "True inertia (links, load, motor; masses too) scaled, the controller's Jbar "
            "unchanged. Metric window: the whole run, from t = 0 (the start-up transient from "
            "the 1 rad initial error dominates, as MSE/MAE^2 of about 6.3 in the paper "
            "suggests, PAPER_NOTES sec. 3). Mean ± sample std over the noise seeds."
        ),
    )
    return table, summary


def analyse_table3(res_traj, seeds, exp: Experiment = TABLE3, paper=PAPER_TABLE3):
    rows, summary = [], {}
    for spec in exp.controllers:
        ms = [run_metrics(res_traj[Run(spec, GAUSSIAN, 1.0, k)]) for k in seeds]
        st = {k: stats([m[k] for m in ms]) for k in ("mse", "mae", "chattering_index")}
        st["peak_torque"] = stats([m["peak_torque"] for m in ms])
        st["paper_cost"] = stats([m["paper_cost"] for m in ms])
        ref = paper.get(spec.name, {}) if not spec.options else {}
        row = {
            "controller": spec.label,
            "mse_mean": st["mse"].mean,
            "mse_std": st["mse"].std,
            "mae_mean": st["mae"].mean,
            "mae_std": st["mae"].std,
            "paper_mse": ref.get("mse", math.nan),
            "paper_mae": ref.get("mae", math.nan),
            "chattering_index_mean_Nm": st["chattering_index"].mean,
            "peak_torque_mean_Nm": st["peak_torque"].mean,
            "n_seeds": len(seeds),
            "n_diverged": sum(m["diverged"] for m in ms),
        }
        rows.append(row)
        summary[spec] = st | {"n_diverged": row["n_diverged"]}
    return rows, summary


def analyse_disturbances(res_traj, seed, plant: Plant) -> tuple[Table, dict]:
    limit = float(np.max(np.asarray(plant.torque_limit)))
    rows, summary = [], {}
    for exp in (FIG08, FIG09, FIG10):
        for scen in exp.scenarios:
            traj = res_traj[Run(NFTSM, scen, 1.0, seed)]
            m = run_metrics(traj, exp.window)
            obs = observer_relative_error(traj) if not m["diverged"] else math.inf
            row = {
                "figure": exp.paper,
                "disturbance": scen.label,
                "rms_error_rad": m["rms_error"] if not m["diverged"] else math.inf,
                "max_abs_error_rad": m["max_abs_error"] if not m["diverged"] else math.inf,
                "observer_relative_error": obs,
                "peak_torque_Nm": m["peak_torque"],
                "diverged": m["diverged"],
                "t_diverged_s": m["t_diverged"],
            }
            rows.append(row)
            summary[scen] = row
    table = Table(
        "table_disturbances",
        "Figs. 8-10: NDO-NFTSM under step, sine and Gaussian disturbances (first seed)",
        tuple(rows[0]),
        tuple(rows),
        notes=(
            f"Window t >= {STEADY_START_S:g} s. Observer relative error: "
            "rms(MA(d) - MA(d_hat)) / rms(MA(d)), with d the true lumped disturbance of eq. (4) "
            f"and MA a centred {SMOOTHING_WINDOW_S * 1e3:.0f} ms moving average. The paper's "
            f"-5 N m step is {5.0 / limit:.2g}x this plant's {fmt(limit)} N m torque limit; the "
            f"scaled step is -5 Jbar / J_liu = {fmt(float(np.max(step_value_for(plant))))} N m "
            "(the same disturbance acceleration as on the paper's J = 1/133 kg m^2 plant)."
        ),
    )
    return table, summary


def _table3_table(rows, title, name, notes) -> Table:
    return Table(name, title, tuple(rows[0]), tuple(rows), notes=notes)


def analyse(
    trajectories: dict[Run, Trajectory],
    s: Settings,
    plant: Plant,
    cfg: rollout.SimConfig,
    *,
    log: Callable[[str], None] | None = None,
) -> Results:
    """All tables and the numbers the claims use, from the simulated runs."""
    seeds = seeds_of(s)
    tables, summaries = {}, {}
    clock = [time.perf_counter()]

    def done(name):
        now = time.perf_counter()
        if log is not None:
            log(f"{name}: analysed in {now - clock[0]:.1f} s")
        clock[0] = now

    tables["table_transient"], summaries["transient"] = analyse_transient(trajectories, s, s.seed)
    done("fig07/fig11 transient")
    tables[TABLE2.name], summaries["table2"] = analyse_table2(trajectories, seeds)
    done(TABLE2.name)
    tables["table_disturbances"], summaries["disturbances"] = analyse_disturbances(
        trajectories, s.seed, plant
    )
    done("fig08-10 disturbances")
    rows3, summaries["table3"] = analyse_table3(trajectories, seeds)
    tables[TABLE3.name] = _table3_table(
        rows3,
        "Table 3: four controllers under Gaussian noise (starting on the trajectory)",
        TABLE3.name,
        "Gaussian torque noise, mean 0, variance 0.01 N^2 m^2, each sample held 0.1 s "
        "(ASSUMPTION, PAPER_NOTES sec. 2). Metric window: the whole run. Mean ± sample std "
        "over the noise seeds; Table 1 gains.",
    )
    done(TABLE3.name)
    rows_v, summaries["variants"] = analyse_table3(trajectories, seeds, VARIANTS, {})
    tables[VARIANTS.name] = _table3_table(
        rows_v,
        "Variants on the Table 3 scenario: NA-SMC gamma1 reading, NFTSM surface form",
        VARIANTS.name,
        "NA-SMC: W' = -(1/gamma1) s h ('divide', default) vs W' = -gamma1 s h ('multiply'). "
        "NDO-NFTSM: standard sig(e')^gamma surface (default) vs the paper's literal "
        "|e'|^gamma tanh(e') (eq. 16). 'Better' = lower mean MSE.",
    )
    done(VARIANTS.name)
    return Results(s, plant, cfg, seeds, trajectories, tables, summaries)


# --- PSO-tuned rows of Tables 2 and 3 ---------------------------------------------------------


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


# --- claims ------------------------------------------------------------------------------------


class Claim(NamedTuple):
    """One quantitative claim of the paper checked against our results."""

    number: str
    claim: str
    paper: str
    ours: str
    settings: str
    rule: str
    verdict: str  # "holds" | "does not hold" | "not comparable" | "not run"
    explanation: str


def pso_plateau(best_history: Sequence[float]) -> tuple[bool, float]:
    """Claim 5 rule: is the best fitness flat over the last iterations (up to iteration 30)?

    Args:
      best_history: best fitness per iteration, (n_iterations,).

    Returns:
      `(holds, relative improvement)` with the improvement `(f[k-w] - f[k]) / |f[k]|`, `k` the
      last iteration <= `PSO_PAPER_ITERATIONS` and `w = PSO_PLATEAU_ITERATIONS` (shortened
      when fewer iterations ran). Not finite: does not hold.
    """
    hist = np.asarray(best_history, dtype=float)
    k = min(PSO_PAPER_ITERATIONS, hist.size) - 1
    start = max(k - PSO_PLATEAU_ITERATIONS, 0)
    if k < 1 or not np.isfinite(hist[k]) or not np.isfinite(hist[start]):
        return False, math.inf
    improvement = float((hist[start] - hist[k]) / max(abs(hist[k]), 1e-300))
    return improvement <= PSO_PLATEAU_TOL, improvement


def _verdict(ok: bool) -> str:
    return "holds" if ok else "does not hold"


def tuned_table3_words(res: Results) -> str:
    """Claim 5: Table 3 mean MSE of the PSO-tuned vs the Table 1 NDO-NFTSM gains, in words."""
    tuned = res.summaries.get("tuned")
    if tuned is None:
        return f"Table 3 with the tuned gains: {tuned_status(res)}"
    a, b = tuned["table3"][NFTSM_PSO]["mse"], res.summaries["table3"][NFTSM]["mse"]
    ratio = a.mean / b.mean if b.mean > 0 else math.nan
    return (
        f"Table 3 mean MSE over {len(res.seeds)} seeds: PSO-tuned {pm(a)} vs Table 1 gains "
        f"{pm(b)} rad^2 (ratio {ratio:.3g})"
    )


def claims(res: Results, pso: PSOOutcome | None = None, pso_status: str = "") -> list[Claim]:
    """Claims 1-6 of PAPER_NOTES.md sec. 4, each decided by its documented rule."""
    s = res.settings
    out: list[Claim] = []
    horizon = f"{res.settings.plant}, {s.t_final:g} s, dt {s.dt * 1e3:g} ms, {s.integrator}"
    tr = res.summaries["transient"]

    # 1. settling time of NDO-NFTSM.
    ts = tr["ndo_nftsm"]["settling_time_noise_free_s"]
    entry = tr["ndo_nftsm"]["first_entry_noisy_s"]
    others = {k: v["settling_time_noise_free_s"] for k, v in tr.items() if k != "ndo_nftsm"}
    out.append(
        Claim(
            "1",
            "NDO-NFTSM reaches steady tracking in about 0.3 s (Fig. 7)",
            "≈ 0.3 s",
            f"{fmt(ts)} s (noise-free); first entry into the band with noise {fmt(entry)} s; "
            + ", ".join(f"{k} {fmt(v)} s" for k, v in others.items()),
            f"{horizon}; initial error 1 rad at rest; seed {s.seed}",
            f"settling time (last exit from a {SETTLING_BAND:.0%} band of the reference "
            f"amplitude) of the noise-free run <= {CLAIM1_LIMIT_S:g} s",
            _verdict(ts <= CLAIM1_LIMIT_S),
            "The noise is switched off for this number because with the 0.1 s-held noise the "
            "error keeps leaving a 0.02 rad band; the noisy run's first entry is given too.",
        )
    )

    # 2. lowest Table 3 errors.
    t3 = res.summaries["table3"]
    mse = {spec.name: st["mse"].mean for spec, st in t3.items()}
    mae = {spec.name: st["mae"].mean for spec, st in t3.items()}
    best_mse, best_mae = min(mse, key=mse.get), min(mae, key=mae.get)
    ok2 = best_mse == "ndo_nftsm" and best_mae == "ndo_nftsm"
    diverged3 = sum(st["n_diverged"] for st in t3.values())
    out.append(
        Claim(
            "2",
            "Under Gaussian noise NDO-NFTSM has the lowest MSE and MAE (Table 3)",
            "NFTSM MSE 1.44e-4, MAE 0.0088 (lowest)",
            "mean MSE: " + ", ".join(f"{k} {fmt(v)}" for k, v in mse.items()),
            f"{horizon}; Gaussian var 0.01, 0.1 s hold; {len(res.seeds)} seeds",
            "NDO-NFTSM has the lowest mean MSE and the lowest mean MAE of the four",
            _verdict(ok2 and diverged3 == 0),
            f"Lowest mean MSE: {best_mse}; lowest mean MAE: {best_mae}. Our absolute values "
            "differ from the paper's because the plant is a finger (Jbar 20x smaller than the "
            "paper's) and the noise hold time is an assumption.",
        )
    )

    # 3. Table 2 band.
    t2 = res.summaries["table2"]
    mse2 = [t2[f]["mse"].mean for f in TABLE2.inertia_scales]
    mae2 = [t2[f]["mae"].mean for f in TABLE2.inertia_scales]
    r_mse, r_mae = max(mse2) / min(mse2), max(mae2) / min(mae2)
    out.append(
        Claim(
            "3",
            "Table 2: MSE and MAE stay in a narrow band for J in {0.8, 1.0, 1.2} J0",
            "MSE 0.0523/0.0479/0.0446 (max/min 1.17); MAE 0.0942/0.0873/0.0784 (1.20)",
            f"MSE {'/'.join(fmt(v) for v in mse2)} (max/min {r_mse:.2f}); "
            f"MAE {'/'.join(fmt(v) for v in mae2)} ({r_mae:.2f})",
            f"{horizon}; initial-error scenario; whole-run window; {len(res.seeds)} seeds",
            f"max/min of the mean MSE and of the mean MAE over the three inertias <= "
            f"{CLAIM3_MAX_RATIO:g}",
            _verdict(max(r_mse, r_mae) <= CLAIM3_MAX_RATIO),
            "Our MSE/MAE trend with inertia is "
            + ("decreasing" if mse2[0] > mse2[-1] else "increasing")
            + " (paper: decreasing).",
        )
    )

    # 4. disturbances.
    dist = res.summaries["disturbances"]
    for tag, scen in (("4a", STEP_SCALED), ("4b", SINE), ("4c", GAUSSIAN)):
        row = dist[scen]
        ok = (
            not row["diverged"]
            and row["rms_error_rad"] <= CLAIM4_MAX_RMS_ERROR
            and row["observer_relative_error"] <= CLAIM4_MAX_OBSERVER_ERROR
        )
        out.append(
            Claim(
                tag,
                f"Observer tracks the disturbance and the error stays small: {scen.label}",
                "qualitative (Figs. 8-10)",
                f"rms e {fmt(row['rms_error_rad'])} rad, max |e| "
                f"{fmt(row['max_abs_error_rad'])} rad, observer rel. error "
                f"{fmt(row['observer_relative_error'])}",
                f"{horizon}; NDO-NFTSM; window t >= {STEADY_START_S:g} s; seed {s.seed}",
                f"not diverged, rms e <= {CLAIM4_MAX_RMS_ERROR:g} rad and observer relative "
                f"error (50 ms moving averages) <= {CLAIM4_MAX_OBSERVER_ERROR:g}",
                _verdict(ok),
                (
                    "The step is scaled to the plant by Jbar/J_liu: "
                    f"{fmt(float(np.max(step_value_for(res.plant))))} N m instead of -5 N m."
                    if scen.scale_to_plant
                    else "Disturbance as in the paper."
                ),
            )
        )
    raw = dist[STEP_UNSCALED]
    limit = float(np.max(np.asarray(res.plant.torque_limit)))
    out.append(
        Claim(
            "4a'",
            "Same, with the paper's literal -5 N m step",
            "qualitative (Fig. 8)",
            (
                f"diverged at t = {fmt(raw['t_diverged_s'])} s"
                if raw["diverged"]
                else f"rms e {fmt(raw['rms_error_rad'])} rad"
            ),
            f"{horizon}; NDO-NFTSM; torque limit {fmt(limit)} N m",
            "not comparable when |-5 N m| exceeds the actuator's torque limit",
            "not comparable" if 5.0 > limit else _verdict(not raw["diverged"]),
            f"-5 N m is {5.0 / limit:.1f}x this plant's torque limit: no controller can "
            "reject it; the rollout is flagged as diverged (a finding, not hidden).",
        )
    )

    # 5. PSO.
    rule5 = (
        f"over the last {PSO_PLATEAU_ITERATIONS} of at most {PSO_PAPER_ITERATIONS} iterations the "
        f"best fitness improves by <= {PSO_PLATEAU_TOL:.1%} (a plateau: 'found the optimum and "
        "maintained it')"
    )
    claim5 = "PSO (20 particles, 30 iterations) converges; optimum beta 0.010, k1 15, K 40.205"
    if pso is None:
        out.append(
            Claim(
                "5",
                claim5,
                "converged by iteration 30; fitness 3.988",
                "—",
                "—",
                rule5,
                "not run",
                f"PSO experiment: {pso_status or 'not run'}.",
            )
        )
    else:
        ok5, improvement = pso_plateau(pso.best_fitness_history)
        hist = np.asarray(pso.best_fitness_history, dtype=float)
        out.append(
            Claim(
                "5",
                claim5,
                "converged by iteration 30; fitness 3.988",
                "best "
                + ", ".join(f"{k_}={fmt(v)}" for k_, v in pso.best_gains.items())
                + f"; fitness {fmt(pso.best_fitness)} after {hist.size} iterations (Table 1 "
                f"gains: {fmt(pso.table1_fitness)}); improvement over the plateau window "
                f"{improvement:.2%}; " + tuned_table3_words(res),
                pso.description,
                rule5,
                _verdict(ok5),
                "Convergence only: the optimum depends on the plant (ours is a finger, so other "
                "gains than the paper's are expected).",
            )
        )
    cost = t3[NFTSM]["paper_cost"]
    out.append(
        Claim(
            "5b",
            "Optimal fitness value 3.988",
            "3.988",
            f"eq. (38) of the Table 1 NFTSM gains here: {pm(cost)}",
            f"{horizon}; Table 3 scenario; w1 = 0.999, w2 = 0.001 (ASSUMPTION)",
            "—",
            "not comparable",
            "The paper states neither w1, w2, the horizon nor the units of |u| in eq. (38), and "
            "its plant differs; 3.988 cannot be recomputed, so no number can be compared with it.",
        )
    )

    # 6. chattering and peak torque.
    chat = {k: v["chattering_index_Nm"] for k, v in tr.items()}
    peak = {k: v["peak_torque_Nm"] for k, v in tr.items()}
    other_chat = max(v for k, v in chat.items() if k != "ndo_nftsm")
    out.append(
        Claim(
            "6a",
            "NDO-NFTSM torque shows no obvious chattering (Fig. 11)",
            "qualitative",
            "chattering index (N m): " + ", ".join(f"{k} {fmt(v)}" for k, v in chat.items()),
            f"{horizon}; Fig. 7 runs (initial error, seed {s.seed}); whole run",
            "the NDO-NFTSM chattering index is not above the largest of the other three",
            _verdict(chat["ndo_nftsm"] <= other_chat),
            "With phi = 0 the reaching term k2 |s|^p sign(s) switches every period: the "
            "paper's tanh acts on the surface (eq. 16), not on this term; see the variants "
            "table for the tanh surface.",
        )
    )
    out.append(
        Claim(
            "6b",
            "NDO-PID has the largest torque amplitude (Fig. 11)",
            "qualitative",
            "peak |tau| (N m): " + ", ".join(f"{k} {fmt(v)}" for k, v in peak.items()),
            f"{horizon}; Fig. 7 runs (initial error, seed {s.seed}); whole run",
            "peak |tau| of NDO-PID >= that of each other controller",
            _verdict(peak["ndo_pid"] >= max(peak.values())),
            f"Largest peak: {max(peak, key=peak.get)}.",
        )
    )
    return out


def claims_markdown(cl: Sequence[Claim], res: Results, pso_status: str) -> str:
    s = res.settings
    head = [
        "# Claims of Pei & Cheng (2025) checked on jaxfinger",
        "",
        f"Plant `{s.plant}`, horizon {s.t_final:g} s, control period {s.dt * 1e3:g} ms, "
        f"{s.integrator} with {res.config.substeps} substep(s), {len(res.seeds)} noise seed(s) "
        f"{list(res.seeds)}, Table 1 gains, dtype "
        f"{jnp.result_type(res.plant.jbar)}{' (quick run)' if s.quick else ''}.",
        "Each verdict is computed from the results by the rule in its row (the rules are "
        "constants in `jaxfinger/experiments.py`; none was changed after seeing the verdict it "
        "decides). The plant is never tuned to make a claim hold.",
        "",
        f"**Step disturbance.** The paper's -5 N m exceeds this plant's "
        f"{fmt(float(np.max(np.asarray(res.plant.torque_limit))))} N m torque limit; Fig. 8 uses "
        f"-5 Jbar/J_liu = {fmt(float(np.max(step_value_for(res.plant))))} N m (the same "
        "disturbance acceleration as on the paper's J = 1/133 kg m^2 plant). The unscaled "
        "-5 N m run is reported in row 4a'.",
        "",
        f"**PSO experiment:** {pso_status}.",
        "",
    ]
    header = ["#", "claim", "paper", "ours", "settings", "rule", "verdict", "why"]
    rows = [
        [c.number, c.claim, c.paper, c.ours, c.settings, c.rule, f"**{c.verdict}**", c.explanation]
        for c in cl
    ]
    return "\n".join(head) + "\n" + markdown_table(header, rows) + "\n"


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


def tables_markdown(res: Results, pso_status: str, pso: PSOOutcome | None = None) -> str:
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
            f"{fmt(PAPER_PSO['beta'], 5)}, k1 {fmt(PAPER_PSO['k1'], 5)}, K "
            f"{fmt(PAPER_PSO['K'], 5)}); CSV columns `{PSO_PREFIX}*`."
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
                        *[fmt(PAPER_PSO.get(n), 5) for n in pso.names],
                        fmt(PAPER_PSO["fitness"], 5),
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


def variants_verdict(res: Results) -> str:
    """One sentence per pair of the variants table: which reading is better (lower MSE)."""
    st = res.summaries["variants"]
    out = []
    for a, b, what in ((NASMC, NASMC_MULTIPLY, "NA-SMC"), (NFTSM, NFTSM_TANH, "NDO-NFTSM")):
        ma, mb = st[a]["mse"].mean, st[b]["mse"].mean
        aa, ab = st[a]["mae"].mean, st[b]["mae"].mean
        better = a if ma <= mb else b
        agree = (ma <= mb) == (aa <= ab)
        out.append(
            f"- {what}: **{better.label}** is better (mean MSE {fmt(min(ma, mb))} vs "
            f"{fmt(max(ma, mb))}; MAE {'agrees' if agree else 'disagrees'})."
        )
    return "\n".join(out)


# --- PSO hook (paper Figs. 5-6; filled in by the tuning issue) --------------------------------


class PSOOutcome(NamedTuple):
    """What the PSO experiment hands back to the report (Figs. 5-6, claim 5)."""

    best_gains: dict[str, float]
    best_fitness: float
    best_fitness_history: np.ndarray  # (n_iterations,)
    mean_fitness_history: np.ndarray  # (n_iterations,)
    position_history: np.ndarray  # (n_iterations, n_params) best position per iteration
    names: tuple[str, ...]  # parameter names, the columns of position_history
    description: str  # settings in words (swarm, iterations, objective, seed)
    provenance: dict[str, Any]
    table1_fitness: float = math.nan  # the same objective at the Table 1 gains


def pso_outcome(result: Mapping[str, Any]) -> PSOOutcome:
    """A `PSOOutcome` from the JSON-ready dict of `jaxfinger.paper.pso.pso_experiment`."""
    hist = result["history"]
    st = result.get("settings", {})
    words = ", ".join(
        f"{k} {st[k]}" for k in ("n_particles", "n_iterations", "t_final", "objective") if k in st
    )
    return PSOOutcome(
        best_gains={k: float(v) for k, v in result["best_gains"].items()},
        best_fitness=float(np.asarray(hist["best_fitness"], dtype=float)[-1]),
        best_fitness_history=np.asarray(hist["best_fitness"], dtype=float),
        mean_fitness_history=np.asarray(hist["mean_fitness"], dtype=float),
        position_history=np.asarray(hist["best_position"], dtype=float),
        names=tuple(result["names"]),
        description=f"NDO-NFTSM, Table 3 scenario; {words}" if words else "NDO-NFTSM",
        provenance=provenance.to_jsonable(dict(result)),
        table1_fitness=float(result.get("cost_table1", math.nan)),
    )


def pso_experiment(plant: Plant, s: Settings) -> PSOOutcome:
    """Paper Figs. 5-6: PSO tuning of NDO-NFTSM's (beta, k1, K) (`jaxfinger.paper.pso`).

    PSO only (the paper's method): `refine_steps=0`, so the reproduction's wall time stays
    bounded; `jaxfinger tune` runs the refinement.
    """
    from . import pso as paper_pso

    result = paper_pso.pso_experiment(plant, quick=s.quick, seed=s.seed, refine_steps=0)
    return pso_outcome(result)


def _run_pso(plant: Plant, s: Settings, enabled: bool) -> tuple[PSOOutcome | None, str]:
    if not enabled:
        return None, "not run (skipped: --quick without --pso, or --no-pso)"
    try:
        outcome = pso_experiment(plant, s)
    except Exception as err:  # a failing optional hook must not sink the whole report
        return None, f"not run (pso_experiment failed: {type(err).__name__}: {err})"
    if outcome is None:
        return None, "not run (experiments.pso_experiment returned nothing)"
    n = outcome.best_fitness_history.size
    return outcome, f"run ({n} iterations, {outcome.description})"


# --- the reproduce runner ----------------------------------------------------------------------

FIGURES = (
    "fig07_tracking.png",
    "fig08_step_disturbance.png",
    "fig09_sine_disturbance.png",
    "fig10_gaussian_disturbance.png",
    "fig11_torque.png",
)


class Reproduction(NamedTuple):
    results: Results
    claims: list[Claim]
    files: list[str]
    provenance: dict[str, Any]


def _controller_record(spec: ControllerSpec) -> dict[str, Any]:
    ctrl = spec.build()
    return {
        "label": spec.label,
        "name": spec.name,
        "registry_name": ctrl.name,
        "options": dict(spec.options),
        "gains": gains_to_dict(ctrl.default_gains),
    }


def _scenario_record(spec: ScenarioSpec, plant: Plant, seed: int) -> dict[str, Any]:
    return {
        "label": spec.label,
        "preset": spec.preset,
        "kwargs": dict(spec.kwargs),
        "scale_to_plant": spec.scale_to_plant,
        "resolved_first_seed": spec.build(plant, seed=seed),
    }


def reproduce(
    out_dir: str | os.PathLike,
    s: Settings | None = None,
    *,
    stream: TextIO | None = None,
    command: list[str] | None = None,
    pso: bool | None = None,
) -> Reproduction:
    """Run every experiment and write figures, tables (md + csv), claims and provenance.

    Args:
      out_dir: output folder (created).
      s: settings (default `settings()`); `settings(quick=True)` for a short run.
      stream: where the progress lines go (default `sys.stderr`).
      command: command line recorded in the provenance.
      pso: run the PSO hook (Figs. 5-6) when `jaxfinger.tuning` exists, then its best gains
        on the Table 2 and Table 3 scenarios (`add_tuned_rows`); default: yes except for quick
        runs (PSO takes longer than the whole quick reproduction).

    Returns:
      A `Reproduction` with the results, the claims, the written paths and the provenance.
    """
    from ..plotting import trajectories as plotting  # matplotlib only when figures are drawn

    s = settings() if s is None else s
    stream = sys.stderr if stream is None else stream
    t_start = time.perf_counter()

    def log(msg):
        print(f"reproduce: {msg}", file=stream, flush=True)

    out_dir = files.check_writable_dir(out_dir)
    plant = plants.get(s.plant)
    seeds = seeds_of(s)
    cfg = rollout.simulation_config(
        plant,
        t_final=s.t_final,
        dt=s.dt,
        integrator=s.integrator,
        inertia_scales=TABLE2.inertia_scales,
    )
    log(
        f"plant {s.plant}, {s.t_final:g} s, dt {s.dt:g} s, {s.integrator} x {cfg.substeps}, "
        f"seeds {list(seeds)}, dtype {jnp.result_type(plant.jbar)}"
    )
    groups = plan(EXPERIMENTS, seeds)
    trajectories, wall = execute(plant, groups, cfg, log=log)
    res = analyse(trajectories, s, plant, cfg, log=log)

    written: list[str] = []

    def write_text(name, text):
        path = os.path.join(out_dir, name)
        files.atomic_write_text(path, text)
        written.append(path)

    colors = {spec.label: plotting.controller_color(spec.build().name) for spec in PAPER_SPECS}
    joint_note = "" if plants.n_joints(plant) == 1 else " (joint 1)"
    step = float(np.max(step_value_for(plant)))

    def figure(name, make):
        t0 = time.perf_counter()
        path = os.path.join(out_dir, name)
        plotting.save_figure(make(), path)
        written.append(path)
        wall[name] = time.perf_counter() - t0
        log(f"{name[:-4]}: {wall[name]:.1f} s")

    first = s.seed
    fig7 = {spec.label: trajectories[Run(spec, INITIAL_ERROR, 1.0, first)] for spec in PAPER_SPECS}
    figure(
        "fig07_tracking.png",
        lambda: plotting.tracking_figure(
            fig7,
            colors=colors,
            title=f"Fig. 7: sin(t) tracking from a 1 rad initial error, {s.plant}{joint_note}, "
            f"Gaussian noise (seed {first})",
            inset_window=(0.0, 0.5),
            inset_loc="upper right" if s.t_final > 3.5 else "lower right",
        ),
    )
    for exp, scen, what in (
        (FIG08, STEP_SCALED, f"step {step:.3g} N m = -5 N m x Jbar/J_liu (scaled to the plant)"),
        (FIG09, SINE, "0.05 sin(t) N m"),
        (FIG10, GAUSSIAN, f"Gaussian noise, var 0.01 N^2 m^2, 0.1 s hold (seed {first})"),
    ):
        traj = trajectories[Run(NFTSM, scen, 1.0, first)]
        d_s, dh_s = smoothed_disturbance(traj)
        caption = None
        if exp is FIG08:
            raw = res.summaries["disturbances"][STEP_UNSCALED]
            caption = (
                "The paper's -5 N m is "
                f"{5.0 / float(np.max(np.asarray(plant.torque_limit))):.1f}x this plant's torque "
                "limit: unscaled, the rollout "
                + (f"diverges (t = {raw['t_diverged_s']:.2f} s)." if raw["diverged"] else "holds.")
            )
        figure(
            f"{exp.name}.png",
            lambda traj=traj, exp=exp, what=what, d_s=d_s, dh_s=dh_s, caption=caption: (
                plotting.disturbance_figure(
                    traj,
                    title=f"{exp.paper}: NDO-NFTSM under {what}, {s.plant}{joint_note}",
                    color=colors[NFTSM.label],
                    smoothed={"$d$, 50 ms\naverage": d_s, r"$\hat d$, 50 ms" "\naverage": dh_s},
                    caption=caption,
                )
            ),
        )
    chat = {
        spec.label: res.summaries["transient"][spec.name]["chattering_index_Nm"]
        for spec in PAPER_SPECS
    }
    figure(
        "fig11_torque.png",
        lambda: plotting.torque_figure(
            fig7,
            colors=colors,
            legend_suffix={k: f"chattering index {v:.3g} N m" for k, v in chat.items()},
            limit=float(np.max(np.asarray(plant.torque_limit))),
            title=f"Fig. 11: joint torque, Fig. 7 runs, {s.plant}{joint_note}",
        ),
    )

    t0 = time.perf_counter()
    pso_on = (not s.quick) if pso is None else bool(pso)
    pso, pso_status = _run_pso(plant, s, pso_on)
    if pso is not None:
        figure(
            "fig05_pso_fitness.png",
            lambda: plotting.pso_fitness_figure(
                pso.best_fitness_history,
                pso.mean_fitness_history,
                title=f"Fig. 5: PSO fitness of NDO-NFTSM on {s.plant}",
                ylabel="eq. (38) cost J (w1 = 0.999, w2 = 0.001)",
            ),
        )
        figure(
            "fig06_pso_parameters.png",
            lambda: plotting.pso_parameters_figure(
                pso.position_history,
                pso.names,
                title=f"Fig. 6: PSO best parameters on {s.plant}",
                labels=PSO_AXIS_LABELS,
                reference={k: v for k, v in PAPER_PSO.items() if k in pso.names},
                reference_label="paper's optimum (its plant)",
            ),
        )
    wall["pso"] = time.perf_counter() - t0
    log(f"pso: {pso_status}")
    t0 = time.perf_counter()
    res, tuned_wall = add_tuned_rows(res, pso, pso_status, log=log)
    wall.update(tuned_wall)
    wall["pso-tuned rows"] = time.perf_counter() - t0
    log(f"pso-tuned rows: {tuned_status(res)}")

    t0 = time.perf_counter()
    cl = claims(res, pso, pso_status)
    for tb in [*res.tables.values(), *([pso_table(pso)] if pso is not None else [])]:
        write_text(f"{tb.name}.csv", table_csv(tb))
    write_text("tables.md", tables_markdown(res, pso_status, pso))
    write_text("claims.md", claims_markdown(cl, res, pso_status))
    wall["tables and claims"] = time.perf_counter() - t0
    log(f"tables and claims: {wall['tables and claims']:.1f} s")
    wall["total"] = time.perf_counter() - t_start

    record = provenance.collect(
        {
            "settings": s,
            "plant_name": s.plant,
            "plant": plant,
            "dtype": str(jnp.result_type(plant.jbar)),
            "config": cfg,
            "model": "rigid" if cfg.rigid else "flexible",
            "step_disturbance_scaled_Nm": step_value_for(plant),
            "J_liu": J_LIU,
            "controllers": [_controller_record(c) for c in groups],
            "scenarios": [
                _scenario_record(sc, plant, s.seed)
                for sc in dict.fromkeys(sc for e in EXPERIMENTS for sc in e.scenarios)
            ],
            "experiments": {e.name: e for e in EXPERIMENTS},
            "claim_rules": {
                "SETTLING_BAND": SETTLING_BAND,
                "CLAIM1_LIMIT_S": CLAIM1_LIMIT_S,
                "CLAIM3_MAX_RATIO": CLAIM3_MAX_RATIO,
                "STEADY_START_S": STEADY_START_S,
                "CLAIM4_MAX_RMS_ERROR": CLAIM4_MAX_RMS_ERROR,
                "CLAIM4_MAX_OBSERVER_ERROR": CLAIM4_MAX_OBSERVER_ERROR,
                "SMOOTHING_WINDOW_S": SMOOTHING_WINDOW_S,
                "PSO_PAPER_ITERATIONS": PSO_PAPER_ITERATIONS,
                "PSO_PLATEAU_ITERATIONS": PSO_PLATEAU_ITERATIONS,
                "PSO_PLATEAU_TOL": PSO_PLATEAU_TOL,
            },
            "pso": {
                "status": pso_status,
                "provenance": None if pso is None else pso.provenance,
                "tuned_rows": {
                    "status": tuned_status(res),
                    "controller": NFTSM_PSO.label,
                    "gains": res.summaries.get("tuned", {}).get("all_gains"),
                    "experiments": {e.name: e for e in TUNED_EXPERIMENTS},
                },
            },
        },
        seeds=list(seeds),
        wall_times=wall,
        command=command,
        files=[os.path.basename(f) for f in written],
        verdicts={c.number: c.verdict for c in cl},
    )
    path = os.path.join(out_dir, "provenance.json")
    provenance.atomic_write_json(path, record)
    written.append(path)
    log(f"done in {wall['total']:.1f} s -> {out_dir}")
    return Reproduction(res, cl, written, record)
