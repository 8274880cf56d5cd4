"""Train R-MADDPG on the guide–scout game: ``effcomm train`` / ``python -m agents.train``.

A run writes ``<log-folder>/rmaddpg/<EnvId>_<N>/`` (``EnvId`` without the ``effcomm/`` prefix, ``N`` the
next free run number) containing

* ``config.yml`` — env id, game config, resolved hyperparameters, seed, command line, versions;
* ``tb/`` — TensorBoard events: ``train/…`` losses and exploration σ, ``rollout/…`` episode reward and
  success rate, ``eval/…`` periodic batched evaluation (p_fail, median final distance, fraction reaching ξ);
* ``evaluations.csv`` — the same evaluations as a table; ``best_model.zip`` / ``best_model.json``;
* ``checkpoints/rmaddpg_<steps>_steps.zip`` (SB3 ``CheckpointCallback``, written atomically);
* ``final_model.zip`` (or ``interrupted_model.zip`` after Ctrl-C) and ``scalars.csv`` (all TB scalars).

Training episodes come from stream ``seed + 1_000_000`` and the in-training evaluation set from stream
``seed + 2_000_000``, so neither overlaps the final evaluation's episodes (seed ``seed``, episodes 0…).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from effcomm.cli import add_config_arguments

TRAIN_STREAM_OFFSET = 1_000_000
EVAL_STREAM_OFFSET = 2_000_000
#: Stream of the held-out episodes on which a run's final model is evaluated (never the figures' seed 0).
HELDOUT_STREAM_OFFSET = 3_000_000
#: Seed offset of the warm start's own episode generator.
WARM_START_SEED_OFFSET = 4_000_000
# What a run resumed in its own folder keeps of each earlier leg's config.yml (under ``earlier``).
EARLIER_KEYS = ("started", "command", "commit", "dirty", "resume", "train_stream_start")
# An interrupted warm start leaves its resumable state here, in the run folder (`--resume` continues it).
WARM_START_CHECKPOINT = "warm_start_checkpoint.pt"
HYPERPARAMS = Path(__file__).with_name("hyperparams") / "rmaddpg.yml"
#: Table I's R-MADDPG without the warm start (also what the RL Zoo route trains by default).
HYPERPARAMS_PAPER = Path(__file__).with_name("hyperparams") / "rmaddpg_paper.yml"
DEFAULT_ENV_ID = "effcomm/GuideScout-v0"
#: ``--algo`` values: R-MADDPG (this module) and RecurrentPPO on the turn-taking face (agents.recurrentppo).
ALGOS = ("rmaddpg", "recurrentppo")
PROJECT_ROOT = Path(__file__).resolve().parents[1]

#: Arguments of :class:`~agents.rmaddpg.RMADDPG` that are not hyperparameters (the run sets them).
NOT_HYPERPARAMS = {
    "self",
    "policy",
    "env",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "stats_window_size",
    "tensorboard_log",
    "verbose",
    "seed",
    "device",
    "_init_setup_model",
}
#: Keys used by the training script itself (``warm_start`` holds :class:`WarmStartOptions` fields).
RUN_KEYS = {
    "n_timesteps",
    "n_envs",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "final_eval_episodes",
    "warm_start",
    "warm_start_eval_every",
}


def algo_keys() -> set[str]:
    """The hyperparameter keys passed to :class:`~agents.rmaddpg.RMADDPG`: its constructor's arguments,
    read from its signature (so a new option needs no second list)."""
    import inspect

    from agents.rmaddpg import RMADDPG

    return set(inspect.signature(RMADDPG.__init__).parameters) - NOT_HYPERPARAMS


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the training options to ``parser`` (used by ``effcomm train`` and ``python -m agents.train``).

    :param parser: the (sub)parser.
    """
    parser.add_argument("--algo", default="rmaddpg", help=f"learner: {' or '.join(ALGOS)} (default rmaddpg)")
    parser.add_argument("--env-id", default=None, help=f"registered env id (default {DEFAULT_ENV_ID})")
    add_config_arguments(parser, defaults=False)  # --snr-db, --steps-max, …, --no-context: GuideScoutConfig's
    parser.add_argument("--seed", type=int, default=0, help="seed of torch, numpy, episodes and noise")
    parser.add_argument("--timesteps", "-n", type=int, default=None, help="env steps (default: hyperparams)")
    parser.add_argument("--n-envs", type=int, default=None, help="parallel episodes (default: hyperparams)")
    parser.add_argument(
        "--hyperparams",
        "--params",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="override hyperparameters, e.g. noise_decay=3000 learning_rate=lin_1e-3_1e-4",
    )
    parser.add_argument(
        "--hyperparams-file", type=Path, default=None, help="zoo-style YAML file (default: the algo's)"
    )
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        help="continue from this checkpoint (.zip): its steps, episodes, schedules and training stream",
    )
    parser.add_argument(
        "--init-from",
        "--trained-agent",
        "-i",
        type=Path,
        default=None,
        help="fine-tune: start from this R-MADDPG checkpoint's networks (same world and architecture; "
        "another SNR or steps_max is the point), then train as configured (a fresh run: steps, "
        "optimizer and schedules start at 0)",
    )
    parser.add_argument("--log-folder", "-f", type=Path, default=Path("runs"), help="root of the run folders")
    parser.add_argument("--run-dir", type=Path, default=None, help="explicit run folder (no numbering)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--device", default="cpu", help="torch device: cpu (default), cuda, auto")
    parser.add_argument("--progress", "-P", action="store_true", help="show a progress bar")
    parser.add_argument("--verbose", "-v", type=int, default=1, help="0: quiet, 1: evaluations, 2: SB3 logs")
    return parser


