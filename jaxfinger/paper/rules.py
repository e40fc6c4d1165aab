"""The claim rules (docs/paper_corrections.md sec. 4), fixed before the results were looked at.

Each claim of `claims.claims` is decided by these constants; `claims.md` prints them and
`provenance.json` records them (`claim_rules`). Nothing here is tuned to make a claim hold.
"""

from __future__ import annotations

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


def claim_rules() -> dict[str, float]:
    """The rules that decide a verdict, by name (what `provenance.json` records)."""
    return {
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
    }
