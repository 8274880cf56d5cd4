"""TensorBoard during training: P_fail's Wilson interval, the constellation and rollout pictures at each
evaluation (``BatchedEvalCallback``), switchable, with the row and CSV columns unchanged; ``--progress``."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from agents import train
from agents.callbacks import BatchedEvalCallback, EvalImages
from agents.loading import RMADDPGBatchedPolicy
from agents.rmaddpg import RMADDPG
from effcomm.envs.vec_env import GuideScoutVecEnv, config_for_env_id

pytestmark = pytest.mark.usefixtures("one_torch_thread")

ENV_ID = "effcomm/GuideScoutSmall-v0"
CSV_COLUMNS = [
    "timesteps", "updates", "train_episodes", "episodes", "failures", "p_fail", "mean_steps",
    "median_final_distance", "frac_reached_xi", "ci95_low", "ci95_high", "seconds", "wall",
]  # fmt: skip
IMAGE_TAGS = {"eval/constellation", "eval/rollout"}


def events(folder: Path) -> EventAccumulator:
    acc = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    return acc


def tiny_model(n_envs: int = 4) -> RMADDPG:
    config = config_for_env_id(ENV_ID)
    env = GuideScoutVecEnv(config, n_envs=n_envs, seed=0)
    return RMADDPG("MultiInputPolicy", env, seed=0, learning_starts=64, buffer_size=512, batch_size=32)


def test_training_logs_the_interval_and_the_pictures(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    argv = ["--env-id", ENV_ID, "--timesteps", "256", "--n-envs", "4", "--run-dir", str(run_dir), "-P"]
    overrides = ["learning_starts=64", "batch_size=32", "buffer_size=2048", "eval_freq=128"]
    overrides += ["eval_episodes=64", "checkpoint_freq=0", "final_eval_episodes=0"]
    assert train.main([*argv, "--verbose", "0", "--hyperparams", *overrides]) == 0
    (tb,) = {p.parent for p in run_dir.rglob("events.out.tfevents.*")}
    acc = events(tb)
    assert IMAGE_TAGS <= set(acc.Tags()["images"])
    for tag in IMAGE_TAGS:
        images = acc.Images(tag)
        assert [i.step for i in images] == [128, 256]
        assert all((i.width, i.height) == (480, 240) for i in images)
        assert all(len(i.encoded_image_string) < 200_000 for i in images)  # small PNGs
    with (run_dir / "evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == CSV_COLUMNS  # the table is unchanged
    low, mid, high = (acc.Scalars(f"eval/{k}") for k in ("p_fail_ci_low", "p_fail", "p_fail_ci_high"))
    for lo, p, hi, row in zip(low, mid, high, rows, strict=True):
        assert lo.step == p.step == hi.step == int(row["timesteps"])
        assert lo.value <= p.value <= hi.value
        assert lo.value == pytest.approx(float(row["ci95_low"]), rel=1e-6)
        assert hi.value == pytest.approx(float(row["ci95_high"]), rel=1e-6)
    assert all(e.value < 30.0 for e in acc.Scalars("eval/image_seconds"))  # loose: timing varies by machine


@pytest.mark.parametrize("images", [False, True])
def test_pictures_are_switchable_and_leave_the_row_alone(images: bool, tmp_path: Path) -> None:
    model = tiny_model()
    model.set_logger(configure(str(tmp_path / "tb"), ["tensorboard", "csv"]))
    config = config_for_env_id(ENV_ID)
    callback = BatchedEvalCallback(config, 64, seed=7, eval_freq=1, log_dir=tmp_path, images=images)
    callback.init_callback(model)
    row = callback.evaluate_and_record()
    model.logger.dump(0)
    assert list(row) == CSV_COLUMNS
    acc = events(tmp_path / "tb")
    assert (IMAGE_TAGS <= set(acc.Tags()["images"])) is images
    assert {"eval/p_fail_ci_low", "eval/p_fail_ci_high"} <= set(acc.Tags()["scalars"])
    progress = (tmp_path / "tb" / "progress.csv").read_text().splitlines()[0].split(",")
    assert "eval/p_fail" in progress and not IMAGE_TAGS & set(progress)  # images go to TensorBoard only
    # The row is the same whether pictures are drawn or not (the evaluation set is fixed by the seed).
    again = BatchedEvalCallback(config, 64, seed=7, eval_freq=1, log_dir=tmp_path / "b", images=not images)
    again.init_callback(model)
    other = again.evaluate()
    assert {k: v for k, v in other.items() if k not in ("seconds", "wall")} == {
        k: v for k, v in row.items() if k not in ("seconds", "wall")
    }


def test_pictures_are_small_seeded_arrays() -> None:
    model = tiny_model()
    model.policy.set_training_mode(False)
    pictures = EvalImages(config_for_env_id(ENV_ID), seed=3, episodes=32)
    first = [pictures.constellation(RMADDPGBatchedPolicy(model.policy), "@ 0 steps")]
    first.append(pictures.rollout(RMADDPGBatchedPolicy(model.policy), "@ 0 steps"))
    second = [pictures.constellation(RMADDPGBatchedPolicy(model.policy), "@ 0 steps")]
    second.append(pictures.rollout(RMADDPGBatchedPolicy(model.policy), "@ 0 steps"))
    pictures.close()
    for a, b in zip(first, second, strict=True):
        assert a.shape == (240, 480, 3) and a.dtype == np.uint8 and a.std() > 0
        np.testing.assert_array_equal(a, b)  # same policy, same episodes: the same picture


def test_eval_images_refuse_bad_sizes() -> None:
    with pytest.raises(ValueError, match="episodes and max_points must be >= 1"):
        EvalImages(config_for_env_id(ENV_ID), seed=0, episodes=0)


def test_eval_images_refuse_a_binary_channel_in_one_line() -> None:
    """The pictures draw complex symbols; a binary channel's messages are signs: a one-line refusal."""
    from dataclasses import replace

    config = replace(config_for_env_id(ENV_ID), channel="bsc", bits=4, pb=0.1)
    pictures = EvalImages(config, seed=3, episodes=4)
    refusal = r"^EvalImages draws complex symbols: the bsc \(4 bits.*4 signs a step$"
    with pytest.raises(ValueError, match=refusal):
        pictures.constellation(None)
    with pytest.raises(ValueError, match="EvalImages draws complex symbols"):
        pictures.rollout(None)


