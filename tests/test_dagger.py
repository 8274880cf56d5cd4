"""DAgger from a heuristic teacher (agents/rmaddpg/dagger.py): its options, the mixing policy (the teacher
at β = 1, the student at β = 0, labels = the teacher's outputs), learning on the small world, and the
command line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from agents.loading import RMADDPGBatchedPolicy, play_episodes
from agents.rmaddpg.dagger import DAggerOptions, Dataset, MixingPolicy, build_model, dagger, main
from effcomm.envs import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.policies import BatchedPolicy, make_policy
from effcomm.runner import run_episodes

#: effcomm/GuideScoutSmall-v0.
SMALL = GuideScoutConfig(height=32, width=32, k=4.0, steps_max=20, snr_db=10.0)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize(
    "field, value",
    [
        ("teacher", ""),
        ("iterations", 0),
        ("episodes", 0),
        ("updates", -1),
        ("batch_size", 0),
        ("max_episodes", 0),
        ("beta0", 1.5),
        ("beta_decay", -0.1),
        ("learning_rate", 0.0),
        ("final_learning_rate", 1.0),  # above learning_rate
        ("max_grad_norm", float("nan")),
        ("mixing", "step"),
        ("iterations", True),
    ],
)
def test_bad_options_are_one_line_errors(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field) as info:
        DAggerOptions(**{field: value})  # type: ignore[arg-type]
    assert "\n" not in str(info.value)


def test_beta_schedule_and_streams() -> None:
    opts = DAggerOptions(beta0=0.8, beta_decay=0.5, episodes=5000, iterations=3, updates=2)
    assert [opts.beta(i) for i in range(3)] == pytest.approx([0.8, 0.4, 0.2])
    assert opts.stream_start(0) == 0 and opts.stream_start(2) == 2 * 8192  # whole blocks of 4096
    assert opts.learning_rate_at(0) == opts.learning_rate
    assert opts.learning_rate_at(5) == pytest.approx(opts.final_learning_rate)


def student(seed: int = 1) -> BatchedPolicy:
    model = build_model(SMALL, seed)
    model.policy.set_training_mode(False)
    return RMADDPGBatchedPolicy(model.policy)


def same_outcomes(a: object, b: object) -> None:
    for name in ("steps", "arrived", "power_sum", "power_max"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("teacher_plays", [True, False])
def test_mixing_executes_the_teacher_at_beta_one_and_the_student_at_zero(teacher_plays: bool) -> None:
    n, seed = 600, 11
    coins = np.full(n, teacher_plays)
    mixer = MixingPolicy(make_policy("hc-search"), student(), coins, coins, SMALL.steps_max)
    mixed = run_episodes(mixer, SMALL, seed, 0, n)
    alone = run_episodes(make_policy("hc-search") if teacher_plays else student(), SMALL, seed, 0, n)
    same_outcomes(mixed, alone)
    # The two differ on this world, so the comparison above can tell them apart.
    other = run_episodes(student() if teacher_plays else make_policy("hc-search"), SMALL, seed, 0, n)
    assert not np.array_equal(other.steps, alone.steps)


def test_labels_are_the_teachers_actions_and_inputs_the_observations() -> None:
    """At β = 1 the executed actions are the teacher's: the on_step hook sees them, and they must be the
    recorded labels (the message projected onto the disk, the step as a/k), with the recorded inputs the
    observations, on every valid step."""
    n, seed = 300, 5
    coins = np.ones(n, dtype=bool)
    mixer = MixingPolicy(make_policy("hc-search"), student(), coins, coins, SMALL.steps_max)
    seen: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def hook(game: GuideScoutGame, _p: object, m: np.ndarray, a: object) -> None:
        live = game.live
        ids = game.ids[live]
        steps = np.asarray(a if not isinstance(a, tuple) else np.stack(a, axis=1), dtype=np.float64)
        seen.append((ids, game.steps[live] - 1, np.asarray(m)[live], steps[live], game.mhat[live]))

    out = run_episodes(mixer, SMALL, seed, 0, n, on_step=hook)
    data = Dataset(mixer.inputs, mixer.labels, out.steps)
    assert int(data.lengths.sum()) == sum(len(ids) for ids, *_ in seen)
    for ids, t, m, a, mhat in seen:
        m = np.where(np.abs(m) > 1, m / np.maximum(np.abs(m), 1), m)  # the label: the message the game sends
        np.testing.assert_allclose(data.labels[ids, t, 0], m.real, atol=1e-6)
        np.testing.assert_allclose(data.labels[ids, t, 1], m.imag, atol=1e-6)
        np.testing.assert_allclose(data.labels[ids, t, 2:4], np.clip(a / SMALL.k, -1, 1), atol=1e-6)
        np.testing.assert_allclose(data.inputs[ids, t, 4], mhat.real, atol=1e-5)
        np.testing.assert_allclose(data.inputs[ids, t, 5], mhat.imag, atol=1e-5)
    assert np.all(np.abs(data.labels[..., 0] + 1j * data.labels[..., 1]) <= 1.0 + 1e-6)
    # The treasure column is each episode's treasure on all its steps.
    g = GuideScoutGame.from_seed(SMALL, seed, 0, n).g
    valid = np.arange(SMALL.steps_max)[None, :] < data.lengths[:, None]
    np.testing.assert_array_equal(
        np.broadcast_to(g[:, None, 0], valid.shape)[valid], data.inputs[..., 2][valid]
    )


@pytest.mark.parametrize("mixing", ["episode", "agent"])
def test_each_episode_and_agent_executes_its_coins_choice(mixing: str) -> None:
    """With mixed coins each row executes the teacher's output exactly where its coin says so (the
    labels), and the student's elsewhere (not the labels). (An episode of a mixed batch does not replay
    as in a batch of one scheme: a block's noise stream is drawn for the episodes still running.)"""
    n, seed = 400, 3
    rng = np.random.default_rng(0)
    guide_coin = rng.random(n) < 0.5
    scout_coin = guide_coin if mixing == "episode" else rng.random(n) < 0.5
    mixer = MixingPolicy(make_policy("hc-search"), student(), guide_coin, scout_coin, SMALL.steps_max)
    executed_m = np.zeros((n, SMALL.steps_max), dtype=np.complex128)
    executed_a = np.full((n, SMALL.steps_max, 2), np.nan)

    def hook(game: GuideScoutGame, _p: object, m: np.ndarray, a: object) -> None:
        live = game.live
        steps = np.asarray(a if not isinstance(a, tuple) else np.stack(a, axis=1), dtype=np.float64)
        executed_m[game.ids[live], game.t - 1] = np.asarray(m)[live]
        executed_a[game.ids[live], game.t - 1] = steps[live] / SMALL.k

    out = run_episodes(mixer, SMALL, seed, 0, n, on_step=hook)
    valid = np.arange(SMALL.steps_max)[None, :] < out.steps[:, None]
    label_m = mixer.labels[..., 0] + 1j * mixer.labels[..., 1]
    same_m = np.isclose(
        label_m, np.where(np.abs(executed_m) > 1, executed_m / np.maximum(np.abs(executed_m), 1), executed_m)
    )
    same_a = np.isclose(mixer.labels[..., 2:4], np.clip(executed_a, -1, 1), atol=1e-6).all(axis=2)
    assert same_m[guide_coin[:, None] & valid].all() and same_a[scout_coin[:, None] & valid].all()
    assert same_m[~guide_coin[:, None] & valid].mean() < 0.05
    assert same_a[~scout_coin[:, None] & valid].mean() < 0.05
    assert (guide_coin == scout_coin).all() == (mixing == "episode")


