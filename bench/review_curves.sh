#!/usr/bin/env bash
# What an analyst's labels are worth: `sift bench review` (a simulated analyst answering from
# the ground truth, PER_ROUND labels a round, the filter retrained after each round, up to
# BUDGET labels) in the queue's order and in a random order, seeds 0, 1, 2, on every dataset in
# DIR that has a `<stem>.labels.csv` beside it. Prints one markdown table: per dataset, order and
# number of labels, the mean and worst accuracy (all episodes and unreviewed only) and
# precision over the seeds.
#
#   bench/review_curves.sh DIR
#   BUDGET=20 PER_ROUND=5 ORDERS="queue random" SEEDS="0 1 2" bench/review_curves.sh DIR
#   SIFT_REVIEW_FLAGS="--epochs 1 --max-turns 2" bench/review_curves.sh DIR   # a cheaper filter
#   JOBS=3 bench/review_curves.sh DIR   # three runs side by side (default 1)
#   RESULTS=OUT bench/review_curves.sh DIR   # keep every round's RESULT.json in OUT/NAME.ORDER.SEED/
#
# Every (dataset, order, seed) run is one `sift bench review`; with JOBS above 1 they go side by
# side (each run is itself multi-threaded, so JOBS pays where a run leaves cores idle, as on
# 40-episode sets). The table is the same whatever JOBS is: each run writes its own file and the
# rows are made afterwards in the order above. Per-round JSON lines go to a temporary folder that
# is removed at the end; progress to stderr.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
dir="${1:?usage: bench/review_curves.sh DIR}"
sift="${SIFT:-$here/target/release/sift}"
seeds="${SEEDS:-0 1 2}"
orders="${ORDERS:-queue random}"
budget="${BUDGET:-10}"
per_round="${PER_ROUND:-5}"
flags="${SIFT_REVIEW_FLAGS:-}"
jobs="${JOBS:-1}"
keep="${RESULTS:-}"
case "$jobs" in "" | *[!0-9]* | 0) echo "review_curves: JOBS must be a whole number of 1 or more, not '$jobs'" >&2; exit 2 ;; esac
[ -x "$sift" ] || { echo "review_curves: no sift binary at $sift (cargo build --release)" >&2; exit 2; }
work="$(mktemp -d "${TMPDIR:-/tmp}/sift-review-curves.XXXXXX")"
# Runs still going when the script stops (an error, ^C) are stopped with it.
trap 'kill $(jobs -p) 2> /dev/null || true; rm -rf "$work"' EXIT

# The labelled datasets in DIR, in the shell's (sorted) glob order.
datasets=()
for data in "$dir"/*; do
  case "$data" in *.zarr | *.hdf5 | *.h5 | *.mcap) ;; *) continue ;; esac
  [ -f "${data%.*}.labels.csv" ] && datasets+=("$data")
done
[ "${#datasets[@]}" -gt 0 ] || { echo "review_curves: no dataset with a .labels.csv beside it in $dir" >&2; exit 2; }

# One run: its JSON lines, its stderr and its exit status in files named after it.
run_one() {
  local data="$1" order="$2" seed="$3" out="$4"
  local stem="${data%.*}" keep_flags=()
  [ -z "$keep" ] || keep_flags=(--results "$keep/$(basename "$out")")
  echo "review_curves: $(basename "$stem"), $order order, seed $seed" >&2
  if "$sift" bench review "$data" --labels "$stem.labels.csv" --budget "$budget" \
    --per-round "$per_round" --order "$order" --seed "$seed" "${keep_flags[@]}" $flags > "$out.jsonl" 2> "$out.err"; then
    echo 0 > "$out.rc"
  else
    echo $? > "$out.rc"
  fi
}

running=0
for data in "${datasets[@]}"; do
  name="$(basename "${data%.*}")"
  for order in $orders; do
    for seed in $seeds; do
      if [ "$running" -ge "$jobs" ]; then
        wait -n || true
        running=$((running - 1))
      fi
      run_one "$data" "$order" "$seed" "$work/$name.$order.$seed" &
      running=$((running + 1))
    done
  done
done
wait

echo "| dataset | order | labels | accuracy mean / worst | unreviewed accuracy mean / worst | precision mean / worst |"
echo "|---|---|---|---|---|---|"
for data in "${datasets[@]}"; do
  name="$(basename "${data%.*}")"
  for order in $orders; do
    lines="$work/$name.$order.jsonl"
    : > "$lines"
    for seed in $seeds; do
      run="$work/$name.$order.$seed"
      [ "$(cat "$run.rc" 2> /dev/null)" = 0 ] ||
        { echo "review_curves: sift bench review failed on $data ($order order, seed $seed):" >&2; cat "$run.err" >&2; exit 1; }
      cat "$run.jsonl" >> "$lines"
    done
    # One JSON object a line with fixed keys: pull the numbers out with sed, then aggregate.
    sed -E 's/.*"labels":([0-9]+),"accuracy":([0-9.eE-]+),"precision":([0-9.eE-]+|null),"recall":[0-9.eE-]+,"accuracy_unreviewed":([0-9.eE-]+).*/\1 \2 \3 \4/' "$lines" |
      sort -n -s -k1,1 |
      awk -v name="$name" -v order="$order" '
        function flush() {
          if (n == 0) return
          printf "| %s | %s | %d | %.3f / %.3f | %.3f / %.3f | %s / %.3f |\n", name, order, k,
            a / n, aw, u / n, uw, (pn ? sprintf("%.3f", p / pn) : "n/a"), pw
        }
        $1 != k { flush(); k = $1; n = 0; a = 0; u = 0; p = 0; pn = 0 }
        { n++; a += $2; u += $4; pv = ($3 == "null") ? 0 : $3; if ($3 != "null") { p += $3; pn++ }
          if (n == 1 || $2 < aw) aw = $2; if (n == 1 || $4 < uw) uw = $4; if (n == 1 || pv < pw) pw = pv }
        END { flush() }'
  done
done
