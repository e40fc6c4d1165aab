"""Closed-loop poles and margins at the actuator of the four controllers on `finger()`.

For Table 1 gains and for the robust-tuned gains of `docs/benchmarks/search_boxes.json` (run
`wide/0`: 20 x 20 PSO, 8 seeds, 2 s, the widened boxes), about the postures `q = 0` and
`q = 0.5 rad` (the `sin t` reference spans [-1, 1] rad): `jaxfinger.sim.margins.analyse`
(float64, dt = 1 ms, the plant's recommended substeps, RK4). The switching laws are refused by
`jf.linearize` and recorded with the reason; NA-SMC is analysed with the boundary layer
`phi = jf.tuning.NFTSM_BOUNDARY_LAYER` (0.01) in place of its sign term.

    python benchmarks/margins.py --out docs/benchmarks/margins.json --page docs/control.md

`--page` rewrites the table between the `margins-table` markers of that page from the JSON
(`table`), so the page's numbers are the JSON's (tests/test_linearize.py checks it).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxfinger as jf  # noqa: E402
from jaxfinger.sim import margins  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
NAMES = ("ndo_nftsm", "ndo_erlsmc", "na_smc", "ndo_pid")
POSTURES = (0.0, 0.5)


def _gains(name: str, which: str):
    ctrl = jf.controllers.get(name)
    if which == "table1":
        return ctrl.default_gains
    runs = json.loads((ROOT / "docs/benchmarks/search_boxes.json").read_text())["runs"]
    return ctrl.default_gains._replace(**runs[f"{name}/wide/0"]["x"])


def _row(plant, name, gains, q):
    try:
        res = margins.analyse(plant, name, gains, at=q)
    except ValueError as err:
        return {"refused": str(err)}
    slow = [
        {"z_abs": float(abs(z)), "z_angle": float(np.angle(z)), "wn": float(w), "zeta": float(c)}
        for z, w, c in zip(res.poles[:8], res.wn[:8], res.damping[:8], strict=True)
    ]
    gm, low = float(res.gain_margin[0]), float(res.gain_margin_lower[0])
    return {
        "spectral_radius": res.spectral_radius,
        "stable": res.stable,
        "slowest_poles": slow,
        "gain_margin": gm,
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) else None,
        "gain_margin_freq": float(res.gain_margin_freq[0]),
        "gain_margin_lower": low,
        "gain_margin_lower_db": float(20 * np.log10(low)) if low > 0 else None,
        "gain_margin_lower_freq": float(res.gain_margin_lower_freq[0]),
        "phase_margin_deg": float(res.phase_margin[0]),
        "phase_margin_freq": float(res.phase_margin_freq[0]),
        "ms": res.ms,
        "ms_freq": res.ms_freq,
    }


BEGIN, END = "<!-- margins-table: begin -->", "<!-- margins-table: end -->"


def _num(x, fmt):
    x = float(x) if isinstance(x, str) else x  # the JSON writes non-finite numbers as strings
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def table(runs: dict) -> str:
    """The Markdown table of `margins.json`'s runs (one row per controller, gains, posture)."""
    lines = [
        "| controller | gains | q (rad) | max abs(z) | its pole: wn (rad/s), zeta | GM (dB) "
        "| lower GM (dB) | PM (deg) @ rad/s | Ms |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, r in runs.items():
        name, which, q = key.split("/")
        head = f"| `{name}` | {which} | {q[2:]} "
        if "refused" in r:
            lines.append(head + "| refused: no linearisation (switching law) | | | | | |")
            continue
        p = r["slowest_poles"][0]
        neutral = np.isnan(float(p["zeta"]))  # z = 1: wn is rounding, zeta undefined
        pole = "z = 1 (neutral)" if neutral else f"{p['wn']:.3g}, {_num(p['zeta'], '.3f')}"
        rho = r["spectral_radius"]
        note = "" if r["stable"] else " (marginal)" if abs(rho - 1) < 1e-9 else " (unstable)"
        lines.append(
            head + f"| {rho:.6f}{note} "
            f"| {pole} | {_num(r['gain_margin_db'], '.1f')} "
            f"| {_num(r['gain_margin_lower_db'], '.1f')} "
            f"| {r['phase_margin_deg']:.1f} @ {r['phase_margin_freq']:.0f} | {r['ms']:.2f} |"
        )
    return "\n".join(lines)


def write_page(page: pathlib.Path, runs: dict) -> None:
    """Replace the table between `BEGIN` and `END` of `page`."""
    text = page.read_text(encoding="utf-8")
    start, stop = text.index(BEGIN) + len(BEGIN), text.index(END)
    page.write_text(text[:start] + "\n" + table(runs) + "\n" + text[stop:], encoding="utf-8")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None)
    parser.add_argument("--page", default=None, help="rewrite this page's margins table")
    args = parser.parse_args(argv)
    plant = jf.plants.finger()
    runs = {}
    for name in NAMES:
        for which in ("table1", "tuned"):
            gains = _gains(name, which)
            variant = ""
            if name == "na_smc":
                gains = gains._replace(phi=jf.tuning.NFTSM_BOUNDARY_LAYER)
                variant = " (phi = 0.01)"
            for q in POSTURES:
                key = f"{name}/{which}/q={q:g}"
                runs[key] = {"gains": {k: float(v) for k, v in gains._asdict().items()}}
                runs[key].update(_row(plant, name, gains, q))
                r = runs[key]
                if "refused" in r:
                    print(f"{key}: refused")
                else:
                    gm = r["gain_margin_db"]
                    low = r["gain_margin_lower_db"]
                    print(
                        f"{key}{variant}: rho {r['spectral_radius']:.6f}  GM "
                        f"{gm if gm is None else round(gm, 2)} dB @ {r['gain_margin_freq']:.1f} "
                        f"rad/s  lower {low if low is None else round(low, 2)} dB  PM "
                        f"{r['phase_margin_deg']:.1f} deg @ {r['phase_margin_freq']:.1f} rad/s  "
                        f"Ms {r['ms']:.3f}"
                    )
    out = {
        "benchmark": "margins",
        "command": "python benchmarks/margins.py " + " ".join(argv or sys.argv[1:]),
        "settings": {"plant": "finger", "postures": POSTURES, "dt": 1e-3, "dtype": "float64"},
        "runs": runs,
    }
    if args.out:
        from jaxfinger.io.provenance import atomic_write_json

        atomic_write_json(args.out, out)
    if args.page:
        write_page(pathlib.Path(args.page), runs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
