"""The channel interface: AWGN exactly as before, Rayleigh fading in every face, heuristics' receivers."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy import stats
from stable_baselines3.common.env_checker import check_env

import effcomm  # noqa: F401  (registers the ids)
from effcomm.channel import (
    AWGNChannel,
    RayleighChannel,
    Realisation,
    make_channel,
    noise_std_per_axis,
    project_unit_disk,
)
from effcomm.envs import GuideScoutConfig, GuideScoutEnv, GuideScoutGame
from effcomm.envs.streams import (
    BLOCK,
    ArrayNoise,
    chunk_fading_normals,
    episode_fading_normals,
    episode_normals,
)
from effcomm.envs.vec_env import GuideScoutVecEnv
from effcomm.evaluation import failure_probability
from effcomm.policies import make_policy
from effcomm.torch_channel import ChannelLayer

SMALL = {"height": 32, "width": 32, "k": 4.0, "steps_max": 20, "snr_db": 10.0}
FADING = [
    {"channel": "rayleigh"},
    {"channel": "rayleigh", "fading": "block"},
    {"channel": "rayleigh", "csi": False},
    {"channel": "rayleigh", "fading": "block", "csi": False},
]


# -- the seam -------------------------------------------------------------------------------------------
def test_awgn_game_adds_exactly_the_scaled_normals():
    """The game's m̂ through Channel.apply is bit for bit ``m + (σ_z/√2)·ε`` per axis, as always."""
    for cfg, snr in ((GuideScoutConfig(snr_db=-3.7), None), (GuideScoutConfig(snr_db_range=(-9, 4)), "rows")):
        n = 500
        rng = np.random.default_rng(3)
        g = rng.integers(0, 513, (n, 2))
        eps = rng.standard_normal((1, n, 2))
        rows = rng.uniform(-9, 4, n) if snr else None
        game = GuideScoutGame(cfg, g, ArrayNoise(eps), snr_db=rows)
        m = rng.uniform(-0.7, 0.7, n) + 1j * rng.uniform(-0.7, 0.7, n)
        mhat = game.transmit(m)
        sd = noise_std_per_axis(rows) if snr else math.sqrt(10 ** (3.7 / 10) / 2)
        np.testing.assert_array_equal(mhat.real, m.real + sd * eps[0, :, 0])
        np.testing.assert_array_equal(mhat.imag, m.imag + sd * eps[0, :, 1])
        assert game.scout_observation().h is None


def test_one_sigma_formula_and_old_names():
    assert noise_std_per_axis(0.0) == AWGNChannel(0.0).noise_std_per_axis == math.sqrt(0.5)
    assert AWGNChannel(7.0).no == AWGNChannel(7.0).noise_var == 10**-0.7
    snr = np.array([-5.0, 0.0, 3.0])
    from effcomm.envs.game import noise_std_per_axis as game_sd

    np.testing.assert_array_equal(game_sd(snr), noise_std_per_axis(snr))
    assert GuideScoutGame(
        GuideScoutConfig(snr_db=2.0), np.zeros((1, 2)), ArrayNoise(np.zeros((1, 1, 2)))
    ).channel == (AWGNChannel(2.0))


def test_config_names_and_validates_the_channel():
    assert GuideScoutConfig().to_dict() == {
        "height": 512,
        "width": 512,
        "k": 32.0,
        "steps_max": 45,
        "snr_db": 0.0,
        "reward_distance": "after",
        "context": True,
        "snr_db_range": None,
        "observe_snr": False,
    }  # an AWGN config's dictionary is what it was before channels were named
    cfg = GuideScoutConfig(channel="rayleigh", fading="block", csi=False)
    assert cfg.to_dict()["channel"] == "rayleigh" and GuideScoutConfig(**cfg.to_dict()) == cfg
    assert make_channel(cfg) == RayleighChannel(0.0, fading="block", csi=False)
    for bad, text in (
        ({"channel": "bpsk"}, "channel must be"),
        ({"channel": "rayleigh", "fading": "slow"}, "fading must be"),
        ({"channel": "rayleigh", "csi": 1}, "csi must be a bool"),
        ({"fading": "block"}, "another channel"),
        ({"csi": False}, "another channel"),
    ):
        with pytest.raises(ValueError, match=text) as info:
            GuideScoutConfig(**bad)
        assert "\n" not in str(info.value)


