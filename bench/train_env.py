"""Throughput of the batched search env (``autonomy.train.search_env``) in UAV-steps per second.

Run by hand: ``.venv/bin/python bench/train_env.py [--threads N]``. For E = 1, 64 and 1024 parallel
environments of the paper scenario (5 UAVs, 100 x 100 cells), random headings, it times ``step`` alone
(flight, frames, sensor, count updates, Eq. (13) fusion, rewards) and ``step`` plus the learner's
observation vectors (``features``), after one warm-up step. Issue 6's target: 200,000 UAV-steps/s.
"""

from __future__ import annotations

import argparse
import time

import torch

from autonomy.train.search_env import SearchEnv, SearchEnvConfig


def bench(n_envs: int, steps: int, with_features: bool) -> float:
    env = SearchEnv(SearchEnvConfig(), n_envs=n_envs, seed=0)
    env.reset(seed=0)
    g = torch.Generator().manual_seed(0)
    acts = [torch.randint(0, env.n_actions, (env.E, env.M), generator=g) for _ in range(steps + 1)]
    obs, *_ = env.step(action=acts[0])  # warm-up
    t0 = time.perf_counter()
    for a in acts[1:]:
        obs, *_ = env.step(action=a)
        if with_features:
            env.features(obs)
    dt = time.perf_counter() - t0
    return steps * env.E * env.M / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"search env throughput, torch {torch.__version__}, {args.threads} thread(s)")
    print(f"{'envs':>6} {'UAVs':>6} {'step only':>16} {'step + features':>18}")
    for n_envs, steps in ((1, 200), (64, 40), (1024, 5)):
        a = bench(n_envs, steps, False)
        b = bench(n_envs, steps, True)
        print(f"{n_envs:>6} {n_envs * 5:>6} {a:>11,.0f} UAV-steps/s {b:>11,.0f} UAV-steps/s", flush=True)


if __name__ == "__main__":
    main()
