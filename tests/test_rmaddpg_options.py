"""R-MADDPG's options beyond the paper: TD3's twin critics and R2D2-style sequence replay."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from agents.loading import load_rmaddpg
from agents.rmaddpg import RMADDPG
from agents.rmaddpg.policies import Hidden
from agents.rmaddpg.sequences import first_memories, unroll
from effcomm.envs import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv

SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)
FAST = dict(batch_size=256, buffer_size=50_000, learning_starts=1_000, noise_decay=300)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def make_model(seed: int = 0, n_envs: int = 16, **kwargs) -> RMADDPG:
    env = GuideScoutVecEnv(SMALL, n_envs=n_envs, seed=seed, stream_offset=1_000_000)
    return RMADDPG("MultiInputPolicy", env, seed=seed, **{**FAST, **kwargs})


def params(model: RMADDPG) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()])


def test_twin_critics_take_the_smaller_target_and_train_both(tmp_path: Path) -> None:
    model = make_model(policy_kwargs={"n_critics": 2})
    policy = model.policy
    assert policy.initial_hidden(3).h.shape == (3, 2 * policy.gru_size)
    assert model.replay_buffer.n_memories == 4  # the buffer keeps both critics' memories
    model.learn(16 * 100)
    d = model.replay_buffer.sample(64)
    assert d.hidden.shape == (64, 4, policy.gru_size)
    h = d.next_hidden[:, 2:].flatten(1)
    action = torch.tanh(torch.randn(64, 4))
    values, memory = policy.critic_values(d.next_obs, action, h, target=True)
    assert values.shape == (64, 2) and memory.shape == (64, 2 * policy.gru_size)
    assert torch.equal(model.target_value(d.next_obs, action, h), values.min(dim=1).values)
    assert not torch.equal(values[:, 0], values[:, 1])  # two critics, initialised and trained apart
    first, _ = policy.critic_values(d.next_obs, action, h, target=True, first_only=True)
    assert torch.equal(first[:, 0], values[:, 0])
    first = [p.detach().clone() for p in policy.critic_net_2.parameters()]
    model.learn(16 * 20, reset_num_timesteps=False)
    moved = [not torch.equal(a, b) for a, b in zip(first, policy.critic_net_2.parameters(), strict=True)]
    assert all(moved)
    model.save(tmp_path / "twin.zip")
    loaded = load_rmaddpg(tmp_path / "twin.zip")
    assert loaded.policy.n_critics == 2 and torch.equal(params(loaded), params(model))


def test_bad_option_values_are_refused() -> None:
    with pytest.raises(ValueError, match="n_critics"):
        make_model(policy_kwargs={"n_critics": 3})
    with pytest.raises(ValueError, match="burn_in"):
        make_model(burn_in=2)
    with pytest.raises(ValueError, match="sequence_length must be"):
        make_model(sequence_length=-1)
    with pytest.raises(ValueError, match="fewer than one window"):
        make_model(sequence_length=40, burn_in=40, learning_starts=16 * 79)


def filled_buffer(steps: int = 300, buffer_size: int = 16 * 200) -> RMADDPG:
    """A model whose buffer has wrapped around (more steps than it holds), no updates."""
    model = make_model(buffer_size=buffer_size, learning_starts=10**6)
    model.learn(16 * steps)
    assert model.replay_buffer.full
    return model


def test_windows_are_consecutive_steps_of_one_env_and_never_cross_the_seam() -> None:
    model = filled_buffer()
    buf = model.replay_buffer
    np.random.seed(1)  # noqa: NPY002
    d = buf.sample_sequences(512, 6)
    assert d.guide_obs.shape == (6, 512, 4) and d.starts.shape == (6, 512) and d.hidden.shape[:2] == (6, 512)
    # within an episode, step t's next observation is step t+1's observation; a new episode starts from
    # zero memories and from the start position
    same = d.starts[1:] == 0
    assert bool(same.any()) and bool((d.starts[1:] == 1).any())
    torch.testing.assert_close(d.next_guide_obs[:-1][same], d.guide_obs[1:][same], rtol=0, atol=0)
    torch.testing.assert_close(d.next_hidden[:-1][same], d.hidden[1:][same], rtol=0, atol=0)
    began = d.starts[1:] == 1
    assert float(d.hidden[1:][began].abs().max()) == 0.0
    np.testing.assert_array_equal(
        d.guide_obs[1:][began][:, 0:2].numpy(), np.broadcast_to(SMALL.start, (int(began.sum()), 2))
    )
    # no window runs from the newest step into the oldest: the step after the write position's last
    # row is never inside a window
    newest = buf.data[(buf.pos - 1) % buf.buffer_size]
    oldest = buf.data[buf.pos]
    rows = torch.from_numpy(np.stack([newest, oldest], 1))  # (n_envs, 2, row)
    window_rows = torch.cat((d.guide_obs, d.noise), dim=2)
    for env in range(buf.n_envs):
        a = torch.cat((rows[env, 0, buf.slices["guide_obs"]], rows[env, 0, buf.slices["noise"]]))
        b = torch.cat((rows[env, 1, buf.slices["guide_obs"]], rows[env, 1, buf.slices["noise"]]))
        pairs = (window_rows[:-1] == a).all(-1) & (window_rows[1:] == b).all(-1)
        assert not bool(pairs.any())


def test_the_sequence_path_gradient_reaches_the_first_step() -> None:
    model = filled_buffer()
    policy = model.policy
    np.random.seed(2)  # noqa: NPY002
    d = model.replay_buffer.sample_sequences(256, 5)
    guide_obs = d.guide_obs.clone().requires_grad_(True)
    d = d._replace(guide_obs=guide_obs)
    out = unroll(policy, d, first_memories(d), range(5), critics=False)
    out.actions[-1].sum().backward()
    reach = guide_obs.grad[0].abs().sum(dim=1)  # (B,) the gradient at the first step's observation
    cut = d.starts[1:].sum(dim=0) > 0  # a new episode began inside the window: the memories were reset
    assert bool((reach[~cut] > 0).all()) and bool((reach[cut] == 0).all())
    assert bool((~cut).any()) and bool(cut.any())


def test_burn_in_refreshes_memories_without_gradient_and_sequence_training_is_deterministic() -> None:
    runs = []
    for _ in range(2):
        model = make_model(seed=5, sequence_length=4, burn_in=2, learning_starts=16 * 40, batch_size=128)
        model.learn(16 * 80)
        runs.append(params(model))
    assert model._n_updates > 0 and torch.equal(runs[0], runs[1])
    untrained = make_model(seed=5)
    assert not torch.equal(runs[0], params(untrained))
    # the losses themselves: finite, and the critics' values are those of the last L steps
    np.random.seed(3)  # noqa: NPY002
    d = model.replay_buffer.sample_sequences(32, 6)
    q, critic_loss, actor_loss = model.sequence_losses(d)
    assert q.shape == (4, 32, 1) and bool(torch.isfinite(critic_loss)) and bool(torch.isfinite(actor_loss()))
    with torch.no_grad():
        burned = unroll(model.policy, d, first_memories(d), range(2)).after
        start = Hidden(*(m[-1] for m in burned))
        again = unroll(model.policy, d, start, range(2, 6), actors=False).values
    torch.testing.assert_close(q.detach(), again, rtol=0, atol=0)
