"""R-MADDPG speed on this machine: one update against SB3 TD3's, env and rollout speed, evaluation time.

Run: ``.venv/bin/python benchmarks/bench_rmaddpg.py [--threads 1] [--batch-size 1024] [--repeat 5]``.

Everything is timed in one process, interleaved over ``--repeat`` rounds, and the best round of each is
reported (the development machine is a shared 2-core VM whose speed drifts), with a calibration of the
machine's speed (:func:`calibration_s` of ``bench_eval.py``):

* ``update, ms`` — one gradient update at the batch size: SB3 TD3 (``MultiInputPolicy``,
  ``net_arch=[64, 64]``, TD3's defaults: twin critics, policy delay 2), R-MADDPG as the paper has it
  (actors every update, Adam's per-tensor loop: ``policy_delay=1``, ``optimizer_kwargs={}``) and with the
  default recipe's settings (``agents/hyperparams/rmaddpg.yml``: fused Adam, its ``policy_delay``);
  the ratios to TD3 are the target of issue 9 (≤ 1.5×);
* ``env steps/s`` — :class:`~effcomm.envs.vec_env.GuideScoutVecEnv` (32 episodes) with random actions;
* ``rollout steps/s`` — R-MADDPG's data collection (joint actor + critic memory + replay insert);
* with ``--eval-episodes N`` (0 to skip): evaluating a checkpoint decentrally on N episodes against
  HC (2 Phase) on the same episodes (``effcomm eval``'s evaluator, ``--workers`` processes).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_eval import calibration_s  # noqa: E402


def best_of(fns: dict[str, Any], repeat: int, calls: int) -> dict[str, float]:
    """Seconds per call of each function: best of ``repeat`` interleaved rounds of ``calls`` calls."""
    best = {name: float("inf") for name in fns}
    for fn in fns.values():
        fn()  # warm-up
    for _ in range(repeat):
        for name, fn in fns.items():
            start = time.perf_counter()
            for _ in range(calls):
                fn()
            best[name] = min(best[name], (time.perf_counter() - start) / calls)
    return best


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--n-envs", type=int, default=32)
    parser.add_argument("--updates", type=int, default=20, help="updates per round")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds (best is reported)")
    parser.add_argument("--eval-episodes", type=int, default=0, help="also time a checkpoint's evaluation")
    parser.add_argument("--checkpoint", type=Path, default=None, help="checkpoint for --eval-episodes")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    import yaml
    from stable_baselines3 import TD3
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.rmaddpg import RMADDPG
    from agents.train import HYPERPARAMS
    from effcomm.envs import GuideScoutConfig, GuideScoutEnv
    from effcomm.envs.vec_env import GuideScoutVecEnv

    config = GuideScoutConfig()
    n, bs = args.n_envs, args.batch_size
    calibration = calibration_s()
    venv = GuideScoutVecEnv(config, n_envs=n, seed=0)
    venv.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (256, n, 4)).astype(np.float32)
    counter = iter(range(10**9))
    env_step = best_of({"env": lambda: venv.step(actions[next(counter) % 256])}, args.repeat, 200)["env"]

    default = yaml.safe_load(HYPERPARAMS.read_text())["default"]
    variants = {
        "rmaddpg_paper": {"policy_delay": 1, "policy_kwargs": {"optimizer_kwargs": {}}},
        "rmaddpg_default": {"policy_delay": int(default.get("policy_delay", 1))},
    }
    models = {}
    for name, kwargs in variants.items():
        env = GuideScoutVecEnv(config, n_envs=n, seed=0)
        model = RMADDPG("MultiInputPolicy", env, seed=0, batch_size=bs, learning_starts=10**9, **kwargs)
        start = time.perf_counter()
        model.learn(n * 200)
        rollout_sps = n * 200 / (time.perf_counter() - start)
        models[name] = model
    td3 = TD3(
        "MultiInputPolicy",
        DummyVecEnv([lambda: GuideScoutEnv(config)]),
        policy_kwargs={"net_arch": [64, 64]},
        batch_size=bs,
        learning_starts=2 * bs,
        gradient_steps=0,
        device="cpu",
        seed=0,
    )
    td3.learn(2 * bs + 10)
    fns: dict[str, Any] = {"td3": lambda: td3.train(1, bs)}
    for name, model in models.items():
        fns[name] = lambda model=model: model.train(1, bs)
    update = best_of(fns, args.repeat, args.updates)
    results: dict[str, Any] = {
        "threads": args.threads,
        "batch_size": bs,
        "calibration": calibration,
        "env_steps_per_s": n / env_step,
        "rollout_steps_per_s": rollout_sps,
        "update_ms": {k: 1e3 * v for k, v in update.items()},
        "ratio_to_td3": {k: update[k] / update["td3"] for k in models},
    }
    print(f"torch threads {args.threads}, batch {bs}, {n} parallel episodes; calibration {calibration}")
    print(f"{'env steps/s (GuideScoutVecEnv, random actions)':<52}{n / env_step:>12,.0f}")
    print(f"{'rollout steps/s (R-MADDPG collection, no updates)':<52}{rollout_sps:>12,.0f}")
    print(f"{'one update, ms (best of interleaved rounds)':<52}{'ms':>12}{'÷ TD3':>10}")
    for name, seconds in update.items():
        print(f"  {name:<50}{1e3 * seconds:>12.2f}{seconds / update['td3']:>10.2f}")

    if args.eval_episodes > 0:
        from effcomm.evaluation import failure_probability

        ckpt = str(args.checkpoint) if args.checkpoint else None
        if ckpt is None:
            raise SystemExit("--eval-episodes needs --checkpoint")
        timing = {}
        for spec in ("hc-2phase", ckpt, "hc-2phase", ckpt):
            r = failure_probability(spec, config, args.eval_episodes, seed=1, workers=args.workers)
            timing[spec] = min(timing.get(spec, float("inf")), r.seconds)
        results["eval_seconds"] = timing
        results["eval_ratio"] = timing[ckpt] / timing["hc-2phase"]
        print(f"evaluation of {args.eval_episodes} episodes, {args.workers} workers, best of 2:")
        for spec, seconds in timing.items():
            print(f"  {spec:<50}{seconds:>12.2f} s")
        print(f"  {'ratio checkpoint / HC (2 Phase)':<50}{results['eval_ratio']:>12.2f}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