def test_cli_flags_follow_from_the_fields():
    import argparse

    from effcomm.arguments import add_config_arguments
    from effcomm.cli import config_from_args

    p = argparse.ArgumentParser()
    add_config_arguments(p)
    args = p.parse_args(["--channel", "rayleigh", "--fading", "block", "--no-csi"])
    assert config_from_args(args) == GuideScoutConfig(channel="rayleigh", fading="block", csi=False)
    args = p.parse_args(["--channel", "bec", "--bits", "12", "--pb", "0.05"])
    assert config_from_args(args) == GuideScoutConfig(channel="bec", bits=12, pb=0.05)
    with pytest.raises(SystemExit):
        p.parse_args(["--channel", "nope"])


def test_rayleigh_apply_numpy_and_torch_agree_and_differentiate():
    rng = np.random.default_rng(2)
    m = rng.normal(size=(400, 2)) * 1.2
    h = rng.normal(size=(400, 2)) * math.sqrt(0.5)
    z = rng.normal(size=(400, 2)) * 0.3
    ch = RayleighChannel(3.0)
    c = lambda a: a[:, 0] + 1j * a[:, 1]  # noqa: E731
    out_np = ch.apply(c(m), Realisation(z=c(z), h=c(h)))
    expected = c(h) * project_unit_disk(c(m)) + c(z)
    np.testing.assert_allclose(out_np, expected, rtol=0, atol=0)
    mt = torch.tensor(m, requires_grad=True)
    out_t = ch.apply(mt, Realisation(z=torch.tensor(z), h=torch.tensor(h)), xp=torch)
    np.testing.assert_allclose(out_t[:, 0].detach().numpy(), out_np.real, atol=1e-9)
    np.testing.assert_allclose(out_t[:, 1].detach().numpy(), out_np.imag, atol=1e-9)
    layer = ChannelLayer()(mt, torch.tensor(z), torch.tensor(h))
    np.testing.assert_allclose(layer.detach().numpy(), out_t.detach().numpy(), atol=0)
    layer.sum().backward()
    assert mt.grad is not None and torch.all(torch.isfinite(mt.grad))
    with pytest.raises(ValueError, match="realisation is"):
        ch.apply(c(m), c(z))


# -- Rayleigh in the batched game -------------------------------------------------------------------------
def _run_zero_policy(cfg, seed, n, steps):
    game = GuideScoutGame.from_seed(cfg, seed, 0, n)
    hs, zs, sd = [], [], game.noise_std
    for _ in range(steps):
        game.transmit(np.full(game.n_running, 0.5 + 0.0j))
        r = game.last_realisation
        hs.append(None if r.h is None else r.h.copy())
        zs.append(r.z.copy())
        game.move(np.zeros((game.n_running, 2)))
    return (None if hs[0] is None else np.array(hs)), np.array(zs), sd


def test_fast_fading_statistics_and_the_noise_is_awgns():
    n, steps = BLOCK, 5
    cfg = GuideScoutConfig(snr_db=4.0, channel="rayleigh", steps_max=45)
    h, z, _ = _run_zero_policy(cfg, 9, n, steps)
    _, z_awgn, _ = _run_zero_policy(GuideScoutConfig(snr_db=4.0), 9, n, steps)
    np.testing.assert_array_equal(z, z_awgn)  # the same seed's noise on both channels (paired)
    g2 = (np.abs(h) ** 2).ravel()
    # |h|² ~ Exp(1): mean 1 and variance 1; the sample mean's sd is 1/√N.
    assert abs(g2.mean() - 1.0) < 5 / math.sqrt(g2.size)
    assert stats.kstest(g2, "expon").pvalue > 1e-3
    assert abs(np.corrcoef(np.abs(h[0]), np.abs(h[1]))[0, 1]) < 5 / math.sqrt(n)  # a new h every step


def test_block_fading_is_one_gain_per_episode_in_every_face():
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh", fading="block")
    h, _, _ = _run_zero_policy(cfg, 4, 300, 3)
    np.testing.assert_array_equal(h[0], h[2])
    normals = chunk_fading_normals(4, 0, 300)
    np.testing.assert_array_equal(h[0], math.sqrt(0.5) * (normals[:, 0] + 1j * normals[:, 1]))
    env = GuideScoutEnv(cfg)
    obs, _ = env.reset(seed=4, options={"episode": 17})
    np.testing.assert_allclose(obs["h"], [h[0, 17].real, h[0, 17].imag], rtol=1e-6)
    vec = GuideScoutVecEnv(cfg, n_envs=20, seed=4)
    o = vec.reset()
    np.testing.assert_allclose(o["h"][17], obs["h"])


