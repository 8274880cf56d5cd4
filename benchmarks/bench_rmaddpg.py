"""R-MADDPG speed on this machine: env steps/s, rollout steps/s, updates/s, and one update vs SB3 TD3.

Run: ``.venv/bin/python benchmarks/bench_rmaddpg.py [--threads 1] [--batch-size 1024] [--json out.json]``.

* ``env steps/s`` — :class:`~effcomm.envs.vec_env.GuideScoutVecEnv` (32 episodes) with random actions;
* ``rollout steps/s`` — R-MADDPG's data collection (joint actor + critic memory + replay insert), no updates;
* ``updates/s`` — R-MADDPG gradient updates (critic Eq. 12 + actors Eq. 13 + soft updates) at the batch size;
* ``TD3 update`` — one SB3 TD3 update (``MultiInputPolicy``, ``net_arch=[64, 64]``, same env, same batch;
  TD3's default policy delay 2 and twin critics), timed in the same process, for comparison.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch


def timed(fn, repeat: int) -> float:
    """Seconds per call of ``fn`` (after one warm-up call). :param fn: callable. :param repeat: calls."""
    fn()
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--n-envs", type=int, default=32)
    parser.add_argument("--updates", type=int, default=100)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    from stable_baselines3 import TD3
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.rmaddpg import RMADDPG
    from effcomm.envs import GuideScoutConfig, GuideScoutEnv
    from effcomm.envs.vec_env import GuideScoutVecEnv

    config = GuideScoutConfig()
    n = args.n_envs
    venv = GuideScoutVecEnv(config, n_envs=n, seed=0)
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (256, n, 4)).astype(np.float32)
    counter = iter(range(10**9))

    def env_step() -> None:
        venv.step(actions[next(counter) % 256])

    env_sps = n / timed(env_step, 2000)

    model = RMADDPG("MultiInputPolicy", venv, seed=0, batch_size=args.batch_size, learning_starts=10**9)
    start = time.perf_counter()
    model.learn(n * 500)
    rollout_sps = n * 500 / (time.perf_counter() - start)
    model.train(2, args.batch_size)
    rmaddpg_update = timed(lambda: model.train(1, args.batch_size), args.updates)

    td3_env = DummyVecEnv([lambda: GuideScoutEnv(config)])
    td3 = TD3(
        "MultiInputPolicy",
        td3_env,
        policy_kwargs={"net_arch": [64, 64]},
        batch_size=args.batch_size,
        learning_starts=2 * args.batch_size,
        gradient_steps=0,
        device="cpu",
        seed=0,
    )
    td3.learn(2 * args.batch_size + 10)
    td3_update = timed(lambda: td3.train(1, args.batch_size), args.updates)

    results = {
        "threads": args.threads,
        "batch_size": args.batch_size,
        "env_steps_per_s": env_sps,
        "rollout_steps_per_s": rollout_sps,
        "rmaddpg_updates_per_s": 1.0 / rmaddpg_update,
        "rmaddpg_update_ms": 1e3 * rmaddpg_update,
        "td3_update_ms": 1e3 * td3_update,
        "ratio_rmaddpg_over_td3": rmaddpg_update / td3_update,
    }
    print(f"torch threads {args.threads}, batch {args.batch_size}, {n} parallel episodes")
    print(f"{'env steps/s (GuideScoutVecEnv, random actions)':<52}{env_sps:>12,.0f}")
    print(f"{'rollout steps/s (R-MADDPG collection, no updates)':<52}{rollout_sps:>12,.0f}")
    print(f"{'R-MADDPG gradient updates/s':<52}{1.0 / rmaddpg_update:>12,.1f}")
    print(f"{'one update, ms':<52}{'R-MADDPG':>12}{'SB3 TD3':>12}")
    print(f"{'':<52}{1e3 * rmaddpg_update:>12.2f}{1e3 * td3_update:>12.2f}")
    print(f"{'ratio R-MADDPG / TD3':<52}{rmaddpg_update / td3_update:>12.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
