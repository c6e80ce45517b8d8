#!/usr/bin/env python3
"""What-if replays on the results `sift bench review --results DIR` saves, without refiltering.

A round's RESULT.json holds every episode's fused quantile (`fused`), its classifier's mean and
min p and the reviewed flags; with the labels sidecar (the ground truth, and the return) that is
enough to recompute the two choices the filter makes last:

  prior DIR...    the labels' threshold (fusion::posterior_threshold) under other prior shapes:
                  the normal's sd, and a broad Beta(2, 2) mixed in with weight b, for each round
                  whose labels started from the share check's cut. Column 1 reproduces the run.
  outlier DIR...  the labels' threshold with a likelihood that lets a label be on the wrong
                  side with probability eps whatever its distance from the cut (eps 0: the
                  run's logistic; the column reproduces the run).
  frozen DIR...   the labels' threshold with its prior centred on the unlabelled run's cut
                  (round-0.json's theta_conf) instead of the labelled run's own share check.
  weight DIR...   the top half of the fused rank (round 0, no labels) at other classifier
                  weights (fusion::weighted_fused_quantiles on classifier_view's ranks); a
                  lift study: the 0.25 column reproduces the run where 0.25 is its weight.
  cut RESULT...   the unlabelled cut of the fused rank at other label-free shares: the share
                  check's (as run), the two-view mixture's (diagnostics.expert_fraction), a
                  mixture of the return alone (fusion::Fit on one view), the lower of the
                  check's and a mixture's, and the top half; each file a RESULT.json of a run
                  without labels (`KEEP=DIR bench/filter_suite.sh` or a bench's round-0.json).
                  Column "check" reproduces the run where the check was used.
  tier RESULT...  the same runs' cut (as run) on other rankings: the fused rank (reproduces the
                  run), the fused rank in the return's two tiers (every episode the return's
                  own mixture puts on the expert side first), the return alone, weight 0.1,
                  and the cut at the return's share wherever the check was used.
  returns LABELS...  the return's own mixture per labels sidecar (share, d', the accuracy it
                  expects; label-free) beside the truth's share and the return's AUC.

Both mirror the Rust (src/filter/fusion.rs) and check themselves against the stored run: the
prior replay's first column must equal the recorded threshold, the weight replay's 0.25 column
the recorded fused ranks (it prints how many match). Usage:

  bench/replay_rounds.py prior  LABELS.csv DIR [DIR...]
  bench/replay_rounds.py outlier LABELS.csv DIR [DIR...]
  bench/replay_rounds.py frozen LABELS.csv DIR [DIR...]
  bench/replay_rounds.py weight LABELS.csv DIR [DIR...]
  bench/replay_rounds.py cut    LABELS.csv RESULT.json [RESULT.json...]
  bench/replay_rounds.py tier   LABELS.csv RESULT.json [RESULT.json...]
  bench/replay_rounds.py returns LABELS.csv [LABELS.csv...]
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
OUTLIERS = [0.0, 0.02, 0.05, 0.1, 0.2]  # outlier mode: a label's chance of being on the wrong side


def posterior_mean(ranks, centre, sd, broad, outlier=0.0):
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
            if outlier == 0.0:
                lp += -math.log1p(math.exp(-abs(z))) + min(z, 0.0)
            else:
                # A label on the wrong side with probability `outlier` whatever its distance.
                lp += math.log(outlier + (1 - 2 * outlier) / (1 + math.exp(-z)))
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


def auc(pos, neg):
    """P(a random positive scores above a random negative), ties counted half (nan if a side is
    empty): the ranking AUC the bench scripts report."""
    if not pos or not neg:
        return float("nan")
    return sum((a > b) + 0.5 * (a == b) for a in pos for b in neg) / (len(pos) * len(neg))


def accuracy(selected, truth):
    return sum(s == t for s, t in zip(selected, truth)) / len(truth)


def labelled_rounds(rows, dirs):
    """Each labelled round of the runs in `dirs`: (path, episodes, truth, reviewed ranks,
    calibration)."""
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "round-*.json"))):
            r = json.load(open(path))
            cal = (r.get("review") or {}).get("calibration")
            if not cal:
                continue
            eps = r["episodes"]
            truth = [rows[e["index"]]["is_expert"] == "1" for e in eps]
            ranks = [(e["fused"], t) for e, t in zip(eps, truth) if e.get("reviewed")]
            yield path, eps, truth, ranks, cal


def cell(eps, truth, theta):
    """The threshold and the accuracy of its selection (reviewed episodes select themselves)."""
    sel = [t if e.get("reviewed") else e["fused"] >= theta for e, t in zip(eps, truth)]
    return f"{theta:.3f}:{accuracy(sel, truth):.3f}"


def prior(rows, dirs):
    print("run round labels check_theta | " + " ".join(f"sd{sd}/b{b}" for sd, b in PRIORS) + " | Beta(2,2)")
    for path, eps, truth, ranks, cal in labelled_rounds(rows, dirs):
        p = cal.get("prior")
        cells = []
        for sd, b in PRIORS + [(None, None)]:
            centre = p["theta"] if (p and sd is not None) else None
            cells.append(cell(eps, truth, posterior_mean(ranks, centre, sd, b)))
        check = f"{p['theta']:.2f}" if p else "none"
        print(f"{path} {len(ranks)} {check} (ran {cal['theta']:.3f}) | " + " ".join(cells))


def outlier(rows, dirs):
    print("run round labels | " + " ".join(f"eps{e}" for e in OUTLIERS))
    for path, eps, truth, ranks, cal in labelled_rounds(rows, dirs):
        p = cal.get("prior")
        centre, sd = (p["theta"], p["sd"]) if p else (None, None)
        cells = [cell(eps, truth, posterior_mean(ranks, centre, sd, 0.0, o)) for o in OUTLIERS]
        print(f"{path} {len(ranks)} (ran {cal['theta']:.3f}) | " + " ".join(cells))


def frozen(rows, dirs):
    print("run round labels | ran | the unlabelled run's cut as the prior's centre (sd 0.1)")
    for path, eps, truth, ranks, cal in labelled_rounds(rows, dirs):
        r0 = json.load(open(os.path.join(os.path.dirname(path), "round-0.json")))
        p = cal.get("prior")
        theta = posterior_mean(ranks, r0["theta_conf"], p["sd"] if p else 0.1, 0.0)
        print(f"{path} {len(ranks)} | {cell(eps, truth, cal['theta'])} | {cell(eps, truth, theta)}")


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


EM_ITERATIONS, MIN_VARIANCE, WEIGHT_FLOOR = 200, 0.01, 0.02  # fusion.rs


def standardise(values):
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / n)
    return [(v - mean) / sd if sd > 0 else 0.0 for v in values]


def mixture_posterior(views):
    """fusion::Fit::new's posterior p(expert | views): a two-class diagonal normal mixture by EM
    (the expert component the one with the higher mean in the first view)."""
    scores = [standardise(v) for v in views]
    n = len(scores[0])
    post = [1.0 if scores[0][e] > 0 else 0.0 for e in range(n)]
    params = [[0.0, 1.0, 0.0, 1.0] for _ in scores]
    weight = 0.5
    for _ in range(EM_ITERATIONS):
        weight = min(max(sum(post) / n, WEIGHT_FLOOR), 1 - WEIGHT_FLOOR)
        for k, s in enumerate(scores):
            out = []
            for wf in (lambda w: w, lambda w: 1 - w):
                total = max(sum(wf(w) for w in post), 1e-9)
                m = sum(wf(w) * x for x, w in zip(s, post)) / total
                v = sum(wf(w) * (x - m) ** 2 for x, w in zip(s, post)) / total
                out += [m, max(v, MIN_VARIANCE)]
            params[k] = out
        new = []
        for e in range(n):
            lr = math.log(weight / (1 - weight))
            for s, p in zip(scores, params):
                x = s[e]
                lr += -0.5 * (math.log(p[1]) + (x - p[0]) ** 2 / p[1]) + 0.5 * (math.log(p[3]) + (x - p[2]) ** 2 / p[3])
            new.append(1 / (1 + math.exp(-lr)) if lr >= 0 else math.exp(lr) / (1 + math.exp(lr)))
        post = new
    return [1 - w for w in post] if params[0][0] < params[0][2] else post


def mixture_share(views):
    """fusion::Fit::new's expert fraction: a two-class diagonal normal mixture by EM."""
    post = mixture_posterior(views)
    return sum(post) / len(post)


