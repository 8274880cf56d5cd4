"""DAgger (Ross, Gordon and Bagnell, 2011) for the two R-MADDPG actors from a heuristic teacher.

The learned guide π_θ1 and scout π_θ2 (Table I: Linear 64 → Linear 64 → GRUCell 64 → tanh head) are
trained here by imitation instead of by the critic's gradient (Eqs. 12–13) or by the unrolled game's
return (:mod:`agents.rmaddpg.warmstart`): it measures whether the actors can *represent* a given
hand-designed scheme, e.g. the decentralized HC (Search) (``hc-search``), when they are shown its actions
on the states their own play reaches.

One iteration ``i`` of :func:`dagger`:

1. **Collect.** Play episodes with :func:`effcomm.runner.run_episodes` and a :class:`MixingPolicy`: at each
   step it asks *both* the teacher and the student (the current actors,
   :class:`agents.loading.RMADDPGBatchedPolicy`) for the guide's message and for the scout's action, records
   the student's inputs and the teacher's outputs as labels, and executes the teacher's output with
   probability β_i = ``beta0 · beta_decay**i``. The coin is thrown once per episode: for both agents
   together (``mixing="episode"``, the default: an episode is the teacher's or the student's, so the
   teacher's scout labels always decode messages of the kind they were sent with when the teacher plays)
   or for each agent on its own (``mixing="agent"``). Both the teacher and the student are called on every
   step with the same observations, so both keep their memories (b₁, b₂ or a heuristic's beliefs) in step
   with the executed game, and both drop the same rows when episodes end (``keep``).
2. **Aggregate.** The iteration's episodes join the data set; only the last ``max_episodes`` are kept.
3. **Train.** ``updates`` Adam steps of supervised regression of both actors on the aggregated data, by
   back-propagation through time over whole episodes (padded to the longest episode of the batch and
   masked): the loss is the mean squared error, over the valid steps and the two components, between the
   guide's message (Re m, Im m) (after its map into the unit disk) and the teacher's message projected
   onto the unit disk, plus the same between the scout's tanh output ``a/k`` and the teacher's step
   ``clip(a/k, −1, 1)``. The scout is fed the recorded m̂ (the executed message through the game's
   channel), its own position and ξ, never g; the guide is fed (p, g), as in play.

The imitation loss of the current actors is also measured on each iteration's fresh episodes before they
are trained on (``loss_fresh``: the loss on the states the current mixture reaches, which no update has
seen), and the actors' own failure rate can be measured after every iteration by the ``evaluate`` hook.

Streams: iteration ``i`` plays episodes ``i·E′ … i·E′ + E − 1`` (E = ``episodes``, E′ = E rounded up to
whole blocks of :data:`effcomm.envs.streams.BLOCK`) of stream ``seed + DAGGER_STREAM_OFFSET``, apart from
the training (``seed + 1e6``), in-training evaluation (``seed + 2e6``) and held-out (``seed + 3e6``) streams
of :mod:`agents.frontend`, and from the figures' seed 0. The coins and the batches come from
``numpy.random.default_rng(seed)``.

Scope: the AWGN channel at a fixed SNR (a binary or fading channel, or an SNR-conditioned policy or config,
is refused in one line).

Run from the command line (:func:`main`)::

    python -m agents.rmaddpg.dagger --run-dir runs/dagger/GuideScout-v0_1 --snr-db -10 --steps-max 45 --seed 1

writes ``final_model.zip`` (``effcomm eval --policy RUN/final_model.zip`` reads it), ``config.yml`` (the
game, the seed, the options, the summary) and ``dagger_evaluations.csv`` (one row per iteration) there.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from agents.rmaddpg.policies import RMADDPGPolicy
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.envs.streams import BLOCK
from effcomm.policies import BatchedPolicy, make_policy
from effcomm.runner import run_episodes

__all__ = [
    "DAGGER_STREAM_OFFSET",
    "DAggerOptions",
    "Dataset",
    "MixingPolicy",
    "collect",
    "dagger",
    "imitation_loss",
    "main",
]

#: Stream offset of DAgger's episodes (``seed + 6_000_000``; see the module docstring).
DAGGER_STREAM_OFFSET = 6_000_000

#: Columns of the recorded inputs: guide (p_x, p_y, g_x, g_y), then scout (Re m̂, Im m̂, ξ) (p is shared).
INPUTS = ("px", "py", "gx", "gy", "mhat_re", "mhat_im", "xi")
#: Columns of the labels: the teacher's message (Re m, Im m) and its step a/k.
LABELS = ("m_re", "m_im", "ax", "ay")

MIXINGS = ("episode", "agent")


@dataclass(frozen=True)
class DAggerOptions:
    """Settings of :func:`dagger`.

    :param teacher: the teacher's policy spec (:func:`effcomm.policies.make_policy`), e.g. ``hc-search``
        (decentralized, the default) or ``hc-search:info=shared`` (a privileged teacher; the student still
        sees only its own observations).
    :param iterations: DAgger iterations (collect, aggregate, train).
    :param episodes: episodes collected per iteration.
    :param beta0: β of the first iteration: the probability that an episode executes the teacher.
    :param beta_decay: β_i = ``beta0 · beta_decay**i``.
    :param mixing: ``"episode"`` (one coin per episode for both agents) or ``"agent"`` (one per agent).
    :param updates: gradient steps per iteration.
    :param batch_size: episodes per gradient step.
    :param learning_rate: Adam's step size for both actors at the first update.
    :param final_learning_rate: the step size decays linearly to this over all the updates.
    :param max_grad_norm: gradient-norm clipping.
    :param max_episodes: the data set keeps the last this many episodes.
    """

    teacher: str = "hc-search"
    iterations: int = 10
    episodes: int = 4096
    beta0: float = 1.0
    beta_decay: float = 0.5
    mixing: str = "episode"
    updates: int = 300
    batch_size: int = 256
    learning_rate: float = 1e-3
    final_learning_rate: float = 1e-4
    max_grad_norm: float = 1.0
    max_episodes: int = 65536

    def __post_init__(self) -> None:
        if not isinstance(self.teacher, str) or not self.teacher.strip():
            raise ValueError(f"dagger teacher must be a policy spec, got {self.teacher!r}")
        for name, low in (
            ("iterations", 1),
            ("episodes", 1),
            ("updates", 0),
            ("batch_size", 1),
            ("max_episodes", 1),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"dagger {name} must be an integer >= {low}, got {value!r}")
        for name in ("beta0", "beta_decay"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (isinstance(value, int | float) and 0.0 <= value <= 1.0):
                raise ValueError(f"dagger {name} must be within [0, 1], got {value!r}")
        for name in ("learning_rate", "max_grad_norm"):
            value = getattr(self, name)
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise ValueError(f"dagger {name} must be a finite number > 0, got {value!r}")
        lr_end = self.final_learning_rate
        if isinstance(lr_end, bool) or not (
            isinstance(lr_end, int | float) and 0 <= lr_end <= self.learning_rate
        ):
            raise ValueError(f"dagger final_learning_rate must be within [0, learning_rate], got {lr_end!r}")
        if self.mixing not in MIXINGS:
            raise ValueError(f"dagger mixing must be one of {', '.join(MIXINGS)}, got {self.mixing!r}")

    def beta(self, iteration: int) -> float:
        """β_i, the probability that an episode of iteration ``iteration`` (0-based) executes the teacher."""
        return float(self.beta0 * self.beta_decay**iteration)

    def learning_rate_at(self, update: int) -> float:
        """The step size of update ``update`` (0-based over all iterations): linear from
        ``learning_rate`` to ``final_learning_rate``."""
        frac = update / max(self.iterations * self.updates - 1, 1)
        return float(self.learning_rate + frac * (self.final_learning_rate - self.learning_rate))

    def stream_start(self, iteration: int) -> int:
        """The first episode index of iteration ``iteration`` in DAgger's stream (whole blocks apart)."""
        return iteration * BLOCK * math.ceil(self.episodes / BLOCK)


