#!/usr/bin/env bash
# Reproduces the BC table of docs/RESULTS.md: filter the shared push dev set, train BC on six
# selections with the same step budget, evaluate every policy in the official simulator.
# Needs ../shared, target/release/sift and the .venv-sim of tools/eval_sim.py. About 40 minutes
# on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-../shared/data/push-sim-mixed-dev.zarr}
OUT=${OUT:-/tmp/sift-bc}
STEPS=${STEPS:-6000}        # per policy: raw runs train STEPS, augmented runs 2/3 + 1/3
EPISODES=${EPISODES:-40}
SIFT=target/release/sift
mkdir -p "$OUT"
if [ ! -f "$OUT/sift.result.json" ]; then
  "$SIFT" filter "$DATA" --out "$OUT/sift.result.json" --theta 0.5 --real-negatives --force
fi
common=(--seed 0 --eval-every 1000 --force)
pre=$((STEPS * 2 / 3)); fine=$((STEPS - pre))
train() { local name=$1; shift; [ -d "$OUT/$name" ] || "$SIFT" train-bc "$DATA" --out "$OUT/$name" "${common[@]}" "$@"; }
train bc-all        --select all    --steps "$STEPS"
train bc-top10      --select top10  --steps "$STEPS"
train bc-top50      --select top50  --steps "$STEPS"
train bc-sift       --result "$OUT/sift.result.json" --steps "$STEPS"
train bc-sift-aug   --result "$OUT/sift.result.json" --augment --steps "$pre" --finetune-steps "$fine"
train bc-expert     --select expert --steps "$STEPS"
.venv-sim/bin/python tools/eval_sim.py -n "$EPISODES" --workers 2 --json "$OUT/eval.json" \
  "$OUT"/bc-all "$OUT"/bc-top10 "$OUT"/bc-top50 "$OUT"/bc-sift "$OUT"/bc-sift-aug "$OUT"/bc-expert
