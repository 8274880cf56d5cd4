"""The R-MADDPG learner on every channel of :mod:`effcomm.channel`: the networks' shapes from the spaces and
the channel, the guide's gradient through the channel layer (and none with ``channel_gradient=False``),
the policy's m̂ against the game's, a tiny warm start and SHAC run that save, the saved model played by the
evaluator (``effcomm eval``) and by SB3's recurrent ``predict`` loop with the same failures, and the refusal
of a model on another channel than its own."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from agents.loading import RMADDPGBatchedPolicy, load_rmaddpg
from agents.rmaddpg import RMADDPG
from agents.rmaddpg.shac import ShacOptions, shac
from agents.rmaddpg.warmstart import WarmStartOptions, sample_realisations, warm_start
from effcomm.channel import FADING_STD, make_channel
from effcomm.cli import main
from effcomm.envs import GuideScoutConfig, GuideScoutEnv
from effcomm.envs.vec_env import GuideScoutVecEnv
from effcomm.policies import make_policy
from effcomm.runner import run_episodes
from effcomm.torch_channel import ChannelLayer

pytestmark = pytest.mark.usefixtures("one_torch_thread")

WORLD: dict[str, Any] = {"height": 32, "width": 32, "k": 4.0, "steps_max": 20}

#: name → (the game's channel parameters, the policy's binary relaxation).
CASES: dict[str, tuple[dict[str, Any], str]] = {
    "awgn": ({"snr_db": 10.0}, "ste"),
    "rayleigh-fast-csi": ({"snr_db": 10.0, "channel": "rayleigh", "fading": "fast"}, "ste"),
    "rayleigh-block-no-csi": (
        {"snr_db": 10.0, "channel": "rayleigh", "fading": "block", "csi": False},
        "ste",
    ),
    "bsc-ste": ({"channel": "bsc", "bits": 8, "pb": 0.05}, "ste"),
    "bsc-gumbel": ({"channel": "bsc", "bits": 8, "pb": 0.05}, "gumbel"),
    "bec": ({"channel": "bec", "bits": 6, "pb": 0.1}, "ste"),
}


def config_of(case: str) -> GuideScoutConfig:
    return GuideScoutConfig(**WORLD, **CASES[case][0])


def model_of(case: str, seed: int = 0, **policy_kwargs: Any) -> RMADDPG:
    kwargs = {"binary_relaxation": CASES[case][1], **policy_kwargs}
    return RMADDPG(
        "MultiInputPolicy",
        GuideScoutVecEnv(config_of(case), n_envs=8, seed=0),
        seed=seed,
        learning_starts=10**9,
        policy_kwargs=kwargs,
    )


def cli_flags(config: GuideScoutConfig) -> list[str]:
    """The command line's flags of a config's world and channel."""
    flags = ["--height", "32", "--width", "32", "--k", "4", "--steps-max", str(config.steps_max)]
    if config.channel in ("awgn", "rayleigh"):
        flags += ["--snr-db", f"{config.snr_db:g}"]
    if config.channel != "awgn":
        flags += ["--channel", config.channel]
    if config.channel == "rayleigh":
        flags += ["--fading", config.fading] + ([] if config.csi else ["--no-csi"])
    if config.channel in ("bsc", "bec"):
        flags += ["--bits", str(config.bits), "--pb", f"{config.pb:g}"]
    return flags


@pytest.mark.parametrize("case", CASES)
def test_shapes_follow_the_spaces_and_the_channel(case: str) -> None:
    config = config_of(case)
    model = model_of(case)
    policy = model.policy
    channel = make_channel(config)
    message = channel.bits or 2
    csi = channel.fading is not None and channel.csi
    assert policy.guide_net.head.out_features == message
    # o₂ = (m̂, [h with CSI], p, ξ); the critic: state features, ξ, the joint action, [h on fading].
    assert policy.scout_net.mlp[0].in_features == message + (2 if csi else 0) + 3
    assert policy.critic_net.mlp[0].in_features == 8 + 1 + message + 2 + (2 if channel.fading else 0)
    assert policy.realisation_key == channel.realisation_key
    assert policy.obs_keys()[2] == channel.realisation_key
    assert ("h" in policy.obs_keys()) == bool(channel.fading)
    buffer = model.replay_buffer
    assert (
        buffer.key == policy.realisation_key and model.replay_buffer_kwargs["realisation_key"] == buffer.key
    )
    assert buffer.dims["noise"] == (channel.bits or 2) and ("h" in buffer.dims) == bool(channel.fading)
    assert buffer.dims["actions"] == message + 2
    # The replay buffer stores and replays the observation's realisation keys.
    env: Any = model.env
    obs: Any = env.reset()
    action = np.zeros((env.num_envs, message + 2), dtype=np.float32)
    new_obs, rewards, dones, infos = env.step(action)
    hid = np.zeros((env.num_envs, buffer.n_memories, buffer.hidden_size), dtype=np.float32)
    buffer.add(obs, new_obs, action, rewards, dones, infos, hid, hid)
    d = buffer.sample(4)
    assert set(d.obs) == set(policy.obs_keys())
    rows = {tuple(r) for r in obs[channel.realisation_key]}
    assert {tuple(r) for r in d.obs[channel.realisation_key].numpy()} <= rows
    if channel.fading:
        assert {tuple(r) for r in d.obs["h"].numpy()} <= {tuple(r) for r in obs["h"]}


@pytest.mark.parametrize("case", CASES)
def test_the_guide_learns_through_the_channel_and_not_without_it(case: str) -> None:
    for gradient in (True, False):
        model = model_of(case, channel_gradient=gradient)
        policy = model.policy
        env: Any = model.env
        obs = policy._obs_tensors(env.reset())
        z = torch.zeros(env.num_envs, policy.gru_size)
        # The critic's message input is detached: a guide gradient can come only via m̂ → scout → a.
        loss = model.actor_loss(obs, z, z, z, detach_message=True)
        grads = torch.autograd.grad(loss, list(policy.guide_net.parameters()), allow_unused=True)
        total = sum(0.0 if g is None else float(g.abs().sum()) for g in grads)
        assert (total > 0.0) == gradient, (case, gradient, total)
    # The warm start's unrolled game reaches the guide through the same layer.
    config = config_of(case)
    policy = model_of(case).policy
    generator = torch.Generator().manual_seed(3)
    from agents.rmaddpg.warmstart import unrolled_return

    g, draws = sample_realisations(config, 16, generator, policy.device)
    assert set(draws) == {policy.realisation_key, *(("h",) if policy.fading else ())}
    returns, _ = unrolled_return(policy, config, g, draws)
    grads = torch.autograd.grad(returns.mean(), list(policy.guide_net.parameters()))
    assert sum(float(g.abs().sum()) for g in grads) > 0.0


@pytest.mark.parametrize("case", CASES)
def test_the_policys_mhat_is_the_games(case: str) -> None:
    config = config_of(case)
    policy = model_of(case).policy
    key = policy.realisation_key
    env = GuideScoutEnv(config)
    obs, _ = env.reset(seed=5)
    state, start, checked = None, True, 0
    for _ in range(3 * config.steps_max):
        action, state = policy.predict(obs, state=state, episode_start=np.array([start]))
        tensors = policy._obs_tensors(obs)
        m = torch.as_tensor(np.clip(action, -1, 1)[None, : policy.message_dim], dtype=torch.float32)
        h = tensors.get("h")
        with torch.no_grad():
            evaluated = policy.channel(m, tensors[key], h)
        trained = policy.channel(m.clone().requires_grad_(True), tensors[key], h)  # a training forward
        obs, _, terminated, truncated, info = env.step(action)
        if policy.channel_model.bits:  # the same bits as the game, in evaluation and in training
            np.testing.assert_array_equal(evaluated.numpy()[0], info["mhat"])
            np.testing.assert_array_equal(trained.detach().numpy()[0], info["mhat"])
        else:  # float32 against the game's float64
            mhat = np.array([info["mhat"].real, info["mhat"].imag])
            np.testing.assert_allclose(evaluated.numpy()[0], mhat, atol=1e-5)
            np.testing.assert_allclose(trained.detach().numpy()[0], mhat, atol=1e-5)
        checked += 1
        start = terminated or truncated
        if start:
            obs, _ = env.reset()
    assert checked == 3 * config.steps_max


def test_relaxations_differ_in_the_gradient_only(relax_both: Any) -> None:
    channel = make_channel(config_of("bsc-ste"))
    flips = (torch.rand((64, 8), generator=torch.Generator().manual_seed(1)) < 0.3).float()
    out = relax_both(channel, flips)
    assert torch.equal(out["ste"][0], out["gumbel"][0])
    assert torch.equal(out["ste"][1], 1.0 - 2.0 * flips)  # STE: the identity's gradient through the sign
    grad = out["gumbel"][1]
    assert not torch.equal(grad, out["ste"][1])
    # The relaxed flip follows the realisation: the gradient's sign is the flip's.
    assert bool(((grad * (1.0 - 2.0 * flips)) > 0).all())
    with pytest.raises(ValueError, match="binary_relaxation"):
        ChannelLayer(channel=channel, relaxation="sigmoid")
    with pytest.raises(ValueError, match="gumbel_temperature"):
        ChannelLayer(channel=channel, relaxation="gumbel", temperature=0.0)


def evaluator_run(path: Path, config: GuideScoutConfig, seed: int, n: int) -> tuple[np.ndarray, ...]:
    """Episodes ``0 … n-1`` of ``seed`` as the evaluator plays them: the main stream's normals and the
    fading gains' normals of every step, the scout's position after every step (NaN once ended), and the
    outcomes (steps, arrived)."""
    channel = make_channel(config)
    eps = np.zeros((n, config.steps_max, channel.normals_per_step))
    eps_h = np.zeros((n, config.steps_max, 2))
    positions = np.full((n, config.steps_max, 2), np.nan)

    def record(game: Any, _policy: Any, _m: Any, _a: Any) -> None:
        live = np.flatnonzero(game.live)
        ids, t = game.ids[live], game.steps[live] - 1
        eps[ids, t] = game.last_eps[live]
        positions[ids, t] = np.stack([game.px[live], game.py[live]], axis=1)
        if game.last_realisation.h is not None:
            h = game.last_realisation.h[live] / FADING_STD
            eps_h[ids, t] = np.stack([h.real, h.imag], axis=1)

    outcomes = run_episodes(make_policy(str(path)), config, seed, 0, n, on_step=record)
    return eps, eps_h, positions, outcomes.steps, outcomes.arrived


def predict_loop(
    path: Path, config: GuideScoutConfig, seed: int, eps: np.ndarray, eps_h: np.ndarray
) -> tuple:
    """SB3's recurrent loop (``model.predict`` with ``state`` and ``episode_start``) on the vector env, one
    episode a row, with the evaluator's normals loaded: the scout's positions, each row's steps and
    arrival."""
    n = eps.shape[0]
    env = GuideScoutVecEnv(config, n_envs=n, seed=seed)  # stream offset 0: the evaluator's treasures
    model = RMADDPG.load(path, env=env)
    env.seed(seed)
    env.reset()
    env.noise.load(np.arange(n), eps)
    if config.channel == "rayleigh" and config.fading == "fast":
        assert env.fading is not None
        env.fading.load(np.arange(n), eps_h)
    obs: Any = env._obs()
    steps = np.zeros(n, dtype=np.int64)
    arrived = np.zeros(n, dtype=bool)
    positions = np.full((n, config.steps_max, 2), np.nan)
    running = np.ones(n, dtype=bool)
    state, start = None, np.ones(n, dtype=bool)
    for t in range(config.steps_max):
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, start, infos = env.step(action)
        p = np.stack([env.game.px, env.game.py], axis=1)
        for i in np.flatnonzero(start & running):  # restarted in place: the end is in terminal_observation
            p[i] = infos[i]["terminal_observation"]["guide"][:2]
            steps[i], arrived[i] = t + 1, infos[i]["is_success"]
        positions[running, t] = p[running]
        running &= ~start
    assert not running.any()
    return positions, steps, arrived


@pytest.mark.parametrize("case", CASES)
def test_tiny_warm_start_and_shac_save_and_play_the_same_everywhere(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = config_of(case)
    model = model_of(case, seed=1)
    before = [p.detach().clone() for p in model.policy.guide_net.parameters()]
    summary = warm_start(model.policy, config, WarmStartOptions(updates=3, batch_size=16), seed=2)
    assert summary["updates"] == 3 and np.isfinite(summary["return"])
    summary = shac(
        model.policy, config, ShacOptions(updates=2, batch_size=16, horizon=5, critic_minibatches=2), seed=2
    )
    assert summary["updates"] == 2
    after = list(model.policy.guide_net.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = load_rmaddpg(path).policy
    assert loaded.channel_spec == model.policy.channel_spec
    assert loaded.binary_relaxation == CASES[case][1]
    expected = "fused" if case == "awgn" else "torch"
    assert RMADDPGBatchedPolicy(loaded).inference == expected

    n, seed = 64, 11
    eps, eps_h, positions, steps, arrived = evaluator_run(path, config, seed, n)
    capsys.readouterr()
    argv = ["eval", "--policy", str(path), *cli_flags(config), "--episodes", str(n), "--seed", str(seed)]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["failures"] == int(n - arrived.sum())
    loop_positions, loop_steps, loop_arrived = predict_loop(path, config, seed, eps, eps_h)
    assert np.array_equal(loop_steps, steps) and np.array_equal(loop_arrived, arrived)
    # The same trajectories, up to float32 rounding (the joint actor applies the channel in float32).
    np.testing.assert_allclose(loop_positions, positions, rtol=0, atol=2e-2, equal_nan=True)
    assert np.nanmax(np.abs(positions - positions[:, :1])) > 1  # the scouts do move


@pytest.mark.parametrize(
    "trained, played",
    [
        ("rayleigh-block-no-csi", "awgn"),
        ("rayleigh-fast-csi", "rayleigh-block-no-csi"),
        ("bsc-ste", "bec"),
        ("awgn", "bsc-ste"),
    ],
)
def test_a_model_on_another_channel_is_refused_in_one_line(
    trained: str, played: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "model.zip"
    model_of(trained).save(path)
    capsys.readouterr()
    argv = ["eval", "--policy", str(path), *cli_flags(config_of(played)), "--episodes", "16"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "channel" in err and "\n" not in err, err
    # Loading it onto another channel's env is refused too: by SB3's space check where the spaces differ,
    # by the learner's channel check where they do not (CSI or not, fast or block fading).
    with pytest.raises(ValueError, match="channel|spaces do not match"):
        RMADDPG.load(path, env=GuideScoutVecEnv(config_of(played), n_envs=2, seed=0))


def test_another_pb_or_snr_is_an_operating_point(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "model.zip"
    model_of("bsc-ste").save(path)
    other = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, channel="bsc", bits=8, pb=0.2)
    capsys.readouterr()
    assert main(["eval", "--policy", str(path), *cli_flags(other), "--episodes", "16"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 16
    with pytest.raises(ValueError, match="fused runs AWGN policies only"):
        RMADDPGBatchedPolicy(load_rmaddpg(path).policy, inference="fused")
