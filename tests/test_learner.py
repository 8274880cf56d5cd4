"""The learner's contracts with its environment: the env owns the channel (one checkpoint is right at any
SNR, through SB3's own loops too), one implementation of the game behind every face, the warm start's
gradient path, devices, world checks and resumed training streams."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from stable_baselines3.common.evaluation import evaluate_policy

from agents.loading import RMADDPGBatchedPolicy, load_rmaddpg
from agents.rmaddpg import RMADDPG
from agents.rmaddpg.warmstart import WarmStartOptions, sample_episodes, unrolled_return, warm_start
from effcomm.envs import GuideScoutConfig, GuideScoutEnv
from effcomm.envs.game import EpisodeOutcomes
from effcomm.envs.vec_env import GuideScoutVecEnv
from effcomm.evaluation import failure_probability
from effcomm.policies import make_policy
from effcomm.runner import run_episodes

ROOT = Path(__file__).resolve().parents[1]
SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def zoo_model_0db() -> Path:
    """The first AWGN model of the zoo index trained at 0 dB / 45 steps with context (an index without
    a channel column is all AWGN)."""
    import csv

    with (ROOT / "runs" / "zoo" / "index.csv").open() as handle:
        for row in csv.DictReader(handle):
            if row.get("channel", "awgn") != "awgn":
                continue
            if float(row["snr_db"]) == 0.0 and int(row["steps_max"]) == 45 and row["context"] == "true":
                return ROOT / row["path"]
    raise AssertionError("no 0 dB / 45 model in runs/zoo/index.csv")


def evaluator_trajectories(
    path: Path, config: GuideScoutConfig, seed: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, EpisodeOutcomes]:
    """Episodes ``0 … n-1`` of ``seed`` as ``effcomm eval`` plays them (its loader, its loop): the channel
    normals ``(n, steps_max, 2)``, the scout's position after every step (NaN once ended), the guide's
    messages ``m`` of every step, and the outcomes."""
    steps_max = config.steps_max
    eps = np.zeros((n, steps_max, 2))
    positions = np.full((n, steps_max, 2), np.nan)
    messages = np.full((n, steps_max), np.nan, dtype=complex)

    def record(game, _policy, m, _a) -> None:  # type: ignore[no-untyped-def]
        live = np.flatnonzero(game.live)
        ids, t = game.ids[live], game.steps[live] - 1
        eps[ids, t] = game.last_eps[live]
        positions[ids, t] = np.stack([game.px[live], game.py[live]], axis=1)
        messages[ids, t] = m[live]

    outcomes = run_episodes(make_policy(str(path)), config, seed, 0, n, on_step=record)
    return eps, positions, messages, outcomes


def predict_loop_trajectories(
    model: RMADDPG, env: GuideScoutVecEnv, eps: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """SB3's canonical recurrent loop (``predict`` with ``state`` and ``episode_start``) on ``env``, one
    episode per row, with the channel normals ``eps`` loaded in: the scout's positions, the guide's
    messages (the action's first two entries), the steps and whether each episode arrived."""
    n, steps_max = eps.shape[0], eps.shape[1]
    env.reset()
    env.noise.load(np.arange(n), eps)
    obs = env._obs()  # its noise entry (the scout's channel inside the joint actor) from the loaded normals
    positions = np.full((n, steps_max, 2), np.nan)
    messages = np.full((n, steps_max), np.nan, dtype=complex)
    steps = np.zeros(n, dtype=np.int64)
    arrived = np.zeros(n, dtype=bool)
    running = np.ones(n, dtype=bool)
    state, start = None, np.ones(n, dtype=bool)
    for t in range(steps_max):
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        clipped = np.clip(action.astype(np.float64), -1.0, 1.0)
        messages[running, t] = clipped[running, 0] + 1j * clipped[running, 1]
        obs, _, start, infos = env.step(action)
        p = np.stack([env.game.px, env.game.py], axis=1)
        for i in np.flatnonzero(start & running):  # restarted in place: the end is in terminal_observation
            p[i] = infos[i]["terminal_observation"]["guide"][:2]
            steps[i], arrived[i] = t + 1, infos[i]["is_success"]
        positions[running, t] = p[running]
        running &= ~start
    assert not running.any()
    return positions, messages, steps, arrived


@pytest.mark.parametrize("snr_db", [-30.0, -10.0, -5.0])
def test_one_checkpoint_is_right_at_any_snr_through_sb3_loops(snr_db: float) -> None:
    """One checkpoint trained at 0 dB, played at SNRs where many episodes fail: SB3's ``predict`` loop and
    ``evaluate_policy`` on the vector env, given the evaluator's episodes (treasures and channel noise),
    play exactly the evaluator's trajectories (messages and positions at every step) and outcomes."""
    path = zoo_model_0db()
    config = GuideScoutConfig(snr_db=snr_db)
    n, seed = 256, 17
    eps, positions, messages, truth = evaluator_trajectories(path, config, seed, n)
    failures = int(n - truth.arrived.sum())
    assert 10 <= failures  # a comparison of outcomes that can tell a wrong channel from the right one

    env = GuideScoutVecEnv(config, n_envs=n, seed=seed)  # stream offset 0: the evaluator's treasures
    model = RMADDPG.load(path, env=env)
    env.seed(seed)  # SB3's load seeds the env with the model's training seed
    loop_positions, loop_messages, steps, arrived = predict_loop_trajectories(model, env, eps)
    # Equal up to float32 rounding: the joint actor adds the noise in float32, the game in float64, and the
    # recurrent memories carry the difference on (measured: up to 1e-3 in m and in p after 45 steps).
    np.testing.assert_allclose(loop_messages, messages, rtol=0, atol=1e-2, equal_nan=True)
    np.testing.assert_allclose(loop_positions, positions, rtol=0, atol=2e-2, equal_nan=True)
    assert np.array_equal(steps, truth.steps) and np.array_equal(arrived, truth.arrived)
    assert np.nanmax(np.abs(positions - positions[:, :1])) > 4  # the scouts do move

    # SB3's evaluate_policy on the same episodes: each of the n envs plays one (its first) episode.
    env.seed(seed)  # back to episode 0 of the stream at evaluate_policy's reset
    reset = env.reset

    def reset_with_the_evaluators_noise():  # type: ignore[no-untyped-def]
        reset()
        env.noise.load(np.arange(n), eps)
        return env._obs()

    env.reset = reset_with_the_evaluators_noise  # type: ignore[method-assign]
    sb3_steps = np.zeros(n, dtype=np.int64)
    sb3_arrived = np.zeros(n, dtype=bool)

    def record_ends(local: dict, _global: dict) -> None:
        if local["done"]:
            i = local["i"]
            sb3_steps[i], sb3_arrived[i] = local["current_lengths"][i], local["info"]["is_success"]

    _, lengths = evaluate_policy(
        model, env, n, deterministic=True, return_episode_rewards=True, warn=False, callback=record_ends
    )
    assert len(lengths) == n
    assert np.array_equal(sb3_steps, truth.steps) and np.array_equal(sb3_arrived, truth.arrived)
    if snr_db == -30.0:
        assert failures / n > 0.9  # was 0.4 % through predict before the env owned σ


@pytest.mark.parametrize(
    "config",
    [
        SMALL,
        GuideScoutConfig(height=48, width=20, k=3.0, steps_max=15, snr_db=0.0),
        GuideScoutConfig(height=32, width=32, k=4.0, steps_max=12, snr_db=5.0, reward_distance="before"),
        GuideScoutConfig(height=16, width=40, k=6.0, steps_max=10, snr_db=-3.0, context=False),
    ],
)
def test_vector_env_and_gymnasium_env_play_identical_episodes(config: GuideScoutConfig) -> None:
    env = GuideScoutEnv(config)
    venv = GuideScoutVecEnv(config, n_envs=1, seed=9)
    obs, _ = env.reset(seed=9)
    vobs = venv.reset()
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(250):
        for key in obs:
            np.testing.assert_array_equal(obs[key], vobs[key][0])
        # Steps aimed at the treasure (plus noise) so that episodes also end by arriving.
        d = (obs["guide"][2:4] - obs["guide"][0:2]) / config.k
        action = np.concatenate([rng.uniform(-1.2, 1.2, 2), d + rng.normal(0, 0.3, 2)]).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        vobs, vreward, vdone, vinfo = venv.step(action[None])
        assert np.float32(reward) == vreward[0]
        assert (terminated or truncated) == bool(vdone[0])
        for key in ("mhat", "xi", "is_success"):
            assert info[key] == vinfo[0][key]
        if terminated or truncated:
            ended += 1
            assert vinfo[0]["TimeLimit.truncated"] == truncated
            for key in obs:
                np.testing.assert_array_equal(obs[key], vinfo[0]["terminal_observation"][key])
            obs, _ = env.reset()
    assert ended >= 10


def test_warm_start_gradient_reaches_the_first_message() -> None:
    env = GuideScoutVecEnv(SMALL, n_envs=4, seed=0)
    policy = RMADDPG("MultiInputPolicy", env, seed=0, learning_starts=10**9).policy
    first: list[torch.Tensor] = []
    guide = policy.guide

    def recording_guide(obs: torch.Tensor, b1: torch.Tensor, target: bool = False):  # type: ignore[no-untyped-def]
        m, b = guide(obs, b1, target)
        m.retain_grad()
        first.append(m)
        return m, b

    policy.guide = recording_guide  # type: ignore[method-assign]
    g, z = sample_episodes(SMALL, 64, torch.Generator().manual_seed(0), policy.device)
    returns, _ = unrolled_return(policy, SMALL, g, z)
    returns.mean().backward()
    assert len(first) == SMALL.steps_max
    assert first[0].grad is not None and first[0].grad.abs().sum() > 0  # back through all 20 steps


def test_warm_start_improves_the_return_and_copies_targets() -> None:
    env = GuideScoutVecEnv(SMALL, n_envs=4, seed=0)
    model = RMADDPG("MultiInputPolicy", env, seed=0, learning_starts=10**9)
    policy = model.policy
    g, z = sample_episodes(SMALL, 512, torch.Generator().manual_seed(99), policy.device)
    with torch.no_grad():
        before = unrolled_return(policy, SMALL, g, z)[0].mean()
    warm_start(policy, SMALL, WarmStartOptions(updates=60, batch_size=128, learning_rate=3e-3), seed=1)
    with torch.no_grad():
        after = unrolled_return(policy, SMALL, g, z)[0].mean()
    assert after > before + 1.0
    for online, target in ((policy.guide_net, policy.guide_target), (policy.scout_net, policy.scout_target)):
        for a, b in zip(online.parameters(), target.parameters(), strict=True):
            assert torch.equal(a, b)


@pytest.mark.parametrize("field, value", [("updates", -1), ("batch_size", 0), ("learning_rate", -1.0)])
def test_bad_warm_start_options(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        WarmStartOptions(**{field: value})


def test_device_auto_trains_and_predicts() -> None:
    env = GuideScoutVecEnv(SMALL, n_envs=8, seed=0)
    model = RMADDPG("MultiInputPolicy", env, seed=0, device="auto", batch_size=32, learning_starts=64)
    model.learn(8 * 20)
    assert model._n_updates > 0
    device = model.policy.device
    assert all(p.device == device for p in model.policy.parameters())
    action, state = model.predict(env.reset(), episode_start=np.ones(8, dtype=bool))
    assert action.shape == (8, 4) and state[0].shape == (8, 64)
    batched = RMADDPGBatchedPolicy(model.policy)
    result = failure_probability(batched, SMALL, 256, seed=3)
    assert 0 <= result.p_fail <= 1


def test_checkpoint_world_is_checked(tmp_path: Path) -> None:
    env = GuideScoutVecEnv(SMALL, n_envs=4, seed=0)
    model = RMADDPG("MultiInputPolicy", env, seed=0, learning_starts=10**9)
    path = tmp_path / "small.zip"
    model.save(path)
    other_k = SMALL.replace(k=6.0)
    with pytest.raises(ValueError, match="another world") as info:
        RMADDPG.load(path, env=GuideScoutVecEnv(other_k, n_envs=4))
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="k 4.0 vs 6.0"):
        failure_probability(str(path), other_k, 64, seed=0)
    with pytest.raises(ValueError, match="context"):
        failure_probability(str(path), SMALL.replace(context=False), 64, seed=0)
    # Another SNR or episode length is fine: the environment applies the channel.
    failure_probability(str(path), SMALL.replace(snr_db=-5.0, steps_max=25), 64, seed=0)
    assert load_rmaddpg(path).policy.k == 4.0


def test_interrupted_warm_start_continues_exactly(tmp_path: Path) -> None:
    # Two stages (the second with another batch size and step size); the interruption falls in the second.
    options = WarmStartOptions(
        updates=3, batch_size=32, stages=({"updates": 5, "batch_size": 48, "learning_rate": 3e-4},)
    )
    assert options.total_updates == 8 and options.at(3) == (options.stages[0], 3e-4)

    def fresh() -> RMADDPG:
        return RMADDPG(
            "MultiInputPolicy", GuideScoutVecEnv(SMALL, n_envs=4, seed=0), seed=0, learning_starts=10**9
        )

    whole = fresh()
    warm_start(whole.policy, SMALL, options, seed=5, log_every=2)
    ckpt = tmp_path / "warm_start_checkpoint.pt"
    first = fresh()

    def stop_at_four(update: int, summary: dict) -> None:
        if update == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        warm_start(first.policy, SMALL, options, seed=5, log=stop_at_four, log_every=2, checkpoint=ckpt)
    assert ckpt.is_file()
    second = fresh()
    summary = warm_start(second.policy, SMALL, options, seed=5, log_every=2, checkpoint=ckpt)
    assert summary["resumed_at"] == 4 and summary["updates"] == 8 and not ckpt.exists()
    for a, b in zip(whole.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def test_train_cli_resumes_an_interrupted_warm_start(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, train_small: Any
) -> None:
    """`agents.train` keeps the warm start's state in the run folder; `--resume RUN/warm_start_checkpoint.pt`
    finishes it with the same weights as an uninterrupted run, and a fresh run refuses that folder."""
    from agents import loading, train

    warm = "warm_start={updates: 2, batch_size: 16, stages: [{updates: 2, batch_size: 24}]}"

    def run(run_dir: Path, *extra: str) -> int:
        settings = ["n_timesteps=0", "warm_start_eval_every=2", "eval_episodes=16", "final_eval_episodes=0"]
        return int(train_small(run_dir, "--hyperparams", warm, *settings, *extra))

    assert run(tmp_path / "whole") == 0
    real = loading.play_episodes
    calls = []

    def interrupt_first(*a: object, **k: object) -> object:
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(loading, "play_episodes", interrupt_first)
    assert run(tmp_path / "cut") == 130
    ckpt = tmp_path / "cut" / train.WARM_START_CHECKPOINT
    assert ckpt.is_file()
    with pytest.raises(ValueError, match="interrupted warm start"):
        run(tmp_path / "cut")
    assert run(tmp_path / "cut", "--resume", str(ckpt)) == 0 and not ckpt.exists()
    whole = RMADDPG.load(tmp_path / "whole" / "final_model.zip")
    resumed = RMADDPG.load(tmp_path / "cut" / "final_model.zip")
    for a, b in zip(whole.policy.parameters(), resumed.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def test_bad_warm_start_checkpoint_is_refused(tmp_path: Path) -> None:
    from agents import train

    bad = tmp_path / "warm_start_checkpoint.pt"
    bad.write_bytes(b"not a checkpoint")
    args = train.add_arguments(__import__("argparse").ArgumentParser()).parse_args(
        ["--env-id", "effcomm/GuideScoutSmall-v0", "--resume", str(bad), "--verbose", "0"]
    )
    with pytest.raises(ValueError, match="not a readable warm-start checkpoint"):
        train.run(args)


def test_recipe_options_train() -> None:
    """critic_mhat widens the critic's input by m̂; actor_start holds the actors; smoothing and delay run."""
    env = GuideScoutVecEnv(SMALL, n_envs=8, seed=0)
    model = RMADDPG(
        "MultiInputPolicy",
        env,
        seed=0,
        batch_size=32,
        learning_starts=64,
        actor_start=10**6,
        policy_delay=2,
        target_policy_noise=0.1,
        policy_kwargs={"critic_mhat": True},
    )
    assert model.policy.critic_net.mlp[0].in_features == 8 + 1 + 4 + 2
    guide_before = [p.detach().clone() for p in model.policy.guide_net.parameters()]
    critic_before = [p.detach().clone() for p in model.policy.critic_net.parameters()]
    model.learn(8 * 20)
    assert model._n_updates > 0
    assert all(
        torch.equal(a, b) for a, b in zip(guide_before, model.policy.guide_net.parameters(), strict=True)
    )
    assert any(
        not torch.equal(a, b)
        for a, b in zip(critic_before, model.policy.critic_net.parameters(), strict=True)
    )


@pytest.mark.parametrize(
    "stage", [{"bogus": 1}, {"updates": 2, "batch_size": 0}, {"updates": 2, "stages": []}, "fast"]
)
def test_bad_warm_start_stage_is_refused(stage: object) -> None:
    with pytest.raises(ValueError, match="warm start"):
        WarmStartOptions(updates=2, stages=(stage,))


def guide_gradient(channel_gradient: bool, detach_message: bool) -> float:
    """Size of the guide's gradient of the actor loss (Eq. 13) on one batch of start observations."""
    env = GuideScoutVecEnv(SMALL, n_envs=16, seed=0)
    model = RMADDPG(
        "MultiInputPolicy",
        env,
        seed=0,
        learning_starts=10**9,
        policy_kwargs={"channel_gradient": channel_gradient},
    )
    policy = model.policy
    obs = policy._obs_tensors(env.reset())
    hid = policy.initial_hidden(16)
    model.actor_loss(obs, hid.b1, hid.b2, hid.h, detach_message=detach_message).backward()
    return float(sum(p.grad.abs().sum() for p in policy.guide_net.parameters() if p.grad is not None))


def test_channel_gradient_off_stops_the_gradient_at_the_channel(tmp_path: Path) -> None:
    # Through the scout only (the message fed to the critic detached): all of it crosses the channel.
    assert guide_gradient(True, detach_message=True) > 0
    assert guide_gradient(False, detach_message=True) == 0
    # The critic's direct dependence on m still trains the guide.
    assert guide_gradient(False, detach_message=False) > 0
    # A warm start through the unrolled game cannot train the guide without it; the option is saved.
    env = GuideScoutVecEnv(SMALL, n_envs=4, seed=0)
    model = RMADDPG(
        "MultiInputPolicy", env, seed=0, learning_starts=10**9, policy_kwargs={"channel_gradient": False}
    )
    before = [p.detach().clone() for p in model.policy.guide_net.parameters()]
    warm_start(model.policy, SMALL, WarmStartOptions(updates=3, batch_size=32), seed=1)
    assert all(torch.equal(a, b) for a, b in zip(before, model.policy.guide_net.parameters(), strict=True))
    model.save(tmp_path / "m.zip")
    assert RMADDPG.load(tmp_path / "m.zip").policy.channel_gradient is False
    with pytest.raises(ValueError, match="channel_gradient"):
        RMADDPG("MultiInputPolicy", env, policy_kwargs={"channel_gradient": "no"})
