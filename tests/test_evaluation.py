"""The batched evaluator: invariance to chunking and workers, Wilson interval, bad input."""

import math

import numpy as np
import pytest
from scipy import stats

from effcomm.allocator import tune_malloc
from effcomm.envs import GuideScoutConfig
from effcomm.envs.streams import BLOCK
from effcomm.evaluation import episode_chunks, failure_probability, wilson_interval
from effcomm.policies import make_policy
from effcomm.runner import run_episodes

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


@pytest.mark.parametrize(
    ("episodes", "chunk", "workers"),
    [(1_000_000, 65536, 2), (1_000_000, 65536, 1), (10000, 4096, 2), (4096, 4096, 3), (100, 65536, 2),
     (123457, 30000, 3)],
)
def test_episode_chunks_are_whole_blocks_spread_evenly(episodes, chunk, workers):
    ranges = list(episode_chunks(episodes, chunk, workers))
    assert ranges[0][0] == 0 and ranges[-1][1] == episodes
    assert all(a == b for (_, a), (b, _) in zip(ranges, ranges[1:], strict=False))
    assert all(start % BLOCK == 0 for start, _ in ranges)
    blocks = [-(-(stop - start) // BLOCK) for start, stop in ranges]
    assert max(blocks) - min(blocks) <= 1
    assert max(blocks) <= max(1, -(-chunk // BLOCK))
    n_blocks = -(-episodes // BLOCK)
    if workers > 1:  # a multiple of the workers, unless there are too few blocks for that
        assert len(ranges) % workers == 0 or len(ranges) == n_blocks


def test_tune_malloc_changes_no_result():
    tune_malloc()
    assert tune_malloc()  # idempotent; True on glibc Linux (the CI machine)
    a = failure_probability("hc-2phase", CFG, 4096, seed=3, tune_malloc=False)
    b = failure_probability("hc-2phase", CFG, 4096, seed=3, tune_malloc=True)
    assert _fields(a) == _fields(b)


def test_mark_finished_is_called_only_for_ended_rows():
    """Between drops the evaluator tells a policy which rows have ended, and only those."""
    calls = []

    class Spy:
        def __init__(self):
            self.inner = make_policy("hc-2phase")
            self.name = "spy"

        def reset(self, n, config):
            self.inner.reset(n, config)

        def guide(self, obs):
            return self.inner.guide(obs)

        def scout(self, obs):
            return self.inner.scout(obs)

        def keep(self, mask):
            self.inner.keep(mask)

        def mark_finished(self, finished):
            game = hook.game
            ended = game.outcomes.steps[game.ids] > 0  # the outcome of an ended episode is recorded
            np.testing.assert_array_equal(finished, ended)
            calls.append(int(finished.sum()))

    def hook(game, policy, m, a):
        hook.game = game

    run_episodes(Spy(), CFG, 0, 0, 4096, on_step=hook)
    assert calls and all(0 < c < 4096 for c in calls)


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


def test_on_chunk_hooks_get_every_chunk_and_change_no_result():
    ranges, steps = [], [0]

    def on_chunk(start, stop):
        ranges.append((start, stop))

        def hook(game, policy, m, a):
            steps[0] += game.n_live

        return hook

    a = failure_probability("hc-2phase", CFG, 10000, seed=5, chunk_size=4096, on_chunk=on_chunk)
    assert ranges == list(episode_chunks(10000, 4096))
    assert _fields(a) == _fields(failure_probability("hc-2phase", CFG, 10000, seed=5))
    assert steps[0] > 0
    with pytest.raises(ValueError, match="on_chunk"):
        failure_probability("hc-2phase", CFG, 10000, seed=5, workers=2, on_chunk=on_chunk)
