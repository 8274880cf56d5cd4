"""R-MADDPG speed on this machine: one update against SB3 TD3's, env and rollout speed, evaluation time.

Run: ``.venv/bin/python benchmarks/bench_rmaddpg.py [--threads 1] [--batch-size 1024] [--repeat 5]``.

Everything is timed in one process, interleaved over ``--repeat`` rounds, and the best round of each is
reported (a machine's speed drifts between rounds), with a calibration of the
machine's speed (:func:`calibration_s` of ``bench_eval.py``):

* ``update, ms`` — one gradient update at the batch size: SB3 TD3 (``MultiInputPolicy``,
  ``net_arch=[64, 64]``, TD3's defaults: twin critics, policy delay 2), R-MADDPG as the paper has it
  (actors every update, Adam's per-tensor loop: ``policy_delay=1``, ``optimizer_kwargs={}``) and with the
  default recipe's settings (``agents/hyperparams/rmaddpg.yml``: fused Adam, its ``policy_delay``);
  the ratios to TD3 are set against a target of ≤ 1.5×; with ``--options`` also the paper's settings
  with TD3's twin critics (``n_critics: 2``) and with sequence replay (``sequence_length: 8, burn_in: 4``);
* ``its matrix products alone`` — a floor of each update: the matrix products alone (every ``mm`` and
  ``addmm`` that two consecutive updates dispatch, forward and backward, recorded by
  :func:`update_products`) replayed on random tensors of the same shapes and strides
  (:func:`replay_products`, interleaved rounds), per update, with their Gflop/s, and the products and
  torch operations an update dispatches;
* ``env steps/s`` — :class:`~effcomm.envs.vec_env.GuideScoutVecEnv` (32 episodes) with random actions;
* ``rollout steps/s`` — R-MADDPG's data collection (joint actor + critic memory + replay insert);
* with ``--compare-inference MODEL.zip …`` instead of any timing: what the fused inference changes in the
  results (:func:`compare_inference`);
* with ``--eval-episodes N`` (0 to skip): evaluating a checkpoint decentrally on N episodes against
  HC (2 Phase) on the same episodes (``effcomm eval``'s evaluator, ``--workers`` processes; with
  ``--workers 1`` also the checkpoint with its actors run in one call a step instead of row blocks),
  the checkpoint both with its default inference (``inference=fused``: :mod:`agents.rmaddpg.inference`)
  and with torch's modules (``PATH.zip:inference=torch``, the path the committed figures were made with),
  and a floor: the time the two actors' matrix products alone take for the checkpoint's episode steps
  (:func:`actor_products_s`), to set against a target of ≤ 5× HC (2 Phase); the evaluations and the
  floor are measured in each of ``--eval-rounds`` interleaved rounds (best of each kept), and the
  ratios of each inference to the floor are printed (target: ≤ 1.5× for the default); the floor is
  also timed in ``--workers`` processes at once (:func:`parallel_products_s`: the cores, caches and
  memory shared as in the evaluation), and the ratios to that floor printed beside; and, since the
  machine may be shared, the same ratios in CPU time (the evaluating process and its workers, against
  the floor's CPU time: what other load takes of the cores drops out) and the load average before and
  after the evaluations.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_eval import calibration_s  # noqa: E402


def best_of(fns: dict[str, Any], repeat: int, calls: int, clock: Any = time.perf_counter) -> dict[str, float]:
    """Seconds per call of each function: best of ``repeat`` interleaved rounds of ``calls`` calls, by
    ``clock`` (wall time by default)."""
    best = {name: float("inf") for name in fns}
    for fn in fns.values():
        fn()  # warm-up
    for _ in range(repeat):
        for name, fn in fns.items():
            start = clock()
            for _ in range(calls):
                fn()
            best[name] = min(best[name], (clock() - start) / calls)
    return best


def cpu_seconds() -> float:
    """CPU seconds used so far by this process and its reaped children (user + system)."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def actor_products_s(
    policy: Any, rows: int | None = None, repeat: int = 5, calls: int = 200, clock: Any = time.perf_counter
) -> float:
    """Seconds per episode step of the matrix products alone of a checkpoint's two actors (every
    ``Linear``, the GRU cell's two products and the head, as ``torch.addmm`` on ``rows``-row blocks like
    the evaluator's), per row: what evaluating a checkpoint costs at least, beyond the game itself.

    :param policy: an ``RMADDPGPolicy``. :param rows: rows per call (default: the evaluator's block,
        ``agents.loading.BLOCK_ROWS``). :param repeat: rounds (best is kept). :param calls: calls per round.
    :param clock: the clock (``time.perf_counter``: wall time; ``time.process_time``: CPU time).
    """
    from agents.loading import BLOCK_ROWS

    rows = BLOCK_ROWS if rows is None else rows
    products = []
    for net in (policy.guide_net, policy.scout_net):
        linears = [m for m in net.mlp if isinstance(m, torch.nn.Linear)]
        products += [(m.weight, m.bias) for m in (*linears, net.head)]
        products += [(net.gru.weight_ih, net.gru.bias_ih), (net.gru.weight_hh, net.gru.bias_hh)]
    inputs = [torch.randn(rows, w.shape[1]) for w, _ in products]

    def step() -> None:
        for (w, b), x in zip(products, inputs, strict=True):
            torch.addmm(b, x, w.t())

    with torch.inference_mode():
        return best_of({"products": step}, repeat, calls, clock)["products"] / rows


