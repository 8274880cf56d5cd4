"""A learned checkpoint evaluated by one process or by several worker processes plays the same episodes:
``failure_probability(..., workers=2)`` and ``effcomm eval --workers 2`` give per-episode outcomes and
counts identical to ``workers=1`` (the heuristics' counterpart is in tests/test_evaluation.py).

Each loader is checked on the smallest checkpoint of its algorithm in runs/zoo/index.csv, at an SNR where
its episodes both fail and arrive, over 6000 episodes: two blocks of the episode streams, the second one
partial, so that the two workers play different blocks.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from effcomm.cli import main as effcomm_main
from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import failure_probability

ROOT = Path(__file__).resolve().parents[1]
EPISODES, SEED, SNR_DB = 6000, 3, -5.0


def smallest_checkpoint(algo: str) -> Path:
    """The smallest AWGN checkpoint file of ``algo`` listed in the zoo index (ties: the first path; the
    test plays it on AWGN, and an index without a channel column is all AWGN)."""
    with (ROOT / "runs" / "zoo" / "index.csv").open() as handle:
        paths = {
            ROOT / row["path"]
            for row in csv.DictReader(handle)
            if row["algo"] == algo and row.get("channel", "awgn") == "awgn"
        }
    present = sorted(p for p in paths if p.is_file())
    if not present:
        pytest.skip(f"no {algo} checkpoint of runs/zoo/index.csv is present")
    return min(present, key=lambda p: p.stat().st_size)


@pytest.mark.usefixtures("one_torch_thread")
@pytest.mark.parametrize("algo", ["rmaddpg", "recurrentppo"])
def test_workers_change_no_episode_of_a_checkpoint(algo: str, capsys: pytest.CaptureFixture[str]) -> None:
    if algo == "recurrentppo":
        pytest.importorskip("sb3_contrib")
    path = str(smallest_checkpoint(algo))
    cfg = GuideScoutConfig(snr_db=SNR_DB)
    one, one_out = failure_probability(path, cfg, EPISODES, SEED, chunk_size=4096, return_outcomes=True)
    two, two_out = failure_probability(
        path, cfg, EPISODES, SEED, chunk_size=4096, workers=2, return_outcomes=True
    )
    assert 0 < one.failures < EPISODES  # outcomes of both kinds, so that a changed episode can show
    for field in ("steps", "arrived", "power_sum", "power_max"):
        np.testing.assert_array_equal(getattr(two_out, field), getattr(one_out, field), err_msg=field)
    keys = ("failures", "p_fail", "ci95", "mean_steps", "mean_power", "max_power")
    assert {k: getattr(two, k) for k in keys} == {k: getattr(one, k) for k in keys}

    # The command line, with its default chunk size (one chunk for one process, one block per worker).
    argv = ["eval", "--policy", path, "--snr-db", str(SNR_DB), "--episodes", str(EPISODES)]
    argv += ["--seed", str(SEED), "--workers", "2", "--no-progress"]
    capsys.readouterr()
    assert effcomm_main(argv) == 0
    cli = json.loads(capsys.readouterr().out)
    assert {k: cli[k] for k in keys} == {k: one.to_dict()[k] for k in keys}
