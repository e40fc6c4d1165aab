"""Ours, not the paper's: the four controllers tuned with equal effort, compared held out.

Table 3 compares the controllers at the paper's Table 1 gains, of which only NDO-NFTSM's are a
PSO optimum (Sec. 4); the others were not tuned for the plant. Here every controller gets the
same tuning effort (`jf.tuning.tune_all`): the same PSO budget (20 particles x 30 iterations,
the paper's), hyperparameters, PSO key, pinned search box (`BOXES`), the Table 3 scenario, the
robust objective of `jf.tune` (mean eq. (38) cost over `noise_seeds` training noise seeds,
common random numbers, float64 finalists), no refinement. Each tuned gain set, and the Table 1
gain set for reference, then runs on `holdout_seeds` noise realisations from the held-out key
stream of `jf.optim.holdout` (checked disjoint from the training keys) in one compiled, vmapped
call per controller (the same program for both gain sets). Reported per controller: the
training cost, the held-out eq. (38) cost, MSE, MAE and chattering index (Table 3's metrics),
each `mean [lo, hi]` with a 95 % Student t interval, `mean +- t_{0.975, n-1} std / sqrt(n)`,
and the tuned gains. The ranking by held-out MSE is an observation of ours, set beside the
paper's Table 3 ranking; it is not one of the paper's claims and changes no verdict.

    ee = equal_effort(jf.plants.finger(), paper.settings())      # `EqualEffort`
    print(markdown(ee, "run"))
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import jax
import numpy as np

from ..controllers.base import gains_to_dict
from ..dynamics.plants import Plant
from ..optim import holdout as holdout_lib
from ..optim import pso as pso_lib
from ..optim.problem import Problem
from ..optim.run_control import RunControl
from ..optim.seeds import Seeds
from ..optim.space import SearchSpace, search_space
from ..optim.stages import PSO
from ..optim.tuning import tune_all
from ..sim import rollout
from ..sim.batch import batch_size, index
from .analysis import run_metrics
from .formatting import Table, fmt, markdown_table
from .run import unbatch
from .specs import GAUSSIAN, PAPER_SPECS, PAPER_TABLE3, Settings

TITLE = "Ours: the four controllers tuned with equal effort (robust objective, held-out seeds)"
NAME = "table_equal_effort"

#: PSO hyperparameters, pinned: the paper's inertia 0.9 -> 0.4, c1 = 0.8, c2 = 0.5, and
#: jaxfinger 0.1.0's velocity clamp (0.2 of the range), so a change of `jf.pso`'s defaults
#: cannot change this table.
PSO_PARAMS = pso_lib.PSOParams(w_start=0.9, w_end=0.4, c1=0.8, c2=0.5, v_max_frac=0.2)
PSO_BOUNDS = "reflect"
#: Search boxes `{controller: {gain: (lower, upper)}}`, all searched in log10, pinned so a later
#: change of the declared defaults cannot change this table: the boxes widened for issue 14
#: (reasons and ceilings in the controller modules; e.g. rates `c`, `k`, `k1` up to 1/dt), since
#: in jaxfinger 0.1.0's boxes three of the four equal-effort optima sat on a face (ERLSMC `c`,
#: `k` upper, PID `kd` upper, NA-SMC `gamma1` lower). Optima on a face are still reported.
BOXES: dict[str, dict[str, tuple[float, float]]] = {
    "ndo_nftsm": {"beta": (1e-3, 1.0), "k1": (1.0, 1e3), "K": (5.0, 500.0)},
    "ndo_erlsmc": {"c": (1.0, 1e3), "k": (1.0, 1e3), "K": (5.0, 500.0)},
    "na_smc": {"c": (1.0, 1e3), "gamma1": (1e-5, 10.0), "eta": (0.01, 1e3)},
    "ndo_pid": {"kp": (1.0, 1e5), "kd": (0.1, 1e3), "K": (5.0, 500.0)},
}
CONFIDENCE = 0.95
#: Table 3's metrics (per held-out run), in the table's order.
METRICS = ("paper_cost", "mse", "mae", "chattering_index")


class EffortSettings(NamedTuple):
    """The equal budget and the seeds of the comparison (recorded in the provenance)."""

    n_particles: int = 20  # the paper's swarm
    n_iterations: int = 30  # the paper's iterations
    noise_seeds: int = 8  # training noise seeds (`jf.tune`'s robust default)
    holdout_seeds: int = 16  # held-out noise seeds (never used in tuning)
    finalists: int = 4  # `jf.tune`'s default: PSO candidates judged alone in float64
    t_final: float = 6.0  # s, tuning and held-out horizon
    dt: float = 1e-3  # s
    integrator: str = "rk4"
    seed: int = 0  # Table 3 scenario key PRNGKey(seed) (training seed 0) and PSO key

    def check(self) -> EffortSettings:
        """Validated settings (ValueError naming the field and its range)."""
        for name, lo in (
            ("n_particles", 2),
            ("n_iterations", 1),
            ("noise_seeds", 1),
            ("holdout_seeds", 2),
            ("finalists", 0),
            ("seed", 0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
                raise ValueError(f"equal-effort {name} must be an integer >= {lo}, got {v!r}")
        if not (math.isfinite(self.t_final) and self.t_final > 0):
            raise ValueError(f"equal-effort t_final must be > 0 s, got {self.t_final!r}")
        return self


def effort_settings(s: Settings, **overrides) -> EffortSettings:
    """The comparison's settings for a reproduction: its horizon, dt, integrator and first seed.

    The budget is the paper's 20 x 30 on 8 training seeds, 16 held-out seeds; `quick`: 6 x 2 on
    2 training seeds, 4 held-out seeds (a smoke test, not a result).
    """
    base = EffortSettings(t_final=s.t_final, dt=s.dt, integrator=s.integrator, seed=s.seed)
    if s.quick:
        base = base._replace(n_particles=6, n_iterations=2, noise_seeds=2, holdout_seeds=4)
    return base._replace(**overrides).check()


def spaces() -> dict[str, SearchSpace]:
    """The pinned search space of every paper controller (`BOXES`, log10)."""
    return {
        name: search_space(name, tuple(box), bounds=box, log={g: True for g in box})
        for name, box in BOXES.items()
    }


# --- statistics --------------------------------------------------------------------------------


def t_quantile(p: float, df: int) -> float:
    """The `p` quantile (`0.5 < p < 1`) of Student's t with `df >= 1` degrees of freedom.

    Bisection on the closed-form CDF for integer `df` (Abramowitz & Stegun 26.7.3-4, with
    `theta = atan(t / sqrt(df))`): `P(|T| <= t)` is `(2/pi)(theta + sin theta sum_k a_k
    cos^(2k+1) theta)` for odd `df`, `sin theta sum_k b_k cos^(2k) theta` for even `df`.
    """
    if not (0.5 < p < 1) or isinstance(df, bool) or not isinstance(df, int | np.integer) or df < 1:
        raise ValueError(f"t_quantile needs 0.5 < p < 1 and an integer df >= 1, got {p}, {df}")

    def two_sided(t: float) -> float:  # P(|T| <= t)
        th = math.atan(t / math.sqrt(df))
        c, sn = math.cos(th), math.sin(th)
        if df % 2:
            term, total = c, c if df > 1 else 0.0
            for k in range(1, (df - 1) // 2):
                term *= c * c * (2 * k) / (2 * k + 1)
                total += term
            return 2.0 / math.pi * (th + sn * total)
        term, total = 1.0, 1.0
        for k in range(1, df // 2):
            term *= c * c * (2 * k - 1) / (2 * k)
            total += term
        return sn * total

    target = 2.0 * p - 1.0
    lo, hi = 0.0, 1.0
    while two_sided(hi) < target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if two_sided(mid) < target else (lo, mid)
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


class Interval(NamedTuple):
    """Mean of `n` values and its two-sided t confidence interval."""

    mean: float
    low: float
    high: float
    n: int


def interval(values: Sequence[float], confidence: float = CONFIDENCE) -> Interval:
    """`mean +- t_{(1+confidence)/2, n-1} std(ddof=1) / sqrt(n)` (NaN bounds for `n < 2`)."""
    v = np.asarray(values, dtype=float).ravel()
    mean = float(np.mean(v)) if v.size else math.nan
    if v.size < 2:
        return Interval(mean, math.nan, math.nan, int(v.size))
    half = t_quantile(0.5 + confidence / 2.0, v.size - 1) * float(np.std(v, ddof=1))
    half /= math.sqrt(v.size)
    return Interval(mean, mean - half, mean + half, int(v.size))


def ci_text(iv: Interval) -> str:
    """`mean [low, high]` for a Markdown cell."""
    return f"{fmt(iv.mean)} [{fmt(iv.low)}, {fmt(iv.high)}]"


# --- the comparison ----------------------------------------------------------------------------


class EqualEffort(NamedTuple):
    """The comparison: its table, the ranking observation, settings, provenance, wall times."""

    table: Table  # `table_equal_effort`: one row per controller
    settings: EffortSettings
    ranking: tuple[str, ...]  # controller labels, best (lowest held-out mean MSE) first
    observation: str  # the ranking beside the paper's Table 3, in words (Markdown)
    intervals: dict[str, dict[str, Interval]]  # {label: {"heldout_<metric>": Interval, ...}}
    provenance: dict[str, Any]
    wall: dict[str, float]


def heldout_scenarios(plant: Plant, es: EffortSettings):
    """`(training batch, held-out batch, held-out scenario list)` of the Table 3 scenario.

    Training: `jf.tune`'s robust batch (the scenario's key `PRNGKey(seed)` and `noise_seeds - 1`
    keys of the training stream); held-out: `holdout_seeds` keys of the held-out stream.
    Raises ValueError if a key occurs in both.
    """
    scen = GAUSSIAN.build(plant, seed=es.seed)
    train = holdout_lib.training_batch(plant, scen, es.noise_seeds)
    hold = holdout_lib.stream_batch(plant, scen, es.holdout_seeds, "holdout")
    holdout_lib.check_disjoint(training=train, holdout=hold)
    return train, hold, [index(hold.scenario, i) for i in range(batch_size(hold))]


def _keys(batch) -> list[list[int]]:
    """The raw uint32 noise keys of a batch, one list per scenario (provenance)."""
    key = batch.scenario.key
    if jax.dtypes.issubdtype(np.asarray(key).dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    return np.asarray(key).reshape(batch_size(batch), -1).astype(int).tolist()


def _evaluate(plant, ctrl, gains, scens, cfg) -> list[dict[str, float]]:
    """Table 3 metrics (whole run) of one gain set on every held-out scenario."""
    batch = rollout.simulate_batch(plant, ctrl, gains, scens, cfg)
    return [run_metrics(traj) for traj in unbatch(batch)]


def equal_effort(
    plant: Plant,
    s: Settings,
    *,
    es: EffortSettings | None = None,
    log: Callable[[str], None] | None = None,
) -> EqualEffort:
    """Tune the four controllers with equal effort and compare them on held-out seeds.

    Args:
      plant: nominal plant of the reproduction.
      s: its settings (for `effort_settings` when `es` is None, and the dtype of the runs).
      es: the comparison's settings (default `effort_settings(s)`).
      log: where the progress lines go.

    Returns:
      An `EqualEffort`.
    """
    es = effort_settings(s) if es is None else es.check()
    wall: dict[str, float] = {}
    t0 = time.perf_counter()
    cfg = rollout.simulation_config(plant, t_final=es.t_final, dt=es.dt, integrator=es.integrator)
    train, hold, hold_scens = heldout_scenarios(plant, es)
    names = tuple(spec.name for spec in PAPER_SPECS)
    pinned = spaces()
    scenario = GAUSSIAN.build(plant, seed=es.seed)
    problems = {
        n: Problem(plant, n, scenario, config=cfg, objective="paper", space=pinned[n])
        for n in names
    }
    results = tune_all(
        problems,
        (PSO(es.n_particles, es.n_iterations, PSO_PARAMS, PSO_BOUNDS, finalists=es.finalists),),
        # held out: evaluated below on full trajectories (Table 3's metrics)
        Seeds(train=es.noise_seeds, holdout=0),
        key=jax.random.PRNGKey(es.seed),
        run=RunControl(progress=None if log is not None else False),
    )
    wall["tune_all"] = time.perf_counter() - t0
    if log is not None:
        log(f"equal effort: tune_all of {len(names)} controllers in {wall['tune_all']:.1f} s")
    rows, intervals, per_run = [], {}, {}
    for spec in PAPER_SPECS:
        r = results[spec.name]
        t1 = time.perf_counter()
        ctrl = spec.build()
        tuned = _evaluate(plant, ctrl, r.gains, hold_scens, cfg)
        table1 = _evaluate(plant, ctrl, ctrl.default_gains, hold_scens, cfg)
        wall[f"pso compile {spec.label}"] = float(r.pso_result.compile_time_s)
        wall[f"pso run {spec.label}"] = float(r.pso_result.run_time_s)
        wall[f"held-out {spec.label}"] = took = time.perf_counter() - t1
        if log is not None:
            log(f"equal effort: held-out runs of {spec.label} in {took:.1f} s")
        per_run[spec.label] = tuned
        ivs = {f"heldout_{m}": interval([x[m] for x in tuned]) for m in METRICS}
        ivs["table1_heldout_paper_cost"] = interval([x["paper_cost"] for x in table1])
        ivs["table1_heldout_mse"] = interval([x["mse"] for x in table1])
        intervals[spec.label] = ivs
        n_it = int(r.pso_result.n_iterations_run)
        gains = gains_to_dict(r.gains)
        row = {
            "controller": spec.label,
            "tuned_gains": "; ".join(f"{g}={fmt(gains[g], 5)}" for g in r.space.names),
            "n_particles": es.n_particles,
            "n_iterations": n_it,
            "n_training_seeds": int(r.n_training),
            # float: the CSV writes floats in full (an int of 4800 would read "4.8e+03")
            "pso_rollouts": float(es.n_particles * n_it * int(r.n_training)),
            "n_finalists": len(r.finalists),
            "selected": r.selected,
            "training_cost": float(r.cost.train),
            "training_cost_x64": float(r.cost_x64),
            "table1_training_cost": float(r.cost_default_gains),
        }
        for key, iv in ivs.items():
            row[f"{key}_mean"] = iv.mean
            row[f"{key}_ci_low"] = iv.low
            row[f"{key}_ci_high"] = iv.high
        row["n_heldout_seeds"] = len(tuned)
        row["n_diverged"] = int(sum(x["diverged"] for x in tuned))
        row["on_box_face"] = "; ".join(f"{g} {side}" for g, side in (r.on_face or {}).items())
        row["paper_mse"] = PAPER_TABLE3[spec.name]["mse"]
        row["paper_mae"] = PAPER_TABLE3[spec.name]["mae"]
        rows.append(row)
    ranking = tuple(
        sorted(
            (spec.label for spec in PAPER_SPECS),
            key=lambda lb: _finite(intervals[lb]["heldout_mse"].mean),
        )
    )
    for row in rows:
        row["rank_heldout_mse"] = ranking.index(row["controller"]) + 1
    faces = {row["controller"]: row["on_box_face"] for row in rows if row["on_box_face"]}
    observation = _observation(ranking, intervals, per_run, faces)
    wall["total"] = time.perf_counter() - t0
    chosen = (
        f"the best of up to {es.finalists} PSO finalists and the Table 1 start judged alone in "
        "float64"
        if es.finalists
        else "PSO's own best"
    )
    notes = (
        f"Not in the paper. Every controller tuned with the same effort: PSO "
        f"{es.n_particles} particles x {es.n_iterations} iterations (hyperparameters pinned: "
        f"{_params_text()}; particle 0 starts at Table 1), the same PSO key PRNGKey({es.seed}), "
        "pinned log10 boxes (`jaxfinger.paper.equal_effort.BOXES`), eq. (38) cost averaged over "
        f"the same {es.noise_seeds} training noise seeds (the Table 3 scenario with key "
        f"PRNGKey({es.seed}) and {_plural(es.noise_seeds - 1, 'key')} of the training stream of "
        f"`jf.optim.holdout`), {chosen}, no refinement; {es.t_final:g} s horizon, {cfg.dt:g} s "
        f"steps. Held out: {es.holdout_seeds} noise keys of the held-out stream, never used in "
        "tuning (checked disjoint), the same for every controller (and for the Table 1 gains "
        "column). Held-out columns: mean [95 % Student t interval] over those runs, whole-run "
        "window; the intervals cover the noise of the evaluation, not the spread of the tuning "
        "itself (one PSO run per controller). Training cost: the mean over the training seeds."
    )
    table = Table.from_rows(NAME, TITLE, rows, notes=notes)
    prov = {
        "settings": es,
        "pso_params": PSO_PARAMS,
        "pso_bounds": PSO_BOUNDS,
        "boxes": {n: {g: list(b) for g, b in box.items()} for n, box in BOXES.items()},
        "confidence": CONFIDENCE,
        "interval": "Student t, mean +- t_{0.975, n-1} std(ddof=1) / sqrt(n)",
        "training_keys": _keys(train),
        # The batch each tune call actually trained on (the same keys for all: equal effort).
        "training_keys_by_controller": {
            spec.label: _keys(results[spec.name].training.batch) for spec in PAPER_SPECS
        },
        "heldout_keys": _keys(hold),
        "gains": {spec.label: gains_to_dict(results[spec.name].gains) for spec in PAPER_SPECS},
        "tune_settings": {n: results[n].settings for n in names},
        "ranking_heldout_mse": list(ranking),
    }
    return EqualEffort(table, es, ranking, observation, intervals, prov, wall)


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.inf


def _params_text() -> str:
    p = PSO_PARAMS
    return f"w {p.w_start:g} -> {p.w_end:g}, c1 {p.c1:g}, c2 {p.c2:g}, v_max {p.v_max_frac:g}"


def paper_ranking() -> tuple[str, ...]:
    """The paper's Table 3 controllers by MSE, lowest first."""
    by_name = {spec.name: spec.label for spec in PAPER_SPECS}
    return tuple(by_name[n] for n in sorted(by_name, key=lambda n: PAPER_TABLE3[n]["mse"]))


