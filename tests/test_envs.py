"""The guide–scout environment: Gymnasium faces, dynamics, reward, context bit, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from stable_baselines3.common.env_checker import check_env

import effcomm.envs  # noqa: F401  (registers the ids)
from effcomm.envs import ENV_IDS, GuideScoutConfig, GuideScoutEnv, GuideScoutGame, context_bit, shaping_reward
from effcomm.envs.rules import linf
from effcomm.envs.streams import ArrayNoise


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_registered_envs_pass_checkers(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, warn=False)
    gym_check_env(env.unwrapped, skip_render_check=True)


def test_defaults_are_the_papers():
    c = GuideScoutConfig()
    assert (c.height, c.width, c.k, c.steps_max, c.snr_db) == (512, 512, 32.0, 45, 0.0)
    assert c.start == (256.0, 256.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"steps_max": 0},
        {"height": 0},
        {"width": -3},
        {"k": 0},
        {"k": float("nan")},
        {"snr_db": float("inf")},
        {"snr_db": 70},
        {"reward_distance": "middle"},
        {"steps_max": 2.5},
    ],
)
def test_bad_config(kwargs):
    with pytest.raises(ValueError):
        GuideScoutConfig(**kwargs)


def _game(g, cfg=None, eps=None):
    cfg = cfg or GuideScoutConfig()
    g = np.atleast_2d(np.asarray(g))
    if eps is None:
        eps = np.zeros((cfg.steps_max, g.shape[0], 2))
    return GuideScoutGame(cfg, g, ArrayNoise(eps))


def test_context_bit_hand_made():
    g = np.array([[100, 100]] * 4, dtype=float)
    p = np.array([[116, 84], [116.01, 100], [100, 100], [83.9, 100]])
    u = g - p
    assert context_bit(linf(u[:, 0], u[:, 1]), 32.0).tolist() == [True, False, True, False]
    assert not context_bit(linf(u[:, 0], u[:, 1]), 32.0, context=False).any()


def test_reward_eqs_9_to_11():
    u = np.array([[0.0, 0.0], [3.0, -4.0], [0.5, 0.5], [0.6, 0.0]])
    arrived = np.max(np.abs(u), axis=1) <= 0.5
    r = shaping_reward(u[:, 0], u[:, 1], 45, arrived)
    expected = [10.0, -(10 / 45) * np.log(8.0), 10.0 - (10 / 45) * np.log(2.0), -(10 / 45) * np.log(1.6)]
    np.testing.assert_allclose(r, expected)


def test_termination_truncation_and_move_clipping():
    cfg = GuideScoutConfig(steps_max=3)
    game = _game([[300, 256]], cfg)
    game.transmit(np.array([0.0 + 0j]))
    res = game.move(np.array([[100.0, 0.0]]))  # clipped to k = 32
    np.testing.assert_allclose(game.p, [[288.0, 256.0]])
    assert not res.terminated[0] and not res.truncated[0]
    assert game.xi[0]  # |300 - 288| = 12 <= k/2
    game.transmit(np.array([0.0 + 0j]))
    res = game.move(np.array([[11.6, 0.3]]))  # ‖g − p‖∞ = 0.4 -> terminated
    assert res.terminated[0] and not res.truncated[0]
    keep = game.drop_finished()
    assert keep is not None and not keep.any() and game.n_running == 0
    assert game.outcomes.arrived[0] and game.outcomes.steps[0] == 2


def test_truncation_at_steps_max():
    cfg = GuideScoutConfig(steps_max=2)
    game = _game([[0, 0]], cfg)
    for _ in range(2):
        game.transmit(np.array([0j]))
        res = game.move(np.zeros((1, 2)))
    assert res.truncated[0] and not res.terminated[0]
    game.drop_finished()
    assert not game.outcomes.arrived[0] and game.outcomes.steps[0] == 2


def test_position_stays_in_world():
    game = _game([[0, 512]])
    for _ in range(20):
        game.transmit(np.array([0j]))
        game.move(np.array([[-32.0, 32.0]]))
    np.testing.assert_allclose(game.p, [[0.0, 512.0]])


def test_reward_distance_before_and_after():
    for mode, expected_u in (("after", [12.0, 0.0]), ("before", [44.0, 0.0])):  # a clipped to 32
        game = _game([[300, 256]], GuideScoutConfig(reward_distance=mode))
        game.transmit(np.array([0j]))
        res = game.move(np.array([[34.0, 0.0]]))
        assert res.reward[0] == pytest.approx(-(10 / 45) * np.log(sum(expected_u) + 1))


def test_scout_observation_has_no_treasure():
    game = _game([[1, 2]])
    game.transmit(np.array([0.5 + 0.5j]))
    obs = game.scout_observation()
    # snr_db: None unless observe_snr + range; h: None unless a fading channel tells the scout its gain
    assert set(vars(obs)) == {"mhat", "px", "py", "xi", "snr_db", "h"}
    assert obs.h is None


def test_env_applies_its_own_noise_and_power_constraint():
    env = GuideScoutEnv(snr_db=3.0)
    obs, _ = env.reset(seed=5)
    z = obs["noise"].astype(float)  # this step's noise, scaled by the env's σ_z/√2
    _, _, _, _, info = env.step(np.array([5.0, 5.0, 0.0, 0.0], dtype=np.float32))  # clipped to box, then disk
    expected = np.sqrt(0.5) * (1 + 1j) + (z[0] + 1j * z[1])
    assert info["mhat"] == pytest.approx(expected, abs=1e-6)
    # The observed noise has the env's per-axis standard deviation σ_z/√2 (SNR 3 dB).
    sd = np.sqrt(10 ** (-0.3) / 2)
    zs = []
    for _ in range(400):
        obs, _ = env.reset()
        zs.append(obs["noise"])
    assert np.std(np.asarray(zs)) == pytest.approx(sd, rel=4 / np.sqrt(800))


def test_env_nan_action_is_refused():
    env = GuideScoutEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0, 0, 0], dtype=np.float32))


def test_game_nan_message_is_refused():
    game = _game([[1, 2]])
    with pytest.raises(ValueError, match="NaN"):
        game.transmit(np.array([complex(np.nan, 0)]))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.floats(min_value=-1e9, max_value=1e9, allow_nan=False), min_size=4, max_size=4))
def test_env_actions_clipped_and_power_bounded(action):
    env = GuideScoutEnv(snr_db=60.0)
    env.reset(seed=1)
    p0 = env._game.p.copy()
    _, _, _, _, info = env.step(np.array(action, dtype=np.float32))
    sd = env._game.channel.noise_std_per_axis
    assert abs(info["mhat"]) <= 1.0 + 8 * sd  # |m| <= 1 plus (tiny) noise
    assert np.all(np.abs(env._game.p - p0) <= 32.0 + 1e-9)
    assert env._game._power_max[0] <= 1.0


def test_env_episodes_are_the_evaluators_episodes():
    env = GuideScoutEnv()
    env.reset(seed=11)
    env.reset()
    g_env = env._game.g[0]
    game = GuideScoutGame.from_seed(GuideScoutConfig(), 11, 0, 5)
    np.testing.assert_array_equal(g_env, game.g[1])
