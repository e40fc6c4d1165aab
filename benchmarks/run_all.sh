#!/usr/bin/env bash
# Run every benchmark on this machine (about 25 min on 2 cores) and copy the results that the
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
XLA_FLAGS="$(python -c 'import sys; sys.path.insert(0, "benchmarks"); import workload; print(workload.XLA_TUNED_FLAGS)')" \
  python benchmarks/gradient.py --no-rss --out "$OUT/xla_flags" 2>&1 | tee "$OUT/gradient_xla_flags.log"
python benchmarks/pso.py --out "$OUT" 2>&1 | tee "$OUT/pso.log"
python benchmarks/hlo_profile.py --compare-tuned --out "$OUT" 2>&1 | tee "$OUT/hlo_profile.log"
python benchmarks/throughput.py --jax-only --dtype float64 --sizes 1,256,4096 --no-plot \
  --out "$OUT/float64" 2>&1 | tee "$OUT/throughput_float64.log"
cp "$OUT/throughput.json" "$OUT/throughput.png" "$OUT/gradient.json" "$OUT/pso.json" \
  "$OUT/hlo_profile.json" docs/benchmarks/
cp "$OUT/xla_flags/gradient.json" docs/benchmarks/gradient_xla_flags.json
cp "$OUT/float64/throughput.json" docs/benchmarks/throughput_float64.json
echo "results copied to docs/benchmarks/"
