#!/usr/bin/env bash
# The filter's quality over a folder of labelled datasets: runs `sift filter` (the default
# recipe, or the flags in SIFT_FILTER_FLAGS) with seeds 0, 1, 2 on every dataset in DIR that
# has a `<stem>.labels.csv` beside it, and prints one markdown table: mean and worst accuracy,
# precision and recall over the seeds, both return baselines, and the mean wall time a run.
#
#   bench/filter_suite.sh DIR                      # the default recipe
#   SIFT_FILTER_FLAGS="--recipe sift" bench/filter_suite.sh DIR
#   SIFT=target/release/sift SEEDS="0 1 2" bench/filter_suite.sh DIR
#   KEEP=runs bench/filter_suite.sh DIR            # keep each run's RESULT.json and report
#
# Results go to a temporary folder that is removed at the end (KEEP=DIR copies each run's
# `NAME.SEED.json` and `NAME.SEED.txt` there first). Per-run lines go to stderr.
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
dir="${1:?usage: bench/filter_suite.sh DIR}"
sift="${SIFT:-$here/target/release/sift}"
seeds="${SEEDS:-0 1 2}"
flags="${SIFT_FILTER_FLAGS:-}"
[ -x "$sift" ] || { echo "filter_suite: no sift binary at $sift (cargo build --release)" >&2; exit 2; }
keep="${KEEP:-}"
[ -z "$keep" ] || mkdir -p "$keep"
work="$(mktemp -d "${TMPDIR:-/tmp}/sift-filter-suite.XXXXXX")"
trap 'rm -rf "$work"' EXIT

# "precision P recall R accuracy A" of the line starting with NAME in a filter report.
metrics() { awk -v n="$1" '$1 == n { for (i = 1; i <= NF; i++) { if ($i == "precision") p = $(i+1); if ($i == "recall") r = $(i+1); if ($i == "accuracy") a = $(i+1) } } END { print a, p, r }' "$2"; }

echo "| dataset | episodes | accuracy mean / worst | precision mean / worst | recall mean / worst | top 10 % accuracy | top 50 % accuracy | above both (worst) | s / run |"
echo "|---|---|---|---|---|---|---|---|---|"
found=0
for data in "$dir"/*; do
  case "$data" in *.zarr | *.hdf5 | *.h5 | *.mcap) ;; *) continue ;; esac
  stem="${data%.*}"
  [ -f "$stem.labels.csv" ] || continue
  found=1
  name="$(basename "$stem")"
  episodes=$(($(wc -l < "$stem.labels.csv") - 1))
  rows="$work/$name.rows"
  : > "$rows"
  for seed in $seeds; do
    report="$work/$name.$seed.txt"
    start=$(date +%s.%N)
    # shellcheck disable=SC2086 # the flags are words
    "$sift" filter "$data" --labels "$stem.labels.csv" --out "$work/$name.$seed.json" --seed "$seed" $flags > "$report" 2> "$work/$name.$seed.err" ||
      { echo "filter_suite: sift filter failed on $data (seed $seed):" >&2; cat "$work/$name.$seed.err" >&2; exit 1; }
    end=$(date +%s.%N)
    [ -z "$keep" ] || cp "$work/$name.$seed.json" "$report" "$keep/"
    read -r a p r <<< "$(metrics sift "$report")"
    read -r a10 _ _ <<< "$(metrics top10 "$report")"
    read -r a50 _ _ <<< "$(metrics top50 "$report")"
    secs=$(awk -v s="$start" -v e="$end" 'BEGIN { printf "%.1f", e - s }')
    echo "$a $p $r $a10 $a50 $secs" >> "$rows"
    echo "filter_suite: $name seed $seed: accuracy $a precision $p recall $r (top10 $a10, top50 $a50) in $secs s" >&2
  done
  # Precision of an empty selection is "n/a": it counts as 0 in the worst and is left out of the mean.
  awk -v name="$name" -v eps="$episodes" '
    { n++; a += $1; p_ok = ($2 != "n/a"); if (p_ok) { pn++; p += $2 } ; r += $3; t += $6
      if (n == 1 || $1 < aw) aw = $1; pv = p_ok ? $2 : 0; if (n == 1 || pv < pw) pw = pv
      if (n == 1 || $3 < rw) rw = $3; a10 = $4; a50 = $5 }
    END {
      above = (aw > a10 && aw > a50) ? "yes" : "**no**"
      printf "| %s | %d | %.3f / %.3f | %s / %.3f | %.3f / %.3f | %.3f | %.3f | %s | %.0f |\n",
        name, eps, a / n, aw, (pn ? sprintf("%.3f", p / pn) : "n/a"), pw, r / n, rw, a10, a50, above, t / n
    }' "$rows"
done
[ "$found" = 1 ] || { echo "filter_suite: no dataset with a .labels.csv beside it in $dir" >&2; exit 2; }
