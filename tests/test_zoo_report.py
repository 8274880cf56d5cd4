"""agents.zoo_report: a model listed at several points is evaluated at each, and its README lists them."""

from __future__ import annotations

import json
from pathlib import Path

from agents.zoo_report import folder_readme, markdown, saved_result
from effcomm.envs.config import GuideScoutConfig

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScout-v0_5"  # trained at 0 dB / 45, seed 1


def _comparison(steps_max: int, failures: int, hc: int) -> dict[str, object]:
    p, q = failures / 1000, hc / 1000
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
        "beats_hc_2phase": p * 2 < q,
    }


def test_final_eval_is_reused_only_at_the_point_it_was_made() -> None:
    model = FOLDER / "final_model.zip"
    home = GuideScoutConfig(snr_db=0.0, steps_max=45)
    saved = saved_result(model, 3000001, 100_000, home)
    assert saved is not None and saved["failures"] >= 0
    assert saved_result(model, 3000001, 100_000, GuideScoutConfig(snr_db=0.0, steps_max=40)) is None
    assert saved_result(model, 3000001, 100_000, GuideScoutConfig(snr_db=-2.0, steps_max=45)) is None
    assert saved_result(model, 3000002, 100_000, home) is None  # another stream
    assert saved_result(model, 3000001, 50_000, home) is None  # another size


def test_readme_and_table_list_every_point_the_model_is_used_at() -> None:
    rows = [_comparison(55, 1, 2), _comparison(45, 3, 20), _comparison(40, 7, 30)]
    text = folder_readme(FOLDER, rows)
    table = [line for line in text.splitlines() if line.startswith("| 0")]
    assert [line.split("|")[2].strip() for line in table] == ["45", "40", "55"]  # trained point first
    assert "(trained here)" in table[0] and "(trained here)" not in table[1] + table[2]
    assert table[0].endswith("**yes** |") and table[2].endswith("**no** |")
    assert "recipe `default`" in text.splitlines()[0]
    md = markdown(rows).splitlines()
    assert "| SNR (dB) | steps_max |" in md[0] and len(md) == 2 + len(rows)


def test_an_snr_conditioned_final_eval_is_never_reused_for_a_fixed_snr_row(tmp_path: Path) -> None:
    model = tmp_path / "final_model.zip"
    model.write_bytes(b"")
    saved = {
        "seed": 3000000,
        "episodes": 1000,
        "failures": 1,
        "config": {"snr_db": 0.0, "steps_max": 45, "context": True, "snr_db_range": [-10.0, 5.0]},
    }
    (tmp_path / "final_eval.json").write_text(json.dumps(saved))
    assert saved_result(model, 3000000, 1000, GuideScoutConfig(snr_db=0.0, steps_max=45)) is None
    saved["config"]["snr_db_range"] = None  # the same file at a fixed SNR is reused
    (tmp_path / "final_eval.json").write_text(json.dumps(saved))
    assert saved_result(model, 3000000, 1000, GuideScoutConfig(snr_db=0.0, steps_max=45)) == saved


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
    folder = ROOT / "runs" / "zoo" / "rmaddpg" / "GuideScout-v0_17"  # resumed after the machine stopped
    text = folder_readme(folder, [])
    assert "made in 2 legs" in text and "rmaddpg_1280000_steps.zip" in text
    legs = [line for line in text.splitlines() if line.startswith("* started ")]
    assert len(legs) == 1 and "from episode 0" in legs[0] and "--resume" not in legs[0]
    assert "evaluations_abandoned.csv" in text
    assert "made in" not in folder_readme(FOLDER, [])  # a run made in one go