_PARALLEL: dict[str, Any] = {}


def _products_in_worker(_: int) -> float:
    """One worker of :func:`parallel_products_s`: wait for the others, then time the products."""
    _PARALLEL["barrier"].wait()
    torch.set_num_threads(1)
    return actor_products_s(_PARALLEL["policy"], repeat=5, calls=100)


def parallel_products_s(policy: Any, workers: int) -> float:
    """:func:`actor_products_s` in ``workers`` processes at once (forked, started together), the mean of
    their times: the floor per row under the same sharing of the cores, caches and memory as an
    evaluation with that many workers. :param policy: an ``RMADDPGPolicy``. :param workers: processes."""
    import multiprocessing

    if workers == 1:
        return actor_products_s(policy, repeat=5, calls=100)
    ctx = multiprocessing.get_context("fork")
    _PARALLEL.update(policy=policy, barrier=ctx.Barrier(workers))
    with ctx.Pool(workers) as pool:
        times = pool.map(_products_in_worker, range(workers))
    return float(np.mean(times))


class _Recorder(TorchDispatchMode):
    """Records the matrix products (``aten.mm``, ``aten.addmm``) and counts every op dispatched."""

    def __init__(self) -> None:
        super().__init__()
        self.products: list[tuple[Any, list[tuple[tuple[int, ...], tuple[int, ...]]]]] = []
        self.ops = 0

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None) -> Any:
        self.ops += 1
        if func in (torch.ops.aten.mm.default, torch.ops.aten.addmm.default):
            self.products.append((func, [(tuple(a.shape), tuple(a.stride())) for a in args[:3]]))
        return func(*args, **(kwargs or {}))


def update_products(update: Any, calls: int = 2) -> tuple[list[Any], int]:
    """The matrix products of ``calls`` calls of ``update`` (shapes and strides) and how many torch ops
    they dispatched. :param update: a callable doing one gradient update. :param calls: updates recorded
    (2: TD3 and the default recipe update their actors every second update)."""
    recorder = _Recorder()
    with recorder:
        for _ in range(calls):
            update()
    return recorder.products, recorder.ops


def replay_products(products: list[Any]) -> tuple[Any, float]:
    """A callable running the recorded products on random tensors of their shapes and strides, and
    their floating-point operations. :param products: from :func:`update_products`."""
    replay, flop = [], 0.0
    for func, specs in products:
        tensors = [torch.empty_strided(shape, stride).normal_() for shape, stride in specs]
        replay.append((func, tensors))
        a, b = specs[-2][0], specs[-1][0]
        flop += 2.0 * a[0] * a[1] * b[1]

    def run() -> None:
        for func, tensors in replay:
            func(*tensors)

    return run, flop


