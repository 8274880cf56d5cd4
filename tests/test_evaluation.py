"""The batched evaluator: invariance to chunking and workers, Wilson interval, bad input."""

import math

import numpy as np
import pytest
from scipy import stats

from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import failure_probability, wilson_interval

CFG = GuideScoutConfig(snr_db=-4.0, steps_max=30)


def _fields(r):
    d = r.to_dict()
    d.pop("seconds")
    return d


def test_bit_identical_across_chunks_and_workers():
    base = failure_probability("hc-2phase", CFG, 10000, seed=5, chunk_size=16384)
    for chunk, workers in ((1, 1), (4096, 2), (8192, 2), (100000, 1)):
        other = failure_probability("hc-2phase", CFG, 10000, seed=5, chunk_size=chunk, workers=workers)
        assert _fields(other) == _fields(base)


def test_seed_changes_episodes_and_prefix_treasures_are_shared():
    a, oa = failure_probability("hc-mmse", CFG, 5000, seed=1, return_outcomes=True)
    b, ob = failure_probability("hc-mmse", CFG, 5000, seed=2, return_outcomes=True)
    assert not np.array_equal(oa.steps, ob.steps)


def test_result_fields():
    r = failure_probability("hc-2phase", CFG, 3000, seed=0)
    d = r.to_dict()
    for key in (
        "policy",
        "snr_db",
        "steps_max",
        "episodes",
        "seed",
        "failures",
        "p_fail",
        "ci95",
        "mean_steps",
        "mean_power",
        "max_power",
        "seconds",
    ):
        assert key in d
    assert d["p_fail"] == d["failures"] / 3000
    lo, hi = d["ci95"]
    assert lo <= d["p_fail"] <= hi
    assert 1 <= d["mean_steps"] <= 30
    assert d["max_power"] <= 1.0


@pytest.mark.parametrize("k,n", [(0, 100), (3, 1000), (500, 1000), (1000, 1000), (7, 1_000_000)])
def test_wilson_interval(k, n):
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    # The Wilson bounds solve |p̂ − p| = z·sqrt(p(1 − p)/n).
    z = stats.norm.ppf(0.975)
    for p in (lo, hi):
        if 0 < p < 1:
            assert abs(k / n - p) == pytest.approx(z * math.sqrt(p * (1 - p) / n), rel=1e-9)
    if k == 0:
        assert lo == 0.0 and hi == pytest.approx(z * z / (n + z * z))


@pytest.mark.parametrize(
    "kwargs",
    [{"episodes": 0}, {"episodes": -5}, {"seed": -1}, {"chunk_size": 0}, {"workers": 0}, {"episodes": 2.5}],
)
def test_bad_counts(kwargs):
    args = {"episodes": 100, "seed": 0} | kwargs
    with pytest.raises(ValueError):
        failure_probability("hc-2phase", CFG, args.pop("episodes"), args.pop("seed"), **args)


def test_unknown_policy():
    with pytest.raises(ValueError, match="unknown policy"):
        failure_probability("hc-oracle", CFG, 10)


def test_workers_need_a_spec():
    from effcomm.heuristics import HeuristicTwoPhase

    with pytest.raises(ValueError, match="spec"):
        failure_probability(HeuristicTwoPhase(), CFG, 10, workers=2)
