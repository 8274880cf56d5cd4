"""A channel defined here, outside the package, and registered with :func:`effcomm.channel.register_channel`,
runs through the whole project with no change to the game, the wrappers or the learners: the Gymnasium
env's checkers, PettingZoo's API test, the vector env, the evaluator (a heuristic that applies, and a
one-line refusal of one that does not), the command line's ``--channel``, the figures' names and R-MADDPG's
warm start through the channel layer.

The channel is a phase-offset AWGN channel ``m̂ = e^{jφ}·P(m) + z`` with a fixed φ and no parameters."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest

from effcomm.channel import (
    CHANNELS,
    Channel,
    Realisation,
    channel_names,
    make_channel,
    project_unit_disk,
    register_channel,
    validate_snr_db,
)
from effcomm.envs import GuideScoutConfig, GuideScoutEnv
from effcomm.envs.vec_env import GuideScoutVecEnv
from effcomm.evaluation import failure_probability
from effcomm.policies import make_policy

NAME = "phase-offset"
PHI = 0.9  # radians: far enough from 0 that an estimator that ignores it fails visibly
WORLD: dict[str, Any] = {"height": 32, "width": 32, "k": 4.0, "steps_max": 20, "snr_db": 10.0}


@dataclass(frozen=True)
class PhaseOffsetChannel(Channel):
    """``m̂ = e^{jφ}·P(m) + z``, ``z ~ CN(0, σ_z²)``, φ = :data:`PHI` (known to no receiver of the
    package: HC's coherent receivers refuse it)."""

    name: ClassVar[str] = NAME
    snr_db: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "snr_db", validate_snr_db(self.snr_db))

    def apply(self, m: Any, realisation: Realisation | Any, xp: Any = np) -> Any:
        z = realisation.z if isinstance(realisation, Realisation) else realisation
        x = project_unit_disk(m, xp)
        if xp is np:
            return complex(math.cos(PHI), math.sin(PHI)) * x + z
        c, s = math.cos(PHI), math.sin(PHI)
        re, im = x[..., 0:1], x[..., 1:2]
        return xp.cat([c * re - s * im, s * re + c * im], dim=-1) + z


@pytest.fixture
def plugin() -> Iterator[GuideScoutConfig]:
    """The channel registered for one test (and removed afterwards), and a small world's config on it."""
    register_channel(PhaseOffsetChannel)
    try:
        yield GuideScoutConfig(**WORLD, channel=NAME)
    finally:
        del CHANNELS[NAME]


class Derotated:
    """A heuristic of the AWGN channel played on the plugin channel with the guide's message turned by
    ``e^{−jφ}`` (``turn=True``) or not: turned, the scout receives what it would on AWGN."""

    def __init__(self, spec: str, turn: bool) -> None:
        self.inner = make_policy(spec)
        self.name = f"{spec} {'derotated' if turn else 'as is'}"
        self.turn = complex(math.cos(PHI), -math.sin(PHI)) if turn else 1.0

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.inner.reset(n, config.replace(channel="awgn"))

    def guide(self, obs: Any) -> np.ndarray:
        return self.turn * np.asarray(self.inner.guide(obs))

    def scout(self, obs: Any) -> Any:
        return self.inner.scout(obs)

    def keep(self, mask: np.ndarray) -> None:
        self.inner.keep(mask)


def test_the_registry_names_it_and_forgets_it(plugin: GuideScoutConfig) -> None:
    assert channel_names()[-1] == NAME and channel_names()[:4] == ("awgn", "rayleigh", "bsc", "bec")
    channel = make_channel(plugin)
    assert isinstance(channel, PhaseOffsetChannel) and channel.snr_db == 10.0
    assert plugin.to_dict()["channel"] == NAME and GuideScoutConfig(**plugin.to_dict()) == plugin
    with pytest.raises(ValueError, match="is a parameter of another channel"):
        plugin.replace(bits=4)
    with pytest.raises(ValueError, match="registered already"):
        register_channel(PhaseOffsetChannel)
    from effcomm.curves import channel_tag, figure_stem, zoo_channel, zoo_channel_fields

    assert channel_tag(plugin) == zoo_channel(plugin) == NAME and figure_stem(plugin, 1) == f"fig1_{NAME}"
    assert zoo_channel_fields(NAME) == {"channel": NAME}
    with pytest.raises(ValueError, match="unknown channel"):
        zoo_channel_fields(f"{NAME}-4")


def test_an_unregistered_name_is_refused_in_one_line() -> None:
    assert NAME not in channel_names()
    with pytest.raises(ValueError, match=r"channel must be one of awgn, rayleigh, bsc, bec") as info:
        GuideScoutConfig(channel=NAME)
    assert "\n" not in str(info.value)


