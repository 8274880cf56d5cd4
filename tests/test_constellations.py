"""``effcomm constellations``: the guide's messages of played episodes, split by ξ, as a PNG."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from effcomm.cli import main
from effcomm.constellations import MAX_EPISODES, collect_messages
from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import failure_probability
from effcomm.policies import make_policy

ZOO_MODEL = Path(__file__).resolve().parents[1] / "runs/zoo/rmaddpg/GuideScout-v0_0db/best_model.zip"


def test_messages_are_those_of_the_evaluators_episodes():
    cfg = GuideScoutConfig(snr_db=-3.0)
    n = 300
    msgs = collect_messages(make_policy("hc-2phase"), cfg, n, seed=4)
    _, out = failure_probability("hc-2phase", cfg, n, seed=4, return_outcomes=True)
    assert msgs.size == int(out.steps.sum())  # one message per step of every episode, no more
    assert np.all(msgs.m.real**2 + msgs.m.imag**2 <= 1.0)
    np.testing.assert_array_equal(msgs.xi, np.maximum(np.abs(msgs.ux), np.abs(msgs.uy)) <= cfg.k / 2)
    assert np.count_nonzero(msgs.t == 1) == n and msgs.t.max() == out.steps.max()
    power = msgs.m.real**2 + msgs.m.imag**2
    assert power.sum() == pytest.approx(out.power_sum.sum(), rel=1e-9)
    s = msgs.summary()
    assert s["messages_xi0"] + s["messages_xi1"] == msgs.size and s["messages_xi1"] > 0


def test_cli_writes_png_and_prints_json(tmp_path, capsys):
    png = tmp_path / "c.png"
    argv = ["constellations", "--policy", "hc-2phase", "--snr-db", "0", "--episodes", "64", "--out", str(png)]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["png"] == str(png) and printed["episodes"] == 64 and printed["messages"] > 64
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["c.png"]


@pytest.mark.parametrize(
    "argv",
    [
        ["constellations", "--policy", "hc-magic"],
        ["constellations", "--policy", "hc-2phase", "--episodes", "0"],
        ["constellations", "--policy", "hc-2phase", "--episodes", str(MAX_EPISODES + 1)],
        ["constellations", "--policy", "hc-2phase", "--snr-db", "nan"],
        ["constellations", "--policy", "missing/model.zip"],
    ],
)
def test_bad_input_is_one_line_exit_2(argv, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        sys.exit(main([*argv, "--out", str(tmp_path / "c.png")]))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("effcomm: error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "c.png").exists()


@pytest.mark.skipif(not ZOO_MODEL.exists(), reason="the committed zoo model is not in this checkout")
def test_zoo_checkpoint(tmp_path, capsys, one_torch_thread):
    png = tmp_path / "zoo.png"
    argv = ["constellations", "--policy", str(ZOO_MODEL), "--episodes", "16", "--out", str(png)]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["messages"] >= 16 and png.exists()