def test_csi_reaches_the_scout_only_with_csi():
    for csi in (True, False):
        cfg = GuideScoutConfig(**SMALL, channel="rayleigh", csi=csi)
        game = GuideScoutGame.from_seed(cfg, 1, 0, 10)
        game.transmit(np.zeros(10, dtype=complex))
        o2 = game.scout_observation()
        if csi:
            np.testing.assert_array_equal(o2.h, game.last_realisation.h)
        else:
            assert o2.h is None
        assert not hasattr(game.guide_observation(), "h")  # the guide is never told h


def test_game_refuses_a_mismatched_fading_source():
    with pytest.raises(ValueError, match="needs a source"):
        GuideScoutGame(
            GuideScoutConfig(channel="rayleigh"), np.zeros((1, 2)), ArrayNoise(np.zeros((1, 1, 2)))
        )
    with pytest.raises(ValueError, match="no use"):
        GuideScoutGame(
            GuideScoutConfig(),
            np.zeros((1, 2)),
            ArrayNoise(np.zeros((1, 1, 2))),
            fading=ArrayNoise(np.zeros((1, 1, 2))),
        )


# -- the Gymnasium, vector and PettingZoo faces -------------------------------------------------------------
@pytest.mark.parametrize("kwargs", FADING)
def test_fading_envs_pass_checkers(kwargs):
    env = gym.make("effcomm/GuideScoutSmall-v0", **kwargs)
    check_env(env.unwrapped, warn=False)
    gym_check_env(env.unwrapped, skip_render_check=True)


def test_awgn_observation_has_no_gain_and_fading_observation_has_this_steps():
    assert "h" not in GuideScoutEnv(GuideScoutConfig(**SMALL)).reset(seed=0)[0]
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh")
    env = GuideScoutEnv(cfg)
    obs, _ = env.reset(seed=5, options={"episode": 3})
    eps_h = episode_fading_normals(5, 3, cfg.steps_max, "fast")
    eps_z = episode_normals(5, 3, cfg.steps_max)
    sd = noise_std_per_axis(cfg.snr_db)
    rng = np.random.default_rng(0)
    for t in range(4):
        np.testing.assert_allclose(obs["h"], math.sqrt(0.5) * eps_h[t], rtol=1e-6)
        a = rng.uniform(-0.5, 0.5, 4)
        obs, _, term, trunc, info = env.step(a.astype(np.float32))
        h = math.sqrt(0.5) * complex(*eps_h[t])
        m = complex(float(np.float32(a[0])), float(np.float32(a[1])))
        assert info["mhat"] == pytest.approx(h * m + sd * complex(*eps_z[t]), abs=1e-12)
        if term or trunc:
            break


def test_vector_env_plays_the_gymnasium_faces_fading_episodes():
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh")
    vec = GuideScoutVecEnv(cfg, n_envs=1, seed=8)
    env = GuideScoutEnv(cfg)
    o_env, _ = env.reset(seed=8)
    o_vec = vec.reset()
    rng = np.random.default_rng(1)
    for _ in range(45):
        np.testing.assert_array_equal(o_vec["h"][0], o_env["h"])
        np.testing.assert_array_equal(o_vec["noise"][0], o_env["noise"])
        a = rng.uniform(-1, 1, 4).astype(np.float32)
        o_env, _, term, trunc, info = env.step(a)
        o_vec, _, _, infos = vec.step(a[None])
        assert infos[0]["mhat"] == info["mhat"]
        if term or trunc:
            o_env, _ = env.reset()


@pytest.mark.parametrize("kwargs", FADING)
def test_fading_aec_passes_api_test(kwargs):
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import api_test, seed_test

    from effcomm.envs import aec

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(aec.env(**SMALL, **kwargs), num_cycles=60)
        seed_test(lambda: aec.env(**SMALL, **kwargs), num_cycles=60)
    e = aec.raw_env(**SMALL, **kwargs)
    e.reset(seed=0)
    e.step(np.array([0.3, 0.1]))
    csi = kwargs.get("csi", True)
    assert e.observe("scout").shape == ((7,) if csi else (5,))
    assert e.state().shape == (9,)
    gain = e._game.last_realisation.h[0]
    if csi:
        assert complex(*e.observe("scout")[5:7]) == gain


# -- heuristics on fading ----------------------------------------------------------------------------------
@pytest.mark.parametrize("spec", ["hc-mmse", "hc-2phase", "hc-2phase:info=decentralized", "hc-search"])
def test_coherent_heuristics_refuse_fading_without_csi(spec):
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh", csi=False)
    with pytest.raises(ValueError, match="needs the fading gain at the scout") as info:
        failure_probability(spec, cfg, episodes=10, seed=1)
    assert "\n" not in str(info.value)


