"""RL Zoo with R-MADDPG (``python -m agents.zoo``): train in the zoo's layout, enjoy, record_video,
-optimize with optuna, the same config keys as ``effcomm train``, and one-line refusals of bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

pytest.importorskip("rl_zoo3", reason="the RL Zoo is the optional extra effcomm[zoo]")

from agents import train, zoo  # noqa: E402
from agents.loading import load_rmaddpg  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ENV_ID = "effcomm/GuideScoutSmall-v0"
ZOO_NAME = "effcomm-GuideScoutSmall-v0"  # the zoo's folder name for the env id
# The same tiny overrides for both trainers (zoo: -params key:value, effcomm train: key=value).
TINY = {
    "n_envs": 4,
    "learning_starts": 128,
    "buffer_size": 4096,
    "batch_size": 64,
    "eval_freq": 256,
    "eval_episodes": 64,
    "final_eval_episodes": 64,
}
STEPS = 512


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny zoo training run; returns the zoo's log folder."""
    import torch

    threads = torch.get_num_threads()
    logs = tmp_path_factory.mktemp("zoo") / "logs"
    params = [f"{k}:{v}" for k, v in TINY.items()]
    argv = ["train", "--env", ENV_ID, "-n", str(STEPS), "--seed", "0", "-f", str(logs), "--num-threads", "1"]
    argv += ["--device", "cpu", "--verbose", "0", "-params", *params]
    try:
        assert zoo.main(argv) == 0
    finally:
        torch.set_num_threads(threads)
    return logs


