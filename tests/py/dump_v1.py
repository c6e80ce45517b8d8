"""Open a v1 dataset with zarr-python 2's LMDBStore and dump each array's raw bytes.

usage: dump_v1.py DATASET OUT_DIR
Writes OUT_DIR/<array>.bin (C order, little-endian) and OUT_DIR/meta.json (shape, dtype, and the
compressor of every array), for the Rust cross-check test.
"""
import json
import sys
import warnings

import zarr

warnings.simplefilter("ignore")
src, out = sys.argv[1], sys.argv[2]
root = zarr.open(zarr.LMDBStore(src, readonly=True, lock=False), mode="r")
meta = {}
for name in ("observations", "actions", "rewards", "timeouts", "episode_ends"):
    arr = root[name]
    data = arr[:]
    with open(f"{out}/{name}.bin", "wb") as f:
        f.write(data.astype(data.dtype.newbyteorder("<")).tobytes())
    meta[name] = {
        "shape": list(arr.shape),
        "dtype": arr.dtype.str,
        "chunks": list(arr.chunks),
        "compressor": arr.compressor.get_config() if arr.compressor else None,
    }
with open(f"{out}/meta.json", "w") as f:
    json.dump(meta, f)
