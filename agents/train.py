"""R-MADDPG on the guide–scout game: ``effcomm train`` / ``python -m agents.train`` (the default learner).

The run itself is :class:`agents.frontend.Trainer`'s; this module is R-MADDPG's hooks
(:class:`RMADDPGTrainer`) and its warm start. A run writes ``<log-folder>/rmaddpg/<EnvId>_<N>/``
(``EnvId`` without the ``effcomm/`` prefix, ``N`` the next free run number) containing

* ``config.yml`` — env id, game config, resolved hyperparameters, seed, streams, the ``--timesteps``
  budget and how it was spent (``budget``), command line, commit, hardware, versions;
* ``tb_warm_start/`` — the warm start's TensorBoard events, one point per update: ``train/return`` (the
  batch's mean return), ``train/batch_p_fail``, ``train/batch_size``, ``train/learning_rate``,
  ``train/grad_norm`` (before clipping), ``train/skipped_updates`` (the spike guard's, ``skip_spikes``),
  ``train/episode_steps`` (unrolled steps charged so far), and at
  each of its evaluations ``eval/p_fail`` with ``eval/p_fail_ci_low`` / ``eval/p_fail_ci_high``, the other
  ``eval/…`` scalars and the ``eval/constellation`` and ``eval/rollout`` pictures;
  ``warm_start_evaluations.csv`` — the same evaluations as a table; with ``warm_start_keep: best``,
  ``warm_start_best.pt`` (the best-evaluated actors, while the run goes on; the model ends with them and
  ``config.yml`` says which under ``warm_start.kept``);
* ``tb_shac/`` and ``shac_evaluations.csv`` — the same for the SHAC phase (``shac`` hyperparameter,
  :mod:`agents.rmaddpg.shac`; after the warm start, before R-MADDPG's phase), whose evaluations play both
  the online and the Polyak-averaged actors (column ``actors``); ``shac_value.pt`` — its value nets, its
  options and the averaged actors (the model's actors are the deployed ones);
* ``tb_1/`` — the R-MADDPG phase's events: ``train/…`` losses and exploration σ, ``rollout/…`` episode
  reward and success rate, ``eval/…`` periodic batched evaluation (p_fail and its interval, median final
  distance, fraction reaching ξ, the pictures);
* ``evaluations.csv`` — the same evaluations as a table; ``best_model.zip`` / ``best_model.json``;
* ``checkpoints/rmaddpg_<steps>_steps.zip`` (SB3 ``CheckpointCallback``, written atomically);
* ``final_model.zip`` (or ``interrupted_model.zip`` after Ctrl-C), ``final_eval.json`` and ``scalars.csv``
  (all TensorBoard scalars).

``--timesteps N`` is the run's whole budget in environment steps: the warm start comes first, each update
charged ``batch_size x steps_max`` unrolled episode steps (:meth:`WarmStartOptions.episode_steps`); it runs
the leading updates that fit (the full schedule's first ones); SHAC comes next, each update charged
``batch_size x horizon`` steps, with what is left after the whole warm start; and R-MADDPG's phase gets
what is left after both whole phases, ``max(0, N - cost of all their updates)``. A budgeted run is thus
the start of the unbudgeted one. Without ``--timesteps`` the run is the hyperparameters' (the whole warm
start, the whole SHAC phase, then ``n_timesteps`` R-MADDPG steps). A run whose budget fits no update of
any phase keeps its networks' initialisation and skips the final evaluation.

The game's channel (``--channel``, ``--fading``, ``--no-csi``, ``--bits``, ``--pb``) is the config's,
recorded in ``config.yml`` under ``env``; the policy stores it too (its ``channel`` keyword, from the env),
and the warm start, SHAC and R-MADDPG's phase all train through that channel's differentiable layer. On a
binary channel (``bsc``, ``bec``) the TensorBoard pictures (the guide's constellation, one episode's frame)
are not drawn: its messages are signs, not points of the plane.

Training episodes come from stream ``seed + 1_000_000`` and the in-training evaluation set from stream
``seed + 2_000_000``, so neither overlaps the final evaluation's episodes (seed ``seed + 3_000_000``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from agents.callbacks import BatchedEvalCallback
from agents.frontend import (
    ALGOS,
    DEFAULT_ENV_ID,
    EARLIER_KEYS,
    EVAL_STREAM_OFFSET,
    HELDOUT_STREAM_OFFSET,
    NO_CONTEXT_ENV_ID,
    PROJECT_ROOT,
    TRAIN_STREAM_OFFSET,
    Trainer,
    add_arguments,
    env_name,
    export_scalars,
    learning_rate_schedule,
    main,
    next_run_dir,
    parse_value,
    provenance,
    read_hyperparams,
    relative_command,
    relative_path,
    run,
)

__all__ = [
    "ALGOS",
    "DEFAULT_ENV_ID",
    "EARLIER_KEYS",
    "EVAL_STREAM_OFFSET",
    "HELDOUT_STREAM_OFFSET",
    "NO_CONTEXT_ENV_ID",
    "PROJECT_ROOT",
    "TRAIN_STREAM_OFFSET",
    "RMADDPGTrainer",
    "add_arguments",
    "env_name",
    "export_scalars",
    "learning_rate_schedule",
    "main",
    "next_run_dir",
    "parse_value",
    "provenance",
    "relative_command",
    "relative_path",
    "run",
]

#: Seed offset of the warm start's own episode generator.
WARM_START_SEED_OFFSET = 4_000_000
# An interrupted warm start leaves its resumable state here, in the run folder (`--resume` continues it).
WARM_START_CHECKPOINT = "warm_start_checkpoint.pt"
#: With ``warm_start_keep: best``, the best-evaluated actors so far (removed once the run has kept them).
WARM_START_BEST = "warm_start_best.pt"
#: What a warm start leaves in the model (the ``warm_start_keep`` hyperparameter).
WARM_START_KEEP = ("final", "best")
#: The warm start's TensorBoard folder in the run folder (SB3's own run is ``tb_1``).
WARM_START_TB = "tb_warm_start"
#: Seed offset of SHAC's own episode generator (and of its value net's initialisation).
SHAC_SEED_OFFSET = 5_000_000
#: An interrupted SHAC phase leaves its resumable state here, in the run folder (`--resume` continues it).
SHAC_CHECKPOINT = "shac_checkpoint.pt"
#: SHAC's TensorBoard folder, evaluations and value nets in the run folder.
SHAC_TB = "tb_shac"
SHAC_EVALUATIONS = "shac_evaluations.csv"
SHAC_VALUE = "shac_value.pt"
HYPERPARAMS = Path(__file__).with_name("hyperparams") / "rmaddpg.yml"
#: Table I's R-MADDPG without the warm start (also what the RL Zoo route trains by default).
HYPERPARAMS_PAPER = Path(__file__).with_name("hyperparams") / "rmaddpg_paper.yml"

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
    "warm_start_keep",
}
#: Keys of the SHAC phase (``shac`` holds :class:`~agents.rmaddpg.shac.ShacOptions` fields), read by
#: ``effcomm train`` only: RL Zoo's route does not run SHAC, so they are not :data:`RUN_KEYS`.
SHAC_KEYS = {"shac", "shac_eval_every"}


def algo_keys() -> set[str]:
    """The hyperparameter keys passed to :class:`~agents.rmaddpg.RMADDPG`: its constructor's arguments,
    read from its signature (so a new option needs no second list)."""
    import inspect

    from agents.rmaddpg import RMADDPG

    return set(inspect.signature(RMADDPG.__init__).parameters) - NOT_HYPERPARAMS


def load_hyperparams(env_id: str, path: Path, overrides: list[str]) -> dict[str, Any]:
    """``default`` merged with the env id's section and the ``KEY=VALUE`` overrides.

    :param env_id: registered env id. :param path: YAML file. :param overrides: ``KEY=VALUE`` strings.
    :raises ValueError: unreadable file, unknown key, malformed override.
    """
    params = read_hyperparams(env_id, path, overrides)
    unknown = sorted(set(params) - algo_keys() - RUN_KEYS - SHAC_KEYS)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s): {', '.join(unknown)}")
    for key in ("learning_rate", "noise_decay", "noise_scale", "noise_min", "gamma", "tau"):
        if isinstance(params.get(key), str) and key != "learning_rate":
            params[key] = parse_value(params[key])
    return params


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
    # a warm start or a SHAC phase alone is a run too
    low = 0 if warm_start_options(params).total_updates > 0 or shac_options(params).updates > 0 else 1
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < low:
        raise ValueError(f"n_timesteps must be an integer >= {low}, got {steps!r}")
    for key in (
        "eval_freq",
        "checkpoint_freq",
        "final_eval_episodes",
        "warm_start_eval_every",
        "shac_eval_every",
    ):
        value = params.get(key) if key != "shac_eval_every" else params.get(key) or 0
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ValueError(f"{key} must be an integer >= 0, got {value!r}")
    learning_rate_schedule(params.get("learning_rate"))
    warm_start_keep(params)
    warm_start_options(params)
    shac_options(params)


def shac_options(params: dict[str, Any]) -> Any:
    """The :class:`~agents.rmaddpg.shac.ShacOptions` of the ``shac`` hyperparameter (absent: no SHAC).

    :param params: resolved hyperparameters. :raises ValueError: unknown field or bad value.
    """
    from agents.rmaddpg.shac import ShacOptions

    return ShacOptions.from_mapping(params.get("shac"))


def warm_start_keep(params: dict[str, Any]) -> str:
    """The ``warm_start_keep`` hyperparameter, one of :data:`WARM_START_KEEP` (absent: ``final``, the last
    update's actors). :param params: resolved hyperparameters. :raises ValueError: another value, or
    ``best`` without warm-start evaluations to choose from."""
    keep = params.get("warm_start_keep") or "final"
    if keep not in WARM_START_KEEP:
        raise ValueError(f"warm_start_keep must be one of {', '.join(WARM_START_KEEP)}, got {keep!r}")
    if keep == "best" and not params.get("warm_start_eval_every"):
        raise ValueError(
            "warm_start_keep: best needs warm_start_eval_every > 0 (the evaluations it chooses from)"
        )
    return str(keep)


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


def draws_pictures(config: Any) -> bool:
    """Whether the evaluations log the constellation and rollout pictures: not on a channel that sends
    bits (:attr:`~effcomm.channel.Channel.sends_bits`), whose messages are ``bits`` signs (the pictures
    draw complex symbols). :param config: the game."""
    from effcomm.channel import channel_class

    return not channel_class(getattr(config, "channel", "awgn")).sends_bits


def rmaddpg_eval_callback(config: Any, **kwargs: Any) -> BatchedEvalCallback:
    """The R-MADDPG phase's in-training evaluation, with the pictures where :func:`draws_pictures`.

    :param config: the game. :param kwargs: :class:`~agents.callbacks.BatchedEvalCallback`'s others.
    """
    kwargs.setdefault("images", draws_pictures(config))
    return BatchedEvalCallback(config, **kwargs)


class RMADDPGTrainer(Trainer):
    """R-MADDPG's hooks of :class:`~agents.frontend.Trainer`: its hyperparameters, the warm start before
    SB3's ``learn`` (and its share of ``--timesteps``), ``--init-from`` and the warm start's own
    ``--resume``. :param args: parsed options."""

    algo = "rmaddpg"
    hyperparams_file = HYPERPARAMS
    eval_callback = staticmethod(rmaddpg_eval_callback)
    final_eval_keys = ("episodes", "failures", "p_fail", "ci95")

    def __init__(self, args: argparse.Namespace) -> None:
        super().__init__(args)
        self.warm: Any = None  # WarmStartOptions
        self.warm_updates = 0  # the warm start's updates in this run (all, or those the budget fits)
        self.shac: Any = None  # ShacOptions
        self.shac_updates = 0  # SHAC's updates in this run (all, or those the budget fits)
        self.earlier_warm: Any = None  # a resumed SHAC phase: the interrupted leg's warm start record
        self.budget: dict[str, Any] | None = None
        self.source: Any = None  # --init-from's model

    @property
    def shac_resume(self) -> bool:
        """``--resume RUN/shac_checkpoint.pt``: an interrupted SHAC phase goes on (its warm start is done)."""
        return self.args.resume is not None and Path(self.args.resume).name == SHAC_CHECKPOINT

    @property
    def warm_resume(self) -> bool:
        """``--resume RUN/warm_start_checkpoint.pt``: an interrupted warm start goes on."""
        return (
            self.args.resume is not None and Path(self.args.resume).suffix == ".pt" and not self.shac_resume
        )

    @property
    def resumed(self) -> bool:
        return self.args.resume is not None and not self.warm_resume and not self.shac_resume

    def check_options(self) -> None:
        from agents.loading import load_rmaddpg

        args = self.args
        # --resume takes an SB3 checkpoint (.zip), an interrupted warm start (warm_start_checkpoint.pt) or
        # an interrupted SHAC phase (shac_checkpoint.pt)
        if self.shac_resume:
            from agents.rmaddpg.shac import load_checkpoint as load_shac_checkpoint

            if not Path(args.resume).is_file():
                raise ValueError(f"{args.resume}: checkpoint not found")
            load_shac_checkpoint(Path(args.resume))
        elif self.warm_resume:
            from agents.rmaddpg.warmstart import load_checkpoint

            if not Path(args.resume).is_file():
                raise ValueError(f"{args.resume}: checkpoint not found")
            load_checkpoint(Path(args.resume))  # a bad checkpoint is refused before anything is written
        elif args.resume is not None:
            load_rmaddpg(args.resume)
        if args.init_from is not None and args.resume is not None:
            raise ValueError("--init-from starts a new run from a model; --resume continues one: choose one")
        self.source = load_rmaddpg(args.init_from) if args.init_from is not None else None

    def load_hyperparams(self, env_id: str, path: Path, overrides: list[str]) -> dict[str, Any]:
        return load_hyperparams(env_id, path, overrides)

    def apply_budget(self, params: dict[str, Any], config: Any) -> None:
        """The warm start's leading updates that fit in ``--timesteps``, and R-MADDPG's phase the rest
        after the whole warm start (module docstring). :param params: changed in place. :param config:
        the game."""
        self.warm = warm_start_options(params)
        self.warm_updates = self.warm.total_updates
        self.shac = shac_options(params)
        self.shac_updates = self.shac.updates
        budget = self.args.timesteps
        if budget is None:
            return
        if budget < 1:
            raise ValueError(f"--timesteps must be >= 1, got {budget}")
        steps_max = int(config.steps_max)
        whole = self.warm.episode_steps(self.warm.total_updates, steps_max)
        self.warm_updates = self.warm.updates_within(budget, steps_max)
        self.shac_updates = self.shac.updates_within(budget - whole)
        whole_shac = self.shac.episode_steps(self.shac.updates)
        params["n_timesteps"] = max(budget - whole - whole_shac, 0)
        self.budget = {
            "timesteps": budget,
            "warm_start_updates": self.warm_updates,
            "warm_start_episode_steps": self.warm.episode_steps(self.warm_updates, steps_max),
            **(
                {
                    "shac_updates": self.shac_updates,
                    "shac_episode_steps": self.shac.episode_steps(self.shac_updates),
                }
                if self.shac.updates
                else {}
            ),
            "rmaddpg_timesteps": params["n_timesteps"],
        }

    def check_params(self, params: dict[str, Any]) -> None:
        validate_run(params)

    def build_model(self, config: Any, params: dict[str, Any]) -> Any:
        from agents.rmaddpg import RMADDPG
        from effcomm.envs.vec_env import GuideScoutVecEnv

        args = self.args
        keys = algo_keys()
        algo_kwargs = {k: v for k, v in params.items() if k in keys}
        algo_kwargs["learning_rate"] = learning_rate_schedule(params["learning_rate"])
        algo_kwargs["policy_kwargs"] = dict(algo_kwargs.get("policy_kwargs") or {})
        n_envs = int(params["n_envs"])
        env = self.env = GuideScoutVecEnv(
            config, n_envs=n_envs, seed=args.seed, stream_offset=TRAIN_STREAM_OFFSET
        )
        self.stream_start = 0
        if self.resumed:
            model = RMADDPG.load(args.resume, env=env, device=args.device)
            model.set_random_seed(args.seed)
            # Continue the training stream where the interrupted run was: every finished episode started a
            # new one, so n_envs + finished episodes have been handed out (the ones running are abandoned).
            self.stream_start = model._episode_num + n_envs
            env.start_at(self.stream_start)
            # The replay buffer is not saved with a checkpoint: refill it before updating again.
            model.learning_starts = model.num_timesteps + int(params["learning_starts"])
            self.resumed_steps = int(model.num_timesteps)
            return model
        # Constructing the model validates every hyperparameter before anything is written.
        model = RMADDPG(
            "MultiInputPolicy",
            env,
            seed=args.seed,
            verbose=max(args.verbose - 1, 0),
            device=args.device,
            **algo_kwargs,
        )
        if self.source is not None:
            init_networks(model, self.source, config, str(args.init_from))
        return model

    def resume_run_dir(self, checkpoint: Path, env_id: str) -> Path:
        if self.warm_resume or self.shac_resume:
            return checkpoint.parent  # the interrupted warm start's (or SHAC phase's) own folder
        return super().resume_run_dir(checkpoint, env_id)

    def check_run_dir(self, run_dir: Path) -> None:
        if not self.warm_resume and (run_dir / WARM_START_CHECKPOINT).exists():
            raise ValueError(
                f"{run_dir} holds an interrupted warm start: continue it with --resume "
                f"{run_dir / WARM_START_CHECKPOINT} or choose another --run-dir"
            )
        if self.shac_resume:  # the interrupted leg's warm start, before config.yml is rewritten
            self.earlier_warm = yaml_record(run_dir / "config.yml").get("warm_start")
        if not self.shac_resume and (run_dir / SHAC_CHECKPOINT).exists():
            raise ValueError(
                f"{run_dir} holds an interrupted SHAC phase: continue it with --resume "
                f"{run_dir / SHAC_CHECKPOINT} or choose another --run-dir"
            )

    def record_options(self) -> dict[str, Any]:
        init_from = self.args.init_from
        return {
            **super().record_options(),
            "init_from": relative_path(init_from) if init_from is not None else None,
            "budget": self.budget,
        }

    def train_stream_start(self) -> int:
        return self.stream_start

    def before_learn(
        self, config: Any, params: dict[str, Any], record: dict[str, Any], run_dir: Path
    ) -> None:
        """The warm start (its budgeted updates), then SHAC's, unless an SB3 checkpoint is resumed (a
        resumed SHAC phase skips the finished warm start)."""
        if self.resumed:
            return
        if not self.shac_resume:
            self.warm_start_phase(config, params, record, run_dir)
        if self.shac.updates == 0:
            return
        if self.shac_updates == 0:
            record["shac"] = {"updates": 0, "planned_updates": self.shac.updates}
            return
        if self.shac_resume and self.earlier_warm is not None:
            record["warm_start"] = self.earlier_warm  # the leg that was interrupted ran it
        record["shac"] = run_shac(
            self.model,
            config,
            self.shac,
            self.args,
            int(params["eval_episodes"]),
            int(params.get("shac_eval_every") or 0),
            run_dir,
            max_updates=self.shac_updates,
        )

    def warm_start_phase(
        self, config: Any, params: dict[str, Any], record: dict[str, Any], run_dir: Path
    ) -> None:
        """The warm start (its budgeted updates). :param config: the game. :param params: the
        hyperparameters. :param record: ``config.yml``. :param run_dir: the run folder."""
        if self.warm.total_updates == 0:
            return
        if self.warm_updates == 0:
            record["warm_start"] = {"updates": 0, "planned_updates": self.warm.total_updates}
            if self.args.verbose >= 1:
                cost = self.warm.episode_steps(1, int(config.steps_max))
                print(
                    f"warm start: none of its {self.warm.total_updates} updates fits in --timesteps "
                    f"{self.args.timesteps} (the first costs {cost} episode steps)",
                    flush=True,
                )
            return
        record["warm_start"] = run_warm_start(
            self.model,
            config,
            self.warm,
            self.args,
            int(params["eval_episodes"]),
            int(params["warm_start_eval_every"]),
            run_dir,
            max_updates=self.warm_updates,
            keep=warm_start_keep(params),
        )

    def counts(self) -> dict[str, Any]:
        return {"episodes_done": int(self.model._episode_num)}

    def run_made_no_update(self, record: dict[str, Any]) -> bool:
        warm = record.get("warm_start") or {}
        shac = record.get("shac") or {}
        return (
            self.model._n_updates == 0
            and not warm.get("updates")
            and not shac.get("updates")
            and self.source is None
        )

    def batched_policy(self, name: str) -> Any:
        from agents.loading import RMADDPGBatchedPolicy

        return RMADDPGBatchedPolicy(self.model.policy, name=f"{self.algo}:{name}")


def evaluation_row(policy: Any, config: Any, n_eval: int, stream: int, **lead: Any) -> dict[str, Any]:
    """One row of a training phase's evaluations CSV: ``lead``'s columns, then ``n_eval`` episodes of stream
    ``stream`` played by ``policy``'s actors (:func:`agents.loading.play_episodes`), ``ci95`` as
    ``ci95_low`` / ``ci95_high``, and the evaluation's seconds.

    :param policy: an R-MADDPG policy. :param config: the game. :param n_eval: episodes.
    :param stream: their stream. :param lead: the row's first columns (update count, wall time, …).
    """
    from agents.loading import RMADDPGBatchedPolicy, play_episodes

    start = time.perf_counter()
    result = play_episodes(RMADDPGBatchedPolicy(policy), config, n_eval, stream)
    return {
        **lead,
        **{k: v for k, v in result.to_dict().items() if k != "ci95"},
        "ci95_low": result.ci95[0],
        "ci95_high": result.ci95[1],
        "eval_seconds": round(time.perf_counter() - start, 2),
    }


def run_warm_start(
    model: Any,
    config: Any,
    options: Any,
    args: argparse.Namespace,
    n_eval: int,
    eval_every: int,
    run_dir: Path,
    max_updates: int | None = None,
    keep: str = "final",
) -> dict:
    """Warm-start the actors (:mod:`agents.rmaddpg.warmstart`), evaluating them every ``eval_every`` updates
    and at the end on the in-training evaluation set (stream ``seed + EVAL_STREAM_OFFSET``), one row each in
    ``warm_start_evaluations.csv``, and monitoring every update in TensorBoard (``tb_warm_start/``, one
    step per update: ``train/…`` and, at the evaluations, ``eval/…`` with the pictures).

    With ``keep="best"`` (early stopping) the model ends with the actors of the best of those evaluations
    (lowest P_fail, then lowest median final distance, then the earliest), kept in ``warm_start_best.pt``
    while the run goes on; the record's ``kept`` says which. The choice is made on the in-training
    evaluation set only, never on the final evaluation's held-out episodes nor on the figures' seed 0.
    A resumed warm start sets aside the rows made after its checkpoint (``…_abandoned.csv``), which it
    plays again, to the same rows, and first evaluates its checkpoint's update if a stop came between
    that checkpoint and its evaluation.

    :param model: the new model. :param config: the game. :param options: the warm start's options.
    :param args: the run's options. :param n_eval: evaluation episodes. :param eval_every: updates between
        evaluations (0: only at the end). :param run_dir: the run folder.
    :param max_updates: the budget's updates (None: all).
    :param keep: ``"final"`` (the last update's actors) or ``"best"`` (:data:`WARM_START_KEEP`).
    """
    from stable_baselines3.common.logger import configure

    from agents.callbacks import (
        EvalImages,
        append_csv_row,
        record_evaluation,
        record_pictures,
        set_aside_rows_after,
    )
    from agents.loading import RMADDPGBatchedPolicy
    from agents.rmaddpg.warmstart import load_checkpoint, warm_start

    csv_path = run_dir / "warm_start_evaluations.csv"
    checkpoint = Path(args.resume) if args.resume else run_dir / WARM_START_CHECKPOINT
    resumed = load_checkpoint(checkpoint) if checkpoint.is_file() else None
    if resumed is not None:
        set_aside_rows_after(csv_path, int(resumed["update"]), column="warm_updates")
    best = BestActors(run_dir / WARM_START_BEST) if keep == "best" else None
    total = options.total_updates if max_updates is None else min(max_updates, options.total_updates)
    steps_max = int(config.steps_max)
    logger = configure(str(run_dir / WARM_START_TB), ["tensorboard"])
    images = EvalImages(config, args.seed + EVAL_STREAM_OFFSET)

    def evaluate(update: int, summary: dict[str, Any]) -> dict[str, Any]:
        row = evaluation_row(
            model.policy,
            config,
            n_eval,
            args.seed + EVAL_STREAM_OFFSET,
            warm_updates=update,
            wall_seconds=summary.get("seconds"),
            batch_return=summary.get("return"),
        )
        append_csv_row(csv_path, row)
        if best is not None:
            best.consider(row, model.policy)
        record_evaluation(logger, row)
        if draws_pictures(config):
            record_pictures(
                logger, images, RMADDPGBatchedPolicy(model.policy), f"@ {update} warm-start updates"
            )
        logger.dump(update)
        model.policy.set_training_mode(True)
        if args.verbose >= 1:
            print(
                f"warm start eval @ {update}: p_fail {row['p_fail']:.4g} "
                f"[{row['ci95_low']:.3g}, {row['ci95_high']:.3g}]",
                flush=True,
            )
        return row

    def monitor(update: int, summary: dict[str, Any]) -> None:
        logger.record("train/return", summary["return"])
        logger.record("train/batch_p_fail", summary["p_fail_batch"])
        logger.record("train/batch_size", summary["batch_size"])
        logger.record("train/learning_rate", summary["learning_rate"])
        logger.record("train/grad_norm", summary["grad_norm"])
        logger.record("train/skipped_updates", summary["skipped"])
        logger.record("train/episode_steps", options.episode_steps(update, steps_max))
        logger.record("train/n_updates", update)
        if not (eval_every and update % eval_every == 0 and update < total) and update < total:
            logger.dump(update)  # else the evaluation's dump writes these too

    def log(update: int, summary: dict[str, Any]) -> None:
        if args.verbose >= 1:
            print(f"warm start {update}/{total}: {summary}", flush=True)
        if eval_every and update % eval_every == 0 and update < total:
            evaluate(update, summary)

    try:
        if resumed is not None and eval_every and int(resumed["update"]) % eval_every == 0:
            # a run stopped between its checkpoint and that update's evaluation: evaluate it now
            update = int(resumed["update"])
            if update not in evaluated_updates(csv_path):
                model.policy.guide_net.load_state_dict(resumed["guide"])
                model.policy.scout_net.load_state_dict(resumed["scout"])
                evaluate(update, {"seconds": resumed["seconds"], "return": resumed.get("return")})
        summary = warm_start(
            model.policy,
            config,
            options,
            seed=args.seed + WARM_START_SEED_OFFSET,
            log=log,
            log_every=eval_every or 50,
            checkpoint=checkpoint,
            max_updates=max_updates,
            on_update=monitor,
        )
        row = evaluate(total, summary)
    finally:
        images.close()
        logger.close()
    summary.update(eval_episodes=n_eval, eval_p_fail=row["p_fail"])
    if best is not None:
        summary["kept"] = best.restore(model.policy)
        if args.verbose >= 1:
            print(f"warm start: keeping the actors of update {summary['kept']['warm_updates']}", flush=True)
    return summary


class BestActors:
    """The best-evaluated actors of a warm start so far (``warm_start_keep: best``), on disk so that a
    resumed run keeps choosing among all its evaluations. :param path: the file (written atomically)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.row: dict[str, Any] | None = None
        if path.is_file():
            self.row = torch_load(path)["row"]

    @staticmethod
    def rank(row: dict[str, Any]) -> tuple[float, float, int]:
        """Lower is better: P_fail, then the median final distance, then the earlier update."""
        return (float(row["p_fail"]), float(row["median_final_distance"]), int(row["warm_updates"]))

    def consider(self, row: dict[str, Any], policy: Any) -> None:
        """Keep ``policy``'s actors if ``row`` (their evaluation) is the best so far."""
        import io

        import torch

        from effcomm.io import atomic_write_bytes

        if self.row is not None and self.rank(self.row) <= self.rank(row):
            return
        buffer = io.BytesIO()
        torch.save(
            {"row": row, "guide": policy.guide_net.state_dict(), "scout": policy.scout_net.state_dict()},
            buffer,
        )
        atomic_write_bytes(self.path, buffer.getvalue())
        self.row = row

    def restore(self, policy: Any) -> dict[str, Any]:
        """Load the kept actors into ``policy`` (online and target nets), remove the file, and say which
        evaluation they had (``warm_updates``, ``p_fail`` and its interval)."""
        assert self.row is not None, "no evaluation was made"
        state = torch_load(self.path)
        for net, target, key in (
            (policy.guide_net, policy.guide_target, "guide"),
            (policy.scout_net, policy.scout_target, "scout"),
        ):
            net.load_state_dict(state[key])
            target.load_state_dict(state[key])
        self.path.unlink()
        keys = ("warm_updates", "p_fail", "ci95_low", "ci95_high", "episodes")
        return {k: self.row[k] for k in keys} | {"selected_on": "the in-training evaluation set"}


def evaluated_updates(path: Path) -> set[int]:
    """The ``warm_updates`` of the rows of a ``warm_start_evaluations.csv`` (none if absent).
    :param path: the CSV."""
    import csv

    if not path.exists():
        return set()
    with path.open(newline="") as handle:
        return {int(row["warm_updates"]) for row in csv.DictReader(handle)}


def torch_load(path: Path) -> dict[str, Any]:
    """A small torch file of this module's own making (CPU tensors). :param path: the file."""
    import torch

    return torch.load(path, map_location="cpu", weights_only=True)


def yaml_record(path: Path) -> dict[str, Any]:
    """The mapping in a ``config.yml`` ({} if absent or unreadable). :param path: the file."""
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return {}
    return data if isinstance(data, dict) else {}


def run_shac(
    model: Any,
    config: Any,
    options: Any,
    args: argparse.Namespace,
    n_eval: int,
    eval_every: int,
    run_dir: Path,
    max_updates: int | None = None,
) -> dict:
    """Train the actors with SHAC (:mod:`agents.rmaddpg.shac`), evaluating the online and the averaged
    actors every ``eval_every`` updates and at the end on the in-training evaluation set (stream
    ``seed + EVAL_STREAM_OFFSET``), one row each in ``shac_evaluations.csv``, and monitoring every update
    in TensorBoard (``tb_shac/``: ``train/…`` and, at the evaluations, ``eval/…`` of the online actors and
    ``eval_averaged/p_fail``). The value nets end in ``shac_value.pt``.

    :param model: the model (its actors are trained). :param config: the game. :param options: SHAC's
        options. :param args: the run's options. :param n_eval: evaluation episodes. :param eval_every:
        updates between evaluations (0: only at the end). :param run_dir: the run folder.
    :param max_updates: the budget's updates (None: all).
    """
    from stable_baselines3.common.logger import configure

    from agents.callbacks import EvalImages, append_csv_row, record_evaluation, record_pictures
    from agents.loading import RMADDPGBatchedPolicy
    from agents.rmaddpg.shac import shac

    csv_path = run_dir / SHAC_EVALUATIONS
    total = options.updates if max_updates is None else min(max_updates, options.updates)
    logger = configure(str(run_dir / SHAC_TB), ["tensorboard"])
    images = EvalImages(config, args.seed + EVAL_STREAM_OFFSET)
    last: dict[str, Any] = {}

    def evaluate(update: int, summary: dict[str, Any], run: Any) -> None:
        for actors, policy in (("online", model.policy), ("averaged", run.averaged_copy())):
            row = evaluation_row(
                policy,
                config,
                n_eval,
                args.seed + EVAL_STREAM_OFFSET,
                shac_updates=update,
                actors=actors,
                wall_seconds=summary.get("seconds"),
                objective=summary.get("objective"),
                value_loss=summary.get("value_loss"),
            )
            append_csv_row(csv_path, row)
            last[actors] = row
            if actors == "online":
                record_evaluation(logger, row)
                if draws_pictures(config):
                    record_pictures(logger, images, RMADDPGBatchedPolicy(policy), f"@ {update} SHAC updates")
            else:
                logger.record("eval_averaged/p_fail", row["p_fail"])
            if args.verbose >= 1:
                print(
                    f"shac eval @ {update} ({actors}): p_fail {row['p_fail']:.4g} "
                    f"[{row['ci95_low']:.3g}, {row['ci95_high']:.3g}]",
                    flush=True,
                )
        logger.dump(update)
        model.policy.set_training_mode(True)

    def monitor(update: int, summary: dict[str, Any]) -> None:
        for key in ("objective", "window_reward", "p_fail_batch", "learning_rate", "grad_norm", "value_loss"):
            logger.record(f"train/{key}", summary[key])
        logger.record("train/target_mean", summary["target_mean"])
        logger.record("train/episode_steps", options.episode_steps(update))
        logger.record("train/n_updates", update)
        if not (eval_every and update % eval_every == 0) and update < total:
            logger.dump(update)  # else the evaluation's dump writes these too

    def log(update: int, summary: dict[str, Any], run: Any) -> None:
        if args.verbose >= 1:
            print(f"shac {update}/{total}: {summary}", flush=True)
        if (eval_every and update % eval_every == 0) or update == total:
            evaluate(update, summary, run)

    try:
        summary = shac(
            model.policy,
            config,
            options,
            seed=args.seed + SHAC_SEED_OFFSET,
            log=log,
            log_every=eval_every or 50,
            checkpoint=run_dir / SHAC_CHECKPOINT,  # a resumed phase's run folder is its checkpoint's
            max_updates=max_updates,
            on_update=monitor,
            value_path=run_dir / SHAC_VALUE,
        )
    finally:
        images.close()
        logger.close()
    summary.update(
        eval_episodes=n_eval,
        deployed=options.deploy,
        **{f"eval_p_fail_{actors}": row["p_fail"] for actors, row in last.items()},
    )
    return summary


def final_evaluation(model: Any, config: Any, episodes: int, args: argparse.Namespace, run_dir: Path) -> dict:
    """The final model on ``episodes`` held-out episodes (stream ``seed + HELDOUT_STREAM_OFFSET``, never the
    figures' seed 0), written to ``final_eval.json`` (:func:`agents.frontend.final_evaluation`).

    :param model: the trained model. :param config: the game. :param episodes: how many.
    :param args: the run's options. :param run_dir: the run folder.
    """
    from agents.frontend import final_evaluation as evaluate
    from agents.loading import RMADDPGBatchedPolicy

    model.policy.set_training_mode(False)
    policy = RMADDPGBatchedPolicy(model.policy, name="rmaddpg:final_model.zip")
    return evaluate(policy, config, episodes, args.seed, run_dir, RMADDPGTrainer.final_eval_keys)


if __name__ == "__main__":
    sys.exit(main())
