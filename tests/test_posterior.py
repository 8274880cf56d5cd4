"""Tests for :mod:`effcomm.posterior` (moments of a Gaussian likelihood restricted to the integer grid).

Every value of :func:`grid_gaussian_moments` is checked against the brute-force sum over all grid
points (:func:`grid_gaussian_mean_var_bruteforce`, itself cross-checked against mpmath), with the
accuracy contract ``|mean - ref| <= 1e-9 (1 + sd_ref)`` and ``|var - ref| <= 1e-8 var_ref + 1e-14``.
The regime tests put inputs exactly on, and a few ulps either side of, every switching threshold and
use a spy on the regime functions to make sure that both sides of each threshold are really exercised.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from effcomm import posterior
from effcomm.posterior import grid_gaussian_mean_var_bruteforce, grid_gaussian_moments

try:
    import mpmath as mp
except ImportError:  # pragma: no cover
    mp = None
needs_mpmath = pytest.mark.skipif(mp is None, reason="mpmath not installed")

SIZES = (0, 1, 2, 5, 17, 63, 64, 65, 100, 512)


# --------------------------------------------------------------------------------------------------
# Helpers.
# --------------------------------------------------------------------------------------------------


def reference(mu: Any, var: Any, size: int, dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Brute force in row blocks (bounded memory), returned as float64."""
    m, v = np.broadcast_arrays(np.asarray(mu, dtype=np.float64), np.asarray(var, dtype=np.float64))
    mf, vf = m.ravel(), v.ravel()
    rows = max(1, 2**19 // (size + 1))
    out_m, out_v = np.empty(mf.size), np.empty(mf.size)
    for start in range(0, mf.size, rows):
        sl = slice(start, start + rows)
        rm, rv = grid_gaussian_mean_var_bruteforce(mf[sl], vf[sl], size, dtype=dtype)
        out_m[sl], out_v[sl] = rm, rv
    return out_m.reshape(m.shape), out_v.reshape(m.shape)


def check(mu: Any, var: Any, size: int, dtype: type = np.float64) -> tuple[np.ndarray, np.ndarray]:
    """Assert the accuracy contract against the brute force; return the fast results."""
    mean, v = grid_gaussian_moments(mu, var, size)
    ref_m, ref_v = reference(mu, var, size, dtype)
    assert mean.shape == ref_m.shape and v.shape == ref_v.shape
    assert np.isfinite(mean).all() and np.isfinite(v).all()
    err_m = np.abs(mean - ref_m) / (1e-9 * (1.0 + np.sqrt(ref_v)))
    err_v = np.abs(v - ref_v) / (1e-8 * ref_v + 1e-14)
    mu_b, var_b = np.broadcast_arrays(np.asarray(mu, dtype=float), np.asarray(var, dtype=float))
    for name, err, got, want in (("mean", err_m, mean, ref_m), ("var", err_v, v, ref_v)):
        if err.size and err.max() > 1.0:
            i = np.unravel_index(np.argmax(err), err.shape)
            pytest.fail(
                f"{name} off by {err[i]:.3g} x tolerance at mu={mu_b[i]!r}, var={var_b[i]!r}, "
                f"size={size}: got {got[i]!r}, want {want[i]!r}"
            )
    return mean, v


REGIME_FUNCS = ("_small", "_cos_interior", "_edge_em", "_window", "_edge_outside", "_wide", "_fallback")


@contextmanager
def regime_spy(monkeypatch: pytest.MonkeyPatch) -> Iterator[Counter[str]]:
    """Count how many elements each regime function (and E-M order) receives."""
    counts: Counter[str] = Counter()

    def wrap(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def spy(*args: Any) -> Any:
            key = name if name not in ("_edge_em", "_small") else f"{name}/{args[-1]}"
            counts[key] += int(np.size(args[0]))
            return fn(*args)

        return spy

    with monkeypatch.context() as mctx:
        for name in REGIME_FUNCS:
            mctx.setattr(posterior, name, wrap(name, getattr(posterior, name)))
        yield counts


def ulp_neighbours(x: float) -> list[float]:
    return [float(np.nextafter(x, -np.inf)), float(x), float(np.nextafter(x, np.inf))]


def mixed_sample(rng: np.random.Generator, n: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Random (mu, var) over the full validated ranges, weighted towards the interesting places."""
    var = np.exp(rng.uniform(math.log(1e-12), math.log(1e10), n))
    s = np.sqrt(var)
    kind = rng.integers(0, 5, n)
    end = np.where(rng.random(n) < 0.5, -0.5, size + 0.5)
    inward = np.where(end < 0, 1.0, -1.0)
    mu = np.select(
        [kind == 0, kind == 1, kind == 2, kind == 3],
        [
            rng.uniform(-1e7, 1e7, n),  # anywhere
            rng.uniform(-0.5, size + 0.5, n),  # on the grid
            end + inward * rng.uniform(-3.0, 9.0, n) * s,  # within a few s of an end
            rng.integers(0, size + 1, n) + rng.standard_normal(n) * s,  # the simulation's pattern
        ],
        default=end - inward * rng.uniform(0.0, 3.0, n) * var,  # outside, decay rate up to 3 per step
    )
    return np.clip(mu, -1e7, 1e7), var


# --------------------------------------------------------------------------------------------------
# The reference itself.
# --------------------------------------------------------------------------------------------------


@needs_mpmath
@pytest.mark.parametrize(
    "mu, var, size",
    [
        (3.3, 2.0, 10),
        (-0.5, 1e-6, 5),
        (0.5, 1e-12, 1),  # exact 50/50 split
        (-1e6, 1e6, 64),  # geometric pile-up at 0, ratio ~ exp(-1)
        (600.0, 30.0, 512),
        (1e7, 1e10, 512),
        (256.0, 1e10, 512),  # almost uniform
        (-37.2, 4e4, 100),
    ],
)
def test_bruteforce_matches_mpmath(mu: float, var: float, size: int) -> None:
    with mp.workdps(50):
        w = [mp.exp(-((n - mp.mpf(mu)) ** 2) / (2 * mp.mpf(var))) for n in range(size + 1)]
        z = mp.fsum(w)
        mean = mp.fsum(n * wn for n, wn in enumerate(w)) / z
        var_ref = mp.fsum((n - mean) ** 2 * wn for n, wn in enumerate(w)) / z
    for dtype in (np.float64, np.longdouble):
        m, v = grid_gaussian_mean_var_bruteforce(mu, var, size, dtype=dtype)
        assert abs(float(m) - float(mean)) <= 1e-13 * (1 + size)
        assert abs(float(v) - float(var_ref)) <= 1e-12 * float(var_ref) + 1e-300
    check(mu, var, size)


def test_bruteforce_closed_forms() -> None:
    m, v = grid_gaussian_mean_var_bruteforce([0.3, -5.0, 1e6], [1.0, 1e-3, 1e9], 0)
    assert np.all(m == 0.0) and np.all(v == 0.0)
    # two points: P(1) = 1 / (1 + exp((1 - 2 mu) / (2 var)))
    mu, var = 0.2, 0.7
    p1 = 1.0 / (1.0 + math.exp((1 - 2 * mu) / (2 * var)))
    m, v = grid_gaussian_mean_var_bruteforce(mu, var, 1)
    assert float(m) == pytest.approx(p1, rel=1e-14) and float(v) == pytest.approx(p1 * (1 - p1), rel=1e-13)


# --------------------------------------------------------------------------------------------------
# Random inputs over the full ranges.
# --------------------------------------------------------------------------------------------------


@settings(deadline=None, max_examples=40, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), size=st.sampled_from(SIZES))
def test_random_batches(seed: int, size: int) -> None:
    mu, var = mixed_sample(np.random.default_rng(seed), 1000, size)
    check(mu, var, size)


@settings(deadline=None, max_examples=150, derandomize=True)
@given(
    mu=st.floats(-1e7, 1e7, allow_nan=False),
    log10_var=st.floats(-12.0, 10.0),
    size=st.sampled_from(SIZES),
)
def test_random_scalars(mu: float, log10_var: float, size: int) -> None:
    mean, v = check(mu, 10.0**log10_var, size)
    assert mean.shape == () and v.shape == ()


@settings(deadline=None, max_examples=100, derandomize=True)
@given(
    dist=st.floats(-40.0, 40.0),  # distance of mu from the lower end, in standard deviations
    log10_s=st.floats(-6.0, 5.0),
    size=st.sampled_from((5, 64, 65, 512)),
    upper=st.booleans(),
)
def test_random_near_an_end(dist: float, log10_s: float, size: int, upper: bool) -> None:
    s = 10.0**log10_s
    mu = -0.5 + dist * s
    check(size - mu if upper else mu, s * s, size)


def test_simulation_pattern_one_million() -> None:
    """The workload of the paper: a million (mu, var) pairs in one call, checked on a subsample."""
    rng = np.random.default_rng(12345)
    n, size = 10**6, 512
    var = np.exp(rng.uniform(math.log(0.01), math.log(3e4), n))
    mu = rng.integers(0, size + 1, n) + rng.standard_normal(n) * np.sqrt(var)
    mean, v = grid_gaussian_moments(mu, var, size)
    assert mean.shape == (n,) and np.isfinite(mean).all() and np.isfinite(v).all()
    sub = rng.choice(n, 5000, replace=False)
    ref_m, ref_v = reference(mu[sub], var[sub], size)
    assert np.all(np.abs(mean[sub] - ref_m) <= 1e-9 * (1 + np.sqrt(ref_v)))
    assert np.all(np.abs(v[sub] - ref_v) <= 1e-8 * ref_v + 1e-14)


def test_many_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Results do not depend on the block size (rare elements are collected across blocks)."""
    mu, var = mixed_sample(np.random.default_rng(7), 5000, 512)
    whole = grid_gaussian_moments(mu, var, 512)
    monkeypatch.setattr(posterior, "_CHUNK", 97)
    blocks = check(mu, var, 512)
    # equal up to rounding (numpy's SIMD loops may round the last few elements of an array differently)
    np.testing.assert_allclose(whole[0], blocks[0], rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(whole[1], blocks[1], rtol=1e-12, atol=1e-300)


# --------------------------------------------------------------------------------------------------
# Regime boundaries.
# --------------------------------------------------------------------------------------------------


def _positions(size: int, s: float) -> np.ndarray:
    """Centres relative to the ends that cover all edge cases for a given s."""
    d = np.array([0.0, 0.1, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 6.9, 7.0, 7.1, 7.5, 8.0, 12.0])
    lo = np.concatenate([-0.5 + d * s, -0.5 - d * s, [0.0, 0.5, 1.0, 4.0, 4.5, 5.0, size / 2]])
    return np.concatenate([lo, size - lo])


@pytest.mark.parametrize("size", [5, 63, 64, 65, 512, 1000])
@pytest.mark.parametrize(
    "s_edge",
    [
        posterior._S_TINY,
        posterior._S_SMALL,
        posterior._S_ALIAS,
        1.5,  # exact-window widths 16 / 32
        posterior._S_EM,
        posterior._S_EM_MID,
        posterior._S_EM_BIG,
        "half_grid",  # the wide-grid quadrature starts at s = (size + 1) / 2
    ],
)
def test_variance_thresholds(size: int, s_edge: float | str) -> None:
    """Accuracy for s on, one ulp either side of, and 3% either side of each threshold on s."""
    s0 = 0.5 * (size + 1) if s_edge == "half_grid" else float(s_edge)
    ss = ulp_neighbours(s0) + [0.97 * s0, 1.03 * s0]
    mu = np.concatenate([_positions(size, s) for s in ss])
    var = np.concatenate([np.full(_positions(size, s).size, s * s) for s in ss])
    check(mu, var, size)


def _just(x: float, side: int) -> float:
    """x moved 4 ulps down (side -1) or up (side +1), or x itself (side 0)."""
    for _ in range(4 * abs(side)):
        x = float(np.nextafter(x, side * np.inf))
    return x


SWITCHES = [
    # (name, size, var as a function of the switch parameter t, mu as a function of t, t at the switch,
    #  regime just below, regime just above)
    ("s_tiny", 512, lambda t: t * t, lambda t: 100.3, posterior._S_TINY, "_small/1", "_small/4"),
    ("s_small", 512, lambda t: t * t, lambda t: 100.3, posterior._S_SMALL, "_small/4", "_cos_interior"),
    ("s_alias", 512, lambda t: t * t, lambda t: 100.3, posterior._S_ALIAS, "_cos_interior", None),
    ("s_em", 512, lambda t: t * t, lambda t: 4.0, posterior._S_EM, "_window", "_edge_em/7"),
    ("s_em_mid", 512, lambda t: t * t, lambda t: 4.0, posterior._S_EM_MID, "_edge_em/7", "_edge_em/4"),
    ("s_em_big", 512, lambda t: t * t, lambda t: 4.0, posterior._S_EM_BIG, "_edge_em/4", "_edge_em/2"),
    ("s_wide", 512, lambda t: t * t, lambda t: 100.0, 256.5, "_edge_em/2", "_wide"),
    ("d_edge", 512, lambda t: 100.0, lambda t: t, -0.5 + 70.0, "_edge_em/4", None),
    ("k_small", 512, lambda t: 0.09, lambda t: t, 4.0, "_window", "_small/4"),
    ("z_out", 512, lambda t: 900.0, lambda t: t, -0.5 - 45.0, "_edge_outside", "_edge_em/2"),
    ("lambda", 512, lambda t: 100.0, lambda t: t, -100.5, "_window", "_edge_outside"),
    ("delta_gl", 512, lambda t: 1e6, lambda t: t, 256.0 - 6e6 / 513, "_edge_outside", "_wide"),
]


@pytest.mark.parametrize("name, size, var_f, mu_f, t0, below, above", SWITCHES, ids=[c[0] for c in SWITCHES])
def test_regime_switches(
    name: str,
    size: int,
    var_f: Callable[[float], float],
    mu_f: Callable[[float], float],
    t0: float,
    below: str | None,
    above: str | None,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Inputs a few ulps either side of a threshold land in the two neighbouring regimes, and both are
    accurate; at the threshold itself the input is accurate too (whichever side it goes)."""
    for side, want in ((-1, below), (0, None), (1, above)):
        t = _just(t0, side)
        with regime_spy(monkeypatch) as counts:
            check(mu_f(t), var_f(t), size)
        if side:
            assert counts == (Counter({want: 1}) if want else Counter()), (side, counts)
        else:
            assert set(counts) <= {below, above} - {None}, counts


def test_small_grids_are_summed_exactly(monkeypatch: pytest.MonkeyPatch) -> None:
    for size, want in ((63, "_window"), (64, "_edge_em/4")):
        with regime_spy(monkeypatch) as counts:
            check(10.0, 100.0, size)
        assert counts == Counter({want: 1})


@pytest.mark.parametrize("size", [64, 65, 512])
def test_distance_thresholds(size: int) -> None:
    """mu exactly D s, D_far s and -Z_out s from an end, +- 1 ulp, for many s."""
    ss = np.exp(np.linspace(math.log(0.3), math.log(3e3), 61))
    mus, vs = [], []
    for s in ss:
        for k in (posterior._D_EDGE, posterior._D_FAR, -posterior._Z_OUT, posterior._K_SMALL + 0.5):
            for x in ulp_neighbours(-0.5 + k * s) + ulp_neighbours(size + 0.5 - k * s):
                mus.append(x)
                vs.append(s * s)
    check(np.array(mus), np.array(vs), size)


@pytest.mark.parametrize("size", [65, 512])
def test_outside_thresholds(size: int) -> None:
    """Decay rate exactly 1 per step, the continued-fraction switch z = 8, and the wide-grid ratio."""
    mus, vs = [], []
    for var in np.exp(np.linspace(math.log(0.5), math.log(1e10), 40)):
        s = math.sqrt(var)
        for x in ulp_neighbours(-0.5 - posterior._LAMBDA_EM * var):  # lambda = 1
            mus += [x, size - x]
            vs += [var, var]
        for x in ulp_neighbours(-0.5 - posterior._Z_CF * s):  # J_k switches to the continued fraction
            mus += [x, size - x]
            vs += [var, var]
        # log ratio of the end weights = _DELTA_GL exactly
        off = posterior._DELTA_GL * var / (size + 1)
        for x in ulp_neighbours(0.5 * size - off):
            mus += [x, size - x]
            vs += [var, var]
    check(np.array(mus), np.array(vs), size)


def test_every_regime_is_exercised(monkeypatch: pytest.MonkeyPatch) -> None:
    """Random inputs over the full ranges reach every regime (guards against dead or mis-routed code)."""
    rng = np.random.default_rng(3)
    with regime_spy(monkeypatch) as counts:
        for size in (5, 512):
            mu, var = mixed_sample(rng, 8000, size)
            check(mu, var, size)
        check([1e16, -3e20, 200.0], [1.0, 1e25, 1e40], 512)  # beyond the validated range: brute force
    expected = {
        "_small/1",
        "_small/4",
        "_cos_interior",
        "_edge_em/2",
        "_edge_em/4",
        "_edge_em/7",
        "_window",
        "_edge_outside",
        "_wide",
        "_fallback",
    }
    assert expected <= {k for k, c in counts.items() if c > 0}, counts


@pytest.mark.parametrize(
    "mu, var, size, regime",
    [
        (100.3, 0.02, 512, "_small/1"),
        (100.3, 0.2, 512, "_small/4"),
        (100.3, 1.0, 512, "_cos_interior"),
        (10.0, 900.0, 512, "_edge_em/2"),
        (10.0, 49.0, 512, "_edge_em/4"),
        (3.0, 16.0, 512, "_edge_em/7"),
        (2.0, 4.0, 512, "_window"),
        (-500.0, 100.0, 512, "_window"),  # decay rate 5 per step
        (-30.0, 100.0, 512, "_edge_outside"),
        (256.0, 1e6, 512, "_wide"),
        (3.0, 1e6, 20, "_window"),  # small grids are summed exactly
    ],
)
def test_regime_routing(
    mu: float, var: float, size: int, regime: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    with regime_spy(monkeypatch) as counts:
        check(mu, var, size)
    assert counts == Counter({regime: 1})


def test_interior_is_free(monkeypatch: pytest.MonkeyPatch) -> None:
    """Centres well inside with var >= 1.44 need no work and return (mu, var) unchanged."""
    mu = np.linspace(100.0, 400.0, 1001)
    var = np.full_like(mu, 100.0)
    with regime_spy(monkeypatch) as counts:
        mean, v = check(mu, var, 512)
    assert sum(counts.values()) == 0
    np.testing.assert_array_equal(mean, mu)
    np.testing.assert_array_equal(v, var)


# --------------------------------------------------------------------------------------------------
# Special cases named in the specification.
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("var", [1e-12, 1e-6, 0.01, 0.1])
@pytest.mark.parametrize("size", [0, 1, 5, 64, 512])
def test_tiny_variances(var: float, size: int) -> None:
    grid = np.arange(size + 1, dtype=float)
    mu = np.concatenate([grid, grid + 0.5, grid - 0.5, grid + 0.25, grid + 1e-7, [-3.0, size + 7.0]])
    mean, v = check(mu, np.full_like(mu, var), size)
    if var <= 1e-6:  # a point mass on every grid point (neighbours weigh at most exp(-700))
        np.testing.assert_allclose(mean[: size + 1], grid, rtol=0, atol=1e-300)
        assert np.all(v[: size + 1] <= 1e-300)


def test_half_integer_split() -> None:
    mean, v = check([0.5, 2.5, 511.5], [1e-12, 1e-12, 1e-12], 512)
    np.testing.assert_allclose(mean, [0.5, 2.5, 511.5], rtol=0, atol=1e-15)
    np.testing.assert_allclose(v, [0.25, 0.25, 0.25], rtol=1e-15)


@pytest.mark.parametrize("size", [1, 5, 512])
def test_centres_far_outside(size: int) -> None:
    mu, var = np.meshgrid(
        [-1e7, -1e6, -50.0, -0.6, size + 0.6, size + 30.0, 1e6, 1e7],
        [1e-12, 0.01, 1.0, 100.0, 1e4, 1e6, 1e8, 1e10],
    )
    mean, _ = check(mu, var, size)
    dist = np.where(mu < 0, -mu, mu - size)  # distance from the nearer end
    point = dist > 50.0 * var  # weights fall by more than e^50 per grid step: a point mass at that end
    assert point.sum() > 10
    np.testing.assert_allclose(mean[point], np.where(mu < 0, 0.0, size)[point], rtol=0, atol=1e-20)


@pytest.mark.parametrize("size", [0, 1, 5, 64, 512])
def test_huge_variance_is_uniform(size: int) -> None:
    mu = np.array([-3.0, 0.0, size / 3, float(size), size + 2.0])
    check(mu, np.full_like(mu, 1e10), size)
    # at var = 1e30 (brute-force fallback beyond the validated range) the weights are uniform to 1e-25
    mean, v = grid_gaussian_moments(mu, np.full_like(mu, 1e30), size)
    np.testing.assert_allclose(mean, size / 2, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(v, ((size + 1) ** 2 - 1) / 12, rtol=1e-12, atol=1e-15)
    mean, v = grid_gaussian_moments(mu, np.full_like(mu, 1e10), size)
    np.testing.assert_allclose(mean, size / 2, rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(v, ((size + 1) ** 2 - 1) / 12, rtol=1e-4, atol=1e-12)


def test_size_zero_and_one() -> None:
    mu = np.array([-1e7, -1.0, 0.0, 0.3, 0.5, 0.7, 1.0, 2.0, 1e7])
    for var in (1e-12, 0.1, 1.0, 1e3, 1e10):
        mean, v = grid_gaussian_moments(mu, var, 0)
        assert np.all(mean == 0.0) and np.all(v == 0.0)
        mean, v = check(mu, var, 1)
        p1 = 1.0 / (1.0 + np.exp(np.clip((1 - 2 * mu) / (2 * var), -700, 700)))
        np.testing.assert_allclose(mean, p1, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(v, p1 * (1 - p1), rtol=1e-8, atol=1e-14)


def test_shapes_and_broadcasting() -> None:
    m0, v0 = grid_gaussian_moments(np.float64(3.2), np.array(2.0), 10)
    assert m0.shape == () and v0.shape == ()
    m1, v1 = grid_gaussian_moments(3.2, 2.0, 10)
    assert float(m1) == float(m0) and float(v1) == float(v0)
    mu = np.array([[-2.0], [0.3], [250.7]])
    var = np.array([[1e-6, 0.5, 30.0, 1e5]])
    mean, v = check(mu, var, 512)
    assert mean.shape == (3, 4) and v.shape == (3, 4)
    mu_b, var_b = np.broadcast_arrays(mu, var)
    flat_m, flat_v = grid_gaussian_moments(mu_b.ravel(), var_b.ravel(), 512)
    np.testing.assert_array_equal(mean.ravel(), flat_m)
    np.testing.assert_array_equal(v.ravel(), flat_v)
    # non-contiguous input
    big_mu = np.linspace(-10, 520, 40).reshape(5, 8).T
    check(big_mu, np.full((8, 5), 9.0), 512)
    empty = grid_gaussian_moments(np.zeros((0, 3)), 1.0, 512)
    assert empty[0].shape == (0, 3) and empty[1].shape == (0, 3)


def test_mirror_symmetry() -> None:
    rng = np.random.default_rng(11)
    mu, var = mixed_sample(rng, 4000, 512)
    m1, v1 = grid_gaussian_moments(mu, var, 512)
    m2, v2 = grid_gaussian_moments(512.0 - mu, var, 512)
    sd = np.sqrt(v1)
    assert np.all(np.abs((512.0 - m2) - m1) <= 2e-9 * (1 + sd))
    assert np.all(np.abs(v2 - v1) <= 2e-8 * v1 + 2e-14)


def test_never_nan() -> None:
    mus = [
        -1.7e308,
        -9e307,
        -1e300,
        -1e100,
        -1e15,
        -1e7,
        -1.0,
        -0.5,
        0.0,
        0.5,
        7.3,
        256.0,
        511.5,
        512.5,
        513.0,
        1e7,
        1e15,
        1e100,
        1e300,
        9e307,
        1.7e308,
    ]
    vs = [5e-324, 1e-300, 1e-100, 1e-12, 0.01, 1.0, 25.0, 1e4, 1e10, 1e15, 1e30, 1e100, 1e300, 1.7e308]
    for size in (0, 1, 5, 64, 512):
        mu, var = (a.ravel() for a in np.meshgrid(mus, vs))
        mean, v = grid_gaussian_moments(mu, var, size)
        assert np.isfinite(mean).all() and np.isfinite(v).all()
        assert np.all((mean >= 0) & (mean <= size)) and np.all((v >= 0) & (v <= size * size / 4 + 1e-12))
        check(mu, var, size)  # the brute force is reliable for every finite input


@pytest.mark.parametrize(
    "mu, var, size",
    [
        (0.0, 0.0, 5),
        (0.0, -1.0, 5),
        (0.0, np.nan, 5),
        (0.0, np.inf, 5),
        (np.nan, 1.0, 5),
        (np.inf, 1.0, 5),
        (0.0, 1.0, -1),
        (0.0, 1.0, 2.5),
    ],
)
def test_invalid_input(mu: float, var: float, size: Any) -> None:
    with pytest.raises(ValueError):
        grid_gaussian_moments(np.array([1.0, mu]), np.array([1.0, var]), size)


def test_q_table() -> None:
    """The tabulated Q(z) = int_z^inf exp(-w^2/2) dw (used instead of erfc) is good to 1e-15."""
    from scipy import special

    z = np.linspace(0.0, 8.0, 100001)
    exact = math.sqrt(math.pi / 2) * special.erfc(z / math.sqrt(2))
    assert np.max(np.abs(posterior._q_func(z) - exact)) <= 1.5e-15


def test_longdouble_reference_agrees() -> None:
    """Where float64 sums could lose digits (pile-ups far outside, tiny spreads), use long double."""
    rng = np.random.default_rng(5)
    var = np.exp(rng.uniform(math.log(1e-12), math.log(1e10), 3000))
    mu = np.where(rng.random(3000) < 0.5, -0.5 - rng.uniform(0, 3, 3000) * var, rng.uniform(-1, 66, 3000))
    check(np.clip(mu, -1e7, 1e7), var, 64, dtype=np.longdouble)
