#!/usr/bin/env python3
"""What-if replays on the results `sift bench review --results DIR` saves, without refiltering.

A round's RESULT.json holds every episode's fused quantile (`fused`), its classifier's mean and
min p and the reviewed flags; with the labels sidecar (the ground truth, and the return) that is
enough to recompute the two choices the filter makes last:

  prior DIR...    the labels' threshold (fusion::posterior_threshold) under other prior shapes:
                  the normal's sd, and a broad Beta(2, 2) mixed in with weight b, for each round
                  whose labels started from the share check's cut. Column 1 reproduces the run.
  weight DIR...   the top half of the fused rank (round 0, no labels) at other classifier
                  weights (fusion::weighted_fused_quantiles on classifier_view's ranks); a
                  lift study: the 0.25 column reproduces the run where 0.25 is its weight.

Both mirror the Rust (src/filter/fusion.rs) and check themselves against the stored run: the
prior replay's first column must equal the recorded threshold, the weight replay's 0.25 column
the recorded fused ranks (it prints how many match). Usage:

  bench/replay_rounds.py prior  LABELS.csv DIR [DIR...]
  bench/replay_rounds.py weight LABELS.csv DIR [DIR...]
"""
import csv
import glob
import json
import math
import os
import sys

SOFTNESS = 0.1  # fusion::THRESHOLD_SOFTNESS
GRID = 400  # fusion::THRESHOLD_GRID
PRIORS = [(0.1, 0.0), (0.1, 0.1), (0.1, 0.2), (0.1, 0.3), (0.1, 0.5), (0.15, 0.0), (0.2, 0.0)]
WEIGHTS = [0.0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.5]


def posterior_mean(ranks, centre, sd, broad):
    grid = [(k + 0.5) / GRID for k in range(GRID)]
    beta = [t * (1 - t) for t in grid]
    if centre is None:
        log_prior = [math.log(b) for b in beta]
    elif broad == 0.0:
        log_prior = [-0.5 * ((t - centre) / sd) ** 2 for t in grid]
    else:
        normal = [math.exp(-0.5 * ((t - centre) / sd) ** 2) for t in grid]
        sn, sb = sum(normal), sum(beta)
        log_prior = [math.log((1 - broad) * n / sn + broad * b / sb) for n, b in zip(normal, beta)]
    post = []
    for t, lp in zip(grid, log_prior):
        for q, expert in ranks:
            z = (q - t) / SOFTNESS
            z = z if expert else -z
            lp += -math.log1p(math.exp(-abs(z))) + min(z, 0.0)
        post.append(lp)
    peak = max(post)
    w = [math.exp(l - peak) for l in post]
    return sum(a * t for a, t in zip(w, grid)) / sum(w)


def rank_scores(values):
    n = len(values)
    order = sorted(range(n), key=lambda a: (values[a], a))
    out = [0.0] * n
    i = 0
    while i < n:
        j = i + 1
        while j < n and values[order[j]] == values[order[i]]:
            j += 1
        q = ((i + j - 1) / 2 + 0.5) / n
        for e in order[i:j]:
            out[e] = math.log(q / (1 - q))
        i = j
    return out


def quantiles(values):
    n = len(values)
    return [(round(n / (1 + math.exp(-z)) - 0.5) + 0.5) / n for z in rank_scores(values)]


def accuracy(selected, truth):
    return sum(s == t for s, t in zip(selected, truth)) / len(truth)


def prior(rows, dirs):
    print("run round labels check_theta | " + " ".join(f"sd{sd}/b{b}" for sd, b in PRIORS) + " | Beta(2,2)")
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "round-*.json"))):
            r = json.load(open(path))
            cal = (r.get("review") or {}).get("calibration")
            if not cal:
                continue
            eps = r["episodes"]
            truth = [rows[e["index"]]["is_expert"] == "1" for e in eps]
            ranks = [(e["fused"], t) for e, t in zip(eps, truth) if e.get("reviewed")]
            p = cal.get("prior")
            cells = []
            for sd, b in PRIORS + [(None, None)]:
                centre = p["theta"] if (p and sd is not None) else None
                theta = posterior_mean(ranks, centre, sd, b)
                sel = [t if e.get("reviewed") else e["fused"] >= theta for e, t in zip(eps, truth)]
                cells.append(f"{theta:.3f}:{accuracy(sel, truth):.3f}")
            check = f"{p['theta']:.2f}" if p else "none"
            print(f"{d} {os.path.basename(path)} {len(ranks)} {check} (ran {cal['theta']:.3f}) | " + " ".join(cells))


def weight(rows, dirs):
    print("run check sep ran | " + " ".join(f"w{w}" for w in WEIGHTS) + " | fused ranks reproduced")
    for d in dirs:
        r = json.load(open(os.path.join(d, "round-0.json")))
        eps = r["episodes"]
        truth = [rows[e["index"]]["is_expert"] == "1" for e in eps]
        ret = rank_scores([float(rows[e["index"]]["return"]) for e in eps])
        cls = [(a + b) / 2 for a, b in zip(rank_scores([e["confidence"] for e in eps]), rank_scores([e["min"] for e in eps]))]
        cells, same = [], 0
        for w in WEIGHTS:
            s = [a + b for a, b in zip(ret, cls)] if w == 0.5 else [(1 - w) * a + w * b for a, b in zip(ret, cls)]
            q = quantiles(s)
            if w == 0.25:
                same = sum(abs(a - e["fused"]) < 1e-9 for a, e in zip(q, eps))
            cells.append(f"{accuracy([x >= 0.5 for x in q], truth):.3f}")
        share = r.get("diagnostics", {}).get("share") or {}
        ran = accuracy([e["selected"] for e in eps], truth)
        print(f"{d} used={share.get('used')} {share.get('separation', 0):.2f} {ran:.3f} | " + " ".join(cells) + f" | {same}/{len(eps)}")


def main():
    if len(sys.argv) < 4 or sys.argv[1] not in ("prior", "weight"):
        sys.exit(__doc__)
    rows = {int(r["episode"]): r for r in csv.DictReader(open(sys.argv[2]))}
    (prior if sys.argv[1] == "prior" else weight)(rows, sys.argv[3:])


if __name__ == "__main__":
    main()
