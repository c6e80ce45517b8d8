"""Baseline for `sift bench load`: zarr-python 2 reading every array of a v1 dataset in full,
with the official loader's clip of the observations, and reporting the same JSON fields.

usage: .venv/bin/python bench/zarr_python_load.py DATASET
(the venv of ./scripts/test has zarr<3, lmdb and numpy)
"""
import json
import resource
import sys
import time
import warnings

import numpy as np
import zarr

warnings.simplefilter("ignore")

LOW = {97: None, 139: None}


def bounds(obs_dim):
    """Per-column bounds of TRIFINGER.md section 4, in the v1 field order."""
    jp_lo, jp_hi = [-0.33, 0.0, -2.7] * 3, [1.0, 1.57, 0.0] * 3
    kp_lo, kp_hi = [-0.6, -0.6, 0.0] * 8, [0.6, 0.6, 0.3] * 8
    pos_lo, pos_hi = [-0.3, -0.3, 0.0], [0.3, 0.3, 0.3]
    goal = (pos_lo, pos_hi) if obs_dim == 97 else (kp_lo, kp_hi)
    parts = [
        goal,
        ([-0.397] * 9, [0.397] * 9),
        ([0.0], [1.0]),
        ([0.0], [0.3]),
        (kp_lo, kp_hi),
        ([-1.0] * 4, [1.0] * 4),
        (pos_lo, pos_hi),
        goal,
        ([0.0] * 3, [1.0] * 3),
        ([-0.6, -0.6, 0.0] * 3, [0.6, 0.6, 0.6] * 3),
        ([-5.0] * 9, [5.0] * 9),
        (jp_lo, jp_hi),
        ([0.0], [20.0]),
        ([-0.397] * 9, [0.397] * 9),
        ([-10.0] * 9, [10.0] * 9),
    ]
    lo = np.concatenate([np.array(p[0], np.float32) for p in parts])
    hi = np.concatenate([np.array(p[1], np.float32) for p in parts])
    assert lo.shape[0] == obs_dim, lo.shape
    return lo, hi


t0 = time.perf_counter()
root = zarr.open(zarr.LMDBStore(sys.argv[1], readonly=True, lock=False), mode="r")
obs = root["observations"][:]
lo, hi = bounds(obs.shape[1])
np.clip(obs, lo, hi, out=obs)
arrays = [obs, root["actions"][:], root["rewards"][:], root["timeouts"][:], root["episode_ends"][:]]
seconds = time.perf_counter() - t0
nbytes = sum(a.nbytes for a in arrays[:4])
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(json.dumps({
    "seconds": seconds,
    "bytes": nbytes,
    "gb_per_s": nbytes / seconds / 1e9,
    "obs_gb_per_s": obs.nbytes / seconds / 1e9,
    "peak_rss_bytes": peak,
    "rss_ratio": peak / nbytes,
    "blosc_threads": "zarr default",
}))