def parse_value(text: str) -> Any:
    """A hyperparameter value from the command line (YAML syntax: ``3000``, ``1e-3``, ``[64, 64]``)."""
    value = yaml.safe_load(text)
    if isinstance(value, str):  # YAML reads 1e-3 as a string
        try:
            return float(value)
        except ValueError:
            return value
    return value


def load_hyperparams(env_id: str, path: Path, overrides: list[str]) -> dict[str, Any]:
    """``default`` merged with the env id's section and the ``KEY=VALUE`` overrides.

    :param env_id: registered env id. :param path: YAML file. :param overrides: ``KEY=VALUE`` strings.
    :raises ValueError: unreadable file, unknown key, malformed override.
    """
    try:
        table = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read hyperparameters {path}: {exc}") from None
    params: dict[str, Any] = dict(table.get("default", {}))
    params.update(table.get(env_id) or {})
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"hyperparameter override must be KEY=VALUE, got {item!r}")
        params[key.strip()] = parse_value(text)
    unknown = sorted(set(params) - algo_keys() - RUN_KEYS)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s): {', '.join(unknown)}")
    for key in ("learning_rate", "noise_decay", "noise_scale", "noise_min", "gamma", "tau"):
        if isinstance(params.get(key), str) and key != "learning_rate":
            params[key] = parse_value(params[key])
    return params


def learning_rate_schedule(value: Any) -> float | Any:
    """A float, or ``"lin_<start>_<end>"`` (linear from start to end over the run; ``end`` defaults to 0).

    :param value: the ``learning_rate`` hyperparameter.
    :raises ValueError: malformed or non-positive.
    """
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"learning_rate must be > 0, got {value!r}")
        return float(value)
    if isinstance(value, str) and value.startswith("lin_"):
        parts = value[4:].split("_")
        try:
            start = float(parts[0])
            end = float(parts[1]) if len(parts) > 1 else 0.0
        except (ValueError, IndexError):
            raise ValueError(f"learning_rate schedule must be lin_<start>[_<end>], got {value!r}") from None
        if not (start > 0 and end >= 0):
            raise ValueError(f"learning_rate schedule needs start > 0 and end >= 0, got {value!r}")

        def schedule(progress_remaining: float) -> float:
            return end + (start - end) * progress_remaining

        return schedule
    raise ValueError(f"learning_rate must be a positive number or lin_<start>_<end>, got {value!r}")


def validate_run(params: dict[str, Any]) -> None:
    """One-line ``ValueError`` for inconsistent settings of the run itself (the algorithm's own are
    checked once, by :meth:`RMADDPG.validate`, when the model is built — still before anything is written).

    :param params: resolved hyperparameters.
    """
    for key in ("n_envs", "eval_episodes"):
        value = params.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{key} must be an integer >= 1, got {value!r}")
    steps = params.get("n_timesteps")
    low = 0 if warm_start_options(params).total_updates > 0 else 1  # a warm start alone is a run too
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < low:
        raise ValueError(f"n_timesteps must be an integer >= {low}, got {steps!r}")
    for key in ("eval_freq", "checkpoint_freq", "final_eval_episodes", "warm_start_eval_every"):
        value = params.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{key} must be an integer >= 0, got {value!r}")
    learning_rate_schedule(params.get("learning_rate"))
    warm_start_options(params)


