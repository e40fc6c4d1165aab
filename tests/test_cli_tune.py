"""`jaxfinger tune`'s options: refused with one line before any file is touched, or accepted."""

import json
import os

import pytest

from jaxfinger import cli

T = "0.3"  # s, the horizon of tests/test_tuning.py (shared compilations)
SMALL = ["--particles", "4", "--iterations", "2", "--t-final", T, "--quiet"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--inertia", "0.9,1.1"], "--inertia shapes the --robust batch; add --robust"),
        (["--disturbances", "step"], "--disturbances shapes the --robust batch"),
        (["--single-seed", "--validation-seeds", "4"], "--single-seed (no validation stream)"),
        (["--refine-when", "sometimes"], "invalid choice: 'sometimes'"),
        (["--holdout-seeds", "10000000000"], "--holdout-seeds must be at most 100000"),
        (["--noise-seeds", "200000"], "--noise-seeds must be at most 100000"),
        # Refused by the library's own checks, before the folder is claimed:
        (["--dt", "0.003"], "must be a whole multiple (>= 1) of the control period dt=0.003"),
        (["--per-joint", "--plant", "finger3", "--phi", "0.01"], "controller ndo_pid has no gain"),
    ],
)
def test_a_refused_tune_touches_nothing(tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    rc = cli.main(["tune", "--controller", "ndo_pid", *SMALL, *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()  # no manifest.json, no folder


@pytest.mark.slow
def test_a_refused_tune_does_not_block_the_corrected_command(tmp_path, capsys):
    out = str(tmp_path / "out")
    assert cli.main(["tune", "--controller", "ndo_pid", *SMALL, "--dt", "0.003", "--out", out]) == 2
    capsys.readouterr()
    assert (
        cli.main(
            [
                "tune",
                "--controller",
                "ndo_pid",
                *SMALL,
                "--noise-seeds",
                "2",
                "--holdout-seeds",
                "2",
                "--out",
                out,
            ]
        )
        == 0
    )
    manifest = json.loads(open(os.path.join(out, "manifest.json")).read())
    assert manifest["status"] == "complete"


@pytest.mark.slow
def test_finalists_0_does_not_report_a_float64_cost_it_never_computed(tmp_path, capsys):
    # Under float64 (the test session) the cost alone in float64 is the cost itself; under
    # float32 with --finalists 0 it is not evaluated: never "diverged".
    rc = cli.main(
        [
            "tune",
            "--controller",
            "ndo_pid",
            *SMALL,
            "--finalists",
            "0",
            "--noise-seeds",
            "2",
            "--holdout-seeds",
            "0",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "diverged" not in out
    assert "(Table 1) -> " in out


@pytest.mark.slow
def test_a_control_period_of_0_1_ms_is_accepted(tmp_path, capsys):
    # 0.1 s of noise hold is 1000 whole periods of 1e-4 s, though 0.1 is not exact in float32.
    rc = cli.main(
        [
            "tune",
            "--controller",
            "ndo_pid",
            "--particles",
            "2",
            "--iterations",
            "1",
            "--t-final",
            "0.02",
            "--dt",
            "0.0001",
            "--noise-seeds",
            "1",
            "--finalists",
            "0",
            "--holdout-seeds",
            "0",
            "--quiet",
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert rc == 0, capsys.readouterr().err
