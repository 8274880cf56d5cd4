"""Held-out comparison of the zoo's models with HC (2 Phase): ``python -m agents.zoo_report``.

For every row of ``runs/zoo/index.csv`` (or the paths given), evaluate the model and HC (2 Phase) on the
*same* held-out episodes — stream ``seed + 3_000_000`` of the model's training seed, which no training,
selection or figure uses (the figures' test set is seed 0) — and say whether the model beats HC
significantly: the upper end of its 95 % Wilson interval below HC's P_fail on those episodes (issue 9's
criterion). Rows whose folder has a ``final_eval.json`` on the same stream reuse it (the training run
wrote it with the same evaluator); ``--recompute`` evaluates again. Prints one JSON object per model and
a Markdown table (``--markdown F`` writes it atomically).

A model selected on stream ``seed + 3_000_000`` (the earlier zoo snapshot's stage-2 selection did that)
must not be judged on it: ``--stream-offset`` picks another stream for such rows (the table says which).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from agents.train import HELDOUT_STREAM_OFFSET, PROJECT_ROOT
from effcomm.curves import ZooRow, read_zoo_index

INDEX = PROJECT_ROOT / "runs" / "zoo" / "index.csv"
#: Index ``algo`` → the learner's name in folder READMEs.
ALGO_TITLES = {"rmaddpg": "R-MADDPG", "recurrentppo": "RecurrentPPO (sb3-contrib)"}


def saved_result(model: Path, stream: int, episodes: int, config: Any) -> dict[str, Any] | None:
    """The final model's ``final_eval.json`` if it holds this very evaluation (same stream, episodes and
    point: a fixed SNR, steps_max, context), else None. A row that uses the model at another point than the
    one it was trained for is evaluated afresh, and so is every row of an SNR-conditioned model (its final
    evaluation drew the SNR per episode; a row is one fixed SNR).

    :param model: the checkpoint. :param stream: episode stream. :param episodes: episode count.
    :param config: the row's :class:`~effcomm.envs.config.GuideScoutConfig`.
    """
    saved = model.parent / "final_eval.json"
    if model.name != "final_model.zip" or not saved.is_file():
        return None
    data: dict[str, Any] = json.loads(saved.read_text())
    point = data.get("config") or {}
    same_point = (
        point.get("snr_db_range") is None  # an SNR-conditioned run's final evaluation draws the SNR
        and float(point.get("snr_db", float("nan"))) == float(config.snr_db)
        and int(point.get("steps_max", -1)) == int(config.steps_max)
        and bool(point.get("context")) == bool(config.context)
    )
    return data if same_point and data["seed"] == stream and data["episodes"] == episodes else None


def compare(row: ZooRow, episodes: int, offset: int, recompute: bool, workers: int) -> dict[str, Any]:
    """One model against HC (2 Phase) on the held-out episodes of its row.

    :param row: an index row (:func:`effcomm.curves.read_zoo_index`). :param episodes: held-out episodes.
    :param offset: stream offset. :param recompute: evaluate even where ``final_eval.json`` has the
        result. :param workers: processes.
    """
    from effcomm.envs.config import GuideScoutConfig
    from effcomm.evaluation import failure_probability

    model = Path(row.path)
    config = GuideScoutConfig(snr_db=row.snr_db, steps_max=row.steps_max, context=row.context)
    stream = row.seed + offset
    mine = None if recompute else saved_result(model, stream, episodes, config)
    if mine is None:
        mine = failure_probability(str(model), config, episodes, stream, workers=workers).to_dict()
    hc = failure_probability("hc-2phase", config, episodes, stream, workers=workers).to_dict()
    return {
        "path": row.listed,
        "algo": row.algo,
        "recipe": row.recipe,
        "kind": row.kind,
        "seed": row.seed,
        "snr_db": config.snr_db,
        "steps_max": config.steps_max,
        "context": config.context,
        "stream": stream,
        "episodes": episodes,
        "failures": mine["failures"],
        "p_fail": mine["p_fail"],
        "ci95": mine["ci95"],
        "hc_2phase_failures": hc["failures"],
        "hc_2phase_p_fail": hc["p_fail"],
        "beats_hc_2phase": mine["ci95"][1] < hc["p_fail"],
    }


def markdown(results: list[dict[str, Any]]) -> str:
    """The results as a Markdown table. :param results: outputs of :func:`compare`."""
    lines = [
        "| model | recipe | kind | seed | SNR (dB) | steps_max | held-out stream | P_fail (failures) "
        "| 95 % CI | HC (2 Phase) | beats HC |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lo, hi = r["ci95"]
        lines.append(
            f"| `{r['path']}` | {r.get('recipe', '')} | {r['kind']} | {r['seed']} | {r['snr_db']:g} | "
            f"{r['steps_max']} | {r['stream']} ({r['episodes']:,} ep.) | "
            f"{r['p_fail']:.2e} ({r['failures']}) | [{lo:.2e}, {hi:.2e}] | "
            f"{r['hc_2phase_p_fail']:.2e} ({r['hc_2phase_failures']}) | "
            f"{'yes' if r['beats_hc_2phase'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def earlier_legs(cfg: dict[str, Any]) -> list[str]:
    """README lines on the interrupted legs of a run resumed in its own folder (``earlier`` in its
    config.yml), oldest first; none for a run made in one go. :param cfg: the run's config.yml."""
    legs = cfg.get("earlier") or []
    if not legs:
        return []
    lines = [
        f"The run was made in {len(legs) + 1} legs; the command and time above are the last one's, which "
        f"went on from `{cfg.get('resume')}` (training stream from episode {cfg.get('train_stream_start')}, "
        "the replay buffer refilled first). Before it:",
        "",
    ]
    for leg in legs:
        lines.append(
            f"* started {leg.get('started')} at commit `{leg.get('commit')}`"
            + (" (uncommitted changes)" if leg.get("dirty") else "")
            + f", training stream from episode {leg.get('train_stream_start')}: "
            f"`OMP_NUM_THREADS=1 .venv/bin/{leg.get('command')}`"
        )
    return [*lines, ""]