def check_share(share):
    """The share the run's check cut at before any bound (the trusted rank's peak where there was
    one), or the top half where the check was not used."""
    if not share.get("used"):
        return 0.5
    return (share.get("trusted") or {}).get("share", share.get("share"))


def cut(rows, files):
    print("run truth | check (used) mix ret | ran | top-half check mix ret min(check,mix) min(check,ret) | best (share)")
    for path in files:
        r = json.load(open(path))
        eps = r["episodes"]
        truth = [rows[e["index"]]["is_expert"] == "1" for e in eps]
        d = r.get("diagnostics") or {}
        share = d.get("share") or {}
        check = check_share(share)
        mix = d["expert_fraction"]
        ret = mixture_share([[float(rows[e["index"]]["return"]) for e in eps]])
        at = lambda s: accuracy([e["fused"] >= 1 - s - 1e-12 for e in eps], truth)
        shares = [0.5, check, mix, ret, min(check, mix), min(check, ret)]
        best = max((at(k / len(eps)), k / len(eps)) for k in range(len(eps) + 1))
        ran = accuracy([e["selected"] for e in eps], truth)
        print(f"{os.path.basename(path)} {sum(truth) / len(truth):.2f} | {check:.2f} ({share.get('used')}) {mix:.2f} {ret:.2f} | {ran:.3f} | "
              + " ".join(f"{at(s):.3f}" for s in shares) + f" | {best[0]:.3f} ({best[1]:.2f})")


