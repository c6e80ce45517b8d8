#!/usr/bin/env python3
"""The table and plot of a BC-value run (bench/bc_value.sh) from eval_sim.py's --json file.

Policies are named ``s<training seed>-<name>`` (``s0-plain``, ``s1-sift-x3``...). Per name, over
the training seeds: mean return (+- the standard error over the evaluation episodes of the
per-episode mean over training seeds), success and transient success rates, and the paired
differences to ``plain`` and to ``expert``: for every evaluation seed the difference of the two
policies' returns (each averaged over the training seeds), its mean and standard error. Only
evaluation seeds that every policy has finished are counted, so a run cut off mid-chunk still
compares like with like.

Use: tools/bc_value_report.py docs/bc-value-push.json [--plot docs/bc-value-push.png]
(the plot needs matplotlib; without it the table is still printed).
"""
import argparse
import json
import re
from collections import defaultdict

import numpy as np

ORDER = ["plain", "top50", "sift", "sift-x3", "expert"]


def base_name(policy):
    m = re.match(r"^s\d+-(.+)$", policy)
    return m.group(1) if m else policy


def load(path):
    doc = json.load(open(path))
    by = defaultdict(dict)  # policy -> seed -> row
    for r in doc["episodes"]:
        by[r["policy"]][r["seed"]] = r
    common = set.intersection(*(set(v) for v in by.values())) if by else set()
    seeds = sorted(common)
    groups = defaultdict(list)  # base name -> [policy]
    for p in sorted(by):
        groups[base_name(p)].append(p)
    return doc, by, seeds, groups


def per_seed(by, policies, seeds, field):
    """Per evaluation seed, the mean over the policies (training seeds) of `field`."""
    return np.array([np.mean([float(by[p][s][field]) for p in policies]) for s in seeds])


def se(x):
    return float(np.std(x, ddof=1) / np.sqrt(len(x))) if len(x) > 1 else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("json")
    ap.add_argument("--plot", help="write a PNG of the returns per policy here")
    args = ap.parse_args()
    doc, by, seeds, groups = load(args.json)
    names = [n for n in ORDER if n in groups] + sorted(n for n in groups if n not in ORDER)
    ret = {n: per_seed(by, groups[n], seeds, "return") for n in names}
    print(f"{doc['task']}: {len(seeds)} evaluation episodes (seeds {seeds[0]}..{seeds[-1]}) "
          f"in common, training seeds per policy: "
          + ", ".join(f"{n} {len(groups[n])}" for n in names))
    print()
    print("| policy | mean return +- s.e. | success | transient success | vs plain, paired | "
          "vs expert, paired |")
    print("|---|---|---|---|---|---|")
    for n in names:
        succ = per_seed(by, groups[n], seeds, "success").mean()
        trans = per_seed(by, groups[n], seeds, "transient_success").mean()

        def diff(ref):
            if ref not in ret or ref == n:
                return "-"
            d = ret[n] - ret[ref]
            return f"{d.mean():+.0f} +- {se(d):.0f}"

        print(f"| {n} | {ret[n].mean():.0f} +- {se(ret[n]):.0f} | {succ:.2f} | {trans:.2f} | "
              f"{diff('plain')} | {diff('expert')} |")
    if args.plot:
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print(f"(no matplotlib: {args.plot} not written)")
            return
        fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
        rng = np.random.default_rng(0)
        for i, n in enumerate(names):
            for p in groups[n]:
                y = np.array([by[p][s]["return"] for s in seeds])
                ax.scatter(i + rng.uniform(-0.25, 0.25, len(y)), y, s=7, alpha=0.45,
                           color="tab:gray", linewidths=0)
            m, e = ret[n].mean(), se(ret[n])
            ax.errorbar(i, m, yerr=2 * e, fmt="o", color="tab:red", capsize=6, ms=7,
                        label="mean ± 2 s.e. (paired episodes)" if i == 0 else None)
        ax.set_xticks(range(len(names)), names)
        ax.set_ylabel("episode return")
        ax.set_title(f"BC on {doc['task']}: {len(seeds)} paired evaluation episodes "
                     f"x {max(len(g) for g in groups.values())} training seeds")
        ax.grid(axis="y", alpha=0.3)
        ax.legend(loc="lower right")
        fig.tight_layout()
        fig.savefig(args.plot)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
