"""Throughput of :func:`effcomm.posterior.grid_gaussian_moments` in ns per element, on one thread.

Run ``.venv/bin/python benchmarks/bench_posterior.py [--n 1000000] [--size 512] [--repeat 7]``.

Each scenario draws ``n`` (mu, var) pairs once and reports the best of ``repeat`` calls, as CPU time
of this process (less sensitive to other load on the machine than wall time, which is shown too),
together with the worst error of a subsample against the brute-force sum, in units of the accuracy
bounds ``1e-9 (1 + sd)`` (mean) and ``1e-8 var + 1e-14`` (variance).  Two reference loops (``a * b``
and ``exp`` over 10^6 doubles) are timed first so that the figures can be scaled to another machine.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

# The figures are per core: pin BLAS / OpenMP pools to one thread before numpy is imported.
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

from effcomm.posterior import grid_gaussian_mean_var_bruteforce, grid_gaussian_moments  # noqa: E402

Arrays = tuple[np.ndarray, np.ndarray]
Scenario = Callable[[np.random.Generator, int, int], Arrays]


def _interior(rng: np.random.Generator, n: int, size: int) -> Arrays:
    # with var = 100 about 27% of these centres are within 7 sd of an end (edge corrections)
    return rng.uniform(0.0, size, n), np.full(n, 100.0)


def _strict_interior(rng: np.random.Generator, n: int, size: int) -> Arrays:
    return rng.uniform(75.0, size - 75.0, n), np.full(n, 100.0)


def _mix(rng: np.random.Generator, n: int, size: int) -> Arrays:
    var = np.exp(rng.uniform(np.log(0.01), np.log(3e4), n))
    mu = rng.integers(0, size + 1, n) + rng.standard_normal(n) * np.sqrt(var)
    return mu, var


def _edge_large(rng: np.random.Generator, n: int, size: int) -> Arrays:
    var = np.exp(rng.uniform(np.log(25.0), np.log(3e4), n))
    dist = rng.uniform(-3.0, 6.0, n) * np.sqrt(var)  # from 3 sd outside to 6 sd inside
    return np.where(rng.random(n) < 0.5, -0.5 + dist, size + 0.5 - dist), var


def _small(rng: np.random.Generator, n: int, size: int) -> Arrays:
    var = np.exp(rng.uniform(np.log(1e-4), np.log(0.25), n))
    return rng.integers(0, size + 1, n) + rng.standard_normal(n) * np.sqrt(var), var


SCENARIOS: dict[str, Scenario] = {
    "interior (var=100, mu ~ U[0, size])": _interior,
    "strictly interior (var=100, mu ~ U[75, size-75])": _strict_interior,
    "realistic mix (var log-U[0.01, 3e4], mu = grid pt + N(0, var))": _mix,
    "near-edge large var (var log-U[25, 3e4], -3..6 sd from an end)": _edge_large,
    "small var (var log-U[1e-4, 0.25], mu = grid pt + N(0, var))": _small,
}


def _best(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Best CPU and best wall time (seconds) of ``repeat`` calls."""
    cpu = wall = np.inf
    for _ in range(repeat):
        t0, w0 = time.process_time(), time.perf_counter()
        fn()
        cpu = min(cpu, time.process_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
    return cpu, wall


def _max_errors(mu: np.ndarray, var: np.ndarray, size: int, mean: np.ndarray, v: np.ndarray) -> Arrays:
    ref_m, ref_v = grid_gaussian_mean_var_bruteforce(mu, var, size)
    err_m = np.abs(mean - ref_m) / (1e-9 * (1.0 + np.sqrt(ref_v)))
    err_v = np.abs(v - ref_v) / (1e-8 * ref_v + 1e-14)
    return err_m.max(), err_v.max()


def main() -> None:
    """Print ns/element per scenario."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000, help="elements per call")
    ap.add_argument("--size", type=int, default=512, help="the grid is {0, ..., size}")
    ap.add_argument("--repeat", type=int, default=7, help="timed calls per scenario (best is reported)")
    ap.add_argument("--check", type=int, default=4000, help="elements checked against the brute force")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    a = np.random.default_rng(1).random(1_000_000)
    out = np.empty_like(a)
    mul, _ = _best(lambda: np.multiply(a, a, out=out), 20)
    ex, _ = _best(lambda: np.exp(-a, out=out), 20)
    print(f"n = {args.n:,} elements, size = {args.size}, best of {args.repeat} calls, one thread")
    print(f"reference: a * b {mul / a.size * 1e9:.2f} ns/element, exp {ex / a.size * 1e9:.2f} ns/element")
    print(f"{'scenario':<66} {'ns/elem':>8} {'(wall)':>8} {'err_mean':>9} {'err_var':>9}")
    for name, make in SCENARIOS.items():
        mu, var = make(np.random.default_rng(args.seed), args.n, args.size)
        grid_gaussian_moments(mu[:1000], var[:1000], args.size)  # warm-up

        def call(mu: np.ndarray = mu, var: np.ndarray = var) -> Arrays:
            return grid_gaussian_moments(mu, var, args.size)

        cpu, wall = _best(call, args.repeat)
        mean, v = grid_gaussian_moments(mu, var, args.size)
        k = min(args.check, args.n)
        em, ev = _max_errors(mu[:k], var[:k], args.size, mean[:k], v[:k])
        per = 1e9 / args.n
        print(f"{name:<66} {cpu * per:8.1f} {wall * per:8.1f} {em:9.2g} {ev:9.2g}")


if __name__ == "__main__":
    main()
