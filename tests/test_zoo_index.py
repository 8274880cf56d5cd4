"""runs/zoo/index.csv: every row names a committed checkpoint that loads and matches its config.yml, on the
channel both of them name."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
import yaml

from agents.loading import load_rmaddpg
from agents.recurrentppo.loading import load_recurrentppo
from agents.zoo_report import channel_mismatch, stored_channel
from effcomm.curves import ZooRow, read_zoo_index, sends_bits, zoo_channel_fields
from effcomm.policies import make_policy

ROOT = Path(__file__).resolve().parents[1]
ROWS = list(csv.DictReader((ROOT / "runs" / "zoo" / "index.csv").open()))


def _binary(row: dict[str, str]) -> bool:
    return sends_bits(zoo_channel_fields(row["channel"])["channel"])


def _point(row: dict[str, str]) -> tuple[float, int]:
    """A row's operating point: (SNR, steps_max), or (pb, steps_max) on a binary channel."""
    return (float(row["pb"] if _binary(row) else row["snr_db"]), int(row["steps_max"]))


def _row(row: dict[str, str]) -> ZooRow:
    """The reader's row of an index row (same path, channel and point)."""
    (read,) = [
        r
        for r in READ
        if r.listed == row["path"]
        and r.channel == row["channel"]
        and r.steps_max == int(row["steps_max"])
        and (r.pb, r.snr_db) == ((float(row["pb"]), None) if _binary(row) else (None, float(row["snr_db"])))
    ]
    return read


READ = read_zoo_index(ROOT / "runs" / "zoo" / "index.csv", recipes=None, algos=None)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_index_has_the_documented_columns() -> None:
    with (ROOT / "runs" / "zoo" / "index.csv").open() as handle:
        header = handle.readline().strip().split(",")
    assert header == [
        "path",
        "algo",
        "snr_db",
        "steps_max",
        "context",
        "seed",
        "kind",
        "recipe",
        "channel",
        "pb",
    ]
    assert all(row["kind"] in ("final", "selected") and row["context"] in ("true", "false") for row in ROWS)
    assert all(row["algo"] in ("rmaddpg", "recurrentppo") and row["recipe"] for row in ROWS)
    # the channel as effcomm curves names its files (awgn for AWGN); a binary row's point is its pb
    assert all((row["pb"] != "") == _binary(row) and (row["snr_db"] == "") == _binary(row) for row in ROWS)
    points = [(row["path"], *_point(row)) for row in ROWS]
    assert len(points) == len(set(points)), "one row per model and point"
    assert len(READ) == len(ROWS)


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
    binary = _binary(row)
    trained = (float(cfg["env"]["pb" if binary else "snr_db"]), int(cfg["env"]["steps_max"]))
    snr_range = cfg["env"].get("snr_db_range")
    if snr_range is not None:
        # an SNR-conditioned model (SNR drawn per episode and observed): used at SNRs of its range, at the
        # steps_max it was trained for, and its rows differ in the SNR only
        assert cfg["env"]["observe_snr"] is True
        assert snr_range[0] <= float(row["snr_db"]) <= snr_range[1]
        assert int(row["steps_max"]) == trained[1]
        same = {"algo", "seed", "context", "kind", "recipe", "steps_max", "channel"}
        assert all(all(r[f] == row[f] for f in same) for r in ROWS if r["path"] == row["path"]), row
    elif _point(row) != trained:
        # a model used at another point than it was trained for: its training point has a row too, and
        # the rows differ in the point only
        same = {"algo", "seed", "context", "kind", "recipe", "channel"}
        home = [r for r in ROWS if r["path"] == row["path"] and _point(r) == trained]
        assert len(home) == 1 and all(home[0][f] == row[f] for f in same), row
    kwargs = (cfg.get("hyperparams") or {}).get("policy_kwargs") or {}
    if row["algo"] == "recurrentppo":
        model = load_recurrentppo(path)
        assert model.observation_space is not None
        assert make_policy(str(path)).name.startswith("recurrentppo:")
    else:
        learned = load_rmaddpg(path)
        policy = learned.policy
        # the row's channel is the checkpoint's (its policy kwargs' channel) and its config.yml's
        assert learned.policy_kwargs.get("channel") == stored_channel(path)
        assert channel_mismatch(_row(row), cfg["env"], learned.policy_kwargs.get("channel")) is None
        assert policy.context == (row["context"] == "true") and policy.k == cfg["env"]["k"]
        assert policy.observe_snr == bool(cfg["env"].get("observe_snr", False))
        # a recipe that says the channel gradient was stopped is one whose policy stopped it
        assert policy.channel_gradient == ("no-channel-gradient" not in row["recipe"])
        assert kwargs.get("channel_gradient", True) == policy.channel_gradient
    assert channel_mismatch(_row(row), cfg["env"], stored_channel(path)) is None
    if row["kind"] == "final":
        assert (folder / "final_eval.json").is_file() and path.name == "final_model.zip"


def test_a_row_on_another_channel_than_its_model_is_refused_naming_the_row() -> None:
    awgn_env = {"snr_db": 0.0, "steps_max": 45, "context": True}
    rayleigh_env = {**awgn_env, "channel": "rayleigh", "fading": "fast", "csi": True}
    fast_csi = {"name": "rayleigh", "fading": "fast", "csi": True}
    row = ZooRow(
        "m.zip", "rmaddpg", 5.0, 45, True, 0, "final", "default", "runs/zoo/x/m.zip", "rayleigh-fast-csi"
    )
    assert channel_mismatch(row, rayleigh_env, fast_csi) is None
    why = channel_mismatch(row, awgn_env, None)  # an AWGN model listed as a Rayleigh one
    assert why is not None and why.startswith("index row runs/zoo/x/m.zip (5 dB): channel rayleigh-fast-csi")
    assert "config.yml's env is awgn" in why and "the checkpoint's channel is awgn" in why
    why = channel_mismatch(row, rayleigh_env, {**fast_csi, "fading": "block"})
    assert why is not None and "checkpoint's channel is rayleigh-block-csi" in why and "config.yml" not in why
    why = channel_mismatch(row, {**rayleigh_env, "csi": False}, fast_csi)
    assert why is not None and "config.yml's env is rayleigh-fast-nocsi" in why
    # on a binary channel pb is the row's point, not part of the channel: only the bits must agree
    bsc = ZooRow("m.zip", "rmaddpg", None, 45, True, 0, "final", "default", "runs/zoo/x/m.zip", "bsc-8", 0.2)
    env = {**awgn_env, "channel": "bsc", "bits": 8, "pb": 0.05}
    assert channel_mismatch(bsc, env, {"name": "bsc", "bits": 8, "pb": 0.05}) is None
    why = channel_mismatch(bsc, env, {"name": "bsc", "bits": 4, "pb": 0.05})
    assert why is not None and why.startswith("index row runs/zoo/x/m.zip (pb 0.2): channel bsc-8")
