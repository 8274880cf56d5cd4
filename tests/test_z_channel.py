"""The Z channel (``channel="zc"``, :class:`effcomm.channel.ZChannel`): a +1 is received as −1 with
probability pb, a −1 never changes; the envs pass their checkers, HC (Bits) refuses it in one line, and
R-MADDPG's warm start learns through it with both binary relaxations."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from effcomm.channel import Realisation, ZChannel, channel_names, make_channel
from effcomm.envs import GuideScoutConfig, GuideScoutGame
from effcomm.envs.streams import BLOCK
from effcomm.envs.vec_env import GuideScoutVecEnv
from effcomm.evaluation import failure_probability
from effcomm.torch_channel import channel_from_spec, channel_spec

WORLD: dict[str, Any] = {"height": 32, "width": 32, "k": 4.0, "steps_max": 20}
Z = 5.0  # tolerance in binomial standard deviations of the sample


def test_it_is_registered_and_named() -> None:
    assert "zc" in channel_names()
    cfg = GuideScoutConfig(channel="zc", bits=5, pb=0.25)
    channel = make_channel(cfg)
    assert isinstance(channel, ZChannel) and channel.describe() == "zc (5 bits, pb=0.25)"
    assert channel_spec(channel) == {"name": "zc", "bits": 5, "pb": 0.25}
    assert channel_from_spec(channel_spec(channel)) == channel
    from effcomm.curves import fig1_axis, figure_stem, zoo_channel_fields

    assert figure_stem(cfg, 1) == "fig1_zc-5" and fig1_axis(cfg) == "pb"
    assert zoo_channel_fields("zc-5") == {"channel": "zc", "bits": 5}
    with pytest.raises(ValueError, match="no SNR"):
        cfg.replace(observe_snr=True)


def test_only_a_plus_one_flips_at_rate_pb() -> None:
    n, bits, pb = 2 * BLOCK, 6, 0.3
    cfg = GuideScoutConfig(channel="zc", bits=bits, pb=pb)
    game = GuideScoutGame.from_seed(cfg, 2, 0, n)
    m = np.random.default_rng(1).uniform(-1, 1, (n, bits))
    y = game.transmit(m)
    x = np.where(m >= 0, 1.0, -1.0)
    plus = x > 0
    assert set(np.unique(y)) <= {-1.0, 1.0}
    assert (y[~plus] == -1.0).all()  # a −1 is never flipped
    flipped = y[plus] == -1.0
    tolerance = Z * math.sqrt(pb * (1 - pb) / flipped.size)  # binomial, from the sample size
    assert abs(flipped.mean() - pb) < tolerance, (flipped.mean(), pb, tolerance)
    assert game.last_realisation is not None
    mask = game.last_realisation.mask
    np.testing.assert_array_equal(y, np.where(mask, -1.0, x))
    # The torch face: the same values, and the straight-through gradient 1 − f.
    mt = torch.tensor(m, requires_grad=True)
    yt = make_channel(cfg).apply(mt, Realisation(z=None, mask=torch.tensor(mask)), xp=torch)
    np.testing.assert_array_equal(yt.detach().numpy(), y)
    yt.sum().backward()
    assert mt.grad is not None
    np.testing.assert_array_equal(mt.grad.numpy(), 1.0 - mask)


def test_the_gumbel_relaxation_keeps_the_bits_and_changes_the_gradient(relax_both: Any) -> None:
    channel = make_channel(GuideScoutConfig(channel="zc", bits=8, pb=0.2))
    flips = (torch.rand((64, 8), generator=torch.Generator().manual_seed(1)) < 0.2).float()
    out = relax_both(channel, flips)
    assert torch.equal(out["ste"][0], out["gumbel"][0])
    assert not torch.equal(out["ste"][1], out["gumbel"][1])


def test_the_envs_pass_their_checkers_and_agree() -> None:
    from gymnasium.utils.env_checker import check_env

    raw: Any = gym.make("effcomm/GuideScoutSmall-v0", channel="zc", bits=4, pb=0.2).unwrapped
    check_env(raw, skip_render_check=True)
    cfg = raw.config
    vec = GuideScoutVecEnv(cfg, n_envs=1, seed=3)
    o_vec: Any = vec.reset()
    o_env, _ = raw.reset(seed=3)
    rng = np.random.default_rng(2)
    for _ in range(30):
        np.testing.assert_array_equal(o_vec["flips"][0], o_env["flips"])
        a = rng.uniform(-1, 1, cfg.bits + 2).astype(np.float32)
        x = np.where(a[: cfg.bits] >= 0, 1.0, -1.0)
        flipped = o_env["flips"] > 0.5
        o_env, _, term, trunc, info = raw.step(a)
        o_vec, _, _, infos = vec.step(a[None])
        np.testing.assert_array_equal(infos[0]["mhat"], info["mhat"])
        np.testing.assert_array_equal(info["mhat"], np.where(flipped, -1.0, x))
        if term or trunc:
            o_env, _ = raw.reset()


def test_hc_bits_refuses_it_in_one_line() -> None:
    with pytest.raises(ValueError, match="runs on the bsc and bec channels only; got zc") as info:
        failure_probability("hc-bits", GuideScoutConfig(**WORLD, channel="zc"), 64, 3)
    assert "\n" not in str(info.value)


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("relaxation", ["ste", "gumbel"])
def test_two_warm_start_updates_learn_through_it(relaxation: str) -> None:
    from agents.rmaddpg import RMADDPG
    from agents.rmaddpg.warmstart import WarmStartOptions, warm_start

    config = GuideScoutConfig(**WORLD, channel="zc", bits=8, pb=0.05)
    model = RMADDPG(
        "MultiInputPolicy",
        GuideScoutVecEnv(config, n_envs=8, seed=0),
        seed=1,
        learning_starts=10**9,
        policy_kwargs={"binary_relaxation": relaxation},
    )
    policy = model.policy
    assert policy.realisation_key == "flips" and policy.message_dim == 8
    before = [p.detach().clone() for p in policy.guide_net.parameters()]
    summary = warm_start(policy, config, WarmStartOptions(updates=2, batch_size=16), seed=2)
    assert summary["updates"] == 2 and np.isfinite(summary["return"])
    after = list(policy.guide_net.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
