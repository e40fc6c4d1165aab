"""Reproduction of Pei & Cheng (Symmetry 2025, 17(4):560), Sec. 4, on a `jaxfinger` plant.

The library knows nothing of this package; it only calls the library. One concept a module:

    specs       the experiments as data, the settings, the paper's numbers
    rules       the claim rules (constants fixed before the results were looked at)
    run         experiments -> unique runs -> one compiled, vmapped call per controller
    analysis    trajectories -> tables and the numbers the claims use (`Results`)
    pso         the paper's PSO experiment (Figs. 5-6) and the reproduction's PSO step
    tuned       the PSO-tuned NDO-NFTSM rows of Tables 2 and 3
    claims      the claims, each decided by its rule; `claims.md`
    formatting  the `Table` type and its cells, CSV and Markdown
    tables      `tables.md` and the PSO table
    report      `reproduce`: everything above, then figures, files and provenance

    from jaxfinger import paper
    rep = paper.reproduce("results/", paper.settings(quick=True))
"""

from .analysis import Results, analyse
from .claims import Claim
from .pso import PSOOutcome, pso_experiment
from .report import FIGURES, Reproduction, reproduce
from .run import execute, plan
from .specs import (
    EXPERIMENTS,
    PAPER_OPTIMUM,
    PAPER_SPECS,
    TUNED_EXPERIMENTS,
    ControllerSpec,
    Experiment,
    Run,
    ScenarioSpec,
    Settings,
    seeds_of,
    settings,
)
from .tuned import PSO_PREFIX

__all__ = [
    "EXPERIMENTS",
    "FIGURES",
    "PAPER_OPTIMUM",
    "PAPER_SPECS",
    "PSO_PREFIX",
    "TUNED_EXPERIMENTS",
    "Claim",
    "ControllerSpec",
    "Experiment",
    "PSOOutcome",
    "Reproduction",
    "Results",
    "Run",
    "ScenarioSpec",
    "Settings",
    "analyse",
    "execute",
    "plan",
    "pso_experiment",
    "reproduce",
    "seeds_of",
    "settings",
]
