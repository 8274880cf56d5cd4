"""The evaluator's R-MADDPG actors run in row blocks (agents.loading.row_blocks): same episodes, any block."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents.loading import RMADDPGBatchedPolicy, load_rmaddpg, row_blocks
from effcomm.envs.config import GuideScoutConfig
from effcomm.evaluation import failure_probability

ZOO_MODEL = Path(__file__).resolve().parents[1] / "runs/zoo/rmaddpg/GuideScout-v0_2/final_model.zip"

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize(
    ("n", "block", "sizes"),
    [
        (0, 64, [0]),
        (64, 64, [64]),
        (65, 64, [65]),  # a remainder of one row joins the block before it
        (80, 64, [80]),
        (81, 64, [64, 17]),
        (200, 64, [64, 64, 72]),
        (1000, None, [1000]),
    ],
)
def test_row_blocks_cover_the_rows_without_tiny_calls(n: int, block: int | None, sizes: list[int]) -> None:
    slices = row_blocks(n, block)
    assert [s.stop - s.start for s in slices] == sizes
    assert slices[0].start == 0 and slices[-1].stop == n
    assert all(a.stop == b.start for a, b in zip(slices, slices[1:], strict=False))


@pytest.mark.parametrize("block", [0, -16, 24])
def test_a_bad_block_size_is_refused(block: int) -> None:
    with pytest.raises(ValueError, match="multiple of 16"):
        row_blocks(100, block)


def test_blocks_play_the_same_episodes_as_one_call() -> None:
    policy = load_rmaddpg(ZOO_MODEL).policy
    policy.set_training_mode(False)
    config = GuideScoutConfig(snr_db=-2.0, steps_max=45)
    outcomes = {}
    for block in (None, 1024, 208):
        _, outcomes[block] = failure_probability(
            RMADDPGBatchedPolicy(policy, block_rows=block), config, 3072, 11, return_outcomes=True
        )
    assert outcomes[None].steps.mean() > 10  # episodes end at many different steps: the rows shrink
    for block in (1024, 208):
        for field in ("steps", "arrived", "power_sum", "power_max"):
            assert np.array_equal(getattr(outcomes[None], field), getattr(outcomes[block], field)), field
