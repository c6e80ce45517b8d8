#!/usr/bin/env python3
"""The official LeRobot library's side of Sift's LeRobot v3.0 checks.

Two commands, both run with the official `lerobot-dataset` package (the standalone
`LeRobotDataset`, which imports torch; too heavy for CI, so their outputs are shipped as
fixtures under tests/fixtures/lerobot/ and the Rust tests compare against them):

  make-fixture ZARR OUT   writes a small LeRobot v3.0 dataset with the official writer
                          (LeRobotDataset.create / add_frame / save_episode / finalize) from the
                          first episodes of a TriFinger Zarr dataset (Sift's built-in sample),
                          cut to a few frames each (--episodes, --frames), with a generic layout: observation.state
                          (joint positions and velocities), observation.environment_state
                          (object position and goal), action, next.reward, next.done and a small
                          video (observation.images.top).
  dump DIR OUT.json       loads DIR with the official LeRobotDataset and writes what it read:
                          episodes, frame counts, per-episode sums and first/last rows of every
                          numeric feature, tasks, and each episode's video timestamps.

Regenerate the fixtures (tests/fixtures/lerobot/README.md says when) with
  .venv-lerobot/bin/python tools/lerobot_official.py make-fixture assets/sample.zarr \
      tests/fixtures/lerobot/sample-generic
  target/release/sift export tests/fixtures/lerobot/sample-generic \
      --selection tests/fixtures/lerobot/selection.json --format lerobot --out /tmp/sift-export
  .venv-lerobot/bin/python tools/lerobot_official.py dump /tmp/sift-export \
      tests/fixtures/lerobot/sift-export.official.json
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

FPS = 50
EPISODES = 5
FRAMES = 40
IMAGE_HW = 16
# Columns of the v1 push observation (TRIFINGER.md section 3).
JOINT_POSITION = slice(69, 78)
JOINT_VELOCITY = slice(88, 97)
OBJECT_POSITION = slice(42, 45)
DESIRED_GOAL = slice(45, 48)


def make_fixture(zarr_path: Path, out: Path, episodes: int, frames: int) -> None:
    import zarr
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    root = zarr.open(zarr.LMDBStore(str(zarr_path), readonly=True, lock=False), mode="r")
    obs = np.asarray(root["observations"])
    actions = np.asarray(root["actions"])
    rewards = np.asarray(root["rewards"])
    ends = np.asarray(root["episode_ends"])
    features = {
        "observation.state": {
            "dtype": "float32",
            "shape": (18,),
            "names": [f"joint_position_{i}" for i in range(9)]
            + [f"joint_velocity_{i}" for i in range(9)],
        },
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (6,),
            "names": ["object_x", "object_y", "object_z", "goal_x", "goal_y", "goal_z"],
        },
        "action": {"dtype": "float32", "shape": (9,), "names": [f"torque_{i}" for i in range(9)]},
        "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
        "next.done": {"dtype": "bool", "shape": (1,), "names": None},
        "observation.images.top": {
            "dtype": "video",
            "shape": (IMAGE_HW, IMAGE_HW, 3),
            "names": ["height", "width", "channels"],
        },
    }
    if out.exists():
        shutil.rmtree(out)
    ds = LeRobotDataset.create(
        repo_id="sift/sample-generic",
        fps=FPS,
        features=features,
        root=out,
        robot_type="trifinger_sim",
        use_videos=True,
        vcodec="h264",
    )
    tasks = ["push the cube to the goal", "push the cube, weak policy"]
    start = 0
    for e in range(episodes):
        end = int(ends[e]) + 1
        rows = range(start, min(end, start + frames) if frames > 0 else end)
        start = end
        last = len(rows) - 1
        for k, r in enumerate(rows):
            o = obs[r]
            # A deterministic image: brightness follows the object's height and the frame.
            image = np.full((IMAGE_HW, IMAGE_HW, 3), (k * 5 + e * 40) % 256, dtype=np.uint8)
            ds.add_frame(
                {
                    "observation.state": np.concatenate([o[JOINT_POSITION], o[JOINT_VELOCITY]]),
                    "observation.environment_state": np.concatenate(
                        [o[OBJECT_POSITION], o[DESIRED_GOAL]]
                    ),
                    "action": actions[r].astype(np.float32),
                    "next.reward": np.array([rewards[r]], dtype=np.float32),
                    "next.done": np.array([k == last]),
                    "observation.images.top": image,
                    "task": tasks[e % 2],
                }
            )
        ds.save_episode()
    ds.finalize()
    # The writer's scratch images are not part of the dataset.
    shutil.rmtree(out / "images", ignore_errors=True)


def dump(path: Path, out: Path) -> None:
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id="sift/check", root=path)
    meta = ds.meta
    numeric = [
        k
        for k, f in meta.features.items()
        if f["dtype"] in ("float32", "float64", "int64", "bool") and k != "index"
    ]
    hf = ds.hf_dataset.with_format(None)
    table = {k: np.asarray(hf[k], dtype=np.float64).reshape(len(hf), -1) for k in numeric}
    episodes = []
    for ep in meta.episodes:
        lo, hi = int(ep["dataset_from_index"]), int(ep["dataset_to_index"])
        entry = {
            "episode_index": int(ep["episode_index"]),
            "length": int(ep["length"]),
            "from": lo,
            "to": hi,
            "tasks": list(ep["tasks"]),
            "sums": {k: table[k][lo:hi].sum(axis=0).tolist() for k in numeric},
            "first": {k: table[k][lo].tolist() for k in numeric},
            "last": {k: table[k][hi - 1].tolist() for k in numeric},
            "videos": {
                key: {
                    "chunk_index": int(ep[f"videos/{key}/chunk_index"]),
                    "file_index": int(ep[f"videos/{key}/file_index"]),
                    "from_timestamp": float(ep[f"videos/{key}/from_timestamp"]),
                    "to_timestamp": float(ep[f"videos/{key}/to_timestamp"]),
                }
                for key in meta.video_keys
            },
        }
        episodes.append(entry)
    # Frames through the official __getitem__ path where it needs no video decoder (torchvision
    # 0.29 has no VideoReader and torchcodec is not installed): each episode's first and last.
    getitem_checked = 0
    if not meta.video_keys:
        for ep in episodes:
            for i in (ep["from"], ep["to"] - 1):
                frame = ds[i]
                for k in numeric:
                    got = np.asarray(frame[k], dtype=np.float64).reshape(-1)
                    assert np.allclose(got, table[k][i]), (k, i)
                getitem_checked += 1
    # The video frames at each episode's first and last timestamp, decoded with PyAV from the
    # file and time the metadata give: a mean pixel value per frame.
    if meta.video_keys:
        import av

        for ep in episodes:
            for key, v in ep["videos"].items():
                path_root = Path(path)
                rel = meta.info["video_path"].format(
                    video_key=key, chunk_index=v["chunk_index"], file_index=v["file_index"]
                )
                with av.open(str(path_root / rel)) as container:
                    frames = [
                        (float(f.time), float(f.to_ndarray(format="rgb24").mean()))
                        for f in container.decode(video=0)
                    ]
                last_t = v["to_timestamp"] - 1.0 / meta.fps

                def at(t):
                    return min(frames, key=lambda f: abs(f[0] - t))[1]

                v["first_frame_mean"] = at(v["from_timestamp"])
                v["last_frame_mean"] = at(last_t)
    result = {
        "codebase_version": meta.info["codebase_version"],
        "fps": meta.fps,
        "total_episodes": meta.total_episodes,
        "total_frames": meta.total_frames,
        "num_frames": ds.num_frames,
        "features": sorted(meta.features),
        "tasks": sorted(meta.tasks.index.tolist()),
        "stats_keys": sorted(meta.stats) if meta.stats else [],
        "getitem_checked": getitem_checked,
        "episodes": episodes,
    }
    out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    make = sub.add_parser("make-fixture")
    make.add_argument("zarr", type=Path)
    make.add_argument("out", type=Path)
    make.add_argument("--episodes", type=int, default=EPISODES)
    make.add_argument("--frames", type=int, default=FRAMES, help="frames per episode (0: all)")
    d = sub.add_parser("dump")
    d.add_argument("dataset", type=Path)
    d.add_argument("out", type=Path)
    args = parser.parse_args()
    if args.command == "make-fixture":
        make_fixture(args.zarr, args.out, args.episodes, args.frames)
    else:
        dump(args.dataset, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