def check_supported(config: GuideScoutConfig, policy: RMADDPGPolicy | None = None) -> None:
    """One-line ``ValueError`` for what DAgger does not handle: a channel other than AWGN, a config that
    draws the SNR per episode, an SNR-conditioned policy."""
    if config.channel != "awgn" or (policy is not None and policy.channel_spec["name"] != "awgn"):
        raise ValueError("dagger trains AWGN policies only (the channel is not awgn)")
    if config.snr_db_range is not None or config.observe_snr:
        raise ValueError("dagger trains at one fixed SNR: the config draws or shows the SNR per episode")
    if policy is not None and policy.observe_snr:
        raise ValueError("dagger does not train SNR-conditioned policies (use a fixed-SNR environment)")


# -- 1. Collection: the mixing policy -----------------------------------------------------------------


def scout_steps(a: np.ndarray | tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """A scout's actions as one ``(n, 2)`` float array (a policy may return per-axis ``(a_x, a_y)``)."""
    if isinstance(a, tuple):
        return np.stack([np.asarray(c, dtype=np.float64) for c in a], axis=1)
    return np.asarray(a, dtype=np.float64)


class MixingPolicy:
    """Plays a teacher and a student side by side, executes one of them per episode and agent, and
    records the student's inputs with the teacher's outputs as labels (see the module docstring).

    :param teacher: the teacher's batched policy. :param student: the student's batched policy.
    :param guide_teacher: ``(E,)`` True where episode ``e``'s guide executes the teacher's message.
    :param scout_teacher: ``(E,)`` the same for the scout's step.
    :param steps_max: the game's horizon (the recorded arrays' time axis).
    """

    def __init__(
        self,
        teacher: BatchedPolicy,
        student: BatchedPolicy,
        guide_teacher: np.ndarray,
        scout_teacher: np.ndarray,
        steps_max: int,
    ) -> None:
        self.name = f"dagger({teacher.name}, {student.name})"
        self.teacher, self.student = teacher, student
        self.guide_teacher = np.asarray(guide_teacher, dtype=bool)
        self.scout_teacher = np.asarray(scout_teacher, dtype=bool)
        n = self.guide_teacher.shape[0]
        self.inputs = np.zeros((n, steps_max, len(INPUTS)), dtype=np.float32)
        self.labels = np.zeros((n, steps_max, len(LABELS)), dtype=np.float32)
        self._ids = np.arange(n)
        self._t = 0
        self._k = 1.0

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Start ``n`` episodes (rows 0 … n−1 are episodes 0 … n−1 of the coins) in both policies."""
        if n != self.guide_teacher.shape[0]:
            raise ValueError(
                f"the mixing policy was made for {self.guide_teacher.shape[0]} episodes, not {n}"
            )
        self.teacher.reset(n, config)
        self.student.reset(n, config)
        self._ids, self._t, self._k = np.arange(n), 0, float(config.k)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """Both guides' messages; records (p, g) and the teacher's message (projected onto the unit disk)."""
        m_teacher = np.asarray(self.teacher.guide(obs), dtype=np.complex128)
        m_student = np.asarray(self.student.guide(obs), dtype=np.complex128)
        mod = np.abs(m_teacher)
        label = np.where(mod > 1.0, m_teacher / np.maximum(mod, 1e-300), m_teacher)
        rows, t = self._ids, self._t
        self.inputs[rows, t, 0:4] = np.stack([obs.px, obs.py, obs.gx, obs.gy], axis=1)
        self.labels[rows, t, 0], self.labels[rows, t, 1] = label.real, label.imag
        return np.where(self.guide_teacher[rows], m_teacher, m_student)

    def scout(self, obs: ScoutObservation) -> np.ndarray:
        """Both scouts' steps; records (m̂, ξ) and the teacher's step ``clip(a/k, −1, 1)``."""
        a_teacher = scout_steps(self.teacher.scout(obs))
        a_student = scout_steps(self.student.scout(obs))
        rows, t = self._ids, self._t
        mhat = np.asarray(obs.mhat, dtype=np.complex128)
        self.inputs[rows, t, 4:7] = np.stack([mhat.real, mhat.imag, np.asarray(obs.xi, float)], axis=1)
        self.labels[rows, t, 2:4] = np.clip(a_teacher / self._k, -1.0, 1.0)
        self._t += 1
        return np.where(self.scout_teacher[rows, None], a_teacher, a_student)

    def mark_finished(self, mask: np.ndarray) -> None:
        """Passed on to whichever of the two policies uses it (rows that ended, not yet dropped)."""
        for policy in (self.teacher, self.student):
            hook = getattr(policy, "mark_finished", None)
            if hook is not None:
                hook(mask)

    def keep(self, mask: np.ndarray) -> None:
        """Drop the rows of episodes that ended, in both policies and in the row → episode map."""
        self.teacher.keep(mask)
        self.student.keep(mask)
        self._ids = self._ids[mask]


@dataclass
class Dataset:
    """Recorded episodes: inputs ``(N, T, 7)`` (:data:`INPUTS`), labels ``(N, T, 4)`` (:data:`LABELS`),
    episode lengths ``(N,)`` (steps ``t < lengths[e]`` are valid)."""

    inputs: np.ndarray
    labels: np.ndarray
    lengths: np.ndarray

    @property
    def episodes(self) -> int:
        return int(self.lengths.shape[0])

    def join(self, other: Dataset, cap: int) -> Dataset:
        """This data set followed by ``other``, keeping the last ``cap`` episodes."""
        out = Dataset(
            np.concatenate([self.inputs, other.inputs])[-cap:],
            np.concatenate([self.labels, other.labels])[-cap:],
            np.concatenate([self.lengths, other.lengths])[-cap:],
        )
        return out


def collect(
    teacher: BatchedPolicy,
    student: BatchedPolicy,
    config: GuideScoutConfig,
    seed: int,
    start: int,
    guide_teacher: np.ndarray,
    scout_teacher: np.ndarray,
) -> tuple[Dataset, np.ndarray]:
    """Play episodes ``start … start + E − 1`` of stream ``seed`` (E = ``len(guide_teacher)``) with the
    mixing policy; return the recorded data and the episodes' arrivals.

    :param teacher: teacher. :param student: student. :param config: the game. :param seed: stream.
    :param start: first episode (a multiple of :data:`~effcomm.envs.streams.BLOCK`).
    :param guide_teacher: ``(E,)`` coins of the guide. :param scout_teacher: ``(E,)`` coins of the scout.
    """
    mixer = MixingPolicy(teacher, student, guide_teacher, scout_teacher, config.steps_max)
    out = run_episodes(mixer, config, seed, start, start + len(guide_teacher))
    return Dataset(mixer.inputs, mixer.labels, out.steps.astype(np.int64)), out.arrived


# -- 3. Training: masked regression through time ------------------------------------------------------


def imitation_loss(
    policy: RMADDPGPolicy, data: Dataset, rows: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor, int]:
    """The guide's and the scout's masked mean squared errors over episodes ``rows`` (differentiable),
    and the number of valid steps, from zero memories over the batch's longest episode.

    :param policy: the actors. :param data: the data set. :param rows: episode indices of the batch.
    """
    lengths = data.lengths[rows]
    horizon = int(lengths.max(initial=0))
    device = policy.device
    x = torch.from_numpy(np.ascontiguousarray(data.inputs[rows, :horizon].transpose(1, 0, 2))).to(device)
    y = torch.from_numpy(np.ascontiguousarray(data.labels[rows, :horizon].transpose(1, 0, 2))).to(device)
    mask = torch.from_numpy(np.arange(horizon)[:, None] < lengths[None, :]).to(device).float()
    b1 = torch.zeros((len(rows), policy.gru_size), device=device)
    b2 = torch.zeros_like(b1)
    guide_sq = torch.zeros((), device=device)
    scout_sq = torch.zeros((), device=device)
    for t in range(horizon):
        m, b1 = policy.guide(x[t, :, 0:4], b1)
        scout_obs = torch.cat((x[t, :, 0:2], x[t, :, 6:7]), dim=1)
        a, b2 = policy.scout(x[t, :, 4:6], scout_obs, b2)
        guide_sq = guide_sq + (((m - y[t, :, 0:2]) ** 2).sum(dim=1) * mask[t]).sum()
        scout_sq = scout_sq + (((a - y[t, :, 2:4]) ** 2).sum(dim=1) * mask[t]).sum()
    n = int(lengths.sum())
    scale = 1.0 / max(2 * n, 1)  # mean over the valid steps and the two components
    return guide_sq * scale, scout_sq * scale, n


def evaluate_loss(policy: RMADDPGPolicy, data: Dataset, chunk: int = 2048) -> dict[str, float]:
    """The imitation losses over all of ``data`` (no gradient), weighted by valid steps."""
    totals, steps = np.zeros(2), 0
    with torch.no_grad():
        for s in range(0, data.episodes, chunk):
            rows = np.arange(s, min(s + chunk, data.episodes))
            g, a, n = imitation_loss(policy, data, rows)
            totals += np.array([float(g), float(a)]) * n
            steps += n
    g, a = totals / max(steps, 1)
    return {"guide": float(g), "scout": float(a), "total": float(g + a)}


def dagger(
    model: Any,
    config: GuideScoutConfig,
    options: DAggerOptions,
    seed: int,
    evaluate: Callable[[int, dict[str, Any]], dict[str, Any] | None] | None = None,
    log: Callable[[int, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Train ``model``'s guide and scout actors by DAgger from ``options.teacher`` (module docstring).

    The online actors are trained with their own Adam optimizer (the critic and the policy's optimizers
    are left alone) and copied into the target actors at the end.

    :param model: an :class:`~agents.rmaddpg.RMADDPG` (its ``policy``'s actors are modified in place).
    :param config: the game (a fixed SNR, AWGN).
    :param options: see :class:`DAggerOptions`.
    :param seed: the run seed: DAgger's stream is ``seed + DAGGER_STREAM_OFFSET``, its coins and batches
        come from ``numpy.random.default_rng(seed)``.
    :param evaluate: called as ``evaluate(iteration, summary)`` after each iteration's training (1-based);
        a mapping it returns is merged into that iteration's summary.
    :param log: called as ``log(iteration, summary)`` after each iteration.
    :return: the last iteration's summary, with ``history`` (every iteration's summary).
    :raises ValueError: an unsupported game or policy, or an unknown teacher spec (one line).
    """
    from agents.loading import RMADDPGBatchedPolicy

    policy: RMADDPGPolicy = model.policy
    check_supported(config, policy)
    teacher = make_policy(options.teacher)
    rng = np.random.default_rng(seed)
    params = [*policy.guide_net.parameters(), *policy.scout_net.parameters()]
    optimizer = torch.optim.Adam(params, lr=options.learning_rate)
    data: Dataset | None = None
    history: list[dict[str, Any]] = []
    start_time, start_cpu = time.perf_counter(), time.process_time()
    stream = seed + DAGGER_STREAM_OFFSET
    for iteration in range(options.iterations):
        beta = options.beta(iteration)
        guide_coin = rng.random(options.episodes) < beta
        scout_coin = guide_coin if options.mixing == "episode" else rng.random(options.episodes) < beta
        policy.set_training_mode(False)
        student = RMADDPGBatchedPolicy(policy, name="student")
        fresh, arrived = collect(
            teacher, student, config, stream, options.stream_start(iteration), guide_coin, scout_coin
        )
        loss_fresh = evaluate_loss(policy, fresh)
        data = fresh if data is None else data.join(fresh, options.max_episodes)
        policy.set_training_mode(True)
        last = {"guide": float("nan"), "scout": float("nan"), "total": float("nan")}
        for u in range(options.updates):
            for group in optimizer.param_groups:
                group["lr"] = options.learning_rate_at(iteration * options.updates + u)
            rows = rng.choice(data.episodes, size=min(options.batch_size, data.episodes), replace=False)
            guide_loss, scout_loss, _ = imitation_loss(policy, data, rows)
            loss = guide_loss + scout_loss
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, options.max_grad_norm)
            optimizer.step()
            last = {"guide": guide_loss.item(), "scout": scout_loss.item(), "total": loss.item()}
        policy.set_training_mode(False)
        summary: dict[str, Any] = {
            "iteration": iteration + 1,
            "beta": beta,
            "teacher_guide_fraction": float(guide_coin.mean()),
            "teacher_scout_fraction": float(scout_coin.mean()),
            "collected_p_fail": float(1.0 - arrived.mean()),
            "dataset_episodes": data.episodes,
            "loss_fresh": loss_fresh["total"],
            "loss_fresh_guide": loss_fresh["guide"],
            "loss_fresh_scout": loss_fresh["scout"],
            "loss_batch": last["total"],
            "loss_batch_guide": last["guide"],
            "loss_batch_scout": last["scout"],
            "updates": (iteration + 1) * options.updates,
            "seconds": round(time.perf_counter() - start_time, 1),
            "cpu_seconds": round(time.process_time() - start_cpu, 1),
        }
        if evaluate is not None:
            summary.update(evaluate(iteration + 1, summary) or {})
        history.append(summary)
        if log is not None:
            log(iteration + 1, summary)
    with torch.no_grad():
        policy.guide_target.load_state_dict(policy.guide_net.state_dict())
        policy.scout_target.load_state_dict(policy.scout_net.state_dict())
    policy.set_training_mode(False)
    return {**history[-1], "history": history}


