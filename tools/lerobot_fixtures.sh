#!/usr/bin/env bash
# Regenerates tests/fixtures/lerobot/ with the official LeRobot library (`lerobot-dataset`,
# which needs torch; about 3 GB of wheels, so CI does not install it and compares against the
# shipped outputs instead). Run from the repository root after `cargo build --release`:
#   tools/lerobot_fixtures.sh
# It writes the official dataset (sample-generic/), exports of it and of the built-in sample with
# Sift, and the official library's reading of each export (*.official.json).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=.venv-lerobot
if ! "$venv/bin/python" -c 'import ledataset, torch, torchvision, zarr, lmdb' >/dev/null 2>&1; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check "lerobot-dataset==0.4.4" torch torchvision "zarr>=2.16,<3" lmdb
fi
py="$venv/bin/python"
sift=target/release/sift
fx=tests/fixtures/lerobot
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

"$py" tools/lerobot_official.py make-fixture assets/sample.zarr "$fx/sample-generic"

# The selections the tests use (tests/lerobot.rs writes the same ones).
selection_file() { # N SELECTED... -> a minimal selection file on stdout
  "$py" - "$@" <<'PY'
import json, sys
n, chosen = int(sys.argv[1]), {int(x) for x in sys.argv[2:]}
print(json.dumps({"version": 1, "episodes": [{"index": i, "selected": i in chosen} for i in range(n)]}))
PY
}
selection_file 5 1 3 > "$work/generic.json"
selection_file 40 0 5 9 > "$work/sample.json"
"$sift" export "$fx/sample-generic" --result "$work/generic.json" --format lerobot --out "$work/subset"
"$sift" export assets/sample.zarr --result "$work/sample.json" --format lerobot --out "$work/push"
"$py" tools/lerobot_official.py dump "$work/subset" "$fx/sift-export.official.json"
"$py" tools/lerobot_official.py dump "$work/push" "$fx/sample-trifinger.official.json"
echo "tools/lerobot_fixtures.sh: wrote $fx"