def test_shared_search_refuses_fading():
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh")
    with pytest.raises(ValueError, match="AWGN channel only"):
        failure_probability("hc-search:info=shared", cfg, episodes=10, seed=1)


@pytest.mark.parametrize("spec", ["hc-mmse", "hc-mmse:info=decentralized"])
def test_csi_aware_estimate_is_exact_without_noise(spec):
    """With z = 0 and any h, the equalised estimate p + (m̂/h)/d is g itself (genie and decentralized
    alike, where no message is projected), and the scout's weight of the use is 2d²|h|²/σ_z²."""
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh")
    rng = np.random.default_rng(4)
    n = 64
    g = rng.integers(10, 22, (n, 2))
    h_eps = rng.standard_normal((cfg.steps_max, n, 2))
    game = GuideScoutGame(cfg, g, ArrayNoise(np.zeros((cfg.steps_max, n, 2))), fading=ArrayNoise(h_eps))
    policy = make_policy(spec)
    policy.reset(n, cfg)
    game.transmit(policy.guide(game.guide_observation()))
    policy.scout(game.scout_observation())
    scout = getattr(policy, "scout_half", policy)
    mu = np.stack([scout.wx / scout.lam, scout.wy / scout.lam], axis=1)
    np.testing.assert_allclose(mu, g, atol=1e-9)
    gain2 = np.abs(game.last_realisation.h) ** 2
    d = scout.d if hasattr(scout, "d") and scout is not policy else policy.d_used
    np.testing.assert_allclose(scout.lam, 2 * d * d * gain2 / cfg.noise_var, rtol=1e-12)


def test_heuristics_work_on_fast_fading_with_csi():
    """A coherent scout on Rayleigh (fast, CSI) at 10 dB average SNR finds the treasure nearly always on the
    small world; ignoring h (the AWGN receiver on the faded symbols) does far worse."""
    cfg = GuideScoutConfig(**SMALL, channel="rayleigh")
    n = 2 * BLOCK
    for spec in ("hc-2phase", "hc-2phase:info=decentralized", "hc-search"):
        r = failure_probability(spec, cfg, episodes=n, seed=1)
        assert r.p_fail < 0.05, (spec, r.p_fail)

    class Incoherent:
        """HC (2 Phase) whose scout is not told h (it decodes m̂ as if the channel were AWGN)."""

        def __init__(self):
            self.inner = make_policy("hc-2phase")
            self.name = "incoherent"
            self.shared_knowledge = ""

        def reset(self, n, config):
            self.inner.reset(n, config)
            self.inner.channel = AWGNChannel(config.snr_db)

        def keep(self, mask):
            self.inner.keep(mask)

        def guide(self, o1):
            return self.inner.guide(o1)

        def scout(self, o2):
            return self.inner.scout(o2)

    coherent = failure_probability("hc-2phase", cfg, episodes=n, seed=1)
    incoherent = failure_probability(Incoherent(), cfg, episodes=n, seed=1)
    assert incoherent.failures > coherent.failures + 5 * math.sqrt(max(incoherent.failures, 1))


# -- the binary channels ---------------------------------------------------------------------------------
BINARY = [{"channel": "bsc", "bits": 4, "pb": 0.2}, {"channel": "bec", "bits": 3, "pb": 0.3}]


def test_binary_config_is_validated():
    cfg = GuideScoutConfig(channel="bsc", bits=5, pb=0.25)
    assert {k: cfg.to_dict()[k] for k in ("channel", "bits", "pb")} == {
        "channel": "bsc",
        "bits": 5,
        "pb": 0.25,
    }
    assert "fading" not in cfg.to_dict() and GuideScoutConfig(**cfg.to_dict()) == cfg
    for bad, text in (
        ({"channel": "bsc", "bits": 0}, "bits must be"),
        ({"channel": "bsc", "bits": 65}, "bits must be"),
        ({"channel": "bec", "bits": True}, "bits must be"),
        ({"channel": "bec", "pb": 1.5}, "pb must be"),
        ({"channel": "bec", "pb": float("nan")}, "pb must be"),
        ({"channel": "bsc", "pb": "x"}, "pb must be"),
        ({"bits": 4}, "another channel"),
        ({"channel": "bsc", "csi": False}, "another channel"),
        ({"channel": "bsc", "observe_snr": True}, "no SNR"),
        ({"channel": "bec", "snr_db_range": (0, 1)}, "no SNR"),
    ):
        with pytest.raises(ValueError, match=text) as info:
            GuideScoutConfig(**bad)
        assert "\n" not in str(info.value)


