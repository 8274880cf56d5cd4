"""Batched Monte-Carlo evaluation: the failure probability of a scheme (the paper's headline metric).

``P_fail`` is the probability that the scout has not reached the treasure (‖g − p‖∞ ≤ 0.5) within
``steps_max`` steps, estimated over many episodes (10⁶ in the paper, Sec. V). Episodes are processed in
chunks (bounded memory), optionally by several worker processes; episode ``i`` of a seed is always the
same episode (:mod:`effcomm.envs.streams`) and aggregation runs over the per-episode arrays in episode
order, so results are bit-identical for the same seed whatever the chunk size or number of workers.
Each chunk is played by the one episode loop, :func:`effcomm.runner.run_episodes`.

How many episodes a point gets is a :class:`~effcomm.stopping.StoppingRule`: a fixed count (the default,
reported with the Wilson interval) or a sequential rule (a failure target, a precision target, a minimum and
a cap), played in rounds of whole blocks, looked at at block boundaries in episode order, and reported with
the exact interval of :func:`~effcomm.stopping.sequential_interval`; the result is again the same for any
chunk size, number of workers or backend.
Saved evaluations carry :data:`EVALUATION_VERSION`; a cache reuses one only at the same version.

A long run can keep its state in a file (``state=``, ``effcomm eval --state FILE``): the per-episode
outcomes of the blocks finished so far, in episode order, rewritten atomically as they grow, beside a key
(:func:`state_key`: spec, checkpoint SHA-256, game, seed, rule, evaluator version). A run killed at any
moment (SIGKILL included) and started again with the same key plays only the blocks not yet saved and
returns exactly the result of an uninterrupted run (``seconds`` aside), since the result is a function of
the episodes' outcomes in order alone.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from effcomm.allocator import tune_malloc as _tune_malloc
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import EpisodeOutcomes
from effcomm.envs.streams import BLOCK
from effcomm.io import atomic_write
from effcomm.policies import BatchedPolicy, make_policy
from effcomm.runner import StepHook, run_episodes
from effcomm.stopping import BlockRun, StoppingRule, sequential_interval

#: The evaluator's version, kept in every saved evaluation record (with the checkpoint's SHA-256) so that a
#: cached result is reused only while it still holds: raise it with any change to the evaluator, the game
#: or the policy loaders that can change what an evaluation of the same file on the same episodes returns.
#: 2: a checkpoint's default (fused) inference computes tanh and σ by a rational function, and calls of
#: fewer than four rows padded (docs/results/speed-learners.md). 3: that inference's σ, tanh and GRU
#: update with fused multiply-adds.
EVALUATION_VERSION = 3
DEFAULT_EPISODES = 1_000_000
DEFAULT_CHUNK = 65536

#: ``on_chunk(start, stop)``: returns the ``on_step`` hook for the run of episodes ``start … stop-1``.
ChunkHook = Callable[[int, int], StepHook]


@dataclass
class EvalResult:
    """Outcome of :func:`failure_probability` (the CLI prints it as one JSON object)."""

    policy: str
    snr_db: float
    steps_max: int
    episodes: int
    seed: int
    failures: int
    p_fail: float
    ci95: tuple[float, float]
    mean_steps: float
    mean_power: float
    max_power: float
    seconds: float
    #: Why the run stopped (:data:`~effcomm.stopping.STOP_REASONS`): ``fixed``, ``target``, ``precision``
    #: or ``cap``; the rule's parameters follow (None for a fixed count).
    stop: str = "fixed"
    target_failures: int | None = None
    rel_precision: float | None = None
    min_episodes: int | None = None
    max_episodes: int | None = None
    config: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["ci95"] = list(self.ci95)
        return d


def wilson_interval(failures: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95 % by default).

    :param failures: number of failures.
    :param n: number of trials (> 0).
    :param z: standard-normal quantile of the two-sided level.
    """
    if n <= 0:
        raise ValueError("n must be positive")
    phat = failures / n
    denom = 1.0 + z * z / n
    centre = (phat + z * z / (2 * n)) / denom
    half = z * math.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if failures == 0 else max(0.0, centre - half)
    hi = 1.0 if failures == n else min(1.0, centre + half)
    return (lo, hi)


