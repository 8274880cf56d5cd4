"""Speed of the batched evaluator: 10⁶ episodes of a scheme, wall time and peak memory.

Run: ``.venv/bin/python benchmarks/bench_eval.py [--policy hc-2phase] [--episodes 1000000] [--workers 2]``.
Prints one JSON line per run with wall seconds, episodes per second and the peak resident memory of
the process tree (this process plus its workers), as reported by ``getrusage``.
"""

from __future__ import annotations

import argparse
import json
import resource
import time

from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--policy", nargs="+", default=["hc-2phase"])
    ap.add_argument("--episodes", type=int, default=1_000_000)
    ap.add_argument("--snr-db", type=float, default=0.0)
    ap.add_argument("--steps-max", type=int, default=45)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk-size", type=int, default=65536)
    ap.add_argument(
        "--no-tune-malloc", action="store_true", help="keep glibc's default allocator settings (effcomm.allocator)"
    )
    args = ap.parse_args()
    cfg = GuideScoutConfig(snr_db=args.snr_db, steps_max=args.steps_max)
    for spec in args.policy:
        t0 = time.perf_counter()
        r = failure_probability(
            spec,
            cfg,
            args.episodes,
            seed=0,
            workers=args.workers,
            chunk_size=args.chunk_size,
            tune_malloc=not args.no_tune_malloc,
        )
        wall = time.perf_counter() - t0
        assert isinstance(r, EvalResult)
        self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        print(
            json.dumps(
                {
                    "policy": spec,
                    "episodes": args.episodes,
                    "workers": args.workers,
                    "tune_malloc": not args.no_tune_malloc,
                    "snr_db": args.snr_db,
                    "steps_max": args.steps_max,
                    "wall_s": round(wall, 3),
                    "episodes_per_s": round(args.episodes / wall),
                    "peak_rss_main_mb": round(self_kb / 1024, 1),
                    "peak_rss_worker_mb": round(child_kb / 1024, 1),
                    "p_fail": r.p_fail,
                    "mean_steps": r.mean_steps,
                }
            )
        )


if __name__ == "__main__":
    main()
