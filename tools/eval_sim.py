#!/usr/bin/env python3
"""Evaluate Sift policies in the official simulated TriFinger environment.

The environment is the one the shared datasets were recorded in: ``trifinger_rl_datasets``'
``TriFingerDatasetEnv`` (gymnasium id ``trifinger-cube-<task>-sim-mixed-v0``, no dataset download)
over ``SimTriFingerCubeEnv`` of ``trifinger_simulation`` on PyBullet, with ``flatten_obs=True`` so
observations come in the v1 layout a Sift policy was trained on. The policy runs in a child
``sift act POLICY_DIR`` process: each step writes one observation (obs_dim little-endian f32) to
its stdin and reads 9 little-endian f32 torques back, so the harness holds no network code.

Episode protocol (as the datasets' "hard" protocol): seed numpy, ``random`` and the move_cube task
RNG with the episode seed, ``env.reset()`` (new cube pose and goal), ``env.reset_fingers(500)``
(fingers to the rest pose, cube settles; the episode then has exactly 750 push / 1500 lift
steps), then step the policy's actions, clipped to the action space, until truncation.
Episode seeds are ``--seed + i`` (default 900000 +; the shared datasets used 100000-500000 +).

Reported per policy over N episodes: mean return (and its standard deviation), success rate
(goal reached at the last step, the env's ``has_achieved``), transient success rate (reached at
any step) and mean momentary success (fraction of steps at the goal).

Set-up (its own venv; not part of the tests, about 30 s):
    python3 -m venv .venv-sim
    .venv-sim/bin/pip install trifinger-simulation==2.0.0 trifinger-rl-datasets==1.0.3 "zarr<3" lmdb numpy
Use:
    .venv-sim/bin/python tools/eval_sim.py POLICY_DIR [POLICY_DIR ...] -n 20 --workers 2 --json out.json
"""
import argparse
import json
import logging
import multiprocessing as mp
import os
import random
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore")
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ENV_ID = {"push": "trifinger-cube-push-sim-mixed-v0", "lift": "trifinger-cube-lift-sim-mixed-v0"}
RESET_TIME_MS = 500
ACTION_DIM = 9


def make_env(task):
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
        import gymnasium as gym
        import trifinger_rl_datasets  # noqa: F401  (registers the env ids)
        import trifinger_simulation.tasks.move_cube  # noqa: F401
    logging.getLogger("trifinger_rl_datasets.SimTriFingerCubeEnv").setLevel(logging.ERROR)
    return gym.make(ENV_ID[task], disable_env_checker=True, flatten_obs=True).unwrapped


class SiftActor:
    """One `sift act` child process speaking the raw f32 protocol."""

    def __init__(self, sift, policy_dir, obs_dim):
        self.obs_dim = obs_dim
        self.proc = subprocess.Popen(
            [str(sift), "act", str(policy_dir)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            bufsize=0,
        )
        self.out_bytes = ACTION_DIM * 4

    def __call__(self, obs):
        obs = np.asarray(obs, dtype="<f4")
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"observation of shape {obs.shape}, policy expects ({self.obs_dim},)")
        self.proc.stdin.write(obs.tobytes())
        got = b""
        while len(got) < self.out_bytes:
            chunk = self.proc.stdout.read(self.out_bytes - len(got))
            if not chunk:
                raise RuntimeError(f"sift act exited (code {self.proc.poll()}) without an action")
            got += chunk
        return np.array(struct.unpack("<9f", got), dtype=np.float32)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=10)


_WORKER = {}


def _seed_all(seed):
    import trifinger_simulation.tasks.move_cube as move_cube

    np.random.seed(seed)
    random.seed(seed)
    move_cube.seed(seed)


def run_episode(job):
    """job = (policy_dir, task, obs_dim, seed, sift). Runs in a worker process."""
    policy_dir, task, obs_dim, seed, sift = job
    if "env" not in _WORKER:
        _WORKER["env"] = make_env(task)
        _WORKER["actors"] = {}
    env = _WORKER["env"]
    actors = _WORKER["actors"]
    if policy_dir not in actors:
        actors[policy_dir] = SiftActor(sift, policy_dir, obs_dim)
    actor = actors[policy_dir]
    low, high = env.action_space.low, env.action_space.high
    t0 = time.time()
    _seed_all(seed)
    env.reset()
    obs, _ = env.reset_fingers(RESET_TIME_MS)
    ret, steps, momentary, transient = 0.0, 0, 0, False
    while True:
        action = np.clip(actor(obs), low, high).astype(np.float32)
        obs, rew, _, truncated, info = env.step(action)
        ret += float(rew)
        steps += 1
        if info["has_achieved"]:
            momentary += 1
            transient = True
        if truncated:
            break
    return {
        "policy": policy_dir,
        "seed": seed,
        "return": ret,
        "steps": steps,
        "success": bool(info["has_achieved"]),
        "transient_success": transient,
        "momentary_success": momentary / max(steps, 1),
        "seconds": time.time() - t0,
    }


def summarise(rows):
    r = np.array([x["return"] for x in rows])
    return {
        "episodes": len(rows),
        "mean_return": float(r.mean()),
        "std_return": float(r.std(ddof=1)) if len(r) > 1 else 0.0,
        "success_rate": float(np.mean([x["success"] for x in rows])),
        "transient_success_rate": float(np.mean([x["transient_success"] for x in rows])),
        "mean_momentary_success": float(np.mean([x["momentary_success"] for x in rows])),
        "env_steps_per_s": float(sum(x["steps"] for x in rows) / max(sum(x["seconds"] for x in rows), 1e-9)),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("policies", nargs="+", help="policy directories written by sift train-bc")
    ap.add_argument("-n", "--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=900000, help="seed of the first episode")
    ap.add_argument("--workers", type=int, default=1, help="simulator processes")
    ap.add_argument("--sift", default=str(ROOT / "target" / "release" / "sift"))
    ap.add_argument("--json", help="write every episode and the summaries here")
    args = ap.parse_args()

    jobs = []
    tasks = set()
    for p in args.policies:
        meta = json.loads((Path(p) / "policy.json").read_text())
        if meta.get("layout") != "v1":
            sys.exit(f"{p}: layout {meta.get('layout')}; the simulator speaks v1 observations")
        tasks.add(meta["task"])
        jobs += [(str(p), meta["task"], int(meta["obs_dim"]), args.seed + i, args.sift)
                 for i in range(args.episodes)]
    if len(tasks) != 1:
        sys.exit(f"policies of several tasks {sorted(tasks)}: evaluate each task on its own")
    # Interleave policies so that every worker serves each policy's child process.
    t0 = time.time()
    with mp.get_context("fork").Pool(args.workers) as pool:
        rows = pool.map(run_episode, jobs, chunksize=1)
    summaries = {}
    for p in args.policies:
        mine = sorted((x for x in rows if x["policy"] == str(p)), key=lambda x: x["seed"])
        summaries[str(p)] = summarise(mine)
        s = summaries[str(p)]
        print(
            f"{p}: {s['episodes']} episodes, return {s['mean_return']:.1f} +- {s['std_return']:.1f}, "
            f"success {s['success_rate']:.2f}, transient {s['transient_success_rate']:.2f}, "
            f"momentary {s['mean_momentary_success']:.2f}",
            flush=True,
        )
    print(f"({len(rows)} episodes in {time.time() - t0:.0f} s with {args.workers} workers)")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"seed": args.seed, "task": tasks.pop(), "summaries": summaries, "episodes": rows},
            indent=1))


if __name__ == "__main__":
    main()