def test_the_warm_start_logs_its_updates_evaluations_and_pictures(tmp_path: Path) -> None:
    """The default recipe's first phase: every update's return, batch, step size and gradient norm under
    train/, and at each evaluation P_fail with its interval (as warm_start_evaluations.csv) and the two
    pictures under eval/, in its own TensorBoard folder (one step per update)."""
    from agents.rmaddpg.warmstart import WarmStartOptions

    run_dir = tmp_path / "run"
    stage = "{updates: 2, batch_size: 24, learning_rate: 3.0e-4}"
    warm = f"warm_start={{updates: 2, batch_size: 16, stages: [{stage}]}}"
    argv = ["--env-id", ENV_ID, "--run-dir", str(run_dir), "--verbose", "0", "--hyperparams", warm]
    argv += ["n_timesteps=0", "warm_start_eval_every=2", "eval_episodes=64", "final_eval_episodes=0"]
    assert train.main(argv) == 0
    acc = events(run_dir / train.WARM_START_TB)
    scalars = set(acc.Tags()["scalars"])
    per_update = {"train/return", "train/batch_p_fail", "train/batch_size", "train/learning_rate"}
    per_update |= {"train/grad_norm", "train/episode_steps"}
    assert per_update <= scalars
    for tag in per_update:
        assert [e.step for e in acc.Scalars(tag)] == [1, 2, 3, 4], tag
    options = WarmStartOptions(
        updates=2, batch_size=16, stages=({"updates": 2, "batch_size": 24, "learning_rate": 3e-4},)
    )
    assert [e.value for e in acc.Scalars("train/batch_size")] == [16, 16, 24, 24]
    for event in acc.Scalars("train/learning_rate"):
        assert event.value == pytest.approx(options.at(event.step - 1)[1], rel=1e-6)
    assert [e.value for e in acc.Scalars("train/episode_steps")] == [320, 640, 1120, 1600]
    assert all(e.value > 0 for e in acc.Scalars("train/grad_norm"))
    assert all(-1e6 < e.value < 1e6 for e in acc.Scalars("train/return"))
    with (run_dir / "warm_start_evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["warm_updates"]) for r in rows] == [2, 4]
    for key, column in (("p_fail", "p_fail"), ("p_fail_ci_low", "ci95_low"), ("p_fail_ci_high", "ci95_high")):
        logged = acc.Scalars(f"eval/{key}")
        assert [e.step for e in logged] == [2, 4]
        assert [e.value for e in logged] == pytest.approx([float(r[column]) for r in rows], rel=1e-6)
    assert IMAGE_TAGS <= set(acc.Tags()["images"])
    for tag in IMAGE_TAGS:
        assert [i.step for i in acc.Images(tag)] == [2, 4]
    exported = (run_dir / "scalars.csv").read_text().splitlines()
    assert exported[0] == "tag,step,wall_time,value,run"
    assert any(
        line.startswith("train/grad_norm,") and line.endswith(f",{train.WARM_START_TB}") for line in exported
    )
