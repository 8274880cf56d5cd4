"""runs/zoo/index.csv: every row names a committed checkpoint that loads and matches its config.yml."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from agents.loading import load_rmaddpg
from agents.recurrentppo.loading import load_recurrentppo
from effcomm.policies import make_policy

ROOT = Path(__file__).resolve().parents[1]
ROWS = list(csv.DictReader((ROOT / "runs" / "zoo" / "index.csv").open()))

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_index_has_the_documented_columns() -> None:
    with (ROOT / "runs" / "zoo" / "index.csv").open() as handle:
        header = handle.readline().strip().split(",")
    assert header == ["path", "algo", "snr_db", "steps_max", "context", "seed", "kind", "recipe"]
    assert all(row["kind"] in ("final", "selected") and row["context"] in ("true", "false") for row in ROWS)
    assert all(row["algo"] in ("rmaddpg", "recurrentppo") and row["recipe"] for row in ROWS)
    points = [(row["path"], float(row["snr_db"]), int(row["steps_max"])) for row in ROWS]
    assert len(points) == len(set(points)), "one row per model and point"


@pytest.mark.parametrize("row", ROWS, ids=[f"{r['path']}@{r['snr_db']}dB,{r['steps_max']}" for r in ROWS])
def test_every_row_loads_and_matches_its_config(row: dict[str, str]) -> None:
    path = ROOT / row["path"]
    assert path.is_file() and path.stat().st_size < 2_000_000
    assert not Path(row["path"]).is_absolute()
    folder = path.parent
    assert (folder / "README.md").is_file() and (folder / "config.yml").is_file()
    cfg = yaml.safe_load((folder / "config.yml").read_text())
    assert cfg["algo"] == row["algo"] and int(cfg["seed"]) == int(row["seed"])
    assert cfg["env"]["context"] == (row["context"] == "true")
    trained = (float(cfg["env"]["snr_db"]), int(cfg["env"]["steps_max"]))
    snr_range = cfg["env"].get("snr_db_range")
    if snr_range is not None:
        # an SNR-conditioned model (SNR drawn per episode and observed): used at SNRs of its range, at the
        # steps_max it was trained for, and its rows differ in the SNR only
        assert cfg["env"]["observe_snr"] is True
        assert snr_range[0] <= float(row["snr_db"]) <= snr_range[1]
        assert int(row["steps_max"]) == trained[1]
        same = {"algo", "seed", "context", "kind", "recipe", "steps_max"}
        assert all(all(r[f] == row[f] for f in same) for r in ROWS if r["path"] == row["path"]), row
    elif (float(row["snr_db"]), int(row["steps_max"])) != trained:
        # a model used at another point than it was trained for: its training point has a row too, and
        # the rows differ in the point only
        same = {"algo", "seed", "context", "kind", "recipe"}
        home = [
            r
            for r in ROWS
            if r["path"] == row["path"] and (float(r["snr_db"]), int(r["steps_max"])) == trained
        ]
        assert len(home) == 1 and all(home[0][f] == row[f] for f in same), row
    kwargs = (cfg.get("hyperparams") or {}).get("policy_kwargs") or {}
    if row["algo"] == "recurrentppo":
        model = load_recurrentppo(path)
        assert model.observation_space is not None
        assert make_policy(str(path)).name.startswith("recurrentppo:")
    else:
        policy = load_rmaddpg(path).policy
        assert policy.context == (row["context"] == "true") and policy.k == cfg["env"]["k"]
        assert policy.observe_snr == bool(cfg["env"].get("observe_snr", False))
        # a recipe that says the channel gradient was stopped is one whose policy stopped it
        assert policy.channel_gradient == ("no-channel-gradient" not in row["recipe"])
        assert kwargs.get("channel_gradient", True) == policy.channel_gradient
    if row["kind"] == "final":
        assert (folder / "final_eval.json").is_file() and path.name == "final_model.zip"
