"""Checkpoints: SB3 zip round trip in a fresh process, decentralized loading, clear errors for bad files."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.callbacks import save_atomic
from agents.loading import load_batched_policy, play_episodes
from agents.rmaddpg import RMADDPG
from effcomm.envs import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv

SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)
ROOT = Path(__file__).resolve().parents[1]

PREDICT_SCRIPT = """
import sys, numpy as np, torch
torch.set_num_threads(1)
from agents.rmaddpg import RMADDPG
from effcomm.envs import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv
model = RMADDPG.load(sys.argv[1])
config = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)
env = GuideScoutVecEnv(config, n_envs=8, seed=11)
obs, state, start, out = env.reset(), None, np.ones(8, dtype=bool), []
for _ in range(25):
    action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
    out.append(action)
    obs, _, start, _ = env.step(action)
np.save(sys.argv[2], np.stack(out))
"""


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    torch.set_num_threads(1)
    env = GuideScoutVecEnv(SMALL, n_envs=8, seed=0, stream_offset=1_000_000)
    model = RMADDPG(
        "MultiInputPolicy",
        env,
        seed=0,
        batch_size=64,
        buffer_size=10_000,
        learning_starts=200,
        noise_decay=50,
    )
    model.learn(8 * 60)
    path = tmp_path_factory.mktemp("ckpt") / "model.zip"
    save_atomic(model, path)
    return path


def predictions_here(path: Path) -> np.ndarray:
    model = RMADDPG.load(path)
    env = GuideScoutVecEnv(SMALL, n_envs=8, seed=11)
    obs, state, start, out = env.reset(), None, np.ones(8, dtype=bool), []
    for _ in range(25):
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        out.append(action)
        obs, _, start, _ = env.step(action)
    return np.stack(out)


def test_save_load_in_fresh_process_gives_identical_predictions(trained: Path, tmp_path: Path) -> None:
    out = tmp_path / "pred.npy"
    subprocess.run(
        [sys.executable, "-c", PREDICT_SCRIPT, str(trained), str(out)], check=True, cwd=ROOT, timeout=120
    )
    np.testing.assert_array_equal(np.load(out), predictions_here(trained))


def test_load_restores_everything_needed_to_continue(trained: Path) -> None:
    model = RMADDPG.load(trained)
    assert model.num_timesteps == 8 * 60 and model._n_updates > 0 and model._episode_num > 0
    assert model.policy.k == 4.0 and model.policy.height == 32.0 and model.policy.context
    assert not hasattr(model.policy, "snr_db")  # the environment owns the channel
    for online, target in model.policy.target_pairs():
        assert any(
            not torch.equal(a, b) for a, b in zip(online.parameters(), target.parameters(), strict=True)
        )
    with zipfile.ZipFile(trained) as archive:
        names = set(archive.namelist())
        assert {"policy.pth", "policy.actor_optimizer.pth", "policy.critic_optimizer.pth"} <= names
        assert json.loads(archive.read("data"))["algorithm_name"] == "RMADDPG"
    assert trained.stat().st_size < 2_000_000  # 6 nets of ~30k parameters + Adam moments
    assert not list(trained.parent.glob("*.tmp"))


def test_batched_policy_runs_decentralized(trained: Path) -> None:
    policy = load_batched_policy(trained)
    result = play_episodes(policy, SMALL, 5000, seed=3, chunk_size=4096)
    assert result.episodes == 5000 and 0.0 <= result.p_fail <= 1.0
    again = play_episodes(load_batched_policy(trained), SMALL, 5000, seed=3, chunk_size=8192)
    assert again.failures == result.failures  # the same episodes whatever the chunking


def test_make_policy_routes_zip_to_loader(trained: Path) -> None:
    from effcomm.policies import make_policy

    policy = make_policy(str(trained))
    assert policy.name.startswith("rmaddpg")


def one_line_error(path: Path) -> str:
    with pytest.raises(ValueError) as info:
        load_batched_policy(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


def test_missing_checkpoint(tmp_path: Path) -> None:
    assert "not found" in one_line_error(tmp_path / "nope.zip")


def test_truncated_checkpoint(trained: Path, tmp_path: Path) -> None:
    bad = tmp_path / "truncated.zip"
    data = trained.read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    assert "truncated" in one_line_error(bad) or "corrupt" in one_line_error(bad)
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"not a zip at all")
    assert "unreadable" in one_line_error(garbage)


def test_checkpoint_of_another_algorithm(tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3 import TD3

    td3 = TD3("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs={"net_arch": [8]}, device="cpu")
    path = tmp_path / "td3.zip"
    td3.save(path)
    assert "not an R-MADDPG checkpoint" in one_line_error(path)
