#!/usr/bin/env bash
# bench/bc_value.sh TASK: what Sift's selection is worth for behavioural cloning, in the official
# simulator (docs/RESULTS.md "What the selection is worth").
#
#   1. filter the dataset with the default recipe (`sift filter`, no flags);
#   2. choose the step budget by the held-out loss: a pilot `train-bc --select all` of
#      PILOT_STEPS, validation every 1,000 steps; the budget is the first validation point whose
#      loss is within 2 % of the pilot's lowest (the policies never see the evaluation for it);
#   3. train five policies at that budget for each training seed (0 and 1): `plain` (all
#      episodes), `top50` (top half by return), `sift` (the default selection, raw), `sift-x3`
#      (the selection with its -120 / -240 degree copies for 2/3 of the budget, then 1/3 of
#      fine-tuning on raw), `expert` (the labels' expert episodes: an oracle);
#   4. evaluate every policy with tools/eval_sim.py on the same episode seeds (paired), CHUNK
#      seeds at a time, each chunk its own file; after every chunk the finished chunks are merged
#      into docs/bc-value-TASK.json (eval_sim.py's --json format, policies named s<seed>-<name>).
#
# Resumable: a finished filter result, policy or chunk is kept and skipped, so the script can be
# cut off and started again. Both cores: eval_sim.py's two simulator workers; training uses
# rayon. Needs target/release/sift, the .venv-sim of tools/eval_sim.py and the dataset with its
# .labels.csv (bench/datasets/TASK-bc.json; see bench/datasets/README.md).
set -euo pipefail
cd "$(dirname "$0")/.."
TASK=${1:?usage: bench/bc_value.sh push|lift}
case "$TASK" in
  push) default_episodes=200 ;;
  lift) default_episodes=120 ;;
  *) echo "bench/bc_value.sh: TASK is push or lift, not $TASK" >&2; exit 2 ;;
esac
DATA=${DATA:-target/datasets/$TASK-bc.zarr}
OUT=${OUT:-target/bc-value/$TASK}
EPISODES=${EPISODES:-$default_episodes}
CHUNK=${CHUNK:-20}
EVAL_SEED=${EVAL_SEED:-900000}
PILOT_STEPS=${PILOT_STEPS:-30000}
TRAIN_SEEDS=${TRAIN_SEEDS:-"0 1"}
REPORT=${REPORT:-docs/bc-value-$TASK.json}
PLOT=${PLOT:-docs/bc-value-$TASK.png}
SIFT=target/release/sift
PY=${PY:-.venv-sim/bin/python}
mkdir -p "$OUT/eval"
log() { echo "bc_value[$TASK] $(date +%H:%M:%S) $*" >&2; }

if [ ! -f "$OUT/sift.result.json" ]; then
  log "filtering $DATA (default recipe)"
  "$SIFT" filter "$DATA" --out "$OUT/sift.result.json" --seed 0
fi

# The step budget, from the pilot's held-out loss.
if [ ! -f "$OUT/budget" ]; then
  [ -d "$OUT/pilot" ] || { log "pilot: plain BC, $PILOT_STEPS steps"; \
    "$SIFT" train-bc "$DATA" --out "$OUT/pilot" --select all --steps "$PILOT_STEPS" \
      --eval-every 1000 --seed 0; }
  "$PY" - "$OUT/pilot/training.json" > "$OUT/budget" <<'EOF'
import json, sys
curve = [p for p in json.load(open(sys.argv[1]))["curve"] if p.get("val_loss") is not None]
best = min(p["val_loss"] for p in curve)
print(next(p["step"] for p in curve if p["val_loss"] <= 1.02 * best))
EOF
fi
STEPS=$(cat "$OUT/budget")
pre=$((STEPS * 2 / 3)); fine=$((STEPS - pre))
log "budget: $STEPS steps per policy (sift-x3: $pre augmented + $fine fine-tuning)"

policies=()
for s in $TRAIN_SEEDS; do
  common=(--seed "$s" --eval-every 1000)
  train() {
    local name=$1; shift
    policies+=("$OUT/s$s-$name")
    [ -d "$OUT/s$s-$name" ] && return 0
    log "training s$s-$name"
    "$SIFT" train-bc "$DATA" --out "$OUT/s$s-$name" "${common[@]}" "$@"
  }
  train plain   --select all   --steps "$STEPS"
  train top50   --select top50 --steps "$STEPS"
  train sift    --result "$OUT/sift.result.json" --steps "$STEPS"
  train sift-x3 --result "$OUT/sift.result.json" --augment --steps "$pre" --finetune-steps "$fine"
  train expert  --select expert --steps "$STEPS"
done

merge() {
  "$PY" - "$REPORT" "$TASK" "$EVAL_SEED" "$OUT"/eval/chunk-*.json <<'EOF'
import json, os, sys
from pathlib import Path
report, task, seed, chunks = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
sys.path.insert(0, "tools")
from eval_sim import summarise
rows = []
for c in sorted(chunks):
    for r in json.load(open(c))["episodes"]:
        r = dict(r, policy=os.path.basename(r["policy"]))
        rows.append(r)
names = sorted({r["policy"] for r in rows})
summaries = {n: summarise(sorted((r for r in rows if r["policy"] == n), key=lambda r: r["seed"]))
             for n in names}
rows.sort(key=lambda r: (r["policy"], r["seed"]))
tmp = Path(report + ".tmp")
tmp.write_text(json.dumps({"seed": seed, "task": task, "summaries": summaries, "episodes": rows},
                          indent=1))
tmp.replace(report)
EOF
}

n_chunks=$(((EPISODES + CHUNK - 1) / CHUNK))
for ((c = 0; c < n_chunks; c++)); do
  f=$(printf "%s/eval/chunk-%03d.json" "$OUT" "$c")
  [ -f "$f" ] && continue
  first=$((EVAL_SEED + c * CHUNK))
  n=$((EPISODES - c * CHUNK < CHUNK ? EPISODES - c * CHUNK : CHUNK))
  log "evaluating chunk $((c + 1)) / $n_chunks (seeds $first..$((first + n - 1)))"
  "$PY" tools/eval_sim.py "${policies[@]}" -n "$n" --seed "$first" --workers 2 --json "$f.tmp"
  mv "$f.tmp" "$f"
  merge
  log "merged into $REPORT"
done
merge
"$PY" tools/bc_value_report.py "$REPORT" --plot "$PLOT"
