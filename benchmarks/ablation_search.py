"""Ablation of HC (Search): p_fail of HC (MMSE), HC (2 Phase) and each option of ``hc-search``.

Run (the table in docs/search.md)::

    .venv/bin/python benchmarks/ablation_search.py --episodes 1000000 --seed 0 \\
        --csv docs/search_ablation.csv --markdown docs/search_ablation.md

Every scheme plays the same episodes (same seed: same treasures; the noise is per block of episodes).
Each row is one evaluation: failures, p_fail with its Wilson 95 % interval, the mean and largest |m|²
over all channel uses, and the wall time of the evaluation (single process). ``--figs`` runs instead the
other points of Figs. 1–2 (SNR −10…5 dB at 45 steps, steps_max 50 at 0 dB) and −30 dB for HC (2 Phase)
and the combined scheme; ``--leave-one-out`` the combined scheme with one option off at the ablation
points.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Any

from effcomm.envs import GuideScoutConfig
from effcomm.evaluation import EvalResult, failure_probability

SCHEMES = [
    ("HC (MMSE)", "hc-mmse"),
    ("HC (2 Phase)", "hc-2phase"),
    ("search only", "hc-search:search=true,residual=false,xi_split=false"),
    ("residual only", "hc-search:search=false,residual=true,xi_split=false"),
    ("xi_split only", "hc-search:search=false,residual=false,xi_split=true"),
    ("HC (Search), all on", "hc-search"),
]
POINTS = [(-5.0, 45), (-2.5, 45), (0.0, 45), (0.0, 40), (0.0, 55)]
LOO_SCHEMES = [
    ("all on but search", "hc-search:search=false"),
    ("all on but residual", "hc-search:residual=false"),
    ("all on but xi_split", "hc-search:xi_split=false"),
]
FIG_SCHEMES = [("HC (2 Phase)", "hc-2phase"), ("HC (Search), all on", "hc-search")]
FIG_POINTS = [(-10.0, 45), (-7.5, 45), (2.5, 45), (5.0, 45), (0.0, 50), (-30.0, 45)]


def _row(label: str, spec: str, r: EvalResult) -> dict[str, Any]:
    return {
        "scheme": label, "spec": spec, "snr_db": r.snr_db, "steps_max": r.steps_max, "episodes": r.episodes,
        "seed": r.seed, "failures": r.failures, "p_fail": r.p_fail, "ci_lo": r.ci95[0], "ci_hi": r.ci95[1],
        "mean_power": r.mean_power, "max_power": r.max_power, "mean_steps": r.mean_steps,
        "seconds": round(r.seconds, 2),
    }


def _fmt(p: float) -> str:
    return "0" if p == 0 else f"{p:.2e}"


def markdown(rows: list[dict[str, Any]]) -> str:
    """One line per (scheme, point): p_fail [CI], failures/episodes, power, seconds."""
    out = ["| scheme | SNR (dB) | steps_max | failures / episodes | p_fail | Wilson 95 % CI | mean |m|² | "
           "max |m|² | seconds |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {r['scheme']} | {r['snr_db']:g} | {r['steps_max']} | {r['failures']} / {r['episodes']} | "
            f"{_fmt(float(r['p_fail']))} | [{_fmt(float(r['ci_lo']))}, {_fmt(float(r['ci_hi']))}] | "
            f"{float(r['mean_power']):.3f} | {float(r['max_power']):.3f} | {r['seconds']} |"
        )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--figs", action="store_true", help="the other points of Figs. 1-2 and -30 dB instead")
    ap.add_argument("--leave-one-out", action="store_true", help="the combined scheme with one option off")
    ap.add_argument("--csv", type=Path, default=None)
    ap.add_argument("--markdown", type=Path, default=None)
    args = ap.parse_args(argv)
    schemes, points = (FIG_SCHEMES, FIG_POINTS) if args.figs else (SCHEMES, POINTS)
    if args.leave_one_out:
        schemes = LOO_SCHEMES
    rows: list[dict[str, Any]] = []
    for snr, steps in points:
        cfg = GuideScoutConfig(snr_db=snr, steps_max=steps)
        for label, spec in schemes:
            r = failure_probability(spec, cfg, args.episodes, seed=args.seed, workers=args.workers)
            assert isinstance(r, EvalResult)
            rows.append(_row(label, spec, r))
            print(markdown([rows[-1]]).splitlines()[-1], flush=True)
            if args.csv is not None:  # written as it goes, so a cut-short run keeps what it made
                args.csv.parent.mkdir(parents=True, exist_ok=True)
                with args.csv.open("w", newline="") as f:
                    w = csv.DictWriter(f, fieldnames=list(rows[0]))
                    w.writeheader()
                    w.writerows(rows)
    text = markdown(rows)
    if args.markdown is not None:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(text)
    sys.stdout.write(text)


if __name__ == "__main__":
    main()