def _observation(
    ranking: Sequence[str],
    intervals: Mapping[str, Mapping[str, Interval]],
    per_run: Mapping[str, Sequence[Mapping[str, float]]],
    faces: Mapping[str, str],
) -> str:
    """The ranking by held-out MSE beside the paper's and the Table 1 gains' (same seeds)."""
    paper = paper_ranking()
    table1 = sorted(ranking, key=lambda lb: _finite(intervals[lb]["table1_heldout_mse"].mean))
    best, second = ranking[0], ranking[1]
    diff = interval(
        [b["mse"] - a["mse"] for a, b in zip(per_run[best], per_run[second], strict=True)]
    )
    separated = math.isfinite(diff.low) and diff.low > 0
    same = best == paper[0]
    return (
        "**Observation (ours, not one of the paper's claims; no verdict depends on it).** "
        f"Ranking by held-out mean MSE after equal-effort tuning: {' < '.join(ranking)}. The "
        f"paper's Table 3 (Table 1 gains, its plant): {' < '.join(paper)}; our Table 1 gains on "
        f"the same held-out seeds: {' < '.join(table1)}. Best after equal effort: **{best}**, "
        + ("the same as the paper's" if same else f"not the paper's {paper[0]}")
        + f". {second} minus {best}, paired over the held-out seeds (common noise): "
        f"{ci_text(diff)} rad^2, "
        + (
            "so the first place is resolved at 95 %."
            if separated
            else "an interval that includes 0: the first place is not resolved at 95 %."
        )
        + (
            " Tuned gains on a face of the pinned box (the box, not the cost, stopped the "
            "search there; a wider box could lower these controllers' costs further): "
            + "; ".join(f"{lb} ({where})" for lb, where in faces.items())
            + "."
            if faces
            else " No tuned gain is on a face of its box."
        )
    )