# -- Command line ----------------------------------------------------------------------------------------


def build_model(config: GuideScoutConfig, seed: int) -> Any:
    """A fresh :class:`~agents.rmaddpg.RMADDPG` of Table I's networks for ``config`` (its replay buffer
    kept tiny: DAgger does not use it)."""
    from agents.frontend import TRAIN_STREAM_OFFSET
    from agents.rmaddpg import RMADDPG
    from effcomm.envs.vec_env import GuideScoutVecEnv

    env = GuideScoutVecEnv(config, n_envs=1, seed=seed, stream_offset=TRAIN_STREAM_OFFSET)
    return RMADDPG("MultiInputPolicy", env, seed=seed, buffer_size=1024, learning_starts=10**9)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The command line of :func:`main` (every :class:`DAggerOptions` field is a flag)."""
    parser = argparse.ArgumentParser(
        prog="python -m agents.rmaddpg.dagger",
        description="Train the R-MADDPG actors by DAgger from a heuristic teacher.",
    )
    parser.add_argument("--run-dir", type=Path, required=True, help="output folder (must not hold a model)")
    parser.add_argument("--env-id", default="effcomm/GuideScout-v0", help="the game (an effcomm env id)")
    parser.add_argument("--snr-db", type=float, default=None, help="SNR in dB (default: the env's)")
    parser.add_argument("--steps-max", type=int, default=None, help="horizon (default: the env's)")
    parser.add_argument("--seed", type=int, required=True, help="run seed (not 0: the figures' episodes)")
    parser.add_argument("--eval-episodes", type=int, default=4096, help="in-training evaluation episodes")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    defaults = DAggerOptions()
    for f in fields(DAggerOptions):
        value = getattr(defaults, f.name)
        kind = type(value) if not isinstance(value, str) else str
        parser.add_argument(
            f"--{f.name.replace('_', '-')}", type=kind, default=value, help=f"(default {value})"
        )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    """``python -m agents.rmaddpg.dagger``: train, evaluate after every iteration on stream
    ``seed + EVAL_STREAM_OFFSET`` (``dagger_evaluations.csv``), save ``final_model.zip`` and ``config.yml``.
    Bad input: a one-line error, exit status 2."""
    import yaml

    from agents.callbacks import append_csv_row, save_atomic
    from agents.frontend import EVAL_STREAM_OFFSET, provenance, relative_command
    from agents.train import evaluation_row
    from effcomm.envs import ENV_IDS
    from effcomm.io import atomic_write_text

    args = parse_args(argv)
    try:
        if args.env_id not in ENV_IDS:
            raise ValueError(f"unknown env id {args.env_id!r}; choose one of {', '.join(ENV_IDS)}")
        if args.seed == 0:
            raise ValueError("seed 0 is the figures' evaluation stream; train with another seed")
        if args.eval_episodes < 0 or args.threads < 1:
            raise ValueError("--eval-episodes must be >= 0 and --threads >= 1")
        changes = {k: v for k, v in (("snr_db", args.snr_db), ("steps_max", args.steps_max)) if v is not None}
        config = GuideScoutConfig(**ENV_IDS[args.env_id]).replace(**changes)
        check_supported(config)
        options = DAggerOptions(**{f.name: getattr(args, f.name) for f in fields(DAggerOptions)})
        make_policy(options.teacher)  # an unknown teacher fails before anything is written
        run_dir: Path = args.run_dir
        if (run_dir / "final_model.zip").exists():
            raise ValueError(f"{run_dir} already holds final_model.zip; choose a new --run-dir")
    except ValueError as exc:
        print(f"error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    run_dir.mkdir(parents=True, exist_ok=True)
    csv_path = run_dir / "dagger_evaluations.csv"
    csv_path.unlink(missing_ok=True)
    model = build_model(config, args.seed)
    record: dict[str, Any] = {
        "algo": "rmaddpg",
        "phase": "dagger",
        "command": relative_command(["python -m agents.rmaddpg.dagger", *(argv or sys.argv[1:])]),
        "env_id": args.env_id,
        "env": config.to_dict(),
        "seed": args.seed,
        "dagger": asdict(options),
        "dagger_stream": args.seed + DAGGER_STREAM_OFFSET,
        "eval_stream": args.seed + EVAL_STREAM_OFFSET,
        "eval_episodes": args.eval_episodes,
        "provenance": provenance(),
    }
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))

    def evaluate(iteration: int, summary: dict[str, Any]) -> dict[str, Any]:
        if args.eval_episodes == 0:
            return {}
        row = evaluation_row(
            model.policy, config, args.eval_episodes, args.seed + EVAL_STREAM_OFFSET, iteration=iteration
        )
        return {"eval_p_fail": row["p_fail"], "eval_mean_steps": row["mean_steps"]}

    def log(iteration: int, summary: dict[str, Any]) -> None:
        append_csv_row(csv_path, summary)
        text = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in summary.items())
        print(text, flush=True)

    summary = dagger(model, config, options, args.seed, evaluate=evaluate, log=log)
    save_atomic(model, run_dir / "final_model.zip")
    record["summary"] = {k: v for k, v in summary.items() if k != "history"}
    atomic_write_text(run_dir / "config.yml", yaml.safe_dump(record, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