def tier(rows, files):
    """The cut as run (the same share) on other rankings: the fused rank (reproduces the run), the
    fused rank inside the return's two-class tiers (every episode the return's mixture puts on
    the expert side ahead of every other, the fused rank within each), the return alone and the
    fused rank at classifier weight 0.1; then, wherever the check was used, the cut at the
    return's own share on the fused and the tiered rank."""
    print("run truth | cut ret_share | ran | fused tier return w0.1 | at the return's share: fused tier | tier_top tier_size")
    for path in files:
        r = json.load(open(path))
        eps = r["episodes"]
        n = len(eps)
        truth = [rows[e["index"]]["is_expert"] == "1" for e in eps]
        returns = [float(rows[e["index"]]["return"]) for e in eps]
        share = (r.get("diagnostics") or {}).get("share") or {}
        # The run's cut: the check's share, lowered to the return's where that bound it.
        cut_share = min(check_share(share), share.get("return_bound") or 1.0)
        post = mixture_posterior([returns])
        upper = [p >= 0.5 for p in post]

        def at_cut(q, share=cut_share):
            # The Rust cut: a quantile at or above 1 - share.
            return accuracy([x >= 1 - share - 1e-12 for x in q], truth)

        fused = [e["fused"] for e in eps]
        ret = rank_scores(returns)
        cls = [(a + b) / 2 for a, b in zip(rank_scores([e["confidence"] for e in eps]), rank_scores([e["min"] for e in eps]))]
        ran = accuracy([e["selected"] for e in eps], truth)
        rankings = [fused, quantiles([q + u for q, u in zip(fused, upper)]), quantiles(returns), quantiles([0.9 * a + 0.1 * b for a, b in zip(ret, cls)])]
        cells = [at_cut(q) for q in rankings]
        # The return's share wherever the check was used (above or below it), untiered and tiered.
        at_return = sum(post) / n if share.get("used") else 0.5
        cells += [at_cut(rankings[0], at_return), at_cut(rankings[1], at_return)]
        print(f"{os.path.basename(path)} {sum(truth) / n:.2f} | {cut_share:.2f} {sum(post) / n:.2f} | {ran:.3f} | "
              + " ".join(f"{c:.3f}" for c in cells) + f" | {sum(t for t, u in zip(truth, upper) if u)}/{sum(upper)}")


def returns_mode(paths):
    """The return's own two-class mixture on each labels sidecar (label-free: its expert share,
    its components' separation d', the accuracy it expects of posterior >= 0.5), beside the
    truth (the share, the return's ranking AUC) that it is meant to predict."""
    print("labels episodes | share d' expected_accuracy | truth_share return_auc")
    for path in paths:
        rows = list(csv.DictReader(open(path)))
        returns = [float(r["return"]) for r in rows]
        truth = [r["is_expert"] == "1" for r in rows]
        post = mixture_posterior([returns])
        n = len(rows)
        w = sum(post) / n
        m1 = sum(p * x for p, x in zip(post, returns)) / max(w * n, 1e-9)
        m0 = sum((1 - p) * x for p, x in zip(post, returns)) / max((1 - w) * n, 1e-9)
        v1 = sum(p * (x - m1) ** 2 for p, x in zip(post, returns)) / max(w * n, 1e-9)
        v0 = sum((1 - p) * (x - m0) ** 2 for p, x in zip(post, returns)) / max((1 - w) * n, 1e-9)
        d = (m1 - m0) / math.sqrt((v1 + v0) / 2) if v1 + v0 > 0 else 0.0
        expected = sum(max(p, 1 - p) for p in post) / n
        pos = [x for x, t in zip(returns, truth) if t]
        neg = [x for x, t in zip(returns, truth) if not t]
        print(f"{os.path.basename(path)} {n} | {w:.2f} {d:.2f} {expected:.3f} | {sum(truth) / n:.2f} {auc(pos, neg):.3f}")


def main():
    if len(sys.argv) >= 3 and sys.argv[1] == "returns":
        return returns_mode(sys.argv[2:])
    modes = {"prior": prior, "outlier": outlier, "frozen": frozen, "weight": weight, "cut": cut, "tier": tier}
    if len(sys.argv) < 4 or sys.argv[1] not in modes:
        sys.exit(__doc__)
    rows = {int(r["episode"]): r for r in csv.DictReader(open(sys.argv[2]))}
    modes[sys.argv[1]](rows, sys.argv[3:])


if __name__ == "__main__":
    main()