def warm_start_options(params: dict[str, Any]) -> Any:
    """The :class:`~agents.rmaddpg.warmstart.WarmStartOptions` of the ``warm_start`` hyperparameter.

    :param params: resolved hyperparameters. :raises ValueError: unknown field or bad value.
    """
    from agents.rmaddpg.warmstart import WarmStartOptions

    table = params.get("warm_start") or {}
    if not isinstance(table, dict):
        raise ValueError(f"warm_start must be a mapping of WarmStartOptions fields, got {table!r}")
    try:
        return WarmStartOptions(**table)
    except TypeError:
        known = ", ".join(WarmStartOptions.__dataclass_fields__)
        raise ValueError(f"unknown warm_start field in {sorted(table)}; known: {known}") from None


def relative_path(path: str | Path) -> str:
    """``path`` relative to the project root when it lies inside it (else as given). :param path: a path."""
    try:
        return str(Path(path).resolve().relative_to(PROJECT_ROOT))
    except ValueError:
        return str(path)


def relative_command(argv: list[str]) -> str:
    """The command line with the project root stripped from paths (committed configs carry no machine path).

    :param argv: ``sys.argv``.
    """
    root = str(PROJECT_ROOT) + "/"
    words = [Path(argv[0]).name if argv else "effcomm", *argv[1:]]
    if words[0] in ("train.py", "__main__.py"):
        words[0] = "python -m agents.train"
    return " ".join([words[0], *(shlex.quote(w.replace(root, "")) for w in words[1:])])


def provenance() -> dict[str, Any]:
    """The commit the run's code came from and whether the tree differed from it (``git``; None outside a
    checkout)."""
    import subprocess

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args], cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=10, check=True
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout

    head = git("rev-parse", "HEAD")
    commit = head.strip() if head is not None else None
    status = git("status", "--porcelain", "--untracked-files=no", "--", "effcomm", "agents", "pyproject.toml")
    dirty = None if status is None else [line[3:] for line in status.splitlines()]
    return {"commit": commit, "dirty": None if dirty is None else bool(dirty), "dirty_files": dirty or []}


def env_name(env_id: str) -> str:
    """``effcomm/GuideScout-v0`` → ``GuideScout-v0``."""
    return env_id.split("/", 1)[-1]


def next_run_dir(root: Path, env_id: str, algo: str = "rmaddpg") -> Path:
    """``root/<algo>/<EnvId>_<N>`` with ``N`` one more than the largest existing run number."""
    base = root / algo
    prefix = env_name(env_id) + "_"
    numbers = [
        int(p.name[len(prefix) :])
        for p in base.glob(prefix + "*")
        if p.is_dir() and p.name[len(prefix) :].isdigit()
    ]
    return base / f"{prefix}{max(numbers, default=0) + 1}"


