"""The routes table of ``docs/results/learners/routes.md`` from the held-out sweeps beside this file.

Each ``seed<S>.csv`` / ``snr_seed<S>.csv`` is an ``effcomm sweep eval`` of one seed's models (and
decentralized HC (Search)) on that seed's held-out stream ``3000000 + S``; ``routes.json`` names each
route's models per seed. Run from the repository root: ``python docs/results/learners/routes/table.py``
prints the Markdown table (P_fail with the failure count; the upper end of the 95 % Wilson interval
against the channel-only converse).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from effcomm.limits import metaconverse_bound

HERE = Path(__file__).parent
SNRS = (-10.0, -6.0, -2.0, -1.0, 0.0)


def rows() -> dict[tuple[str, float], dict[str, str]]:
    """Every sweep row by (policy, SNR) (a policy path names its seed's stream)."""
    out: dict[tuple[str, float], dict[str, str]] = {}
    for path in sorted(HERE.glob("*seed*.csv")):
        for row in csv.DictReader(path.open()):
            key = row["policy"] if row["policy"] != "hc-search" else f"hc-search@{row['seed']}"
            out[(key, float(row["snr_db"]))] = row
    return out


def cell(row: dict[str, str] | None, bound: float) -> str:
    """``P (failures)`` and the upper end's ratio to the converse."""
    if row is None:
        return "—"
    p, hi = float(row["p_fail"]), float(row["ci95_hi"])
    return f"{p:.3g} ({row['failures']}) ×{hi / bound:.2g}"


def main() -> None:
    routes = json.loads((HERE / "routes.json").read_text())
    table = rows()
    bounds = {s: float(metaconverse_bound(s, 45)) for s in SNRS}
    head = " | ".join(f"{s:g} dB" for s in SNRS)
    print(f"| route | seed | {head} |")
    print("|---|---|" + "---|" * len(SNRS))
    print("| converse (channel only) | | " + " | ".join(f"{bounds[s]:.3g}" for s in SNRS) + " |")
    for seed in ("0", "1", "2"):
        cells = [cell(table.get((f"hc-search@{3000000 + int(seed)}", s)), bounds[s]) for s in SNRS]
        print(f"| HC (Search), decentralized | {seed} | " + " | ".join(cells) + " |")
    for route, models in routes.items():
        for seed, model in models.items():
            cells = [cell(table.get((model, s)), bounds[s]) for s in SNRS]
            print(f"| {route} | {seed} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