def test_train_writes_the_zoo_layout(zoo_run: Path) -> None:
    run = zoo_run / "rmaddpg" / f"{ZOO_NAME}_1"
    config = yaml.load((run / ZOO_NAME / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    args = yaml.load((run / ZOO_NAME / "args.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert args["algo"] == "rmaddpg" and args["env"] == ENV_ID and args["seed"] == 0
    assert config["n_timesteps"] == STEPS and config["n_envs"] == 4
    model = load_rmaddpg(run / f"{ZOO_NAME}.zip")  # the project's loader accepts the zoo's model
    assert model.num_timesteps == STEPS
    # The P_fail evaluation replaces the zoo's reward evaluation: evaluations.csv, best model on P_fail.
    assert (run / "evaluations.csv").read_text().count("\n") == 1 + STEPS // TINY["eval_freq"]
    assert (run / "best_model.zip").exists() and (run / "final_eval.json").exists()


def test_enjoy_plays_the_trained_model(zoo_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["enjoy", "--env", ENV_ID, "-f", str(zoo_run), "-n", "45", "--device", "cpu", "--seed", "1"]
    assert zoo.main(argv) == 0
    out = capsys.readouterr().out
    assert "Episode Length" in out and "Mean reward" in out  # 45 steps: at least two whole episodes


def test_enjoy_loads_the_best_model(zoo_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["enjoy", "--env", ENV_ID, "-f", str(zoo_run), "-n", "20", "--load-best", "--device", "cpu"]
    assert zoo.main(argv) == 0
    assert "best_model.zip" in capsys.readouterr().out


def test_record_video_writes_a_video(zoo_run: Path) -> None:
    pytest.importorskip("moviepy", reason="record_video's VecVideoRecorder writes with moviepy")
    out = zoo_run / "videos"
    assert zoo.main(["record_video", "--env", ENV_ID, "-f", str(zoo_run), "-n", "8", "-o", str(out)]) == 0
    videos = list(out.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000


def test_optimize_two_trials(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = tmp_path / "logs"
    argv = ["train", "--env", ENV_ID, "-optimize", "--n-trials", "2", "--n-timesteps", "2000", "--seed", "0"]
    argv += ["-f", str(logs), "--num-threads", "1", "--device", "cpu", "--no-optim-plots"]
    argv += ["-params", "n_envs:16", "learning_starts:1900", "buffer_size:4096"]
    assert zoo.main(argv) == 0
    out = capsys.readouterr().out
    assert "Number of finished trials:  2" in out
    assert "batch_size_pow" in out and "noise_decay" in out  # R-MADDPG's sampler ran
    assert len(list((logs / "rmaddpg").glob(f"report_{ZOO_NAME}_2-trials-2000-*.csv"))) == 1


def test_sampler_gives_valid_rmaddpg_arguments() -> None:
    optuna = pytest.importorskip("optuna")
    from agents.train import algo_keys

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(5):
        params = zoo.sample_rmaddpg_params(study.ask(), 4, 1, {})
        assert set(params) <= algo_keys()
        assert params["batch_size"] in (128, 256, 512, 1024, 2048) and 0.95 <= params["gamma"] < 1.0
    assert zoo.convert_rmaddpg_params({"batch_size_pow": 8, "tau": 0.1}) == {"batch_size": 256, "tau": 0.1}


def test_zoo_and_effcomm_train_write_the_same_config_keys(zoo_run: Path, tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    overrides = [f"{k}={v}" for k, v in TINY.items() if k != "n_envs"]
    argv = ["--env-id", ENV_ID, "--timesteps", str(STEPS), "--n-envs", "4", "--run-dir", str(run_dir)]
    argv += ["--hyperparams-file", str(train.HYPERPARAMS_PAPER)]  # the zoo's file (no warm start)
    assert train.main([*argv, "--verbose", "0", "--hyperparams", *overrides]) == 0
    ours = yaml.safe_load((run_dir / "config.yml").read_text())["hyperparams"]
    path = zoo_run / "rmaddpg" / f"{ZOO_NAME}_1" / ZOO_NAME / "config.yml"
    theirs = dict(yaml.load(path.read_text(), Loader=yaml.UnsafeLoader))
    assert set(theirs) == set(ours)
    assert theirs == ours  # same values too: one hyperparameter file, the same overrides and steps


def test_zoo_envs_play_the_training_stream(tmp_path: Path) -> None:
    """The zoo seeds env i with seed + i; ours play streams seed + 10⁶ + i (training) and seed + 2·10⁶ + i
    (the trials' evaluation envs), never the evaluator's streams, even after the model re-seeds them."""
    import argparse

    zoo.register()
    manager = zoo._experiment_manager_class()(argparse.Namespace(), "rmaddpg", ENV_ID, str(tmp_path), seed=5)
    for eval_env, offset in ((False, train.TRAIN_STREAM_OFFSET), (True, train.EVAL_STREAM_OFFSET)):
        env = manager.create_envs(2, eval_env=eval_env, no_log=True)
        env.reset()
        assert env.get_attr("_stream_seed") == [5 + offset, 6 + offset]
        env.seed(9)  # what BaseAlgorithm.set_random_seed does
        env.reset()
        assert env.get_attr("_stream_seed") == [9 + offset, 10 + offset]
        assert env.get_attr("config")[0].height == 32
        env.close()


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "--algo", "nope", "--env", ENV_ID], "unknown algorithm 'nope'"),
        (["enjoy", "--algo", "nope"], "unknown algorithm 'nope'"),
        (["train", "--env", "effcomm/Nope-v0"], "unknown env id 'effcomm/Nope-v0'"),
        (["record_video", "--env", "Nope-v9"], "unknown env id 'Nope-v9'"),
        (["train", "--env", "CartPole-v1"], "rmaddpg plays the guide–scout game only"),
        (["fly"], "unknown command 'fly'"),
        (["train", "--env", ENV_ID, "-params", "colour:1"], "unknown hyperparameter(s) for rmaddpg: colour"),
        (["train", "--env", ENV_ID, "-params", "noise_type:'normal'"], "noise_type is not supported"),
        (["train", "--env", ENV_ID, "-params", "normalize:True"], "normalize is not supported"),
        (["train", "--env", ENV_ID, "-params", "tau:2.0", "-n", "64"], "tau must be within (0, 1]"),
    ],
)
def test_bad_input_is_one_line_and_status_2(
    argv: list[str], expected: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = [*argv, "-f", str(tmp_path / "logs")] if argv[0] == "train" else argv
    assert zoo.main(argv) == 2
    assert expected in one_line_error(capsys)


def test_enjoy_without_a_run_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert zoo.main(["enjoy", "--env", ENV_ID, "-f", str(tmp_path)]) == 2
    assert "folder was not found" in one_line_error(capsys)


def test_module_entry_point_refuses_an_unknown_env_id() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "agents.zoo", "train", "--env", "effcomm/Nope-v0"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and "unknown env id" in proc.stderr
