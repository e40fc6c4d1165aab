#!/usr/bin/env bash
# Run every benchmark on this machine, in default processes (jaxfinger's XLA defaults on;
# each script times the defaults-off configuration in a subprocess where it compares them) (about 25 min on 2 cores) and copy the results that the
# docs quote to docs/benchmarks/. Run it on an otherwise idle machine: the scripts report the
# minimum over repeats, but a busy machine still lowers every figure.
#   pip install -e '.[bench]' && bash benchmarks/run_all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export MPLBACKEND=Agg
OUT=benchmarks/out
mkdir -p "$OUT" docs/benchmarks
python benchmarks/throughput.py --out "$OUT" 2>&1 | tee "$OUT/throughput.log"
python benchmarks/gradient.py --out "$OUT" 2>&1 | tee "$OUT/gradient.log"
JAXFINGER_XLA_DEFAULTS=0 \
  python benchmarks/gradient.py --no-rss --out "$OUT/defaults_off" 2>&1 | tee "$OUT/gradient_defaults_off.log"
python benchmarks/pso.py --out "$OUT" 2>&1 | tee "$OUT/pso.log"
JAXFINGER_XLA_DEFAULTS=0 python benchmarks/hlo_profile.py --compare-tuned --out "$OUT" 2>&1 | tee "$OUT/hlo_profile.log"
python benchmarks/throughput.py --jax-only --dtype float64 --sizes 1,256,4096 --no-plot \
  --out "$OUT/float64" 2>&1 | tee "$OUT/throughput_float64.log"
python benchmarks/xla_settings.py --out "$OUT/xla_settings.json" 2>&1 | tee "$OUT/xla_settings.log"
cp "$OUT/throughput.json" "$OUT/throughput.png" "$OUT/gradient.json" "$OUT/pso.json" \
  "$OUT/hlo_profile.json" "$OUT/xla_settings.json" docs/benchmarks/
cp "$OUT/defaults_off/gradient.json" docs/benchmarks/gradient_defaults_off.json
cp "$OUT/float64/throughput.json" docs/benchmarks/throughput_float64.json
echo "results copied to docs/benchmarks/"