def episode_chunks(episodes: int, chunk_size: int, workers: int = 1) -> Iterator[tuple[int, int]]:
    """Episode ranges of whole blocks, at most ``chunk_size`` (rounded up to whole blocks of BLOCK)
    episodes each. With ``workers > 1`` the number of chunks is a multiple of ``workers`` and the
    blocks are spread evenly over them (chunks differ by at most one block), so that no worker is
    left with one chunk more than the others at the end. The result never depends on the chunks.

    :param episodes: number of episodes.
    :param chunk_size: the largest chunk, in episodes.
    :param workers: worker processes that will share the chunks.
    """
    n_blocks = -(-episodes // BLOCK)
    per_chunk = max(1, -(-chunk_size // BLOCK))
    n_chunks = -(-n_blocks // per_chunk)
    if workers > 1:
        n_chunks = min(n_blocks, -(-n_chunks // workers) * workers)
    base, extra = divmod(n_blocks, n_chunks)
    block = 0
    for c in range(n_chunks):
        size = base + (1 if c < extra else 0)
        yield block * BLOCK, min((block + size) * BLOCK, episodes)
        block += size


#: One unit of evaluation work: ``(policy spec, config, seed, start, stop)``, the episodes ``start … stop-1``.
Chunk = tuple[str, GuideScoutConfig, int, int, int]


def play_chunk(job: Chunk) -> EpisodeOutcomes:
    """Play one chunk with a policy built from its spec (what a worker process, or a Ray task of
    :mod:`effcomm.sweep`, runs).

    :param job: ``(spec, config, seed, start, stop)``; ``start`` is a multiple of the block size.
    """
    spec, config, seed, start, stop = job
    return run_episodes(make_policy(spec), config, seed, start, stop)


def _worker_start(tune: bool) -> None:
    """A worker process's start: it exits once the evaluating process is gone (killed: nothing else
    would end it), and keeps freed memory if ``tune`` (:mod:`effcomm.allocator`)."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    if tune:
        _tune_malloc()


def summarize(
    spec: str,
    config: GuideScoutConfig,
    seed: int,
    parts: Sequence[EpisodeOutcomes],
    seconds: float,
    rule: StoppingRule | None = None,
    stop: str = "fixed",
) -> tuple[EvalResult, EpisodeOutcomes]:
    """The :class:`EvalResult` of a run from its chunks' outcomes, concatenated in episode order (the one
    aggregation, so that a result never depends on how the episodes were split or where they were played).

    :param spec: the policy's name in the result.
    :param config: the game the episodes were played in.
    :param seed: their seed.
    :param parts: the outcomes of consecutive chunks covering episodes ``0 … episodes-1``, in order.
    :param seconds: the time the run took (reported, never part of a comparison).
    :param rule: the stopping rule that was run (None: a fixed count); a sequential one reports the exact
        interval of :func:`~effcomm.stopping.sequential_interval`, a fixed count the Wilson interval.
    :param stop: why it stopped (:data:`~effcomm.stopping.STOP_REASONS`).
    """
    outcomes = EpisodeOutcomes(
        steps=np.concatenate([o.steps for o in parts]),
        arrived=np.concatenate([o.arrived for o in parts]),
        power_sum=np.concatenate([o.power_sum for o in parts]),
        power_max=np.concatenate([o.power_max for o in parts]),
    )
    episodes = len(outcomes.arrived)
    failures = int(episodes - np.count_nonzero(outcomes.arrived))
    total_steps = int(outcomes.steps.sum())
    sequential = rule is not None and rule.sequential
    if sequential:
        assert rule is not None
        ci95 = sequential_interval(rule, failures, episodes)
    else:
        ci95 = wilson_interval(failures, episodes)
    result = EvalResult(
        policy=str(spec),
        snr_db=config.snr_db,
        steps_max=config.steps_max,
        episodes=int(episodes),
        seed=int(seed),
        failures=failures,
        p_fail=failures / episodes,
        ci95=ci95,
        mean_steps=total_steps / episodes,
        mean_power=float(np.sum(outcomes.power_sum)) / max(total_steps, 1),
        max_power=float(outcomes.power_max.max()),
        seconds=seconds,
        stop=stop if sequential else "fixed",
        **(rule.to_dict() if rule is not None else {}),
        config=config.to_dict(),
    )
    return result, outcomes


def stopping_rule(episodes: int | None, stopping: StoppingRule | None) -> StoppingRule:
    """The rule a call names: ``stopping``, else a fixed count of ``episodes`` (default
    :data:`DEFAULT_EPISODES`). :raises ValueError: both given (one line)."""
    if stopping is not None:
        if episodes is not None:
            raise ValueError("give episodes (a fixed count) or a stopping rule, not both")
        if not isinstance(stopping, StoppingRule):
            raise ValueError(f"stopping must be a StoppingRule, got {stopping!r}")
        return stopping
    return StoppingRule.fixed(DEFAULT_EPISODES if episodes is None else episodes)


#: The per-episode arrays of :class:`~effcomm.envs.game.EpisodeOutcomes` a state file keeps.
STATE_ARRAYS = ("steps", "arrived", "power_sum", "power_max")
#: A state file is rewritten when its episodes grow, but not sooner after the last write than this many
#: times that write's duration (so that saving costs at most about 5 % of a long run's time).
STATE_SAVE_SPACING = 20.0


def state_key(spec: str, config: GuideScoutConfig, seed: int, rule: StoppingRule) -> dict[str, Any]:
    """What a state file must match to be continued: the spec, the checkpoint's SHA-256 (None for a spec
    that is not a file), the game, the seed, the stopping rule and :data:`EVALUATION_VERSION`.

    :param spec: the policy spec. :param config: the game. :param seed: the seed. :param rule: the rule.
    """
    from effcomm.provenance import sha256_file

    path = Path(spec)
    return {
        "spec": spec,
        "sha256": sha256_file(path) if path.is_file() else None,
        "config": config.to_dict(),
        "seed": int(seed),
        "rule": {
            "max_episodes": rule.max_episodes,
            "target_failures": rule.target_failures,
            "rel_precision": rule.rel_precision,
            "min_episodes": rule.min_episodes,
        },
        "version": EVALUATION_VERSION,
    }


def _concat(parts: Sequence[EpisodeOutcomes]) -> EpisodeOutcomes:
    if len(parts) == 1:
        return parts[0]
    return EpisodeOutcomes(
        **{name: np.concatenate([getattr(o, name) for o in parts]) for name in STATE_ARRAYS}
    )


class EvalState:
    """The state file of one run: the outcomes of its first episodes and the run's key.

    :param path: the file (NumPy ``.npz``). :param key: :func:`state_key` of the run.
    :param max_episodes: the run's cap (a saved state never holds more).
    """

    def __init__(self, path: str | os.PathLike[str], key: dict[str, Any], max_episodes: int) -> None:
        self.path = Path(path)
        self.key = json.loads(json.dumps(key))  # as it reads back
        self.max_episodes = max_episodes
        self.saved = 0  # episodes in the file
        self._next_save = 0.0  # perf_counter time before which a save that is not forced is skipped

    def load(self) -> EpisodeOutcomes | None:
        """The saved outcomes, if the file holds this run's (None: no file, or one that is not this run's or
        cannot be read; the last two say so on stderr, in one line, and the run starts afresh)."""
        if not self.path.exists():
            return None
        try:
            with np.load(self.path, allow_pickle=False) as data:
                saved_key = json.loads(str(data["key"]))
                if saved_key != self.key:
                    differ = [k for k in self.key if saved_key.get(k) != self.key[k]] or ["fields"]
                    print(
                        f"effcomm: {self.path}: saved by another evaluation (differs in: "
                        f"{', '.join(differ)}); starting afresh",
                        file=sys.stderr,
                    )
                    return None
                out = EpisodeOutcomes(**{name: np.array(data[name]) for name in STATE_ARRAYS})
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            print(f"effcomm: {self.path}: unreadable state ({msg}); starting afresh", file=sys.stderr)
            return None
        n = len(out.arrived)
        lengths = {len(getattr(out, name)) for name in STATE_ARRAYS}
        if lengths != {n} or n > self.max_episodes or (n % BLOCK and n != self.max_episodes):
            print(
                f"effcomm: {self.path}: inconsistent state ({n} episodes); starting afresh", file=sys.stderr
            )
            return None
        self.saved = n
        return out if n else None

    def save(self, parts: Sequence[EpisodeOutcomes], force: bool = False) -> None:
        """Write the outcomes of ``parts`` (consecutive, from episode 0) atomically, if they hold more
        episodes than the file and either ``force`` or the spacing since the last write has passed."""
        n = sum(len(o.arrived) for o in parts)
        if n <= self.saved or not (force or time.perf_counter() >= self._next_save):
            return
        t0 = time.perf_counter()
        out = _concat(parts)
        arrays = {name: getattr(out, name) for name in STATE_ARRAYS}

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, key=np.array(json.dumps(self.key)), **arrays)
                fh.flush()
                os.fsync(fh.fileno())

        atomic_write(self.path, write)
        self.saved = n
        now = time.perf_counter()
        self._next_save = now + STATE_SAVE_SPACING * (now - t0)


def check_counts(episodes: int, seed: int, chunk_size: int, workers: int) -> None:
    """One-line ``ValueError`` unless the counts of a run are integers in range.

    :param episodes: >= 1. :param seed: >= 0. :param chunk_size: >= 1. :param workers: >= 1.
    """
    for name, value, low in (
        ("episodes", episodes, 1),
        ("chunk_size", chunk_size, 1),
        ("workers", workers, 1),
    ):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")


@overload
def failure_probability(
    policy: BatchedPolicy | str,
    config: GuideScoutConfig,
    episodes: int | None = ...,
    seed: int = ...,
    *,
    stopping: StoppingRule | None = ...,
    chunk_size: int = ...,
    workers: int = ...,
    progress: bool = ...,
    return_outcomes: Literal[False] = ...,
    tune_malloc: bool = ...,
    on_chunk: ChunkHook | None = ...,
    state: str | os.PathLike[str] | None = ...,
) -> EvalResult: ...


@overload
def failure_probability(
    policy: BatchedPolicy | str,
    config: GuideScoutConfig,
    episodes: int | None = ...,
    seed: int = ...,
    *,
    stopping: StoppingRule | None = ...,
    chunk_size: int = ...,
    workers: int = ...,
    progress: bool = ...,
    return_outcomes: Literal[True],
    tune_malloc: bool = ...,
    on_chunk: ChunkHook | None = ...,
    state: str | os.PathLike[str] | None = ...,
) -> tuple[EvalResult, EpisodeOutcomes]: ...


def failure_probability(
    policy: BatchedPolicy | str,
    config: GuideScoutConfig,
    episodes: int | None = None,
    seed: int = 0,
    *,
    stopping: StoppingRule | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    workers: int = 1,
    progress: bool = False,
    return_outcomes: bool = False,
    tune_malloc: bool = True,
    on_chunk: ChunkHook | None = None,
    state: str | os.PathLike[str] | None = None,
) -> EvalResult | tuple[EvalResult, EpisodeOutcomes]:
    """Estimate ``P_fail`` of a scheme over ``episodes`` episodes of ``seed``, or over the episodes a
    stopping rule asks for.

    :param policy: a :class:`BatchedPolicy` or a spec string (``"hc-2phase"``, ``"path/model.zip"``);
        ``workers > 1`` needs a spec string (each worker builds its own policy).
    :param config: game parameters (SNR, steps_max, world).
    :param episodes: a fixed number of episodes (the paper uses 10⁶; the default unless ``stopping``).
    :param seed: run seed; the same seed gives the same episodes for every scheme.
    :param stopping: a :class:`~effcomm.stopping.StoppingRule` instead of ``episodes`` (e.g.
        ``StoppingRule(10**6, target_failures=1000, min_episodes=10**4)``); a sequential one is played in
        rounds of whole blocks and stops at the first block boundary where it holds, the same boundary for
        any ``chunk_size`` or ``workers``.
    :param chunk_size: episodes simulated at once (memory bound; rounded up to whole blocks of
        :data:`~effcomm.envs.streams.BLOCK` episodes); does not change the result.
    :param workers: worker processes; does not change the result.
    :param progress: show a progress bar.
    :param return_outcomes: also return the per-episode :class:`EpisodeOutcomes`.
    :param tune_malloc: keep freed memory in the evaluating processes (:mod:`effcomm.allocator`;
        faster, never changes a result); False leaves the C allocator's settings alone.
    :param on_chunk: for extra per-episode measurements (``workers = 1`` only): called with each
        chunk's episode range ``(start, stop)`` before it is played, it returns the ``on_step`` hook of
        that chunk's :func:`~effcomm.runner.run_episodes` (whose ``game.ids`` are relative to ``start``).
    :param state: a state file (``.npz``; needs a spec string, excludes ``on_chunk``): the outcomes of the
        episodes finished so far are saved there as the run goes (:class:`EvalState`: a fixed count after
        each chunk, a sequential rule after each round), and a run whose :func:`state_key` matches the
        file's continues from them, to the result an uninterrupted run gives (``seconds`` aside), in the
        chunks that run plays (with the same ``chunk_size`` and ``workers``); a file of another run is
        replaced (one line on stderr). The finished run's state stays in the file: a rerun returns its
        result at once.
    """
    rule = stopping_rule(episodes, stopping)
    check_counts(rule.max_episodes, seed, chunk_size, workers)
    t0 = time.perf_counter()
    spec = policy if isinstance(policy, str) else getattr(policy, "name", type(policy).__name__)
    if isinstance(policy, str):
        policy_obj = make_policy(policy)  # validates the spec before any work
    else:
        policy_obj = policy
        if workers > 1:
            raise ValueError("workers > 1 needs the policy as a spec string")
    if on_chunk is not None and workers > 1:
        raise ValueError("on_chunk needs workers = 1 (the hooks run in this process)")
    saver = None
    if state is not None:
        if not isinstance(policy, str):
            raise ValueError("a state file needs the policy as a spec string")
        if on_chunk is not None:
            raise ValueError("on_chunk and a state file exclude each other")
        saver = EvalState(state, state_key(policy, config, seed, rule), rule.max_episodes)
    resumed = saver.load() if saver is not None else None
    done_before = 0 if resumed is None else len(resumed.arrived)  # episodes the state file holds
    run = BlockRun(rule) if rule.sequential else None
    parts: list[EpisodeOutcomes] = []
    if resumed is not None:
        if run is None:
            parts.append(resumed)
        else:
            run.planned = done_before
            run.add(0, resumed)  # the rule looked at at every saved boundary, as the first run did
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=rule.max_episodes, initial=done_before, unit="ep", desc=str(spec), leave=False)

    def rounds() -> Iterator[list[tuple[int, int]]]:
        """The chunks to play, round by round: all of them at once for a fixed count."""
        if run is None:  # the chunks of an uninterrupted run, less those a state file holds
            chunks = episode_chunks(rule.max_episodes, chunk_size, workers)
            yield [(max(a, done_before), b) for a, b in chunks if b > done_before]
            return
        while not run.done:
            yield run.plan(workers, chunk_size)

    def take(start: int, stop: int, out: EpisodeOutcomes) -> None:
        before = len(parts) if run is None else run.consumed
        if run is None:
            parts.append(out)
        else:
            run.add(start, out)
        if bar is not None:
            bar.update(stop - start if run is None else run.consumed - before)
        # Chunks arrive in episode order here, so parts is the finished prefix; a sequential run is saved
        # at the end of a round, where the next round's plan depends on the saved episodes alone.
        if saver is not None and (run is None or run.done or run.consumed == run.planned):
            saver.save(parts if run is None else run.parts)

    try:
        if workers == 1:
            if tune_malloc:
                _tune_malloc()
            for ranges in rounds():
                for start, stop in ranges:
                    hook = on_chunk(start, stop) if on_chunk is not None else None
                    take(start, stop, run_episodes(policy_obj, config, seed, start, stop, on_step=hook))
        else:
            assert isinstance(policy, str)
            warm_up = getattr(policy_obj, "warm_up", None)
            if callable(warm_up):
                warm_up(config)  # e.g. compiled kernels, loaded once here and inherited by the workers
            with ProcessPoolExecutor(
                max_workers=workers, initializer=_worker_start, initargs=(tune_malloc,)
            ) as pool:
                for ranges in rounds():
                    jobs: list[Chunk] = [(policy, config, seed, start, stop) for start, stop in ranges]
                    for (start, stop), out in zip(ranges, pool.map(play_chunk, jobs), strict=True):
                        take(start, stop, out)
    finally:
        if bar is not None:
            bar.close()
    if run is not None:
        assert run.stop is not None
        parts, stop_reason = run.parts, run.stop
    else:
        stop_reason = "fixed"
    if saver is not None:
        saver.save(parts, force=True)  # the whole run, whatever the spacing skipped
    result, outcomes = summarize(str(spec), config, seed, parts, time.perf_counter() - t0, rule, stop_reason)
    return (result, outcomes) if return_outcomes else result