def markdown(ee: EqualEffort | None, status: str) -> str:
    """The `tables.md` section: status, the table, its notes and the ranking observation."""
    lines = [f"## {TITLE}", "", f"Equal-effort comparison: {status}.", ""]
    if ee is None:
        return "\n".join(lines)
    rows = []
    for row in ee.table.rows:
        iv = ee.intervals[row["controller"]]
        rows.append(
            [
                row["controller"],
                row["tuned_gains"],
                fmt(row["training_cost"]),
                ci_text(iv["heldout_paper_cost"]),
                ci_text(iv["heldout_mse"]),
                ci_text(iv["heldout_mae"]),
                ci_text(iv["heldout_chattering_index"]),
                f"{row['n_diverged']}/{row['n_heldout_seeds']}",
                ci_text(iv["table1_heldout_mse"]),
                row["on_box_face"] or "—",
            ]
        )
    header = [
        "controller",
        "tuned gains",
        "training cost (eq. 38)",
        "held-out cost (eq. 38)",
        "held-out MSE (rad^2)",
        "held-out MAE (rad)",
        "held-out chattering (N m)",
        "diverged",
        "Table 1 gains: held-out MSE",
        "gain on a box face",
    ]
    lines += [ee.table.notes, "", markdown_table(header, rows), "", ee.observation, ""]
    return "\n".join(lines)


def run_equal_effort(
    plant: Plant,
    s: Settings,
    enabled: bool,
    *,
    es: EffortSettings | None = None,
    log: Callable[[str], None] | None = None,
) -> tuple[EqualEffort | None, str]:
    """`equal_effort` if `enabled`, and its status in words ("run (...)"/"not run (why)").

    A failure is reported in the status rather than raised, so the report still comes out.
    """
    if not enabled:
        return None, "not run (skipped: --quick without --equal-effort, or --no-equal-effort)"
    try:
        ee = equal_effort(plant, s, es=es, log=log)
    except Exception as err:  # an optional step must not sink the whole report
        return None, f"not run (equal_effort failed: {type(err).__name__}: {err})"
    e = ee.settings
    return ee, (
        f"run ({len(ee.table.rows)} controllers, {e.n_particles} x {e.n_iterations} PSO on "
        f"{e.noise_seeds} training seeds each, {e.holdout_seeds} held-out seeds)"
    )
