#!/usr/bin/env python3
"""Label-free per-episode statistics of the outcome and the behaviour, ranked against the labels.

    episode_stats.py STEM [STEM...]

STEM names a dataset and its labels sidecar (`STEM.zarr`, `STEM.labels.csv`, as the datagen
tool writes them). For each statistic it prints the AUC with which it ranks the expert above
the rest (0.5 is chance; ties count half), then the same against each weak policy alone: the
near-expert checkpoint is where a view must beat the return to be worth fusing. Every
statistic is oriented so that larger should mean "more expert" (a leading minus negates);
the orientation of the behaviour statistics is a guess that a label-free filter could not
check, which is why the correlation with the return is printed beside it.

Outcome statistics come from the per-step reward alone (the return's own evidence, reshaped):
the mean reward of the last 150 steps (the winners' seed rule), of the last quarter, of each
half, the share of steps above 0.5 / 0.8 / 0.9, the first step above 0.8 (earlier is better),
the step by which half the return is earned, the maximum, the 90th percentile, the median, the
minimum over the last 150 steps and its spread. Behaviour statistics come from the actions
(9 joint torques): the mean |a_t - a_{t-1}| (smoothness), its second difference, the mean
|a|, the per-joint spread, the smoothness of the first and last 300 steps, and the share of
steps at the episode's largest |a| (saturation).

Typicality statistics compare episodes with each other (orientation-free: one policy's
episodes act alike, a mix of others does not): each episode's behaviour descriptor (per joint
the mean |a|, the spread of a, the mean |a_t - a_{t-1}|, and the mean |joint velocity|; the
descriptor of `sift::dataset::behaviour`), every entry standardised over the episodes, and
minus the mean distance to the 3 nearest other episodes, among all of them and among the top
half by return (the distance `sift::selection::atypicality` asks by). Printed beside them: the
AUC inside the top half by return, where the return no longer separates.

Needs numpy, and zarr < 3 with lmdb (the datagen virtual environment has them).
"""

import csv
import sys
import warnings

import numpy as np
import zarr

from replay_rounds import auc  # the bench scripts' one ranking AUC (ties count half)

warnings.filterwarnings("ignore", category=FutureWarning)


def statistics(rewards, actions):
    """The statistics of one episode, by name, in a fixed order."""
    n = len(rewards)
    cum = np.cumsum(rewards)
    hit = np.nonzero(rewards > 0.8)[0]
    da = np.diff(actions, axis=0)
    at_max = np.abs(actions) >= 0.99 * np.abs(actions).max()
    return {
        "return": rewards.sum(),
        "last 150 mean": rewards[-150:].mean(),
        "last quarter mean": rewards[int(0.75 * n):].mean(),
        "first half mean": rewards[: n // 2].mean(),
        "second half mean": rewards[n // 2:].mean(),
        "share r > 0.5": (rewards > 0.5).mean(),
        "share r > 0.8": (rewards > 0.8).mean(),
        "share r > 0.9": (rewards > 0.9).mean(),
        "-first r > 0.8": -(hit[0] if len(hit) else n) / n,
        "-half return by": -np.searchsorted(cum, cum[-1] / 2) / n,
        "max": rewards.max(),
        "p90": np.percentile(rewards, 90),
        "median": np.median(rewards),
        "last 150 min": rewards[-150:].min(),
        "-last 150 sd": -rewards[-150:].std(),
        "-|da|": -np.abs(da).mean(),
        "-|d2a|": -np.abs(np.diff(da, axis=0)).mean(),
        "-|a|": -np.abs(actions).mean(),
        "-a sd": -actions.std(axis=0).mean(),
        "-|da| first 300": -np.abs(da[:300]).mean(),
        "-|da| last 300": -np.abs(da[-300:]).mean(),
        "-share at max |a|": -at_max.mean(),
    }


def episodes(path):
    store = zarr.LMDBStore(path, readonly=True, lock=False)
    group = zarr.open_group(store, mode="r")
    rewards = group["rewards"][:]
    actions = group["actions"][:]
    start = 0
    for end in group["episode_ends"][:]:
        yield statistics(rewards[start : end + 1], actions[start : end + 1])
        start = end + 1


def descriptors(path):
    """Each episode's behaviour descriptor (as `sift::dataset::behaviour` computes it)."""
    store = zarr.LMDBStore(path, readonly=True, lock=False)
    group = zarr.open_group(store, mode="r")
    actions = group["actions"][:].astype(np.float64)
    observations = group["observations"]
    # Joint velocity: the last 9 columns of both TriFinger layouts (97 push, 139 lift).
    velocity = np.abs(observations[:, observations.shape[1] - 9 :].astype(np.float64))
    rows, start = [], 0
    for end in group["episode_ends"][:]:
        a = actions[start : end + 1]
        rows.append(np.r_[np.abs(a).mean(0), a.std(0), np.abs(np.diff(a, axis=0)).mean(0),
                          velocity[start : end + 1].mean(0)])
        start = end + 1
    return np.array(rows)


def typicality(rows, among, k=3):
    """Minus the mean distance of each episode to its k nearest other episodes of `among`."""
    sd = rows.std(0)
    keep = sd > 1e-9 * np.abs(rows.mean(0))
    z = (rows[:, keep] - rows[:, keep].mean(0)) / sd[keep]
    dist = np.sqrt(((z[:, None, :] - z[None, :, :]) ** 2).sum(-1))
    np.fill_diagonal(dist, np.inf)
    return -np.sort(dist[:, among], axis=1)[:, :k].mean(1)


def report(stem):
    with open(stem + ".labels.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    stats = list(episodes(stem + ".zarr"))
    if len(stats) != len(rows):
        sys.exit(f"{stem}: {len(stats)} episodes in the dataset, {len(rows)} in the labels")
    expert = np.array([r["is_expert"] == "1" for r in rows])
    policies = sorted({r["policy"] for r, e in zip(rows, expert) if not e})
    print(f"{stem.rsplit('/', 1)[-1]}: {len(rows)} episodes, {expert.sum()} expert")
    print(f"  {'statistic':20s}   AUC  corr(return)  " + "  ".join(policies))
    returns = np.array([s["return"] for s in stats])
    for name in stats[0]:
        values = np.array([s[name] for s in stats])
        corr = np.corrcoef(values, returns)[0, 1] if values.std() > 0 else float("nan")
        per = [
            auc(list(values[expert]), [v for v, r in zip(values, rows) if r["policy"] == p])
            for p in policies
        ]
        cells = "  ".join(f"{a:{len(p)}.2f}" for a, p in zip(per, policies))
        print(f"  {name:20s} {auc(list(values[expert]), list(values[~expert])):5.3f}  {corr:+12.2f}  {cells}")
    rows_d = descriptors(stem + ".zarr")
    top = returns >= np.median(returns)
    print(f"  {'typicality':20s}   AUC  AUC in the top half by return ({top.sum()} episodes, {expert[top].sum()} expert)")
    for name, among in (("typical among all", np.ones(len(rows), bool)), ("typical in top half", top)):
        values = typicality(rows_d, among)
        inside = auc(list(values[top & expert]), list(values[top & ~expert]))
        print(f"  {name:20s} {auc(list(values[expert]), list(values[~expert])):5.3f}  {inside:5.3f}")
    inside = auc(list(returns[top & expert]), list(returns[top & ~expert]))
    print(f"  {'return':20s} {auc(list(returns[expert]), list(returns[~expert])):5.3f}  {inside:5.3f}")


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for stem in sys.argv[1:]:
        report(stem.removesuffix(".zarr"))


if __name__ == "__main__":
    main()
