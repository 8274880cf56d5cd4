"""Time of HC (Search)'s compiled phase-2 step per episode-step, on captured states, on one thread.

Run ``.venv/bin/python benchmarks/bench_search_kernel.py [--snr-db 0] [--episodes 8192] [--repeat 10]``.

Plays ``episodes`` episodes once with the compiled backend and records the inputs of every call of
:func:`effcomm.heuristics.search_kernels.step` (the store, the observation, the scratch); then replays
all calls ``repeat`` times on fresh copies and prints one JSON line with the best time per
episode-step (one store row in one step) in nanoseconds and the number of episode-steps, together with
whether every replay reproduced the recorded outputs exactly. The states fit in the caches, so the
figure is the kernel's compute cost; ``benchmarks/bench_eval.py`` measures the whole evaluation.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from effcomm.envs import GuideScoutConfig  # noqa: E402
from effcomm.heuristics import search_kernels as kern  # noqa: E402
from effcomm.heuristics.search import HeuristicSearch  # noqa: E402
from effcomm.runner import run_episodes  # noqa: E402

Call = tuple[Any, ...]


def _copy_one(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        return a.copy()
    if isinstance(a, tuple):  # the kernels' named tuples
        return type(a)(*(_copy_one(f) for f in a))
    return a


def _copy(args: Call) -> Call:
    """A copy of a call's arguments: arrays, and the arrays inside the named tuples, are copied."""
    return tuple(_copy_one(a) for a in args)


def _arrays(args: Call) -> list[np.ndarray]:
    """Every array of a call's arguments, those inside the named tuples included."""
    out: list[np.ndarray] = []
    for a in args:
        if isinstance(a, np.ndarray):
            out.append(a)
        elif isinstance(a, tuple):
            out += _arrays(a)
    return out


def capture(config: GuideScoutConfig, episodes: int, seed: int) -> tuple[list[Call], list[Call]]:
    """The inputs and outputs of every compiled step while ``episodes`` episodes are played."""
    inputs: list[Call] = []
    outputs: list[Call] = []
    step = kern.step

    def recording_step(*args: Any) -> None:
        inputs.append(_copy(args))
        step(*args)
        outputs.append(_copy(args))

    kern.step = recording_step
    try:
        run_episodes(HeuristicSearch(), config, seed, 0, episodes)
    finally:
        kern.step = step
    return inputs, outputs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--snr-db", type=float, default=0.0)
    ap.add_argument("--steps-max", type=int, default=45)
    ap.add_argument("--episodes", type=int, default=8192)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    config = GuideScoutConfig(snr_db=args.snr_db, steps_max=args.steps_max)
    HeuristicSearch().warm_up(config)
    inputs, outputs = capture(config, args.episodes, args.seed)
    rows = sum(int(c[2]) - int(c[1]) for c in inputs)  # r1 - r0 of each call
    best = float("inf")
    exact = True
    for _ in range(args.repeat):
        calls = [_copy(c) for c in inputs]
        t0 = time.perf_counter()
        for c in calls:
            kern.step(*c)
        best = min(best, time.perf_counter() - t0)
        exact &= all(
            np.array_equal(a, b, equal_nan=True)
            for got, want in zip(calls, outputs, strict=True)
            for a, b in zip(_arrays(got), _arrays(want), strict=True)
        )
    print(
        json.dumps(
            {
                "snr_db": args.snr_db,
                "steps_max": args.steps_max,
                "episodes": args.episodes,
                "calls": len(inputs),
                "episode_steps": rows,
                "ns_per_episode_step": round(best * 1e9 / max(rows, 1)),
                "outputs_reproduced": bool(exact),
            }
        )
    )


if __name__ == "__main__":
    main()