def test_the_envs_apply_it(plugin: GuideScoutConfig) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("effcomm/GuideScoutSmall-v0", channel=NAME)
    check_env(env.unwrapped, skip_render_check=True)
    # m̂ is the plugin's map of the step's noise: e^{jφ}·P(m) + z with z as the observation exposes it.
    own = GuideScoutEnv(plugin)
    vec = GuideScoutVecEnv(plugin, n_envs=1, seed=4)
    obs, _ = own.reset(seed=4)
    o_vec: Any = vec.reset()
    rng = np.random.default_rng(7)
    turn = complex(math.cos(PHI), math.sin(PHI))
    for _ in range(25):
        np.testing.assert_array_equal(o_vec["noise"][0], obs["noise"])
        a = rng.uniform(-1.0, 1.0, 4).astype(np.float32)
        z = complex(*obs["noise"].astype(np.float64))
        obs, _, term, trunc, info = own.step(a)
        o_vec, _, _, infos = vec.step(a[None])
        assert infos[0]["mhat"] == info["mhat"]
        m = complex(float(a[0]), float(a[1]))
        sent = complex(project_unit_disk(np.array([m]))[0])
        assert info["mhat"] == pytest.approx(turn * sent + z, abs=1e-6)  # the observation is float32
        if term or trunc:
            obs, _ = own.reset()


def test_the_aec_env_passes_the_api_test(plugin: GuideScoutConfig) -> None:
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import api_test

    from effcomm.envs import aec

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # PettingZoo's advice on agent names and inf bounds
        api_test(aec.env(**WORLD, channel=NAME), num_cycles=60)


def test_the_evaluator_plays_it_and_a_coherent_receiver_refuses_it(
    plugin: GuideScoutConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    n, seed = 2048, 5
    awgn, on_awgn = failure_probability(
        "hc-mmse", plugin.replace(channel="awgn"), n, seed, return_outcomes=True
    )
    turned, on_plugin = failure_probability(Derotated("hc-mmse", True), plugin, n, seed, return_outcomes=True)
    # The same episodes and noise: the derotated guide's scout receives AWGN's m̂ (up to rounding).
    assert np.array_equal(on_plugin.arrived, on_awgn.arrived)
    assert np.array_equal(on_plugin.steps, on_awgn.steps)
    # Not turned, the offset rotates every estimate by φ: the scheme fails far more often, beyond both
    # estimates' 95 % intervals.
    plain = failure_probability(Derotated("hc-mmse", False), plugin, n, seed)
    assert plain.ci95[0] > turned.ci95[1], (plain.p_fail, turned.p_fail, awgn.p_fail)
    with pytest.raises(ValueError, match="is not of that form") as info:
        failure_probability("hc-mmse", plugin, 64, seed)
    assert "\n" not in str(info.value)
    from effcomm.cli import main

    capsys.readouterr()
    argv = ["eval", "--policy", "hc-mmse", "--channel", NAME, "--episodes", "64", "--seed", str(seed)]
    assert main(argv) == 2  # the flag knows the name (the registry's); the scheme refuses the channel
    err = capsys.readouterr().err.strip()
    assert "is not of that form" in err and "\n" not in err, err
    assert main(["eval", "--policy", "hc-bits", "--channel", NAME, "--episodes", "64"]) == 2
    assert "runs on the bsc and bec channels only" in capsys.readouterr().err


@pytest.mark.usefixtures("one_torch_thread")
def test_rmaddpg_learns_through_it(plugin: GuideScoutConfig) -> None:
    import torch

    from agents.rmaddpg import RMADDPG
    from agents.rmaddpg.warmstart import WarmStartOptions, warm_start

    model = RMADDPG(
        "MultiInputPolicy",
        GuideScoutVecEnv(plugin, n_envs=8, seed=0),
        seed=1,
        learning_starts=10**9,
    )
    policy = model.policy
    assert policy.channel_spec == {"name": NAME} and isinstance(policy.channel_model, PhaseOffsetChannel)
    # The policy's channel layer is the plugin's map (torch), with the gradient into the message.
    m = torch.tensor([[0.3, -0.4], [1.5, 0.5]], requires_grad=True)
    z = torch.tensor([[0.01, 0.02], [-0.03, 0.0]])
    mhat = policy.channel(m, z)
    want = make_channel(plugin).apply(
        np.array([0.3 - 0.4j, 1.5 + 0.5j]), Realisation(z=np.array([0.01 + 0.02j, -0.03 + 0.0j]))
    )
    np.testing.assert_allclose(mhat.detach().numpy(), np.stack([want.real, want.imag], axis=1), atol=1e-6)
    (grad,) = torch.autograd.grad(mhat[0, 1], m)
    assert grad[0, 0].item() == pytest.approx(math.sin(PHI), abs=1e-6)  # ∂ Im m̂ / ∂ Re m = sin φ
    before = [p.detach().clone() for p in policy.guide_net.parameters()]
    summary = warm_start(policy, plugin, WarmStartOptions(updates=2, batch_size=16), seed=2)
    assert summary["updates"] == 2 and np.isfinite(summary["return"])
    after = list(policy.guide_net.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