def compare_inference(models: list[Path], episodes: int, seed: int) -> list[dict[str, Any]]:
    """Each checkpoint played with ``inference=fused`` and ``inference=torch`` on episodes ``0 … episodes-1``
    of ``seed`` at 0 dB and 45 steps (one worker): both paths' failures and mean lengths, the episodes that
    end at another step and those with another outcome (printed as a table row each).

    :param models: R-MADDPG checkpoints. :param episodes: episodes. :param seed: the episodes' seed.
    """
    from agents.loading import load_batched_policy
    from effcomm.envs import GuideScoutConfig
    from effcomm.evaluation import failure_probability

    rows = []
    heads = ["model", "failures, torch", "failures, fused", "mean steps, torch", "mean steps, fused"]
    print("| " + " | ".join([*heads, "other step", "other outcome"]) + " |")
    for model in models:
        fused = load_batched_policy(str(model))
        config = GuideScoutConfig(snr_db=0.0, steps_max=45, context=fused.policy.context)
        out = {}
        for mode, policy in (("fused", fused), ("torch", load_batched_policy(f"{model}:inference=torch"))):
            out[mode] = failure_probability(policy, config, episodes, seed, return_outcomes=True)
        (rf, of), (rt, ot) = out["fused"], out["torch"]
        row = {
            "model": str(model),
            "failures": {"torch": rt.failures, "fused": rf.failures},
            "mean_steps": {"torch": rt.mean_steps, "fused": rf.mean_steps},
            "other_step": int(np.count_nonzero(of.steps != ot.steps)),
            "other_outcome": int(np.count_nonzero(of.arrived != ot.arrived)),
        }
        rows.append(row)
        name = model.parent.name
        cells = f"{rt.failures} | {rf.failures} | {rt.mean_steps:.5f} | {rf.mean_steps:.5f}"
        print(f"| `{name}` | {cells} | {row['other_step']} | {row['other_outcome']} |", flush=True)
    return rows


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
    parser.add_argument("--eval-rounds", type=int, default=2, help="interleaved rounds of the evaluations")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--options", action="store_true", help="also the twin-critic and sequence options")
    parser.add_argument(
        "--compare-inference",
        nargs="+",
        type=Path,
        default=None,
        metavar="MODEL.zip",
        help="instead of timing: play each checkpoint with the fused inference and torch's modules on the "
        "same episodes (--compare-episodes of seed --compare-seed at 0 dB, 45 steps, one worker) and count "
        "the episodes that differ",
    )
    parser.add_argument("--compare-episodes", type=int, default=100_000)
    parser.add_argument("--compare-seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.compare_inference:
        compared = compare_inference(args.compare_inference, args.compare_episodes, args.compare_seed)
        if args.json is not None:
            args.json.write_text(json.dumps(compared, indent=2) + "\n")
        return {"compare_inference": compared}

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
    variants: dict[str, dict[str, Any]] = {
        "rmaddpg_paper": {"policy_delay": 1, "policy_kwargs": {"optimizer_kwargs": {}}},
        "rmaddpg_default": {"policy_delay": int(default.get("policy_delay", 1))},
    }
    if args.options:
        paper = variants["rmaddpg_paper"]
        variants["rmaddpg_paper_twin_critics"] = {
            **paper,
            "policy_kwargs": {"optimizer_kwargs": {}, "n_critics": 2},
        }
        variants["rmaddpg_paper_sequence_8_burn_in_4"] = {**paper, "sequence_length": 8, "burn_in": 4}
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
    replays, floors = {}, {}
    for name, fn in fns.items():
        products, ops = update_products(fn, calls=2)
        replays[name], flop = replay_products(products)
        floors[name] = {"flop": flop / 2, "products": len(products) / 2, "ops": ops / 2}
    for name, seconds in best_of(replays, args.repeat, args.updates).items():  # interleaved, as above
        floors[name].update(ms=1e3 * seconds / 2, gflops=floors[name]["flop"] * 2 / seconds / 1e9)
    results: dict[str, Any] = {
        "threads": args.threads,
        "batch_size": bs,
        "calibration": calibration,
        "env_steps_per_s": n / env_step,
        "rollout_steps_per_s": rollout_sps,
        "update_ms": {k: 1e3 * v for k, v in update.items()},
        "ratio_to_td3": {k: update[k] / update["td3"] for k in models},
        "update_products": floors,
    }
    print(f"torch threads {args.threads}, batch {bs}, {n} parallel episodes; calibration {calibration}")
    print(f"{'env steps/s (GuideScoutVecEnv, random actions)':<52}{n / env_step:>12,.0f}")
    print(f"{'rollout steps/s (R-MADDPG collection, no updates)':<52}{rollout_sps:>12,.0f}")
    print(f"{'one update, ms (best of interleaved rounds)':<52}{'ms':>12}{'÷ TD3':>10}")
    for name, seconds in update.items():
        print(f"  {name:<50}{1e3 * seconds:>12.2f}{seconds / update['td3']:>10.2f}")
    heads = f"{'ms':>12}{'÷ TD3':>10}{'Gflop/s':>10}{'products':>10}{'ops':>8}"
    print(f"{'its matrix products alone (a floor)':<52}{heads}")
    for name, f in floors.items():
        ratio = f["ms"] / (1e3 * update["td3"])
        cols = f"{f['ms']:>12.2f}{ratio:>10.2f}{f['gflops']:>10.1f}{f['products']:>10.1f}{f['ops']:>8.0f}"
        print(f"  {name:<50}{cols}")

    if args.eval_episodes > 0:
        from effcomm.evaluation import failure_probability

        ckpt = str(args.checkpoint) if args.checkpoint else None
        if ckpt is None:
            raise SystemExit("--eval-episodes needs --checkpoint")
        from agents.loading import RMADDPGBatchedPolicy, load_rmaddpg

        policy = load_rmaddpg(ckpt).policy
        policy.set_training_mode(False)
        torch_path = f"{ckpt}:inference=torch"
        specs: dict[str, Any] = {"hc-2phase": "hc-2phase", ckpt: ckpt, torch_path: torch_path}
        if args.workers == 1:  # the evaluator's workers build their policy from a spec: objects need 1
            specs[f"{ckpt}, one call a step"] = RMADDPGBatchedPolicy(policy, block_rows=None)
        timing: dict[str, float] = {}
        cpu: dict[str, float] = {}
        row_steps = 0.0
        floor_per_row = floor_parallel = floor_cpu_per_row = float("inf")
        load_before = os.getloadavg()
        for _ in range(args.eval_rounds):  # interleaved: every evaluation and the floor in each round
            for name, spec in specs.items():
                used = cpu_seconds()
                r = failure_probability(spec, config, args.eval_episodes, seed=1, workers=args.workers)
                cpu[name] = min(cpu.get(name, float("inf")), cpu_seconds() - used)
                timing[name] = min(timing.get(name, float("inf")), r.seconds)
                if name == ckpt:
                    row_steps = r.episodes * r.mean_steps
            floor_per_row = min(floor_per_row, actor_products_s(policy, repeat=3, calls=100))
            floor_cpu_per_row = min(
                floor_cpu_per_row, actor_products_s(policy, repeat=3, calls=100, clock=time.process_time)
            )
            floor_parallel = min(floor_parallel, parallel_products_s(policy, args.workers))
        load_after = os.getloadavg()
        floor = row_steps * floor_per_row / args.workers
        floor_shared = row_steps * floor_parallel / args.workers
        floor_cpu = row_steps * floor_cpu_per_row
        results["eval_seconds"] = timing
        results["eval_cpu_seconds"] = cpu
        results["eval_ratio"] = timing[ckpt] / timing["hc-2phase"]
        results["eval_products_floor_s"] = floor
        results["eval_products_floor_workers_s"] = floor_shared
        results["eval_products_floor_cpu_s"] = floor_cpu
        results["eval_floor_ratio"] = {"fused": timing[ckpt] / floor, "torch": timing[torch_path] / floor}
        results["eval_floor_workers_ratio"] = {
            "fused": timing[ckpt] / floor_shared,
            "torch": timing[torch_path] / floor_shared,
        }
        results["eval_floor_cpu_ratio"] = {
            "fused": cpu[ckpt] / floor_cpu,
            "torch": cpu[torch_path] / floor_cpu,
        }
        results["load_average"] = {"before": load_before, "after": load_after}
        rounds = args.eval_rounds
        print(f"evaluation of {args.eval_episodes} episodes, {args.workers} workers, best of {rounds}:")
        print(f"  {'':<50}{'wall s':>12}{'CPU s':>10}")
        for name, seconds in timing.items():
            print(f"  {name:<50}{seconds:>12.2f}{cpu[name]:>10.2f}")
        print(f"  {'the actors matrix products alone (a floor)':<50}{floor:>12.2f}{floor_cpu:>10.2f}")
        label = f"the same, timed in {args.workers} processes at once"
        print(f"  {label:<50}{floor_shared:>12.2f}")
        print(f"  {'ratio checkpoint / HC (2 Phase)':<50}{results['eval_ratio']:>12.2f}")
        print(f"  {'ratio products alone / HC (2 Phase)':<50}{floor / timing['hc-2phase']:>12.2f}")
        for mode, ratio in results["eval_floor_ratio"].items():
            shared = results["eval_floor_workers_ratio"][mode]
            in_cpu = results["eval_floor_cpu_ratio"][mode]
            print(
                f"  {f'ratio checkpoint (inference={mode}) / floor':<50}{ratio:>12.2f}   ({shared:.2f} to the"
            )
            tail = f"floor timed in {args.workers} processes at once; {in_cpu:.2f} in CPU time)"
            print(f"  {'':<50}{'':>12}    {tail}")
        before = ", ".join(f"{x:.2f}" for x in load_before)
        after = ", ".join(f"{x:.2f}" for x in load_after)
        print(f"  load average (1, 5, 15 min) before {before}, after {after}")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return results


if __name__ == "__main__":
    main()
