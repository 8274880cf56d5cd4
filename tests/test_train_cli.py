"""The training CLI: run folder contents, refusal of bad configs, Ctrl-C, --resume."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
import yaml

from agents import train
from agents.loading import load_rmaddpg
from agents.rmaddpg import RMADDPG

TINY = [
    "batch_size=64",
    "buffer_size=20000",
    "learning_starts=200",
    "eval_freq=480",
    "eval_episodes=256",
    "checkpoint_freq=480",
    "noise_decay=100",
]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def parse(*argv: str) -> argparse.Namespace:
    return train.add_arguments(argparse.ArgumentParser()).parse_args(list(argv))


def small_args(tmp_path: Path, *extra: str) -> argparse.Namespace:
    return parse(
        "--env-id",
        "effcomm/GuideScoutSmall-v0",
        "--timesteps",
        "960",
        "--n-envs",
        "16",
        "--log-folder",
        str(tmp_path),
        "--verbose",
        "0",
        "--hyperparams",
        *TINY,
        *extra,
    )


def test_run_writes_the_run_folder(tmp_path: Path) -> None:
    assert train.run(small_args(tmp_path)) == 0
    run_dir = tmp_path / "rmaddpg" / "GuideScoutSmall-v0_1"
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["env_id"] == "effcomm/GuideScoutSmall-v0" and config["seed"] == 0
    assert config["hyperparams"]["noise_decay"] == 100 and config["timesteps_done"] == 960
    assert list(run_dir.rglob("events.out.tfevents.*"))
    assert (run_dir / "best_model.zip").exists() and (run_dir / "final_model.zip").exists()
    assert list((run_dir / "checkpoints").glob("rmaddpg_*_steps.zip"))
    assert (run_dir / "evaluations.csv").read_text().count("\n") == 1 + 960 // 480
    scalars = (run_dir / "scalars.csv").read_text()
    for tag in ("eval/p_fail", "eval/median_final_distance", "eval/frac_reached_xi", "train/critic_loss"):
        assert tag in scalars
    load_rmaddpg(run_dir / "best_model.zip")
    # The next run gets the next number.
    assert train.next_run_dir(tmp_path, "effcomm/GuideScoutSmall-v0").name == "GuideScoutSmall-v0_2"


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--steps-max", "0"], "steps_max"),
        (["--hyperparams", "learning_rate=-0.001"], "learning_rate"),
        (["--hyperparams", "gamma=2"], "gamma"),
        (["--hyperparams", "bogus=1"], "unknown hyperparameter"),
        (["--hyperparams", "noise_decay"], "KEY=VALUE"),
        (["--snr-db", "100"], "SNR"),
        (["--n-envs", "0"], "n_envs"),
        (["--hyperparams", "batch_size=0"], "batch_size"),
        (["--hyperparams", "buffer_size=0"], "buffer_size"),
        (["--hyperparams", "warm_start={bogus: 1}"], "warm_start"),
        (["--hyperparams", "warm_start={updates: -2}"], "updates"),
        (["--steps-max", "-1"], "steps_max"),
    ],
)
def test_inconsistent_config_is_refused_before_training(tmp_path: Path, extra: list[str], match: str) -> None:
    with pytest.raises(ValueError, match=match) as info:
        train.run(small_args(tmp_path, *extra))
    assert "\n" not in str(info.value)
    assert not (tmp_path / "rmaddpg").exists()  # nothing written


def test_main_maps_value_error_to_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = train.main(["--env-id", "effcomm/GuideScoutSmall-v0", "--steps-max", "-3", "-f", str(tmp_path)])
    assert status == 2
    assert capsys.readouterr().err.startswith("error: steps_max")


def test_bad_resume_checkpoint_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not found"):
        train.run(small_args(tmp_path, "--resume", str(tmp_path / "missing.zip")))


def test_ctrl_c_leaves_a_loadable_checkpoint_and_resume_continues(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = RMADDPG.train
    calls = {"n": 0}

    def interrupted(self: RMADDPG, gradient_steps: int, batch_size: int = 1024) -> None:
        calls["n"] += 1
        if calls["n"] == 30:
            raise KeyboardInterrupt
        original(self, gradient_steps, batch_size)

    monkeypatch.setattr(RMADDPG, "train", interrupted)
    assert train.run(small_args(tmp_path)) == 130
    monkeypatch.setattr(RMADDPG, "train", original)
    saved = tmp_path / "rmaddpg" / "GuideScoutSmall-v0_1" / "interrupted_model.zip"
    model = load_rmaddpg(saved)
    steps = model.num_timesteps
    assert 0 < steps < 960
    assert train.run(small_args(tmp_path, "--resume", str(saved))) == 0
    resumed = RMADDPG.load(tmp_path / "rmaddpg" / "GuideScoutSmall-v0_2" / "final_model.zip")
    assert resumed.num_timesteps == 960 and resumed._n_updates > model._n_updates
    assert resumed._episode_num >= model._episode_num  # the exploration schedule continues
    # The training stream continues after the episodes the interrupted run had started.
    record = yaml.safe_load((tmp_path / "rmaddpg" / "GuideScoutSmall-v0_2" / "config.yml").read_text())
    assert record["train_stream_start"] == model._episode_num + 16 > 16
    assert record["resume"].endswith("interrupted_model.zip") and record["command"]
    first = yaml.safe_load((tmp_path / "rmaddpg" / "GuideScoutSmall-v0_1" / "config.yml").read_text())
    assert first["train_stream_start"] == 0 and "commit" in first and "dirty" in first


def test_init_from_fine_tunes_a_trained_model_at_another_point(tmp_path: Path) -> None:
    assert train.run(small_args(tmp_path / "a", "--hyperparams", "final_eval_episodes=0")) == 0
    source = tmp_path / "a" / "rmaddpg" / "GuideScoutSmall-v0_1" / "final_model.zip"
    # no update (learning_starts beyond the run): the new run's model is the source's networks, now at
    # another SNR and steps_max
    args = small_args(
        tmp_path / "b",
        "--init-from",
        str(source),
        "--snr-db",
        "5",
        "--steps-max",
        "25",
        "--timesteps",
        "480",
        "--hyperparams",
        "final_eval_episodes=0",
        "learning_starts=10000",
    )
    assert train.run(args) == 0
    run_dir = tmp_path / "b" / "rmaddpg" / "GuideScoutSmall-v0_1"
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    assert config["init_from"] == str(source) and config["env"]["snr_db"] == 5.0
    assert config["env"]["steps_max"] == 25 and config["resume"] is None
    mine, theirs = load_rmaddpg(run_dir / "final_model.zip"), load_rmaddpg(source)
    a, b = mine.policy.state_dict(), theirs.policy.state_dict()
    assert a.keys() == b.keys() and all(bool((a[k] == b[k]).all()) for k in a)
    # and with training it moves on from there
    args = small_args(
        tmp_path / "c",
        "--init-from",
        str(source),
        "--snr-db",
        "5",
        "--timesteps",
        "480",
        "--hyperparams",
        "final_eval_episodes=0",
        "learning_starts=100",
    )
    assert train.run(args) == 0
    tuned = load_rmaddpg(tmp_path / "c" / "rmaddpg" / "GuideScoutSmall-v0_1" / "final_model.zip")
    c = tuned.policy.state_dict()
    assert any(not bool((c[k] == b[k]).all()) for k in c)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--k", "3"], "another world"),
        (["--hyperparams", "policy_kwargs={net_arch: [32], gru_size: 16}"], "networks differ"),
        (["--resume", "x.zip"], "choose one"),
        (["--algo", "recurrentppo"], "R-MADDPG checkpoint"),
    ],
)
def test_bad_init_from_is_refused_before_anything_is_written(
    tmp_path: Path, extra: list[str], match: str
) -> None:
    assert train.run(small_args(tmp_path / "a", "--hyperparams", "final_eval_episodes=0")) == 0
    source = tmp_path / "a" / "rmaddpg" / "GuideScoutSmall-v0_1" / "final_model.zip"
    if extra[0] == "--resume":
        extra = ["--resume", str(source)]
    with pytest.raises(ValueError, match=match) as info:
        train.run(small_args(tmp_path / "b", "--init-from", str(source), *extra))
    assert "\n" not in str(info.value)
    assert not (tmp_path / "b").exists()
    with pytest.raises(ValueError, match="not found"):
        train.run(small_args(tmp_path / "b", "--init-from", str(tmp_path / "missing.zip")))


def test_resume_in_its_own_folder_keeps_one_trajectory_and_the_earlier_record(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    assert train.run(small_args(tmp_path, "final_eval_episodes=0", "--run-dir", str(run_dir))) == 0
    first = (run_dir / "evaluations.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in first[1:]] == ["480", "960"]
    checkpoint = run_dir / "checkpoints" / "rmaddpg_480_steps.zip"
    # as if the machine had stopped after the evaluation at 960: go on from the checkpoint at 480
    resumed = small_args(
        tmp_path, "final_eval_episodes=0", "--run-dir", str(run_dir), "--resume", str(checkpoint)
    )
    assert train.run(resumed) == 0
    rows = (run_dir / "evaluations.csv").read_text().splitlines()
    assert rows[:2] == first[:2] and [line.split(",")[0] for line in rows[1:]] == ["480", "960"]
    assert rows[2] != first[2]  # the new leg's own evaluation at 960 (a refilled buffer, another stream)
    assert (run_dir / "evaluations_abandoned.csv").read_text().splitlines() == [first[0], first[2]]
    record = yaml.safe_load((run_dir / "config.yml").read_text())
    assert record["resume"].endswith("rmaddpg_480_steps.zip")
    assert len(record["earlier"]) == 1 and record["earlier"][0]["resume"] is None
    assert record["earlier"][0]["train_stream_start"] == 0 and record["earlier"][0]["command"]
