#!/usr/bin/env bash
# Median of N full loads with `sift bench load` and with zarr-python 2, on the same file.
# usage: bench/load_compare.sh DATASET [N]   (build with `cargo build --release` first;
# the Python side uses the venv that ./scripts/test sets up)
set -euo pipefail
cd "$(dirname "$0")/.."
dataset=$1
n=${2:-5}
for tool in sift zarr-python; do
  for _ in $(seq "$n"); do
    if [ "$tool" = sift ]; then
      ./target/release/sift bench load "$dataset"
    else
      .venv/bin/python bench/zarr_python_load.py "$dataset"
    fi
    echo
  done | python3 -c '
import json, statistics, sys
rows = [json.loads(l) for l in sys.stdin if l.strip()]
med = {k: statistics.median(r[k] for r in rows) for k in ("seconds", "obs_gb_per_s", "gb_per_s", "peak_rss_bytes", "rss_ratio")}
print("'"$tool"': median of %d: %.2f s, %.2f GB/s of observations, %.2f GB/s of all arrays, peak RSS %.2f GB = %.2f x the arrays"
      % (len(rows), med["seconds"], med["obs_gb_per_s"], med["gb_per_s"], med["peak_rss_bytes"] / 1e9, med["rss_ratio"]))
'
done
