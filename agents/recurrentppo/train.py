"""``effcomm train --algo recurrentppo``: sb3-contrib's RecurrentPPO on the turn-taking face.

The options are ``effcomm train``'s (:func:`agents.train.add_arguments`); the hyperparameters come from
``agents/hyperparams/recurrentppo.yml`` (rl-zoo style: ``default`` merged with the env id's section and the
``--hyperparams KEY=VALUE`` overrides; keys are :class:`~sb3_contrib.RecurrentPPO`'s arguments and the
run's own, :data:`RUN_KEYS`). A run writes ``<log-folder>/recurrentppo/<EnvId>_<N>/`` (or ``--run-dir``):

* ``config.yml`` — env id, game, resolved hyperparameters, seed, streams, command relative to the project
  root, commit and dirty files (:func:`agents.train.provenance`), versions, and at the end the wall time,
  timesteps, updates and the final evaluation;
* ``tb/`` — TensorBoard events (SB3's ``rollout/…`` and ``train/…``, the batched evaluations ``eval/…``);
* ``evaluations.csv``, ``best_model.zip`` / ``best_model.json`` — every ``eval_freq`` timesteps the policy
  plays ``eval_episodes`` episodes of stream ``seed + 2_000_000`` decentrally through the evaluator
  (:class:`agents.callbacks.BatchedEvalCallback`);
* ``checkpoints/recurrentppo_<steps>_steps.zip``, ``final_model.zip`` (``interrupted_model.zip`` after
  Ctrl-C), all written atomically;
* ``final_eval.json`` — the final model on ``final_eval_episodes`` held-out episodes of stream
  ``seed + 3_000_000`` (never the figures' seed 0); ``scalars.csv`` — every TensorBoard scalar.

Training episodes come from stream ``seed + 1_000_000``. A timestep is one turn of one sub-env (a game
step is two). ``normalize_reward: true`` scales the rewards the learner sees by the running standard
deviation of the discounted return (SB3's ``VecNormalize``, observations untouched, so a checkpoint needs
no statistics to act); episode returns in TensorBoard and every evaluation are the game's own.

``--resume RUN/checkpoints/recurrentppo_<steps>_steps.zip`` (or ``RUN/interrupted_model.zip``) continues an
interrupted run in its own folder: every checkpoint has a sidecar ``<name>.resume.json``
(:func:`resume_state`) with the reward normalizer's statistics and the number of training episodes handed
out, so the resumed run continues the timestep count, the learning-rate schedule, the normalizer and the
training stream (after the episodes the interrupted run had started; the games running at the checkpoint
are abandoned, and their LSTM states with them). Give the same options as the interrupted run.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from agents.callbacks import AtomicCheckpointCallback, BatchedEvalCallback
from agents.train import (
    EVAL_STREAM_OFFSET,
    HELDOUT_STREAM_OFFSET,
    TRAIN_STREAM_OFFSET,
    learning_rate_schedule,
    parse_value,
)

ALGO = "recurrentppo"
HYPERPARAMS = Path(__file__).resolve().parents[1] / "hyperparams" / "recurrentppo.yml"
#: Arguments of :class:`~sb3_contrib.RecurrentPPO` that the run sets itself (not hyperparameters).
NOT_HYPERPARAMS = {
    "self",
    "policy",
    "env",
    "tensorboard_log",
    "verbose",
    "seed",
    "device",
    "_init_setup_model",
}
#: Keys used by the training script itself.
RUN_KEYS = {
    "n_timesteps",
    "n_envs",
    "normalize_reward",
    "eval_freq",
    "eval_episodes",
    "checkpoint_freq",
    "final_eval_episodes",
}
#: Range checks of hyperparameters: key → (kind, low, high, low is exclusive); kind "int" or "float";
#: ``None`` is accepted where the algorithm takes it (``clip_range_vf``, ``target_kl``).
CHECKS: dict[str, tuple[str, float, float, bool]] = {
    "n_steps": ("int", 2, math.inf, False),
    "batch_size": ("int", 2, math.inf, False),
    "n_epochs": ("int", 1, math.inf, False),
    "gamma": ("float", 0.0, 1.0, True),
    "gae_lambda": ("float", 0.0, 1.0, False),
    "clip_range": ("float", 0.0, math.inf, True),
    "clip_range_vf": ("float", 0.0, math.inf, True),
    "ent_coef": ("float", 0.0, math.inf, False),
    "vf_coef": ("float", 0.0, math.inf, False),
    "max_grad_norm": ("float", 0.0, math.inf, True),
    "target_kl": ("float", 0.0, math.inf, True),
    "n_envs": ("int", 1, math.inf, False),
    "n_timesteps": ("int", 1, math.inf, False),
    "eval_episodes": ("int", 1, math.inf, False),
    "eval_freq": ("int", 0, math.inf, False),
    "checkpoint_freq": ("int", 0, math.inf, False),
    "final_eval_episodes": ("int", 0, math.inf, False),
}
NULLABLE = {"clip_range_vf", "target_kl"}


def algo_keys() -> set[str]:
    """The hyperparameter keys passed to :class:`~sb3_contrib.RecurrentPPO` (read from its signature)."""
    from sb3_contrib import RecurrentPPO

    return set(inspect.signature(RecurrentPPO.__init__).parameters) - NOT_HYPERPARAMS


def load_hyperparams(env_id: str, path: Path, overrides: list[str]) -> dict[str, Any]:
    """``default`` merged with the env id's section and the ``KEY=VALUE`` overrides, checked.

    :param env_id: registered env id. :param path: YAML file. :param overrides: ``KEY=VALUE`` strings.
    :raises ValueError: unreadable file, unknown key, malformed override or value out of range.
    """
    try:
        table = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read hyperparameters {path}: {exc}") from None
    if not isinstance(table, dict):
        raise ValueError(f"hyperparameters {path} must be a mapping with a 'default' key")
    params: dict[str, Any] = dict(table.get("default") or {})
    params.update(table.get(env_id) or {})
    for item in overrides:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"hyperparameter override must be KEY=VALUE, got {item!r}")
        params[key.strip()] = parse_value(text)
    unknown = sorted(set(params) - algo_keys() - RUN_KEYS)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) for recurrentppo: {', '.join(unknown)}")
    validate(params)
    return params


def validate(params: dict[str, Any]) -> None:
    """One-line ``ValueError`` for a hyperparameter out of range (:data:`CHECKS`), a malformed
    ``learning_rate`` or ``policy_kwargs``, or an odd ``n_steps``.

    :param params: resolved hyperparameters.
    """
    for key, (kind, low, high, exclusive) in CHECKS.items():
        if key not in params or (key in NULLABLE and params[key] is None):
            continue
        value = params[key]
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if kind == "int" and not (isinstance(value, int) and number):
            raise ValueError(f"{key} must be an integer, got {value!r}")
        if not (number and math.isfinite(value)):
            raise ValueError(f"{key} must be a finite number, got {value!r}")
        if value < low or value > high or (exclusive and value == low):
            bound = (f"> {low:g}" if exclusive else f">= {low:g}") + (
                f" and <= {high:g}" if high < math.inf else ""
            )
            raise ValueError(f"{key} must be {bound}, got {value!r}")
    if params.get("n_steps", 2) % 2:
        raise ValueError(f"n_steps must be even (a game step is two turns), got {params['n_steps']!r}")
    learning_rate_schedule(params.get("learning_rate", 3e-4))
    if not isinstance(params.get("normalize_reward", False), bool):
        raise ValueError(f"normalize_reward must be true or false, got {params['normalize_reward']!r}")
    if not isinstance(params.get("policy_kwargs") or {}, dict):
        raise ValueError(f"policy_kwargs must be a mapping, got {params['policy_kwargs']!r}")


RESUME_SUFFIX = ".resume.json"


def resume_state(model: Any, env: Any) -> dict[str, Any]:
    """What a checkpoint needs beside the model zip to be resumed: the timesteps, the training episodes
    handed out (``env.next_episode``) and the reward normalizer's running statistics (if any).

    :param model: the RecurrentPPO model. :param env: the :class:`TurnTakingVecEnv` under the normalizer.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    state: dict[str, Any] = {"timesteps": int(model.num_timesteps), "episodes_started": int(env.next_episode)}
    wrapper = model.get_env()
    if isinstance(wrapper, VecNormalize):
        rms = wrapper.ret_rms
        state["ret_rms"] = {"mean": float(rms.mean), "var": float(rms.var), "count": float(rms.count)}
    return state