@pytest.mark.parametrize("name", ["bsc", "bec"])
def test_binary_channel_rates_and_faces_of_apply(name):
    n, bits, pb = 2 * BLOCK, 6, 0.3
    cfg = GuideScoutConfig(channel=name, bits=bits, pb=pb)
    game = GuideScoutGame.from_seed(cfg, 2, 0, n)
    m = np.random.default_rng(0).uniform(-1, 1, (n, bits))
    y = game.transmit(m)
    x = np.where(m >= 0, 1.0, -1.0)
    mask = game.last_realisation.mask
    np.testing.assert_array_equal(game.last_sent, x)
    np.testing.assert_array_equal(y, np.where(mask, -x if name == "bsc" else 0.0, x))
    assert abs(mask.mean() - pb) < 5 * math.sqrt(pb * (1 - pb) / mask.size)  # binomial tolerance
    ch = make_channel(cfg)
    mt = torch.tensor(m, requires_grad=True)
    yt = ch.apply(mt, Realisation(z=None, mask=torch.tensor(mask)), xp=torch)
    np.testing.assert_array_equal(yt.detach().numpy(), y)
    yt.sum().backward()  # straight-through: the sign's gradient is the identity's
    np.testing.assert_array_equal(mt.grad.numpy(), np.where(mask, -1.0 if name == "bsc" else 0.0, 1.0))
    for p, expect in ((0.0, 0.0), (1.0, 1.0)):
        edge = GuideScoutGame.from_seed(cfg.replace(pb=p), 2, 0, 100)
        edge.transmit(np.ones((100, bits)))
        assert edge.last_realisation.mask.mean() == expect


@pytest.mark.parametrize("kwargs", BINARY)
def test_binary_envs_pass_checkers_and_agree(kwargs):
    env = gym.make("effcomm/GuideScoutSmall-v0", **kwargs)
    check_env(env.unwrapped, warn=False)
    gym_check_env(env.unwrapped, skip_render_check=True)
    cfg = env.unwrapped.config
    key = make_channel(cfg).realisation_key
    assert env.action_space.shape == (cfg.bits + 2,) and "noise" not in env.observation_space.spaces
    vec = GuideScoutVecEnv(cfg, n_envs=1, seed=3)
    o_vec = vec.reset()
    o_env, _ = env.unwrapped.reset(seed=3)
    rng = np.random.default_rng(2)
    for _ in range(30):
        np.testing.assert_array_equal(o_vec[key][0], o_env[key])
        a = rng.uniform(-1, 1, cfg.bits + 2).astype(np.float32)
        x = np.where(a[: cfg.bits] >= 0, 1.0, -1.0)
        flipped = o_env[key] > 0.5
        o_env, _, term, trunc, info = env.unwrapped.step(a)
        o_vec, _, _, infos = vec.step(a[None])
        np.testing.assert_array_equal(infos[0]["mhat"], info["mhat"])
        np.testing.assert_array_equal(info["mhat"], np.where(flipped, -x if cfg.channel == "bsc" else 0.0, x))
        if term or trunc:
            o_env, _ = env.unwrapped.reset()
    env_r = GuideScoutEnv(cfg, render_mode="rgb_array")
    env_r.reset(seed=0)
    with pytest.raises(ValueError, match="sends bits"):
        env_r.render()


@pytest.mark.parametrize("kwargs", BINARY)
def test_binary_aec_passes_api_test(kwargs):
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import api_test, seed_test

    from effcomm.envs import aec

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(aec.env(**SMALL, **kwargs), num_cycles=60)
        seed_test(lambda: aec.env(**SMALL, **kwargs), num_cycles=60)
    e = aec.raw_env(**SMALL, **kwargs)
    e.reset(seed=0)
    bits = kwargs["bits"]
    assert e.action_space("guide").shape == (bits,) and e.observe("scout").shape == (bits + 3,)
    e.step(np.ones(bits))
    np.testing.assert_array_equal(e.observe("scout")[:bits], e._game.mhat[0])


@pytest.mark.parametrize(
    "spec", ["hc-mmse", "hc-2phase:info=decentralized", "hc-search", "hc-search:info=shared"]
)
def test_heuristics_refuse_the_binary_channels(spec):
    cfg = GuideScoutConfig(**SMALL, channel="bsc")
    with pytest.raises(ValueError, match="sends bits|AWGN channel only") as info:
        failure_probability(spec, cfg, episodes=10, seed=1)
    assert "\n" not in str(info.value)
