"""Determinism: the same seed gives the same episodes and results on every face."""

import numpy as np

from effcomm.envs import GuideScoutConfig, GuideScoutEnv, GuideScoutGame
from effcomm.envs.streams import BLOCK, episode_treasure
from effcomm.evaluation import failure_probability

CFG = GuideScoutConfig(snr_db=-3.0, steps_max=25)


def test_evaluator_repeats_exactly():
    a, oa = failure_probability("hc-2phase", CFG, 5000, seed=9, return_outcomes=True)
    b, ob = failure_probability("hc-2phase", CFG, 5000, seed=9, return_outcomes=True)
    np.testing.assert_array_equal(oa.steps, ob.steps)
    np.testing.assert_array_equal(oa.power_sum, ob.power_sum)
    assert a.to_dict() | {"seconds": 0} == b.to_dict() | {"seconds": 0}


def test_treasures_shared_across_schemes_snr_and_counts():
    g1 = GuideScoutGame.from_seed(CFG, 4, 0, 100)
    g2 = GuideScoutGame.from_seed(CFG.replace(snr_db=3.0), 4, 0, BLOCK + 7)
    np.testing.assert_array_equal(g1.gx, g2.gx[:100])
    np.testing.assert_array_equal(g1.gy, g2.gy[:100])
    assert episode_treasure(4, 57, 512, 512).tolist() == [g1.gx[57], g1.gy[57]]


def test_gym_env_reset_with_seed_repeats():
    def play(env, seed):
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        trace = [obs["guide"].copy(), obs["noise"].copy()]
        for _ in range(10):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            trace += [obs["guide"].copy(), np.array([r, info["mhat"].real, info["mhat"].imag])]
            if term or trunc:
                break
        return trace

    env = GuideScoutEnv(CFG)
    first = play(env, 3)
    play(env, 4)
    again = play(env, 3)
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(first[1], play(env, 4)[1])