def save_resumable(model: Any, env: Any, path: Path) -> Path:
    """Save ``model`` at ``path`` and its :func:`resume_state` beside it (both atomically).

    :param model: the model. :param env: the turn-taking env. :param path: the ``.zip``.
    """
    from agents.callbacks import save_atomic
    from effcomm.io import atomic_write_json

    out = save_atomic(model, path)
    atomic_write_json(resume_path(out), resume_state(model, env))
    return out


def resume_path(checkpoint: Path) -> Path:
    """The sidecar of a checkpoint: ``name.zip`` → ``name.resume.json``. :param checkpoint: the zip."""
    return Path(checkpoint).with_suffix(RESUME_SUFFIX)


def read_resume(checkpoint: Path) -> dict[str, Any]:
    """A checkpoint's resume state, checked. :param checkpoint: the ``.zip``.

    :raises ValueError: missing checkpoint, not a RecurrentPPO checkpoint, or no readable sidecar.
    """
    from agents.recurrentppo.loading import load_recurrentppo

    load_recurrentppo(checkpoint)  # missing, truncated or foreign: one line
    side = resume_path(checkpoint)
    try:
        state = json.loads(side.read_text())
        int(state["timesteps"]), int(state["episodes_started"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(
            f"{checkpoint}: no resume state ({side.name}: {type(exc).__name__}); only checkpoints written "
            "by effcomm train --algo recurrentppo can be resumed"
        ) from None
    return dict(state)


def resume_run_dir(checkpoint: Path) -> Path:
    """The run folder of a checkpoint (``RUN/checkpoints/x.zip`` or ``RUN/x.zip`` → ``RUN``)."""
    parent = Path(checkpoint).parent
    return parent.parent if parent.name == "checkpoints" else parent


class ResumableCheckpointCallback(AtomicCheckpointCallback):
    """:class:`~agents.callbacks.AtomicCheckpointCallback` whose checkpoints get a resume sidecar
    (:func:`save_resumable`). :param env: the turn-taking env; the other arguments are SB3's."""

    def __init__(self, env: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.turn_env = env

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_resumable(self.model, self.turn_env, Path(self._checkpoint_path(extension="zip")))
        return True


class RecurrentPPOEvalCallback(BatchedEvalCallback):
    """:class:`~agents.callbacks.BatchedEvalCallback` playing the turn-taking policy's guide and scout."""

    def batched_policy(self, policy: Any) -> Any:
        """:param policy: the model's :class:`~agents.recurrentppo.policies.TurnLstmPolicy`."""
        from agents.recurrentppo.loading import RecurrentPPOBatchedPolicy

        return RecurrentPPOBatchedPolicy(policy)


def run(args: argparse.Namespace) -> int:
    """Train as ``args`` says (the options of :func:`agents.train.add_arguments`); return the exit status.

    :param args: parsed options.
    :raises ValueError: inconsistent configuration (refused before anything is written).
    """
    import numpy as np
    import sb3_contrib
    import stable_baselines3
    import torch
    from sb3_contrib import RecurrentPPO

    from agents.callbacks import save_atomic
    from agents.recurrentppo.env import TurnTakingVecEnv
    from agents.recurrentppo.policies import TurnLstmPolicy
    from agents.train import (
        DEFAULT_ENV_ID,
        export_scalars,
        next_run_dir,
        provenance,
        relative_command,
        relative_path,
    )
    from effcomm.envs.config import GuideScoutConfig
    from effcomm.envs.vec_env import config_for_env_id
    from effcomm.io import atomic_write_text

    resume = read_resume(Path(args.resume)) if args.resume is not None else None
    if args.threads < 1:
        raise ValueError(f"threads must be >= 1, got {args.threads}")
    no_context = args.context is False
    env_id = args.env_id or ("effcomm/GuideScoutNoContext-v0" if no_context else DEFAULT_ENV_ID)
    overrides: dict[str, Any] = {f: getattr(args, f) for f in GuideScoutConfig.__dataclass_fields__}
    config = config_for_env_id(env_id, **overrides)
    params = load_hyperparams(env_id, Path(args.hyperparams_file or HYPERPARAMS), list(args.hyperparams))
    if args.timesteps is not None:
        params["n_timesteps"] = args.timesteps
    if args.n_envs is not None:
        params["n_envs"] = args.n_envs
    validate(params)
    for key in ("n_timesteps", "n_envs", "eval_episodes"):
        if key not in params:
            raise ValueError(f"{key} must be given (hyperparameter file or option)")
    n_envs = int(params["n_envs"])
    keys = algo_keys()
    algo_kwargs = {k: v for k, v in params.items() if k in keys}
    algo_kwargs["learning_rate"] = learning_rate_schedule(params.get("learning_rate", 3e-4))
    algo_kwargs["policy_kwargs"] = {**(params.get("policy_kwargs") or {}), "k": config.k}

    if resume is not None and resume["timesteps"] >= int(params["n_timesteps"]):
        raise ValueError(
            f"{args.resume}: already at {resume['timesteps']} of n_timesteps {params['n_timesteps']}: "
            "nothing left to train"
        )
    torch.set_num_threads(args.threads)
    env = TurnTakingVecEnv(config, n_envs=n_envs, seed=args.seed, stream_offset=TRAIN_STREAM_OFFSET)
    train_env: Any = env
    if params.get(
        "normalize_reward"
    ):  # the learner's scaling (rl-zoo's `normalize`); rewards stay the game's
        from stable_baselines3.common.vec_env import VecNormalize

        train_env = VecNormalize(
            env, norm_obs=False, norm_reward=True, gamma=float(params.get("gamma", 0.99))
        )
    try:  # constructing the model checks the policy's arguments before anything is written
        model = RecurrentPPO(
            TurnLstmPolicy,
            train_env,
            seed=args.seed,
            verbose=max(args.verbose - 1, 0),
            device=args.device,
            **algo_kwargs,
        )
    except (TypeError, AssertionError, RuntimeError) as exc:
        raise ValueError(f"bad recurrentppo hyperparameters: {str(exc).splitlines()[0]}") from None
    if resume is not None:
        # the interrupted run's networks, optimizer, timesteps and schedule; its normalizer and stream
        model = RecurrentPPO.load(Path(args.resume), env=train_env, device=args.device)
        model.set_random_seed(args.seed)
        if "ret_rms" in resume and hasattr(train_env, "ret_rms"):
            rms = train_env.ret_rms
            saved = resume["ret_rms"]
            rms.mean, rms.var, rms.count = (np.float64(saved[k]) for k in ("mean", "var", "count"))
        env.start_at(int(resume["episodes_started"]))

    if args.run_dir is not None:
        run_dir = Path(args.run_dir)
    elif args.resume is not None:
        run_dir = resume_run_dir(Path(args.resume))
    else:
        run_dir = next_run_dir(Path(args.log_folder), env_id, ALGO)
    run_dir.mkdir(parents=True, exist_ok=True)
    model.tensorboard_log = str(run_dir)
    record: dict[str, Any] = {
        "algo": ALGO,
        "env_id": env_id,
        "env": config.to_dict(),
        "seed": args.seed,
        "hyperparams": params,
        "face": "agents.recurrentppo.env.TurnTakingVecEnv (a timestep is one turn; a game step is two)",
        "resume": relative_path(args.resume) if args.resume is not None else None,
        "resumed_at": int(resume["timesteps"]) if resume is not None else 0,
        "train_stream_seed": args.seed + TRAIN_STREAM_OFFSET,
        "train_stream_start": int(resume["episodes_started"]) if resume is not None else 0,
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
            "sb3_contrib": sb3_contrib.__version__,
            "numpy": np.__version__,
        },
        "started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))

    eval_freq = max(int(params.get("eval_freq", 0)) // n_envs, 1) if params.get("eval_freq") else 0
    eval_cb = RecurrentPPOEvalCallback(
        config,
        n_episodes=int(params["eval_episodes"]),
        seed=args.seed + EVAL_STREAM_OFFSET,
        eval_freq=eval_freq,
        log_dir=run_dir,
        verbose=1 if args.verbose >= 1 else 0,
    )
    callbacks: list[Any] = [eval_cb]
    if params.get("checkpoint_freq"):
        callbacks.append(
            ResumableCheckpointCallback(
                env,
                save_freq=max(int(params["checkpoint_freq"]) // n_envs, 1),
                save_path=str(run_dir / "checkpoints"),
                name_prefix=ALGO,
            )
        )
    status = 0
    start, cpu_start = time.time(), time.process_time()
    try:
        if args.progress:  # SB3's bar is tqdm.rich, which warns "rich is experimental/alpha" each run
            import warnings

            warnings.filterwarnings("ignore", message="rich is experimental")
        # n_timesteps is the run's total: a resumed run trains what is left (its schedule continues)
        model.learn(
            total_timesteps=int(params["n_timesteps"]) - (int(resume["timesteps"]) if resume else 0),
            callback=callbacks,
            tb_log_name="tb",
            reset_num_timesteps=resume is None,
            progress_bar=args.progress,
        )
        final = save_atomic(model, run_dir / "final_model.zip")
    except KeyboardInterrupt:
        final = save_resumable(model, env, run_dir / "interrupted_model.zip")
        print(f"interrupted: saved {final}", file=sys.stderr)
        status = 130
    elapsed, cpu = time.time() - start, time.process_time() - cpu_start
    record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    record["wall_seconds"] = round(elapsed, 1)
    record["timesteps_done"] = int(model.num_timesteps)
    record["timesteps_per_second"] = round(model.num_timesteps / max(elapsed, 1e-9), 1)
    # CPU time of this process (training and in-training evaluations): the rate one free core would give
    record["cpu_seconds"] = round(cpu, 1)
    record["timesteps_per_cpu_second"] = round(model.num_timesteps / max(cpu, 1e-9), 1)
    record["updates_done"] = int(model._n_updates)
    record["episodes_started"] = int(env.next_episode)
    record["best"] = eval_cb.best[0] if eval_cb.best else None
    if status == 0 and params.get("final_eval_episodes"):
        record["final_eval"] = final_evaluation(
            model, config, int(params["final_eval_episodes"]), args.seed, run_dir
        )
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))
    try:
        export_scalars(run_dir)
    except Exception as exc:  # noqa: BLE001 - the export is a convenience
        print(f"warning: could not export scalars: {exc}", file=sys.stderr)
    if args.verbose >= 1:
        print(
            f"{final} after {model.num_timesteps} timesteps, {model._n_updates} updates, {elapsed:.0f}s "
            f"({record['timesteps_per_second']} timesteps/s); best eval p_fail {record['best']}; "
            f"final model {record.get('final_eval')}; folder {run_dir}",
            flush=True,
        )
    return status


def final_evaluation(model: Any, config: Any, episodes: int, seed: int, run_dir: Path) -> dict[str, Any]:
    """The final model on ``episodes`` held-out episodes (stream ``seed + HELDOUT_STREAM_OFFSET``, never
    the figures' seed 0), played decentrally by the evaluator; written to ``final_eval.json``.

    :param model: the trained model. :param config: the game. :param episodes: how many.
    :param seed: the run's seed. :param run_dir: the run folder.
    """
    from agents.recurrentppo.loading import RecurrentPPOBatchedPolicy
    from effcomm.evaluation import failure_probability
    from effcomm.io import atomic_write_text

    model.policy.set_training_mode(False)
    policy = RecurrentPPOBatchedPolicy(model.policy, name="recurrentppo:final_model.zip")
    out = failure_probability(policy, config, episodes, seed + HELDOUT_STREAM_OFFSET).to_dict()
    atomic_write_text(run_dir / "final_eval.json", json.dumps(out, indent=2) + "\n")
    return {key: out[key] for key in ("episodes", "failures", "p_fail", "ci95", "seconds")}
