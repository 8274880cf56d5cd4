"""benchmarks/bench_rmaddpg.py runs and reports what its docstring promises (tiny sizes; speed untested)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_rmaddpg_benchmark_reports_updates_and_ratios(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "bench_rmaddpg.py"), "--batch-size", "64", "--n-envs", "4",
         "--updates", "2", "--repeat", "1", "--json", str(out)],
        capture_output=True, text=True, check=True, cwd=ROOT,
    )
    data = json.loads(out.read_text())
    assert set(data["update_ms"]) == {"td3", "rmaddpg_paper", "rmaddpg_default"}
    assert all(v > 0 for v in data["ratio_to_td3"].values())
    assert set(data["calibration"]) == {"compute", "fresh_memory"}