def folder_readme(run_dir: Path, comparisons: list[dict[str, Any]] | None = None) -> str:
    """A zoo folder's README, written from its own files (config.yml, warm_start_evaluations.csv,
    evaluations.csv, final_eval.json) and, if given, the held-out comparisons with HC (2 Phase): one per
    index row of the model, i.e. per point it is used at (the point it was trained for first).

    :param run_dir: the run folder. :param comparisons: the folder's rows' outputs of :func:`compare`.
    """
    import yaml

    comparisons = comparisons or []
    cfg = yaml.safe_load((run_dir / "config.yml").read_text())
    env = cfg["env"]
    rel = run_dir.resolve().relative_to(PROJECT_ROOT)
    learner = ALGO_TITLES.get(str(cfg.get("algo")), str(cfg.get("algo")))
    recipes = sorted({str(c["recipe"]) for c in comparisons if c.get("recipe")})
    recipe = f", recipe `{recipes[0]}`" if len(recipes) == 1 else ""
    snr_range = env.get("snr_db_range")
    snr_text = (
        f"SNR {env['snr_db']:g} dB"
        if snr_range is None
        else f"SNR drawn per episode from [{snr_range[0]:g}, {snr_range[1]:g}) dB and observed"
    )
    lines = [
        f"# {learner}, {cfg['env_id']} ({snr_text}, steps_max {env['steps_max']}, "
        f"context {str(env['context']).lower()}), seed {cfg['seed']}{recipe}",
        "",
        "Made by the project's own command, from the project root (one torch thread):",
        "",
        "```bash",
        f"OMP_NUM_THREADS=1 .venv/bin/{cfg['command']}",
        "```",
        "",
        f"Code: commit `{cfg.get('commit')}`"
        + (
            f", with uncommitted changes in {', '.join(cfg.get('dirty_files') or [])}"
            if cfg.get("dirty")
            else ""
        )
        + f"; started {cfg.get('started')}, wall time {cfg.get('wall_seconds')} s "
        f"({cfg.get('threads')} thread(s), a shared 2-core VM).",
        "",
        *earlier_legs(cfg),
        "Files: `config.yml` (env, hyperparameters, seed and streams, versions), `final_model.zip` (the",
        "model at the end of training: `kind` `final` in `runs/zoo/index.csv`; no snapshot was picked),",
        "`final_eval.json` (the final model on held-out episodes, stream seed + 3·10⁶)"
        + (
            ", `warm_start_evaluations.csv` (the warm start's evaluations on stream seed + 2·10⁶)"
            if (run_dir / "warm_start_evaluations.csv").exists()
            else ""
        )
        + (", `evaluations.csv` (in-training evaluations)" if (run_dir / "evaluations.csv").exists() else "")
        + (
            ", `evaluations_abandoned.csv` (the evaluations of an interrupted leg after its last checkpoint)"
            if (run_dir / "evaluations_abandoned.csv").exists()
            else ""
        )
        + (", `scalars.csv` (every TensorBoard scalar)" if (run_dir / "scalars.csv").exists() else "")
        + (", `tb_1/` (TensorBoard events)" if (run_dir / "tb_1").is_dir() else "")
        + ".",
        "",
    ]
    # the point it was trained for (none for an SNR-conditioned model: its rows are in SNR order)
    trained = (float(env["snr_db"]), int(env["steps_max"])) if snr_range is None else None
    comparisons = sorted(
        comparisons, key=lambda c: ((c["snr_db"], c["steps_max"]) != trained, c["snr_db"], c["steps_max"])
    )
    if comparisons:
        paths = sorted({str(c["path"]) for c in comparisons})
        lines += [
            f"Held-out comparison (`python -m agents.zoo_report {' '.join(paths)}`), "
            f"{comparisons[0]['episodes']:,} episodes of stream {comparisons[0]['stream']} at each point "
            'it is listed at in the index (HC (2 Phase) on the same episodes; "beats" = the upper end of the '
            "model's 95 % interval below HC's P_fail):",
            "",
            "| SNR (dB) | steps_max | failures | P_fail | 95 % CI | HC (2 Phase), same episodes | beats HC |",
            "|---|---|---|---|---|---|---|",
        ]
        for c in comparisons:
            lo, hi = c["ci95"]
            where = " (trained here)" if (c["snr_db"], c["steps_max"]) == trained else ""
            lines.append(
                f"| {c['snr_db']:g}{where} | {c['steps_max']} | {c['failures']} | {c['p_fail']:.2e} | "
                f"[{lo:.2e}, {hi:.2e}] | {c['hc_2phase_p_fail']:.2e} ({c['hc_2phase_failures']}) | "
                f"**{'yes' if c['beats_hc_2phase'] else 'no'}** |"
            )
        lines.append("")
    lines += [
        f"Evaluate it: `effcomm eval --policy {rel}/final_model.zip --snr-db {env['snr_db']:g} "
        f"--steps-max {env['steps_max']} --episodes 100000 --seed {cfg['heldout_stream_seed']}`.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command line; bad input → one line, exit status 2."""
    parser = argparse.ArgumentParser(prog="agents.zoo_report", description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="*", help="only these index paths (default: every row)")
    parser.add_argument("--episodes", type=int, default=100_000)
    parser.add_argument("--stream-offset", type=int, default=HELDOUT_STREAM_OFFSET)
    parser.add_argument("--recompute", action="store_true")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--markdown", type=Path, default=None)
    parser.add_argument("--readmes", action="store_true", help="write each final model's folder README")
    args = parser.parse_args(argv)
    try:
        rows = read_zoo_index(INDEX, recipes=None, algos=None)
        if args.paths:
            unknown = sorted(set(args.paths) - {r.listed for r in rows})
            if unknown:
                raise ValueError(f"not in runs/zoo/index.csv: {', '.join(unknown)}")
            rows = [r for r in rows if r.listed in args.paths]
        if args.episodes < 1 or args.workers < 1:
            raise ValueError("--episodes and --workers must be >= 1")
        results = []
        for row in rows:
            result = compare(row, args.episodes, args.stream_offset, args.recompute, args.workers)
            print(json.dumps(result), flush=True)
            results.append(result)
        if args.readmes:
            from effcomm.io import atomic_write_text

            finals = sorted({r.listed for r in rows if r.kind == "final"})
            for path in finals:
                folder = (PROJECT_ROOT / path).parent
                mine = [r for r in results if r["path"] == path]
                atomic_write_text(folder / "README.md", folder_readme(folder, mine))
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    table = markdown(results)
    print(table)
    if args.markdown is not None:
        from effcomm.io import atomic_write_text

        atomic_write_text(args.markdown, table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