def export_scalars(run_dir: Path, out: Path | None = None) -> Path | None:
    """Export every TensorBoard scalar under ``run_dir`` to a CSV (``tag,step,wall_time,value``).

    :param run_dir: the run folder. :param out: destination (default ``run_dir/scalars.csv``).
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from effcomm.io import atomic_write_text

    rows = ["tag,step,wall_time,value"]
    for events in sorted(run_dir.rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            for event in acc.Scalars(tag):
                rows.append(f"{tag},{event.step},{event.wall_time:.3f},{event.value:.9g}")
    if len(rows) == 1:
        return None
    out = out or run_dir / "scalars.csv"
    atomic_write_text(out, "\n".join(rows) + "\n")
    return out


def init_networks(model: Any, source: Any, config: Any, name: str) -> None:
    """Fine-tuning: copy every network of ``source`` (actors, critic and their targets) into ``model``.

    :param model: the new :class:`~agents.rmaddpg.RMADDPG`. :param source: the trained one.
    :param config: the new run's game. :param name: how to name ``source`` in errors.
    :raises ValueError: another world (H, W, k, context), another architecture, or another SNR input.
    """
    from agents.rmaddpg.rmaddpg import check_world

    check_world(source.policy, config, f"--init-from {name}")
    mine, theirs = model.policy.state_dict(), source.policy.state_dict()
    shapes = {k: tuple(v.shape) for k, v in mine.items()}
    if shapes != {k: tuple(v.shape) for k, v in theirs.items()}:
        raise ValueError(
            f"--init-from {name}: its networks differ from this run's (policy_kwargs net_arch, gru_size, "
            "observe_snr or critic inputs)"
        )
    model.policy.load_state_dict(theirs)


def run(args: argparse.Namespace) -> int:
    """Train as ``args`` says (see :func:`add_arguments`); return the exit status.

    :param args: parsed options.
    :raises ValueError: inconsistent configuration (refused before training starts).
    """
    algo = getattr(args, "algo", "rmaddpg")
    if algo not in ALGOS:
        raise ValueError(f"unknown --algo {algo!r}; choose one of {', '.join(ALGOS)}")
    if algo == "recurrentppo":
        if getattr(args, "init_from", None) is not None:
            raise ValueError("--init-from takes an R-MADDPG checkpoint (--algo rmaddpg)")
        from agents.recurrentppo.train import run as run_recurrentppo

        return run_recurrentppo(args)
    import numpy as np
    import stable_baselines3
    import torch

    from agents.callbacks import AtomicCheckpointCallback, BatchedEvalCallback, save_atomic
    from agents.loading import load_rmaddpg
    from agents.rmaddpg import RMADDPG
    from effcomm.envs.config import GuideScoutConfig
    from effcomm.envs.vec_env import GuideScoutVecEnv, config_for_env_id
    from effcomm.io import atomic_write_text

    no_context = args.context is False
    env_id = args.env_id or ("effcomm/GuideScoutNoContext-v0" if no_context else DEFAULT_ENV_ID)
    overrides: dict[str, Any] = {f: getattr(args, f) for f in GuideScoutConfig.__dataclass_fields__}
    config = config_for_env_id(env_id, **overrides)
    params = load_hyperparams(env_id, Path(args.hyperparams_file or HYPERPARAMS), list(args.hyperparams))
    if args.timesteps is not None:
        params["n_timesteps"] = args.timesteps
    if args.n_envs is not None:
        params["n_envs"] = args.n_envs
    validate_run(params)
    if args.threads < 1:
        raise ValueError(f"threads must be >= 1, got {args.threads}")
    # --resume takes an SB3 checkpoint (.zip) or an interrupted warm start (a run's warm_start_checkpoint.pt).
    warm_resume = args.resume is not None and Path(args.resume).suffix == ".pt"
    if warm_resume:
        from agents.rmaddpg.warmstart import load_checkpoint

        if not Path(args.resume).is_file():
            raise ValueError(f"{args.resume}: checkpoint not found")
        load_checkpoint(Path(args.resume))  # a bad checkpoint is refused before anything is written
    elif args.resume is not None:
        load_rmaddpg(args.resume)
    init_from = getattr(args, "init_from", None)
    if init_from is not None and args.resume is not None:
        raise ValueError("--init-from starts a new run from a model; --resume continues one: choose one")
    source = load_rmaddpg(init_from) if init_from is not None else None
    keys = algo_keys()
    algo_kwargs = {k: v for k, v in params.items() if k in keys}
    algo_kwargs["learning_rate"] = learning_rate_schedule(params["learning_rate"])
    algo_kwargs["policy_kwargs"] = dict(algo_kwargs.get("policy_kwargs") or {})
    n_envs = int(params["n_envs"])
    warm = warm_start_options(params)

    torch.set_num_threads(args.threads)
    env = GuideScoutVecEnv(config, n_envs=n_envs, seed=args.seed, stream_offset=TRAIN_STREAM_OFFSET)
    stream_start = 0
    if args.resume is not None and not warm_resume:
        model = RMADDPG.load(args.resume, env=env, device=args.device)
        model.set_random_seed(args.seed)
        # Continue the training stream where the interrupted run was: every finished episode started a
        # new one, so n_envs + finished episodes have been handed out (the ones running are abandoned).
        stream_start = model._episode_num + n_envs
        env.start_at(stream_start)
        # The replay buffer is not saved with a checkpoint: refill it before updating again.
        model.learning_starts = model.num_timesteps + int(params["learning_starts"])
    else:
        # Constructing the model validates every hyperparameter before anything is written.
        model = RMADDPG(
            "MultiInputPolicy",
            env,
            seed=args.seed,
            verbose=max(args.verbose - 1, 0),
            device=args.device,
            **algo_kwargs,
        )
        if source is not None:
            init_networks(model, source, config, str(init_from))

    if args.run_dir is not None:
        run_dir = Path(args.run_dir)
    elif warm_resume:
        run_dir = Path(args.resume).parent  # the interrupted warm start's own folder
    else:
        run_dir = next_run_dir(Path(args.log_folder), env_id)
    if not warm_resume and (run_dir / WARM_START_CHECKPOINT).exists():
        raise ValueError(
            f"{run_dir} holds an interrupted warm start: continue it with --resume "
            f"{run_dir / WARM_START_CHECKPOINT} or choose another --run-dir"
        )
    run_dir.mkdir(parents=True, exist_ok=True)
    model.tensorboard_log = str(run_dir)
    earlier: list[Any] = []
    if args.resume is not None and (run_dir / "config.yml").exists():  # resumed in its own folder
        from agents.callbacks import set_aside_rows_after

        before = yaml.safe_load((run_dir / "config.yml").read_text()) or {}
        earlier = [*before.pop("earlier", []), {k: before.get(k) for k in EARLIER_KEYS}]
        if not warm_resume:
            moved = set_aside_rows_after(run_dir / "evaluations.csv", model.num_timesteps)
            if moved:
                print(
                    f"{moved} evaluation(s) after the checkpoint's {model.num_timesteps} timesteps "
                    f"moved to evaluations_abandoned.csv",
                    file=sys.stderr,
                )
    record: dict[str, Any] = {
        "algo": "rmaddpg",
        "env_id": env_id,
        "env": config.to_dict(),
        "seed": args.seed,
        "hyperparams": params,
        "resume": relative_path(args.resume) if args.resume else None,
        "init_from": relative_path(init_from) if init_from is not None else None,
        "train_stream_seed": args.seed + TRAIN_STREAM_OFFSET,
        "train_stream_start": stream_start,
        "eval_stream_seed": args.seed + EVAL_STREAM_OFFSET,
        "heldout_stream_seed": args.seed + HELDOUT_STREAM_OFFSET,
        "command": relative_command(sys.argv),
        "threads": args.threads,
        "device": str(model.device),
        **provenance(),
        "versions": {
            "python": sys.version.split()[0],
            "torch": str(torch.__version__),
            "stable_baselines3": stable_baselines3.__version__,
            "numpy": np.__version__,
        },
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if earlier:
        record["earlier"] = earlier  # the interrupted legs of this run, oldest first
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))

    eval_freq = max(int(params["eval_freq"]) // n_envs, 1) if params["eval_freq"] else 0
    eval_cb = BatchedEvalCallback(
        config,
        n_episodes=int(params["eval_episodes"]),
        seed=args.seed + EVAL_STREAM_OFFSET,
        eval_freq=eval_freq,
        log_dir=run_dir,
        verbose=1 if args.verbose >= 1 else 0,
    )
    callbacks: list[Any] = [eval_cb]
    if params["checkpoint_freq"]:
        callbacks.append(
            AtomicCheckpointCallback(
                save_freq=max(int(params["checkpoint_freq"]) // n_envs, 1),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="rmaddpg",
            )
        )
    status = 0
    start = time.time()
    # --timesteps is the run's total: a resumed run trains what is left (SB3 counts learn() steps as extra).
    sb3_resume = args.resume is not None and not warm_resume
    remaining = int(params["n_timesteps"]) - (model.num_timesteps if sb3_resume else 0)
    try:
        if not sb3_resume and warm.total_updates > 0:
            record["warm_start"] = run_warm_start(
                model,
                config,
                warm,
                args,
                int(params["eval_episodes"]),
                int(params["warm_start_eval_every"]),
                run_dir,
            )
            atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))
        if remaining > 0:
            if args.progress:  # SB3's bar is tqdm.rich, which warns "rich is experimental/alpha" each run
                import warnings

                warnings.filterwarnings("ignore", message="rich is experimental")
            model.learn(
                total_timesteps=remaining,
                callback=callbacks,
                tb_log_name="tb",
                reset_num_timesteps=not sb3_resume,
                progress_bar=args.progress,
            )
        final = save_atomic(model, run_dir / "final_model.zip")
    except KeyboardInterrupt:
        final = save_atomic(model, run_dir / "interrupted_model.zip")
        print(f"interrupted: saved {final}", file=sys.stderr)
        status = 130
    elapsed = time.time() - start
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    record["wall_seconds"] = round(elapsed, 1)
    record["timesteps_done"] = int(model.num_timesteps)
    record["updates_done"] = int(model._n_updates)
    record["episodes_done"] = int(model._episode_num)
    record["best"] = eval_cb.best[0] if eval_cb.best else None
    if status == 0 and params.get("final_eval_episodes"):
        record["final_eval"] = final_evaluation(
            model, config, int(params["final_eval_episodes"]), args, run_dir
        )
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))
    try:
        export_scalars(run_dir)
    except Exception as exc:  # noqa: BLE001 - the export is a convenience
        print(f"warning: could not export scalars: {exc}", file=sys.stderr)
    if args.verbose >= 1:
        print(
            f"{final} after {model.num_timesteps} steps, {model._n_updates} updates, {elapsed:.0f}s; "
            f"best eval p_fail {record['best']}; final model {record.get('final_eval')}; folder {run_dir}",
            flush=True,
        )
    return status


def run_warm_start(
    model: Any,
    config: Any,
    options: Any,
    args: argparse.Namespace,
    n_eval: int,
    eval_every: int,
    run_dir: Path,
) -> dict:
    """Warm-start the actors (:mod:`agents.rmaddpg.warmstart`), evaluating them every ``eval_every`` updates
    and at the end on the in-training evaluation set (stream ``seed + EVAL_STREAM_OFFSET``), one row each in
    ``warm_start_evaluations.csv``.

    :param model: the new model. :param config: the game. :param options: the warm start's options.
    :param args: the run's options. :param n_eval: evaluation episodes. :param eval_every: updates between
        evaluations (0: only at the end). :param run_dir: the run folder.
    """
    from agents.callbacks import append_csv_row
    from agents.loading import RMADDPGBatchedPolicy, play_episodes
    from agents.rmaddpg.warmstart import warm_start

    csv_path = run_dir / "warm_start_evaluations.csv"

    def evaluate(update: int, summary: dict[str, Any]) -> dict[str, Any]:
        start = time.perf_counter()
        result = play_episodes(
            RMADDPGBatchedPolicy(model.policy), config, n_eval, args.seed + EVAL_STREAM_OFFSET
        )
        model.policy.set_training_mode(True)
        row = {
            "warm_updates": update,
            "wall_seconds": summary.get("seconds"),
            "batch_return": summary.get("return"),
            **{k: v for k, v in result.to_dict().items() if k != "ci95"},
            "ci95_low": result.ci95[0],
            "ci95_high": result.ci95[1],
            "eval_seconds": round(time.perf_counter() - start, 2),
        }
        append_csv_row(csv_path, row)
        if args.verbose >= 1:
            print(
                f"warm start eval @ {update}: p_fail {row['p_fail']:.4g} "
                f"[{row['ci95_low']:.3g}, {row['ci95_high']:.3g}]",
                flush=True,
            )
        return row

    def log(update: int, summary: dict[str, Any]) -> None:
        if args.verbose >= 1:
            print(f"warm start {update}/{options.total_updates}: {summary}", flush=True)
        if eval_every and update % eval_every == 0 and update < options.total_updates:
            evaluate(update, summary)

    summary = warm_start(
        model.policy,
        config,
        options,
        seed=args.seed + WARM_START_SEED_OFFSET,
        log=log,
        log_every=eval_every or 50,
        checkpoint=Path(args.resume) if args.resume else run_dir / WARM_START_CHECKPOINT,
    )
    row = evaluate(options.total_updates, summary)
    summary.update(eval_episodes=n_eval, eval_p_fail=row["p_fail"])
    return summary


def final_evaluation(model: Any, config: Any, episodes: int, args: argparse.Namespace, run_dir: Path) -> dict:
    """The final model on ``episodes`` held-out episodes (stream ``seed + HELDOUT_STREAM_OFFSET``, never the
    figures' seed 0), written to ``final_eval.json``.

    :param model: the trained model. :param config: the game. :param episodes: how many.
    :param args: the run's options. :param run_dir: the run folder.
    """
    import json

    from agents.loading import RMADDPGBatchedPolicy
    from effcomm.evaluation import failure_probability
    from effcomm.io import atomic_write_text

    model.policy.set_training_mode(False)
    result = failure_probability(
        RMADDPGBatchedPolicy(model.policy, name="rmaddpg:final_model.zip"),
        config,
        episodes,
        args.seed + HELDOUT_STREAM_OFFSET,
    )
    out = result.to_dict()
    atomic_write_text(run_dir / "final_eval.json", json.dumps(out, indent=2) + "\n")
    return {
        "episodes": out["episodes"],
        "failures": out["failures"],
        "p_fail": out["p_fail"],
        "ci95": out["ci95"],
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.train``; inconsistent options exit with status 2 and a one-line message."""
    parser = add_arguments(argparse.ArgumentParser(prog="agents.train", description=__doc__.split("\n")[0]))
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
