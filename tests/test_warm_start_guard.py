"""The warm start's spike guard (``skip_spikes``) and early stopping (``warm_start_keep: best``): a skipped
update changes nothing, a guard that never fires changes nothing, both resume exactly, and the kept actors
are those of the best in-training evaluation."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pytest
import torch

from agents.rmaddpg import RMADDPG
from agents.rmaddpg import warmstart as ws
from agents.rmaddpg.warmstart import WarmStartOptions, is_spike, warm_start
from effcomm.envs import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv

SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)


def fresh() -> RMADDPG:
    return RMADDPG(
        "MultiInputPolicy", GuideScoutVecEnv(SMALL, n_envs=4, seed=0), seed=0, learning_starts=10**9
    )


def params_of(model: RMADDPG) -> list[torch.Tensor]:
    return [p.detach().clone() for p in model.policy.parameters()]


def test_is_spike_needs_history_and_a_factor() -> None:
    calm = [1.0] * ws.SPIKE_MIN_HISTORY
    assert not is_spike(100.0, calm, 0.0)  # off
    assert not is_spike(100.0, calm[:-1], 10.0)  # too little history
    assert is_spike(10.01, calm, 10.0) and not is_spike(10.0, calm, 10.0)
    assert is_spike(math.nan, calm, 10.0) and is_spike(math.inf, calm, 10.0)
    assert not is_spike(3.0, [1.0] * 5 + [4.0] * 6, 1.5)  # the median follows a lasting rise


@pytest.mark.parametrize("bad", [1, 0.5, -2.0, math.inf, math.nan, True, "10"])
def test_bad_skip_spikes_is_refused(bad: Any) -> None:
    with pytest.raises(ValueError, match="skip_spikes"):
        WarmStartOptions(updates=2, skip_spikes=bad)


def test_a_guard_that_never_fires_changes_nothing() -> None:
    off, on = fresh(), fresh()
    warm_start(off.policy, SMALL, WarmStartOptions(updates=14, batch_size=16), seed=3)
    summary = warm_start(
        on.policy, SMALL, WarmStartOptions(updates=14, batch_size=16, skip_spikes=1e300), seed=3
    )
    assert summary["skipped"] == 0
    for a, b in zip(off.policy.parameters(), on.policy.parameters(), strict=True):
        assert torch.equal(a, b)


def spiking_clip(monkeypatch: pytest.MonkeyPatch, at: set[int]) -> list[int]:
    """Make the clipping report a huge norm at the given (0-based) updates; returns the call counter."""
    real = torch.nn.utils.clip_grad_norm_
    calls: list[int] = []

    def clip(params: Any, max_norm: float) -> torch.Tensor:
        norm = real(params, max_norm)
        calls.append(1)
        return torch.tensor(1e9) if len(calls) - 1 in at else norm

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", clip)
    return calls


def test_a_spike_is_skipped_without_a_step(monkeypatch: pytest.MonkeyPatch) -> None:
    spiking_clip(monkeypatch, at={12})
    model = fresh()
    seen: dict[int, list[torch.Tensor]] = {}

    def snapshot(update: int, summary: dict) -> None:
        seen[update] = params_of(model)

    options = WarmStartOptions(updates=15, batch_size=16, skip_spikes=10.0)
    summary = warm_start(model.policy, SMALL, options, seed=3, on_update=snapshot)
    assert summary["skipped"] == 1
    for a, b in zip(seen[12], seen[13], strict=True):  # update 13 (index 12) took no step
        assert torch.equal(a, b)
    assert any(not torch.equal(a, b) for a, b in zip(seen[13], seen[14], strict=True))


def test_the_guard_resumes_exactly(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    options = WarmStartOptions(updates=20, batch_size=16, skip_spikes=10.0)
    calls = spiking_clip(monkeypatch, at={12, 17})
    whole = fresh()
    total = warm_start(whole.policy, SMALL, options, seed=3, log_every=4)
    assert total["skipped"] == 2
    calls.clear()
    ckpt = tmp_path / "warm_start_checkpoint.pt"

    def stop(update: int, summary: dict) -> None:
        if update == 16:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        warm_start(fresh().policy, SMALL, options, seed=3, log=stop, log_every=4, checkpoint=ckpt)
    state = ws.load_checkpoint(ckpt)
    assert state["update"] == 16 and state["skipped"] == 1 and len(state["norms"]) == 16
    calls[:] = [1] * 16  # the resumed leg's updates keep their indices
    second = fresh()
    summary = warm_start(second.policy, SMALL, options, seed=3, log_every=4, checkpoint=ckpt)
    assert summary["skipped"] == 2 and summary["resumed_at"] == 16
    for a, b in zip(whole.policy.parameters(), second.policy.parameters(), strict=True):
        assert torch.equal(a, b)


WARM = "warm_start={updates: 8, batch_size: 16, learning_rate: 0.01, final_learning_rate: 0.01}"
SETTINGS = ("n_timesteps=0", "warm_start_eval_every=2", "eval_episodes=64", "final_eval_episodes=0")


def run_small(train_small: Any, run_dir: Path, *hyperparams: str, flags: tuple[str, ...] = ()) -> int:
    """The small world's warm start of 8 updates, evaluated every 2, with further hyperparameters."""
    return int(train_small(run_dir, *flags, "--hyperparams", WARM, *SETTINGS, *hyperparams))


def rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_keep_best_ends_with_the_best_evaluated_actors(tmp_path: Path, train_small: Any) -> None:
    import yaml

    from agents import train
    from agents.loading import load_rmaddpg

    assert run_small(train_small, tmp_path / "best", "warm_start_keep=best") == 0
    rows = rows_of(tmp_path / "best" / "warm_start_evaluations.csv")
    assert [int(r["warm_updates"]) for r in rows] == [2, 4, 6, 8]
    chosen = min(rows, key=lambda r: train.BestActors.rank(r))
    record = yaml.safe_load((tmp_path / "best" / "config.yml").read_text())
    kept = record["warm_start"]["kept"]
    assert kept["warm_updates"] == int(chosen["warm_updates"])
    assert not (tmp_path / "best" / train.WARM_START_BEST).exists()
    # the final model plays the in-training evaluation set as the kept evaluation did
    model = load_rmaddpg(tmp_path / "best" / "final_model.zip")
    again = train.evaluation_row(
        model.policy, SMALL.__class__(**record["env"]), 64, 0 + train.EVAL_STREAM_OFFSET
    )
    assert again["failures"] == int(chosen["failures"])
    assert again["median_final_distance"] == pytest.approx(float(chosen["median_final_distance"]), abs=0)


@pytest.mark.parametrize(
    ("override", "message"),
    [("warm_start_keep=last", "warm_start_keep must be one of"), ("warm_start_eval_every=0", "needs")],
)
def test_bad_keep_is_refused(tmp_path: Path, train_small: Any, override: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        run_small(train_small, tmp_path / "x", "warm_start_keep=best", override)


def test_keep_best_resumes_to_the_same_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, train_small: Any
) -> None:
    """Stopped during the evaluation that follows a checkpoint, the resumed run evaluates that update
    first, then goes on: the same rows and the same final actors as an uninterrupted run."""
    from agents import loading, train
    from agents.loading import load_rmaddpg

    assert run_small(train_small, tmp_path / "whole", "warm_start_keep=best") == 0
    real = loading.play_episodes
    calls: list[int] = []

    def interrupt_second(*a: object, **k: object) -> object:
        calls.append(1)
        if len(calls) == 2:  # the evaluation at update 4, after its checkpoint
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(loading, "play_episodes", interrupt_second)
    assert run_small(train_small, tmp_path / "cut", "warm_start_keep=best") == 130
    ckpt = tmp_path / "cut" / train.WARM_START_CHECKPOINT
    assert ws.load_checkpoint(ckpt)["update"] == 4
    assert (
        run_small(train_small, tmp_path / "cut", "warm_start_keep=best", flags=("--resume", str(ckpt))) == 0
    )
    strip = ("wall_seconds", "eval_seconds")
    whole_rows = [
        {k: v for k, v in r.items() if k not in strip}
        for r in rows_of(tmp_path / "whole" / "warm_start_evaluations.csv")
    ]
    cut_rows = [
        {k: v for k, v in r.items() if k not in strip}
        for r in rows_of(tmp_path / "cut" / "warm_start_evaluations.csv")
    ]
    assert cut_rows == whole_rows
    a_model, b_model = (
        load_rmaddpg(tmp_path / "whole" / "final_model.zip"),
        load_rmaddpg(tmp_path / "cut" / "final_model.zip"),
    )
    for a, b in zip(a_model.policy.parameters(), b_model.policy.parameters(), strict=True):
        assert torch.equal(a, b)
