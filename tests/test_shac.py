"""SHAC through the differentiable game (agents/rmaddpg/shac.py): its options, the window's gradient path
into the guide, the TD(λ) targets, exact resumption, learning on a small world, and the training hook."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import torch

from agents.rmaddpg import RMADDPG
from agents.rmaddpg.shac import Shac, ShacOptions, load_checkpoint, shac, td_lambda_targets
from agents.rmaddpg.warmstart import sample_episodes, unrolled_return
from effcomm.envs import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv

SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def fresh(seed: int = 0) -> RMADDPG:
    return RMADDPG(
        "MultiInputPolicy", GuideScoutVecEnv(SMALL, n_envs=4, seed=0), seed=seed, learning_starts=10**9
    )


@pytest.mark.parametrize(
    "field, value",
    [
        ("updates", -1),
        ("horizon", 0),
        ("batch_size", 0),
        ("learning_rate", 0.0),
        ("final_learning_rate", 1.0),  # above learning_rate
        ("critic_learning_rate", float("nan")),
        ("critic_iterations", 0),
        ("lam", 1.5),
        ("gamma", 0.0),
        ("max_grad_norm", -1.0),
        ("value_net_arch", []),
        ("value_tau", 0.0),
        ("actor_tau", 2.0),
        ("critic_warmup", -3),
        ("deploy", "best"),
        ("horizon", True),
    ],
)
def test_bad_options_are_one_line_errors(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field) as info:
        ShacOptions(**{field: value})  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_unknown_field_and_non_mapping_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown shac field"):
        ShacOptions.from_mapping({"horizonn": 5})
    with pytest.raises(ValueError, match="mapping"):
        ShacOptions.from_mapping([1, 2])
    assert ShacOptions.from_mapping(None).updates == 0


def test_learning_rate_decays_after_the_critic_warmup() -> None:
    opts = ShacOptions(updates=12, critic_warmup=1, learning_rate=1e-3, final_learning_rate=0.0)
    assert opts.learning_rate_at(0) == 1e-3 and opts.learning_rate_at(1) == 1e-3
    assert opts.learning_rate_at(6) == pytest.approx(5e-4) and opts.learning_rate_at(11) == 0.0
    assert opts.episode_steps(3) == 3 * opts.batch_size * opts.horizon
    assert opts.updates_within(opts.episode_steps(3) + 1) == 3


def test_td_lambda_targets_by_hand() -> None:
    # Two rows, h = 3, γ = 0.5, λ = 0.5. Row 1 ends at step 1 (no bootstrap from step 2's state).
    rewards = torch.tensor([[1.0, 1.0], [2.0, 10.0], [3.0, 0.0]])
    values = torch.tensor([[0.0, 0.0], [4.0, 4.0], [8.0, 100.0], [16.0, 2.0]])
    dones = torch.tensor([[False, False], [False, True], [False, False]])
    got = td_lambda_targets(rewards, values, dones, gamma=0.5, lam=0.5)
    # Row 0: G2 = 3 + .5*16 = 11; G1 = 2 + .5*(.5*8 + .5*11) = 6.75; G0 = 1 + .5*(.5*4 + .5*6.75) = 3.6875
    # Row 1: G2 = 0 + .5*2 = 1; G1 = 10 (ended); G0 = 1 + .5*(.5*4 + .5*10) = 4.5
    expected = torch.tensor([[3.6875, 4.5], [6.75, 10.0], [11.0, 1.0]])
    torch.testing.assert_close(got, expected)
    # λ = 1: the discounted sum of the rewards to the window's end plus the last value (Monte Carlo).
    mc = td_lambda_targets(rewards, values, dones, gamma=0.5, lam=1.0)
    assert mc[0, 0] == pytest.approx(1 + 0.5 * 2 + 0.25 * 3 + 0.125 * 16)
    assert mc[0, 1] == pytest.approx(1 + 0.5 * 10)


def test_window_gradient_reaches_the_guide_through_the_channel() -> None:
    def guide_gradient(cut: bool) -> float:
        model = fresh()
        model.policy.channel.gradient = not cut
        run = Shac(model.policy, SMALL, ShacOptions(updates=1, horizon=4, batch_size=32), seed=3)
        # A constant value: the guide's only path to the window's objective is then m → m̂ → scout → moves
        # (not the value's dependence on its memory b₁, a second, legitimate path).
        last = run.value_target.net[-1]
        assert isinstance(last, torch.nn.Linear)
        torch.nn.init.zeros_(last.weight)
        run.window(train_actors=True)
        return sum(
            float(p.grad.abs().sum()) for p in model.policy.guide_net.parameters() if p.grad is not None
        )

    assert guide_gradient(cut=False) > 0
    assert guide_gradient(cut=True) == 0


def test_the_value_carries_gradient_to_the_window_end_state() -> None:
    model = fresh()
    run = Shac(model.policy, SMALL, ShacOptions(updates=1, horizon=2, batch_size=8), seed=0)
    r = run.rollout
    px = r.px.clone().requires_grad_(True)
    b1 = r.b1.clone().requires_grad_(True)
    from agents.rmaddpg.shac import value_features

    v = run.value_target(value_features(model.policy, SMALL, px, r.py, r.g, r.xi, r.t, b1, r.b2, None))
    v.sum().backward()
    assert px.grad is not None and float(px.grad.abs().sum()) > 0
    assert b1.grad is not None and float(b1.grad.abs().sum()) > 0


def test_interrupted_run_continues_exactly(tmp_path: Path) -> None:
    opts = ShacOptions(updates=6, horizon=4, batch_size=24, critic_warmup=1, learning_rate=1e-3)
    whole = fresh()
    shac(whole.policy, SMALL, opts, seed=5, log_every=2)
    ckpt = tmp_path / "shac_checkpoint.pt"
    first = fresh()

    def stop_at_four(update: int, summary: dict, run: Shac) -> None:
        if update == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        shac(first.policy, SMALL, opts, seed=5, log=stop_at_four, log_every=2, checkpoint=ckpt)
    assert ckpt.is_file() and int(load_checkpoint(ckpt)["update"]) == 4
    second = fresh()
    value = tmp_path / "shac_value.pt"
    summary = shac(second.policy, SMALL, opts, seed=5, log_every=2, checkpoint=ckpt, value_path=value)
    assert summary["resumed_at"] == 4 and summary["updates"] == 6 and not ckpt.exists() and value.is_file()
    for a, b in zip(whole.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def test_bad_checkpoint_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "shac_checkpoint.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a readable SHAC checkpoint"):
        load_checkpoint(bad)
    torch.save({"kind": "other"}, bad)
    with pytest.raises(ValueError, match="not a SHAC checkpoint"):
        load_checkpoint(bad)


def test_critic_warmup_fits_the_value() -> None:
    model = fresh()
    before = [p.detach().clone() for p in model.policy.guide_net.parameters()]
    run = Shac(
        model.policy, SMALL, ShacOptions(updates=40, horizon=5, batch_size=128, critic_warmup=40), seed=2
    )
    losses = [run.step()["value_loss"] for _ in range(40)]
    # The value's error on each new window (before it trains on it) falls by more than half.
    assert sum(losses[-5:]) < 0.5 * sum(losses[:5])
    for a, b in zip(before, model.policy.guide_net.parameters(), strict=True):
        assert torch.equal(a, b)  # warm-up: the actors do not move


def test_a_few_updates_raise_the_return_and_deploy_the_chosen_actors() -> None:
    model = fresh()
    policy = model.policy
    g, z = sample_episodes(SMALL, 512, torch.Generator().manual_seed(99), policy.device)
    with torch.no_grad():
        before = unrolled_return(policy, SMALL, g, z)[0].mean()
    opts = ShacOptions(
        updates=100, horizon=10, batch_size=64, learning_rate=3e-3, final_learning_rate=3e-3, critic_warmup=20
    )
    shac(policy, SMALL, opts, seed=1)
    with torch.no_grad():
        after = unrolled_return(policy, SMALL, g, z)[0].mean()
    assert after > before + 3.0  # about −27.6 → −20 (a 20-step episode's return spans about −35 … 10)
    for online, target in ((policy.guide_net, policy.guide_target), (policy.scout_net, policy.scout_target)):
        for a, b in zip(online.parameters(), target.parameters(), strict=True):
            assert torch.equal(a, b)


def test_train_cli_runs_and_resumes_a_shac_phase(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, train_small: Any
) -> None:
    """`agents.train` runs SHAC after the (here absent) warm start, keeps its state in the run folder, and
    `--resume RUN/shac_checkpoint.pt` finishes with the same weights as an uninterrupted run."""
    from agents import loading, train

    phase = "shac={updates: 4, horizon: 3, batch_size: 16, critic_warmup: 1}"
    recipe = str(Path(train.__file__).with_name("hyperparams") / "rmaddpg_shac.yml")

    def run(run_dir: Path, *extra: str) -> int:
        settings = ["shac_eval_every=2", "eval_episodes=16", "final_eval_episodes=0"]
        return int(
            train_small(run_dir, "--hyperparams-file", recipe, "--hyperparams", phase, *settings, *extra)
        )

    assert run(tmp_path / "whole") == 0
    assert (tmp_path / "whole" / train.SHAC_VALUE).is_file()
    rows = (tmp_path / "whole" / train.SHAC_EVALUATIONS).read_text().splitlines()
    assert len(rows) == 1 + 2 * 2  # header, then online and averaged at updates 2 and 4
    # The other deployment choice, from the run folder: the averaged actors in both actor slots.
    from agents.rmaddpg.shac import main as shac_main

    assert shac_main(["averaged", str(tmp_path / "whole"), str(tmp_path / "averaged.zip")]) == 0
    saved = torch.load(tmp_path / "whole" / train.SHAC_VALUE, weights_only=True)
    other = RMADDPG.load(tmp_path / "averaged.zip").policy
    for net in (other.guide_net, other.guide_target):
        for key, value in net.state_dict().items():
            assert torch.equal(value, saved["averaged_guide"][key])
    assert shac_main(["averaged", str(tmp_path / "nowhere"), str(tmp_path / "x.zip")]) == 2
    real = loading.play_episodes
    calls = []

    def interrupt_first(*a: Any, **k: Any) -> Any:
        calls.append(1)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(loading, "play_episodes", interrupt_first)
    assert run(tmp_path / "cut") == 130
    ckpt = tmp_path / "cut" / train.SHAC_CHECKPOINT
    assert ckpt.is_file()
    with pytest.raises(ValueError, match="interrupted SHAC phase"):
        run(tmp_path / "cut")
    assert run(tmp_path / "cut", "--resume", str(ckpt)) == 0 and not ckpt.exists()
    whole = RMADDPG.load(tmp_path / "whole" / "final_model.zip")
    resumed = RMADDPG.load(tmp_path / "cut" / "final_model.zip")
    for a, b in zip(whole.policy.parameters(), resumed.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def test_bad_shac_hyperparameter_is_refused() -> None:
    from agents import train

    with pytest.raises(ValueError, match="shac horizon"):
        train.validate_run({**minimal_params(), "shac": {"updates": 3, "horizon": 0}})
    with pytest.raises(ValueError, match="shac_eval_every"):
        train.validate_run({**minimal_params(), "shac_eval_every": -1})


def minimal_params() -> dict:
    return {
        "n_envs": 1,
        "eval_episodes": 1,
        "n_timesteps": 1,
        "eval_freq": 0,
        "checkpoint_freq": 0,
        "final_eval_episodes": 0,
        "warm_start_eval_every": 0,
        "learning_rate": 1e-3,
    }
