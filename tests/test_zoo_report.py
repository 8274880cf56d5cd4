"""agents.zoo_report: a saved evaluation is reused only while its checkpoint digest, the evaluator's version,
the episodes and the point still match; a model listed at several points is evaluated at each; every model
is compared on equal terms with the best decentralized heuristic and, labelled as such, with HC (2 Phase)'s
shared knowledge; its card states the training hardware from config.yml or says it was not recorded."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

import pytest
import yaml

import effcomm.evaluation
from agents.zoo_report import (
    CACHE_NAME,
    EQUAL_TERMS,
    LEGACY_NOTE,
    SHARED_REFERENCE,
    _kept,
    compare,
    folder_readme,
    markdown,
    saved_result,
)
from effcomm.curves import ZooRow, channel_words
from effcomm.envs.config import GuideScoutConfig
from effcomm.evaluation import EvalResult, wilson_interval
from effcomm.provenance import describe, sha256_file

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScout-v0_5"  # trained at 0 dB / 45, seed 1
HOME = GuideScoutConfig(snr_db=0.0, steps_max=45)
HEURISTICS = [EQUAL_TERMS, SHARED_REFERENCE]  # evaluated, in this order, for every row


def _comparison(steps_max: int, failures: int, hc: int, search: int | None = None) -> dict[str, object]:
    """A :func:`compare` record with ``failures`` of 1000 for the model, ``hc`` for HC (2 Phase) (shared
    knowledge) and ``search`` (default ``hc``) for HC (Search), decentralized."""
    search = hc if search is None else search
    p, q, r = failures / 1000, hc / 1000, search / 1000
    return {
        "path": "runs/zoo/rmaddpg/GuideScout-v0_5/final_model.zip",
        "algo": "rmaddpg",
        "recipe": "default",
        "kind": "final",
        "seed": 1,
        "snr_db": 0.0,
        "steps_max": steps_max,
        "context": True,
        "stream": 3000001,
        "episodes": 1000,
        "failures": failures,
        "p_fail": p,
        "ci95": [p / 2, p * 2],
        "hc_2phase_failures": hc,
        "hc_2phase_p_fail": q,
        "hc_2phase_info": "shared",
        "beats_hc_2phase": p * 2 < q,
        "hc_search_failures": search,
        "hc_search_p_fail": r,
        "hc_search_info": "decentralized",
        "beats_hc_search": p * 2 < r,
    }


class _Evaluator:
    """Stands in for :func:`effcomm.evaluation.failure_probability` (no model is played): counts the
    calls per policy and returns ``failures`` failures."""

    def __init__(self, failures: int = 3, heuristics: dict[str, int] | None = None) -> None:
        self.calls: list[str] = []
        self.failures = failures
        self.heuristics = heuristics or {}

    def __call__(
        self, policy: str, config: GuideScoutConfig, episodes: int, seed: int, **_: Any
    ) -> EvalResult:
        self.calls.append(Path(policy).name)
        failures = self.heuristics.get(policy, self.failures)
        return EvalResult(
            policy=policy,
            snr_db=config.snr_db,
            steps_max=config.steps_max,
            episodes=episodes,
            seed=seed,
            failures=failures,
            p_fail=failures / episodes,
            ci95=wilson_interval(failures, episodes),
            mean_steps=20.0,
            mean_power=1.0,
            max_power=1.0,
            seconds=0.0,
            config=config.to_dict(),
        )


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    """A zoo folder with a stand-in checkpoint (bytes, never loaded) and a copy of a real config.yml."""
    folder = tmp_path / "GuideScout-v0_5"
    folder.mkdir()
    shutil.copy(FOLDER / "config.yml", folder / "config.yml")
    (folder / "final_model.zip").write_bytes(b"checkpoint bytes, version A")
    return folder


def _row(folder: Path, steps_max: int = 45) -> ZooRow:
    return ZooRow(
        path=str(folder / "final_model.zip"),
        algo="rmaddpg",
        snr_db=0.0,
        steps_max=steps_max,
        context=True,
        seed=1,
        kind="final",
        recipe="default",
        listed="runs/zoo/rmaddpg/GuideScout-v0_5/final_model.zip",
    )


def test_a_stored_evaluation_is_reused_until_the_checkpoint_or_the_version_changes(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = _Evaluator()
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    row = _row(run_dir, steps_max=40)  # no final_eval.json at this point: evaluated, then kept
    first = compare(row, 64, 3_000_000, False, 1)
    assert fake.calls == ["final_model.zip", *HEURISTICS] and first["evaluation"]["source"] == CACHE_NAME
    stored = json.loads((run_dir / CACHE_NAME).read_text())["evaluations"]
    assert len(stored) == 1 and stored[0]["checkpoint_sha256"] == sha256_file(run_dir / "final_model.zip")
    assert stored[0]["evaluation_version"] == effcomm.evaluation.EVALUATION_VERSION
    assert stored[0]["hardware"]["cores"] >= 1 and stored[0]["evaluated"].endswith("Z")

    fake.calls.clear()
    again = compare(row, 64, 3_000_000, False, 1)  # unchanged: reused (HC is always evaluated)
    assert fake.calls == HEURISTICS and again["failures"] == first["failures"]

    fake.calls.clear()
    compare(row, 128, 3_000_000, False, 1)  # other episodes: evaluated and kept beside the first
    compare(row, 64, 3_000_001, False, 1)  # another stream
    assert fake.calls.count("final_model.zip") == 2
    assert len(json.loads((run_dir / CACHE_NAME).read_text())["evaluations"]) == 3

    fake.calls.clear()
    (run_dir / "final_model.zip").write_bytes(b"checkpoint bytes, version B")  # retrained in place
    fake.failures = 5
    changed = compare(row, 64, 3_000_000, False, 1)
    assert fake.calls == ["final_model.zip", *HEURISTICS] and changed["failures"] == 5
    assert len(json.loads((run_dir / CACHE_NAME).read_text())["evaluations"]) == 3  # superseded, not added

    fake.calls.clear()
    monkeypatch.setattr(effcomm.evaluation, "EVALUATION_VERSION", effcomm.evaluation.EVALUATION_VERSION + 1)
    compare(row, 64, 3_000_000, False, 1)  # the evaluator changed: evaluated again
    assert fake.calls == ["final_model.zip", *HEURISTICS]
    fake.calls.clear()
    compare(row, 64, 3_000_000, True, 1)  # --recompute
    assert fake.calls == ["final_model.zip", *HEURISTICS]


def test_a_final_eval_without_a_digest_is_reused_only_on_trust(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    legacy = {"seed": 3000001, "episodes": 64, "failures": 1, "p_fail": 1 / 64, "ci95": [0.001, 0.08]}
    legacy["config"] = {"snr_db": 0.0, "steps_max": 45, "context": True}
    (run_dir / "final_eval.json").write_text(json.dumps(legacy))
    model = run_dir / "final_model.zip"
    assert saved_result(model, 3000001, 64, HOME) is None
    trusted = saved_result(model, 3000001, 64, HOME, trust_legacy=True)
    assert trusted is not None and trusted["legacy"] and trusted["failures"] == 1

    fake = _Evaluator()
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    result = compare(_row(run_dir), 64, 3_000_000, False, 1, trust_legacy=True)
    assert fake.calls == HEURISTICS and result["evaluation"]["legacy"]
    assert LEGACY_NOTE in folder_readme(run_dir, [result])

    stamped = {**legacy, "checkpoint_sha256": sha256_file(model), "evaluation_version": 1}
    monkeypatch.setattr(effcomm.evaluation, "EVALUATION_VERSION", 1)
    (run_dir / "final_eval.json").write_text(json.dumps(stamped))
    found = saved_result(model, 3000001, 64, HOME)
    assert found is not None and not found["legacy"]
    stamped["checkpoint_sha256"] = "0" * 64  # a digest that does not match is never trusted
    (run_dir / "final_eval.json").write_text(json.dumps(stamped))
    assert saved_result(model, 3000001, 64, HOME, trust_legacy=True) is None


def test_final_eval_is_reused_only_at_the_point_it_was_made(run_dir: Path) -> None:
    shutil.copy(FOLDER / "final_eval.json", run_dir / "final_eval.json")  # the training run's, at 0 dB / 45
    model = run_dir / "final_model.zip"
    saved = saved_result(model, 3000001, 100_000, HOME, trust_legacy=True)
    assert saved is not None and saved["failures"] >= 0
    assert saved_result(model, 3000001, 100_000, HOME) is None  # no digest in it: not without trust
    for other in (GuideScoutConfig(snr_db=0.0, steps_max=40), GuideScoutConfig(snr_db=-2.0, steps_max=45)):
        assert saved_result(model, 3000001, 100_000, other, trust_legacy=True) is None
    assert saved_result(model, 3000002, 100_000, HOME, trust_legacy=True) is None  # another stream
    assert saved_result(model, 3000001, 50_000, HOME, trust_legacy=True) is None  # another size


def test_an_snr_conditioned_final_eval_is_never_reused_for_a_fixed_snr_row(tmp_path: Path) -> None:
    model = tmp_path / "final_model.zip"
    model.write_bytes(b"")
    saved: dict[str, Any] = {
        "seed": 3000000,
        "episodes": 1000,
        "failures": 1,
        "config": {"snr_db": 0.0, "steps_max": 45, "context": True, "snr_db_range": [-10.0, 5.0]},
    }
    (tmp_path / "final_eval.json").write_text(json.dumps(saved))
    assert saved_result(model, 3000000, 1000, HOME, trust_legacy=True) is None
    saved["config"]["snr_db_range"] = None  # the same file at a fixed SNR is reused
    (tmp_path / "final_eval.json").write_text(json.dumps(saved))
    found = saved_result(model, 3000000, 1000, HOME, trust_legacy=True)
    assert found is not None and found["failures"] == 1


def test_the_card_names_the_training_hardware_or_says_it_was_not_recorded(run_dir: Path) -> None:
    assert "hardware not recorded" in folder_readme(run_dir, [])
    hw = {"cpu": "AMD EPYC 7B13", "cores": 2, "machine": "x86_64"}
    cfg = yaml.safe_load((run_dir / "config.yml").read_text())
    (run_dir / "config.yml").write_text(yaml.safe_dump({**cfg, "hardware": hw}, sort_keys=False))
    text = folder_readme(run_dir, [])
    assert f"hardware: {describe(hw)}" in text and "hardware not recorded" not in text
    assert sha256_file(run_dir / "final_model.zip") in text
    assert ".venv/bin/python -m agents.train --seed 1 --run-dir runs/zoo/rmaddpg/GuideScout-v0_5" in text


def test_the_card_says_when_the_warm_start_kept_its_best_evaluation(run_dir: Path) -> None:
    assert "no snapshot was picked" in folder_readme(run_dir, [])
    cfg = yaml.safe_load((run_dir / "config.yml").read_text())
    kept = {"warm_updates": 1500, "p_fail": 5e-05, "episodes": 20000, "ci95_low": 0.0, "ci95_high": 2e-4}
    cfg["warm_start"] = {**(cfg.get("warm_start") or {}), "kept": kept}
    (run_dir / "config.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    text = folder_readme(run_dir, [])
    assert "no snapshot was picked" not in text and "`kind` `selected`" in text
    assert "update 1500, P_fail 5e-05 of 20000 episodes of stream seed + 2·10⁶" in text


def test_readme_and_table_list_every_point_the_model_is_used_at() -> None:
    rows = [_comparison(55, 1, 2), _comparison(45, 3, 20), _comparison(40, 7, 30)]
    text = folder_readme(FOLDER, rows)
    table = [line for line in text.splitlines() if line.startswith("| 0")]
    assert [line.split("|")[2].strip() for line in table] == ["45", "40", "55"]  # trained point first
    assert "(trained here)" in table[0] and "(trained here)" not in table[1] + table[2]
    assert table[0].split("|")[7].strip() == "**yes**" and table[2].split("|")[7].strip() == "**no**"
    assert [line.split("|")[9].strip() for line in table] == ["yes", "yes", "no"]  # the shared reference
    assert "recipe `default`" in text.splitlines()[0]
    md = markdown(rows).splitlines()
    assert "| SNR (dB) | steps_max |" in md[0] and len(md) == 2 + len(rows)


def test_an_snr_conditioned_models_readme_names_its_range_and_lists_its_snrs_in_order() -> None:
    folder = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScoutSNR-v0_1"  # SNR drawn over [-10, 5) dB
    rows = [
        {**_comparison(45, 3, 20), "snr_db": snr, "recipe": "snr-conditioned", "seed": 0}
        for snr in (0.0, -10.0, 5.0)
    ]
    text = folder_readme(folder, rows)
    assert "SNR drawn per episode from [-10, 5) dB and observed" in text.splitlines()[0]
    table = [line for line in text.splitlines() if line.startswith("| ") and "| 45 |" in line]
    assert [line.split("|")[1].strip() for line in table] == ["-10", "0", "5"]
    assert "(trained here)" not in text


def test_a_resumed_runs_readme_names_every_leg() -> None:
    folder = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScout-v0_17"  # resumed from its own checkpoint
    text = folder_readme(folder, [])
    assert "made in 2 legs" in text and "rmaddpg_1280000_steps.zip" in text
    legs = [line for line in text.splitlines() if line.startswith("* started ")]
    assert len(legs) == 1 and "from episode 0" in legs[0] and "--resume" not in legs[0]
    assert "hardware not recorded" in legs[0]
    assert "evaluations_abandoned.csv" in text
    assert "made in" not in folder_readme(FOLDER, [])  # a run made in one go


def test_a_card_without_context_evaluates_without_it() -> None:
    text = folder_readme(ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScoutNoContext-v0_2", [])
    assert "--steps-max 45 --no-context --episodes 100000 --seed 3000001" in text


def test_the_equal_terms_comparison_is_the_best_decentralized_heuristic_and_the_shared_one_a_reference(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # on 64 episodes: the model fails 3 times (Wilson upper end 0.13), HC (2 Phase) with shared knowledge
    # 20 times (0.31), decentralized HC (Search) 5 times (0.08): it beats only the shared reference
    fake = _Evaluator(failures=3, heuristics={EQUAL_TERMS: 5, SHARED_REFERENCE: 20})
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    baselines: dict[Any, Any] = {}
    result = compare(_row(run_dir, steps_max=40), 64, 3_000_000, False, 1, baselines=baselines)
    assert EQUAL_TERMS == "hc-search" and SHARED_REFERENCE == "hc-2phase"
    assert result["hc_search_info"] == "decentralized" and result["hc_2phase_info"] == "shared"
    assert result["hc_search_evaluation"]["shared_knowledge"] == ""
    assert "gain" in result["hc_2phase_evaluation"]["shared_knowledge"]
    assert result["hc_search_failures"] == 5 and result["hc_2phase_failures"] == 20
    assert tuple(result["hc_search_ci95"]) == tuple(wilson_interval(5, 64))
    assert result["beats_hc_2phase"] and not result["beats_hc_search"]

    # each heuristic once per (spec, point, stream, episodes) in a process
    fake.calls.clear()
    compare(_row(run_dir, steps_max=40), 64, 3_000_000, False, 1, baselines=baselines)
    assert fake.calls == []
    compare(_row(run_dir, steps_max=45), 64, 3_000_000, False, 1, baselines=baselines)  # another point
    assert fake.calls == ["final_model.zip", *HEURISTICS] and len(baselines) == 4

    card = folder_readme(run_dir, [result])
    header = next(line for line in card.splitlines() if line.startswith("| SNR (dB)"))
    cells = [c.strip() for c in header.strip("|").split("|")]
    assert cells[5:9] == [
        "HC (Search), decentralized, same episodes",
        "beats HC (Search), decentralized",
        "HC (2 Phase), shared knowledge (reference), same episodes",
        "beats HC (2 Phase), shared knowledge",
    ]
    row = next(line for line in card.splitlines() if line.startswith("| 0 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[5:9] == [f"{5 / 64:.2e} (5)", "**no**", f"{20 / 64:.2e} (20)", "yes"]
    assert "not on equal terms" in card
    head = markdown([result]).splitlines()[0]
    assert head.index("beats HC (Search), decentralized") < head.index("HC (2 Phase), shared knowledge")


def test_an_equal_terms_baseline_that_assumes_shared_knowledge_is_refused(
    run_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import agents.zoo_report

    monkeypatch.setattr(effcomm.evaluation, "failure_probability", _Evaluator())
    monkeypatch.setattr(agents.zoo_report, "EQUAL_TERMS", "hc-search:info=shared")
    with pytest.raises(ValueError, match="shared knowledge"):
        compare(_row(run_dir, steps_max=40), 64, 3_000_000, False, 1)


# -- rows on other channels --------------------------------------------------------------------------
def _channel_run(tmp_path: Path, name: str, env: dict[str, Any]) -> Path:
    """A zoo folder like :func:`run_dir`'s whose config.yml trains on another channel."""
    folder = tmp_path / name
    folder.mkdir()
    cfg = yaml.safe_load((FOLDER / "config.yml").read_text())
    cfg["env"] = {**cfg["env"], **env}
    (folder / "config.yml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    (folder / "final_model.zip").write_bytes(b"checkpoint bytes of " + name.encode())
    return folder


def _channel_row(folder: Path, channel: str, snr_db: float | None, pb: float | None = None) -> ZooRow:
    listed = f"runs/zoo/rmaddpg/{folder.name}/final_model.zip"
    return ZooRow(
        str(folder / "final_model.zip"),
        "rmaddpg",
        snr_db,
        45,
        True,
        1,
        "final",
        "default",
        listed,
        channel,
        pb,
    )


class _ChannelEvaluator(_Evaluator):
    """:class:`_Evaluator` that keeps the config each policy was played on."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.configs: dict[str, GuideScoutConfig] = {}

    def __call__(self, policy: str, config: GuideScoutConfig, *args: Any, **kwargs: Any) -> EvalResult:
        self.configs[Path(policy).name] = config
        return super().__call__(policy, config, *args, **kwargs)


@pytest.mark.parametrize(
    "channel, env, equal",
    [
        ("rayleigh-fast-csi", {"channel": "rayleigh", "fading": "fast", "csi": True}, "hc-search"),
        ("rayleigh-block-csi", {"channel": "rayleigh", "fading": "block", "csi": True}, "hc-search"),
        (
            "rayleigh-block-nocsi",
            {"channel": "rayleigh", "fading": "block", "csi": False},
            "hc-2phase:info=decentralized,pilot=8",
        ),
    ],
)
def test_a_fading_row_is_compared_on_its_channel_with_the_heuristic_that_runs_there(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, channel: str, env: dict[str, Any], equal: str
) -> None:
    fake = _ChannelEvaluator(failures=3, heuristics={equal: 20, SHARED_REFERENCE: 30})
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    folder = _channel_run(tmp_path, "GuideScout-v0_90", {**env, "snr_db": 5.0})
    result = compare(_channel_row(folder, channel, 5.0), 64, 3_000_000, False, 1)
    want = GuideScoutConfig(snr_db=5.0, steps_max=45, **env)
    assert fake.configs["final_model.zip"] == want and fake.configs[equal] == want
    assert result["channel"] == channel and result["snr_db"] == 5.0 and "pb" not in result
    assert result["hc_search_spec"] == equal and result["hc_search_info"] == "decentralized"
    assert result["hc_search_failures"] == 20 and result["beats_hc_search"]
    stored = json.loads((folder / CACHE_NAME).read_text())["evaluations"]
    assert stored[0]["config"]["channel"] == "rayleigh" and stored[0]["config"]["csi"] == env["csi"]
    if env["csi"]:
        assert fake.calls == ["final_model.zip", equal, SHARED_REFERENCE] and result["beats_hc_2phase"]
    else:  # the shared-knowledge reference needs the gain at the scout: skipped, with the reason
        assert fake.calls == ["final_model.zip", equal] and "beats_hc_2phase" not in result
        assert "needs the fading gain at the scout" in result["hc_2phase_skipped"]
    fake.calls.clear()
    compare(_channel_row(folder, channel, 5.0), 64, 3_000_000, False, 1)  # its record holds on its channel
    assert "final_model.zip" not in fake.calls
    awgn_point = GuideScoutConfig(snr_db=5.0, steps_max=45)  # an AWGN record is not one of this channel
    assert saved_result(folder / "final_model.zip", 3_000_001, 64, awgn_point) is None
    assert saved_result(folder / "final_model.zip", 3_000_001, 64, want) is not None
    card = folder_readme(folder, [result])
    assert f"{channel_words(want)} channel, average SNR 5 dB" in card.splitlines()[0]
    assert f"(`{equal}`), the best heuristic" in card and "| average SNR (dB) | steps_max |" in card
    assert "| 5 (trained here) | 45 | 3 |" in card
    flags = "--channel rayleigh --fading " + env["fading"] + ("" if env["csi"] else " --no-csi")
    assert f"final_model.zip {flags} --snr-db 5 --steps-max 45 --episodes" in card
    if not env["csi"]:
        assert "| not run | — |" in card and "is not played: hc-2phase needs the fading gain" in card


def test_a_row_where_no_decentralized_heuristic_runs_is_kept_with_a_note(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = _ChannelEvaluator()
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    env = {"channel": "rayleigh", "fading": "fast", "csi": False, "snr_db": 5.0}
    folder = _channel_run(tmp_path, "GuideScout-v0_91", env)
    result = compare(_channel_row(folder, "rayleigh-fast-nocsi", 5.0), 64, 3_000_000, False, 1)
    assert fake.calls == ["final_model.zip"]
    assert (
        result["hc_search_spec"] is None and "no decentralized heuristic runs" in result["hc_search_skipped"]
    )
    assert "beats_hc_search" not in result and "beats_hc_2phase" not in result
    card = folder_readme(folder, [result])
    assert "On equal terms: none (no decentralized heuristic runs on the rayleigh (fast, no CSI)" in card


def test_a_binary_row_is_compared_at_its_pb_with_hc_bits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fake = _ChannelEvaluator(failures=3, heuristics={"hc-bits": 40})
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", fake)
    env = {"channel": "bsc", "bits": 8, "pb": 0.05}
    folder = _channel_run(tmp_path, "GuideScout-v0_92", env)
    home = compare(_channel_row(folder, "bsc-8", None, 0.05), 64, 3_000_000, False, 1)
    other = compare(_channel_row(folder, "bsc-8", None, 0.1), 64, 3_000_000, False, 1)
    assert fake.calls == ["final_model.zip", "hc-bits"] * 2
    assert fake.configs["hc-bits"] == GuideScoutConfig(channel="bsc", bits=8, pb=0.1, steps_max=45)
    assert (home["channel"], home["snr_db"], home["pb"]) == ("bsc-8", None, 0.05) and other["pb"] == 0.1
    assert home["hc_search_spec"] == "hc-bits" and home["beats_hc_search"]
    assert "sends complex symbols" in home["hc_2phase_skipped"]
    card = folder_readme(folder, [other, home])
    assert "(bsc (8 bits, pb=0.05) channel, steps_max 45" in card.splitlines()[0]
    table = [line for line in card.splitlines() if line.startswith("| 0.")]
    assert [line.split("|")[1].strip() for line in table] == ["0.05 (trained here)", "0.1"]
    assert "| pb | steps_max |" in card and "HC (Bits), decentralized, same episodes" in card
    assert "final_model.zip --channel bsc --bits 8 --pb 0.05 --steps-max 45 --episodes" in card
    assert "hardware not recorded" not in card.split("## Files")[0].split("Records:")[1]
    md = markdown([home, other]).splitlines()
    assert "| channel |" in md[0] and "| bsc-8 |" in md[2] and "| pb 0.05 |" in md[2]
    assert "`hc-bits`: " in md[2] and "| not run | — |" in md[2]


def test_the_command_refuses_a_row_on_another_channel_than_its_model(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import agents.zoo_report

    folder = _channel_run(tmp_path, "GuideScout-v0_93", {})  # an AWGN run, and a checkpoint without channel
    with zipfile.ZipFile(folder / "final_model.zip", "w") as archive:
        archive.writestr("data", json.dumps({"policy_kwargs": {"net_arch": [64, 64]}}))
    index = tmp_path / "index.csv"
    index.write_text(
        "path,algo,snr_db,steps_max,context,seed,kind,recipe,channel,pb\n"
        f"{folder / 'final_model.zip'},rmaddpg,5,45,true,1,final,default,rayleigh-fast-csi,\n"
    )
    monkeypatch.setattr(agents.zoo_report, "INDEX", index)
    monkeypatch.setattr(effcomm.evaluation, "failure_probability", _Evaluator())
    assert agents.zoo_report.main([]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"index row {folder / 'final_model.zip'} (5 dB): channel rayleigh" in err
    assert "config.yml's env is awgn, the checkpoint's channel is awgn" in err


def test_the_equal_terms_baseline_follows_the_channel() -> None:
    from agents.zoo_report import equal_terms
    from effcomm.envs import GuideScoutConfig

    assert equal_terms(GuideScoutConfig()) == "hc-search"
    assert equal_terms(GuideScoutConfig(channel="bsc", bits=4, pb=0.05)) == "hc-bits"
    assert equal_terms(GuideScoutConfig(channel="zc", bits=4, pb=0.1)) is None  # HC (Bits) refuses it
    assert equal_terms(GuideScoutConfig(channel="rayleigh", fading="fast", csi=False)) is None


def test_a_card_lists_only_the_files_a_clone_has() -> None:
    """R-MADDPG's scalars.csv (about 2 MB) is ignored by git, so the card does not list it; an evaluation
    CSV beside it is kept and listed; a missing file is not."""
    run = ROOT / "runs" / "zoo" / "rmaddpg" / "_card_files_probe"
    try:
        run.mkdir(parents=True)
        (run / "scalars.csv").write_text("tag,step,value\n")
        (run / "warm_start_evaluations.csv").write_text("updates\n")
        assert not _kept(run / "scalars.csv")
        assert _kept(run / "warm_start_evaluations.csv")
        assert not _kept(run / "evaluations.csv")
    finally:
        shutil.rmtree(run, ignore_errors=True)