def test_dagger_learns_the_teacher_on_the_small_world() -> None:
    options = DAggerOptions(iterations=4, episodes=1024, updates=100, batch_size=128)
    model = build_model(SMALL, 1)
    summary = dagger(model, SMALL, options, seed=1)
    history = summary["history"]
    assert [h["iteration"] for h in history] == [1, 2, 3, 4]
    assert history[0]["teacher_guide_fraction"] == 1.0
    # The imitation loss on each iteration's fresh episodes (never trained on) falls several-fold.
    assert history[-1]["loss_fresh"] < history[0]["loss_fresh"] / 3
    # The student plays close to the teacher, on episodes of another stream, where the untrained networks fail
    # in 0.99 of them. With this short budget the student's rate is a training outcome, not a sampling one:
    # 0.039, 0.050 and 0.103 at seeds 1, 2, 3 (0.085 at seed 1 with 200 updates an iteration; the teacher 0),
    # and it moves with the last bits of the inference that plays its rollouts. Allowance: 0.15, plus three
    # standard errors of a difference of two rates near 0.15.
    n = 4096
    p_student = play_episodes(RMADDPGBatchedPolicy(model.policy), SMALL, n, 2_000_001).p_fail
    p_teacher = play_episodes(make_policy("hc-search"), SMALL, n, 2_000_001).p_fail
    tolerance = 0.15 + 3 * math.sqrt(2 * 0.15 * 0.85 / n)
    assert p_student <= p_teacher + tolerance, (p_student, p_teacher)
    # The targets are the trained actors.
    for online, target in ((model.policy.guide_net, model.policy.guide_target),):
        for a, b in zip(online.parameters(), target.parameters(), strict=True):
            assert torch.equal(a, b)


def test_unsupported_games_are_refused() -> None:
    model = build_model(SMALL, 1)
    with pytest.raises(ValueError, match="fixed SNR"):
        dagger(model, SMALL.replace(snr_db_range=(0.0, 5.0)), DAggerOptions(iterations=1), seed=1)
    with pytest.raises(ValueError, match="unknown policy"):
        dagger(model, SMALL, DAggerOptions(iterations=1, teacher="no-such"), seed=1)


def test_command_line_writes_a_model_that_effcomm_evaluates(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    run = tmp_path / "run"
    args = ["--run-dir", str(run), "--env-id", "effcomm/GuideScoutSmall-v0", "--seed", "2"]
    small = ["--iterations", "2", "--episodes", "256", "--updates", "3", "--batch-size", "32"]
    assert main([*args, *small, "--eval-episodes", "256"]) == 0
    assert {p.name for p in run.iterdir()} >= {"final_model.zip", "config.yml", "dagger_evaluations.csv"}
    rows = (run / "dagger_evaluations.csv").read_text().splitlines()
    assert len(rows) == 3 and "eval_p_fail" in rows[0]
    policy = make_policy(str(run / "final_model.zip"))
    assert run_episodes(policy, SMALL, 7, 0, 64).steps.shape == (64,)
    # Bad input: one line, exit status 2, nothing overwritten.
    assert main([*args, *small]) == 2
    assert main(["--run-dir", str(tmp_path / "x"), "--seed", "0"]) == 2
    assert main(["--run-dir", str(tmp_path / "x"), "--seed", "1", "--beta0", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("error: ") for line in err)
