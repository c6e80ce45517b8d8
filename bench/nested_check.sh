#!/usr/bin/env bash
# bench/nested_check.sh DATA RESULT.json...: would the share check, run again inside a run's
# selection, tell the expert from a weak checkpoint that the first check took in with it?
#
# For each RESULT.json (a run of `sift filter DATA` without labels): write its selected episodes
# as a dataset of their own (`sift export`), run the default filter on that subset with the
# run's seed, and print one markdown row: the run's selection (accuracy, precision, policies),
# the subset's share check (used, share, separation) and the nested selection (the subset's
# selection where its check was used, else the run's own), scored on the whole dataset against
# DATA's `<stem>.labels.csv`. A measurement harness for docs/RESULTS.md ("The share check
# inside the selection"); the filter does not do this.
#
#   bench/nested_check.sh target/datasets/push-hold-8.zarr R0.json R1.json R2.json
#   SIFT=/tmp/sift bench/nested_check.sh DATA RESULT.json...
#   SIFT_FILTER_FLAGS="--epochs 1 --max-turns 2" bench/nested_check.sh DATA R.json  # cheaper
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
data="${1:?usage: bench/nested_check.sh DATA RESULT.json...}"
shift
[ "$#" -gt 0 ] || { echo "nested_check: no RESULT.json given" >&2; exit 2; }
sift="${SIFT:-$here/target/release/sift}"
flags="${SIFT_FILTER_FLAGS:-}"
[ -x "$sift" ] || { echo "nested_check: no sift binary at $sift (cargo build --release)" >&2; exit 2; }
labels="${data%.*}.labels.csv"
[ -f "$labels" ] || { echo "nested_check: no labels at $labels" >&2; exit 2; }
work="$(mktemp -d "${TMPDIR:-/tmp}/sift-nested.XXXXXX")"
trap 'rm -rf "$work"' EXIT

echo "| result | run: selected, accuracy / precision | run's policies | subset's check: used, share, separation | nested: selected, accuracy / precision | nested's policies |"
echo "|---|---|---|---|---|---|"
for result in "$@"; do
  seed="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["seed"])' "$result")"
  echo "nested_check: $result (seed $seed)" >&2
  "$sift" export "$data" --result "$result" --out "$work/sub.zarr" --force > /dev/null
  "$sift" filter "$work/sub.zarr" --out "$work/sub.json" --seed "$seed" --force $flags > /dev/null
  python3 - "$labels" "$result" "$work/sub.json" <<'EOF'
import csv, json, sys
labels = {int(r["episode"]): r for r in csv.DictReader(open(sys.argv[1]))}
run = json.load(open(sys.argv[2]))
sub = json.load(open(sys.argv[3]))
selected = [e["index"] for e in run["episodes"] if e["selected"]]
share = sub.get("diagnostics", {}).get("share", {})
# The subset's episodes are the run's selection in index order (sift export keeps the order).
nested = ({selected[e["index"]] for e in sub["episodes"] if e["selected"]}
          if share.get("used") else set(selected))
n = len(labels)
experts = sum(r["is_expert"] == "1" for r in labels.values())

def score(chosen):
    tp = sum(labels[i]["is_expert"] == "1" for i in chosen)
    accuracy = (tp + n - experts - (len(chosen) - tp)) / n
    return f"{len(chosen)}, {accuracy:.3f} / {tp / max(1, len(chosen)):.3f}"

def policies(chosen):
    counts = {}
    for i in sorted(chosen):
        counts[labels[i]["policy"]] = counts.get(labels[i]["policy"], 0) + 1
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))

check = f"{'yes' if share.get('used') else 'no'}, {share.get('share', float('nan')):.2f}, {share.get('separation', float('nan')):.2f}"
name = sys.argv[2].split("/")[-1]
print(f"| {name} (seed {run['seed']}) | {score(set(selected))} | {policies(selected)} | {check} | {score(nested)} | {policies(nested)} |")
EOF
done
