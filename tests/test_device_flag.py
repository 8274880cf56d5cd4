"""``--device``: the checkpoint spec option ``:device=`` given from the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from effcomm.cli import main, with_device

ROOT = Path(__file__).resolve().parents[1]
ZOO_MODEL = str(ROOT / "runs/zoo/rmaddpg/GuideScout-v0_2/final_model.zip")
PPO_MODEL = ROOT / "runs/zoo/recurrentppo/GuideScout-v0_1/final_model.zip"
NO_GPU = pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present: cuda is then accepted")

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _eval(capsys: pytest.CaptureFixture[str], *extra: str) -> dict:
    argv = ["eval", "--policy", ZOO_MODEL, "--episodes", "4096", "--seed", "3", "--snr-db", "-2"]
    assert main([*argv, "--no-progress", *extra]) == 0
    result = json.loads(capsys.readouterr().out)
    result.pop("seconds")
    return result


def test_device_cpu_gives_the_default_results(capsys: pytest.CaptureFixture[str]) -> None:
    default = _eval(capsys)
    assert _eval(capsys, "--device", "cpu") == default  # spec (policy name) and counts alike
    assert default["policy"] == ZOO_MODEL


def test_the_flag_is_the_spec_option() -> None:
    assert with_device([ZOO_MODEL, "hc-2phase"], None) == [ZOO_MODEL, "hc-2phase"]
    assert with_device([ZOO_MODEL, "hc-2phase"], "cpu") == [ZOO_MODEL, "hc-2phase"]
    assert with_device([f"{ZOO_MODEL}:device=cpu"], "cpu") == [f"{ZOO_MODEL}:device=cpu"]
    assert with_device(["hc-2phase", "hc-search:info=shared"], "cuda") == [
        "hc-2phase",
        "hc-search:info=shared",
    ]
    if PPO_MODEL.is_file():  # another learner's checkpoint runs on the CPU: left as it is
        assert with_device([str(PPO_MODEL)], "cpu") == [str(PPO_MODEL)]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_is_added_to_checkpoint_specs_only() -> None:
    assert with_device([ZOO_MODEL, "hc-2phase"], "cuda") == [f"{ZOO_MODEL}:device=cuda", "hc-2phase"]
    assert with_device([f"{ZOO_MODEL}:inference=torch"], "cuda") == [
        f"{ZOO_MODEL}:inference=torch,device=cuda"
    ]
    with pytest.raises(ValueError, match="names device 'cpu'"):
        with_device([f"{ZOO_MODEL}:device=cpu"], "cuda")


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_cuda_plays_nearly_the_cpu_episodes(capsys: pytest.CaptureFixture[str]) -> None:
    cpu, cuda = _eval(capsys), _eval(capsys, "--device", "cuda")
    assert cuda["policy"] == f"{ZOO_MODEL}:device=cuda"
    assert abs(cuda["mean_steps"] - cpu["mean_steps"]) < 0.1
    assert abs(cuda["failures"] - cpu["failures"]) <= 3 * max(1.0, cpu["failures"]) ** 0.5


@NO_GPU
@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "--policy", ZOO_MODEL, "--device", "cuda", "--episodes", "4096"],
        ["eval", "--policy", ZOO_MODEL, "--device", "cuda:1", "--episodes", "4096"],
        ["sweep", "eval", "--policies", "hc-2phase", ZOO_MODEL, "--snr-db", "0", "--steps-max", "45"]
        + ["--episodes", "4096", "--out", "never.csv", "--device", "cuda"],
        ["curves", "--policies", ZOO_MODEL, "--episodes", "4096", "--out", "never", "--device", "cuda"],
        ["rollout", "--policy", ZOO_MODEL, "--out", "never.png", "--device", "cuda"],
        ["constellations", "--policy", ZOO_MODEL, "--out", "never.png", "--device", "cuda"],
    ],
)
def test_cuda_without_a_gpu_is_one_line_and_exit_2(argv: list[str], tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "effcomm.cli", *argv],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "sees no CUDA GPU" in proc.stderr
    assert list(tmp_path.iterdir()) == []  # refused before anything is written


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["eval", "--policy", ZOO_MODEL, "--device", "tpu"], "unknown device 'tpu'"),
        (["eval", "--policy", f"{ZOO_MODEL}:device=cpu", "--device", "meta"], "unsupported device"),
        (["curves", "--zoo", "index.csv", "--device", "cuda"], "not a --zoo index's"),
    ],
)
def test_bad_devices_are_one_line_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_heuristics_ignore_the_flag(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["eval", "--policy", "hc-2phase", "--episodes", "4096", "--no-progress"]
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*argv, "--device", "cuda"]) == 0  # no checkpoint: nothing runs on a device
    flagged = json.loads(capsys.readouterr().out)
    assert {k: v for k, v in flagged.items() if k != "seconds"} == {
        k: v for k, v in plain.items() if k != "seconds"
    }
