"""What ``make curves`` costs at least on this machine: a floor from the figures' own episode counts.

Run: ``.venv/bin/python benchmarks/bench_curves_floor.py [--figures docs/figures] [--workers 2]``.

The committed figures (``fig1.csv``, ``fig2.csv``) list every evaluation ``make curves`` runs, with its
episodes and mean episode length. For the learned rows (``policy`` starting with ``rmaddpg``; a point
drawn in both figures counted once) this sums the episode steps the actors must play and multiplies
them by the time of the two actors' matrix products alone per episode step, measured here
(:func:`bench_rmaddpg.actor_products_s`, best of interleaved rounds), spread over ``--workers`` cores.
That is a lower bound of the checkpoint evaluations' time: the GRU's pointwise part, the game and
everything else come on top. The heuristics' rows are reported with the seconds they took when they were
made (the CSV's ``seconds``; measured on whatever the machine was doing then).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_eval import calibration_s  # noqa: E402
from bench_rmaddpg import actor_products_s  # noqa: E402


def figure_rows(folder: Path) -> list[dict[str, str]]:
    """The rows of ``fig1.csv`` and ``fig2.csv``, each evaluation once (keyed by spec and game point).

    :param folder: where the figures' CSVs are.
    """
    seen: dict[tuple[str, str, str, str], dict[str, str]] = {}
    for name in ("fig1.csv", "fig2.csv"):
        with (folder / name).open(newline="") as fh:
            for row in csv.DictReader(fh):
                seen.setdefault((row["spec"], row["snr_db"], row["steps_max"], row["context"]), row)
    return list(seen.values())


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--figures", type=Path, default=Path("docs/figures"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    from agents.loading import load_rmaddpg

    rows = figure_rows(args.figures)
    learned = [r for r in rows if r["policy"].startswith("rmaddpg")]
    heuristic = [r for r in rows if not r["policy"].startswith("rmaddpg")]
    if not learned:
        raise SystemExit(f"{args.figures}: no learned rows in fig1.csv / fig2.csv")
    steps = sum(float(r["episodes"]) * float(r["mean_steps"]) for r in learned)
    per_step = actor_products_s(load_rmaddpg(learned[0]["spec"]).policy, repeat=args.repeat)
    floor = steps * per_step / args.workers
    made = sum(float(r["seconds"]) for r in heuristic)
    results = {
        "calibration": calibration_s(),
        "checkpoint_evaluations": len(learned),
        "episode_steps": steps,
        "products_us_per_step": 1e6 * per_step,
        "floor_minutes": floor / 60,
        "heuristic_evaluations": len(heuristic),
        "heuristic_minutes_when_made": made / 60,
    }
    print(f"calibration {results['calibration']}")
    print(f"checkpoint evaluations in {args.figures}: {len(learned)}, {steps:.4g} episode steps")
    print(f"the two actors' matrix products: {1e6 * per_step:.2f} µs an episode step (one core)")
    print(f"floor of the checkpoint evaluations on {args.workers} workers: {floor / 60:.1f} min")
    print(f"heuristic evaluations: {len(heuristic)}, {made / 60:.1f} min when they were made")
    return results


if __name__ == "__main__":
    main()
