"""Speed of HC (Search) against HC (2 Phase), measured back to back in one process.

Run: ``.venv/bin/python benchmarks/bench_search.py [--episodes 1000000] [--snr-db 0] [--repeat 1]``.
Prints one JSON line per evaluation (wall seconds, p_fail) and the ratio of the medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import effcomm.heuristics.search  # noqa: F401  (registers hc-search)
from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--episodes", type=int, default=1_000_000)
    ap.add_argument("--snr-db", type=float, default=0.0)
    ap.add_argument("--steps-max", type=int, default=45)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--policy", nargs="+", default=["hc-2phase", "hc-search"])
    args = ap.parse_args()
    cfg = GuideScoutConfig(snr_db=args.snr_db, steps_max=args.steps_max)
    walls: dict[str, list[float]] = {spec: [] for spec in args.policy}
    for _ in range(args.repeat):
        for spec in args.policy:  # interleaved, so that load on a shared machine hits both alike
            t0 = time.perf_counter()
            r = failure_probability(spec, cfg, args.episodes, seed=0, workers=1)
            wall = time.perf_counter() - t0
            assert isinstance(r, EvalResult)
            walls[spec].append(wall)
            print(json.dumps({"policy": spec, "episodes": args.episodes, "snr_db": args.snr_db,
                              "steps_max": args.steps_max, "wall_s": round(wall, 2), "p_fail": r.p_fail}))
    base = statistics.median(walls[args.policy[0]])
    for spec in args.policy[1:]:
        print(json.dumps({"ratio": spec, "vs": args.policy[0], "median_wall_ratio":
                          round(statistics.median(walls[spec]) / base, 2)}))


if __name__ == "__main__":
    main()
