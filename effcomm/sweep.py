"""Sweeps over grids of points, played on this machine or on Ray: ``effcomm sweep eval`` / ``sweep train``.

* **Evaluation** gives one :class:`~effcomm.evaluation.EvalResult` per (policy, snr_db, steps_max). Its units
  of work are the chunks of whole blocks of episodes of :func:`~effcomm.evaluation.episode_chunks`, each
  played by :func:`~effcomm.evaluation.play_chunk`, and a point's chunks are aggregated in episode order by
  :func:`~effcomm.evaluation.summarize`: the functions ``effcomm eval`` runs. Every block of episodes is its
  own random stream (:mod:`effcomm.envs.streams`), so a point's result is the same on either backend,
  failure for failure (only ``seconds`` differs). Under a sequential :class:`~effcomm.stopping.StoppingRule`
  a point is played in rounds (:class:`~effcomm.stopping.BlockRun`) and stops at the same block boundary
  on either backend. A sweep with a CSV keeps each finished point in a folder beside it
  (:func:`points_folder`; on the local backend, an unfinished point's episodes too), rewrites the CSV as
  each point finishes, and a rerun with the same arguments evaluates only what is missing: a killed sweep
  resumes to the CSV an uninterrupted one writes (``seconds`` aside). On Ray, a task whose worker dies is
  retried (:data:`RAY_TASK_RETRIES`); it plays the same episodes again.
* **Training** runs one ``effcomm train`` per (snr_db, steps_max, seed) in a subprocess, into a folder named
  by the point (:func:`run_folder`). The core knows nothing of the agents: it runs their command line and
  reads the run folder's contract (:data:`FINAL_MODEL`, :data:`CONFIG`, :data:`WARM_START_CHECKPOINT`,
  :data:`INTERRUPTED_MODEL`). A finished run is skipped, an interrupted one continued (:func:`run_state`).

Backends: :class:`LocalBackend` (a process pool per point; runs one after the other) and
:class:`RayBackend` (``ray.remote`` tasks on a local Ray instance or on a cluster). Ray is imported only
by :class:`RayBackend`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Protocol

from effcomm.curves import CSV_FIELDS, load_point, per_scheme_rules, point_key, results_csv, save_point
from effcomm.envs.config import CHANNEL_FIELDS, GuideScoutConfig
from effcomm.envs.game import EpisodeOutcomes
from effcomm.evaluation import (
    DEFAULT_CHUNK,
    EVALUATION_VERSION,
    Chunk,
    EvalResult,
    check_counts,
    episode_chunks,
    failure_probability,
    play_chunk,
    stopping_rule,
    summarize,
)
from effcomm.io import atomic_write_text
from effcomm.stopping import BlockRun, StoppingRule

BACKENDS = ("local", "ray")
#: Columns of ``sweep eval``'s CSV: the fields of ``effcomm eval``'s JSON, ``ci95`` as ``ci95_lo`` and
#: ``ci95_hi``, and ``config``'s fields that are not columns already.
SWEEP_CSV_FIELDS: tuple[str, ...] = (
    *CSV_FIELDS,
    *(f.name for f in fields(GuideScoutConfig) if f.name not in CSV_FIELDS),
)
#: The env id a training sweep trains on unless ``--env-id`` names one (the paper's setting; with
#: ``context=False``, its no-context ablation), passed explicitly so the folder's name is the run's env.
TRAIN_ENV_ID = "effcomm/GuideScout-v0"
TRAIN_ENV_ID_NO_CONTEXT = "effcomm/GuideScoutNoContext-v0"
#: Default root of the training sweep's run folders.
TRAIN_LOG_FOLDER = "runs/sweep"
#: The run folder's contract with ``effcomm train`` (agents/frontend.py; tests/test_sweep.py checks it).
FINAL_MODEL = "final_model.zip"
INTERRUPTED_MODEL = "interrupted_model.zip"
CONFIG = "config.yml"
WARM_START_CHECKPOINT = "warm_start_checkpoint.pt"
#: Where a training sweep sends a run's stdout and stderr (appended), in its run folder.
TRAIN_LOG = "train.log"
#: How often Ray runs an evaluation task again whose worker died (killed, out of memory, a lost node).
RAY_TASK_RETRIES = 5
_ADDRESS = re.compile(r"^(?:ray://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def _check_axes(**axes: Sequence[Any]) -> None:
    for name, values in axes.items():
        if len(values) == 0:
            raise ValueError(f"empty grid: no {name} given")
        seen: list[Any] = []
        for v in values:
            if v in seen:
                raise ValueError(f"{name} lists {v!r} twice")
            seen.append(v)


@dataclass(frozen=True)
class EvalPoint:
    """One point of an evaluation sweep.

    :param policy: the policy spec (``hc-2phase``, ``name:key=value``, ``model.zip``).
    :param config: the game at this point.
    """

    policy: str
    config: GuideScoutConfig


def eval_points(
    policies: Sequence[str],
    snrs: Sequence[float],
    steps_list: Sequence[int],
    base: GuideScoutConfig | None = None,
) -> list[EvalPoint]:
    """The grid, policy-major then SNR then steps_max (the order of the CSV's rows), validated: every
    policy spec is built once (an unknown name or a missing checkpoint is refused before any work).

    :param policies: policy specs. :param snrs: SNRs (dB). :param steps_list: episode lengths.
    :param base: the game's other parameters (default the paper's).
    :raises ValueError: an empty or repeated axis, a bad spec or game parameter (one line).
    """
    from effcomm.policies import make_policy

    _check_axes(policies=policies, snr_db=snrs, steps_max=steps_list)
    base = base or GuideScoutConfig()
    configs = [base.replace(snr_db=s, steps_max=n) for s in snrs for n in steps_list]
    for spec in policies:
        make_policy(spec)
    return [EvalPoint(spec, cfg) for spec in policies for cfg in configs]


@dataclass(frozen=True)
class TrainJob:
    """One run of a training sweep.

    :param snr_db: the run's SNR. :param steps_max: its episode length. :param seed: its seed.
    :param context: whether the scout observes ξ. :param run_dir: its folder (:func:`run_folder`).
    :param command: the ``effcomm train`` command line. :param threads: torch threads (Ray: CPUs).
    :param resume: the checkpoint it continues (None: a fresh run).
    """

    snr_db: float
    steps_max: int
    seed: int
    context: bool
    run_dir: Path
    command: tuple[str, ...]
    threads: int
    resume: Path | None

    def record(self, status: str, **extra: Any) -> dict[str, Any]:
        """The JSON line of this point. :param status: trained, skipped or failed. :param extra: more keys."""
        return {
            "snr_db": self.snr_db,
            "steps_max": self.steps_max,
            "seed": self.seed,
            "context": self.context,
            "run_dir": str(self.run_dir),
            "status": status,
            "resume": None if self.resume is None else str(self.resume),
            **extra,
        }


class Backend(Protocol):
    """Where a sweep's work runs."""

    def evaluate(
        self,
        points: Sequence[EvalPoint],
        rules: Sequence[StoppingRule],
        seed: int,
        chunk_size: int,
        on_result: Callable[[int, EvalResult], None],
        states: Sequence[Path | None] | None = None,
    ) -> list[EvalResult]:
        """Evaluate every point; the results in grid order.

        :param points: the grid. :param rules: each point's stopping rule. :param seed: their seed.
        :param chunk_size: episodes per unit of work. :param on_result: ``on_result(index, result)`` as
            each point finishes. :param states: each point's state file
            (:func:`~effcomm.evaluation.failure_probability`'s ``state``), where the backend keeps one.
        """
        ...

    def train(self, jobs: Sequence[TrainJob], on_done: Callable[[TrainJob, dict[str, Any]], None]) -> None:
        """Run every job.

        :param jobs: the runs. :param on_done: ``on_done(job, outcome)`` (:func:`run_training`'s) as each
            run ends; an exception it raises stops the runs not yet finished.
        """
        ...

    def close(self) -> None:
        """Release what the backend started."""
        ...


class LocalBackend:
    """This machine: each point on ``workers`` processes (:func:`~effcomm.evaluation.failure_probability`),
    training runs one after the other.

    :param workers: worker processes per evaluation point.
    """

    def __init__(self, workers: int = 1) -> None:
        check_counts(1, 0, 1, workers)
        self.workers = workers

    def evaluate(
        self,
        points: Sequence[EvalPoint],
        rules: Sequence[StoppingRule],
        seed: int,
        chunk_size: int,
        on_result: Callable[[int, EvalResult], None],
        states: Sequence[Path | None] | None = None,
    ) -> list[EvalResult]:
        """Each point in turn, its episodes kept in its state file (if given) as they finish."""
        results = []
        for i, (p, rule) in enumerate(zip(points, rules, strict=True)):
            r = failure_probability(
                p.policy,
                p.config,
                None,
                seed,
                stopping=rule,
                chunk_size=chunk_size,
                workers=self.workers,
                state=None if states is None else states[i],
            )
            results.append(r)
            on_result(i, r)
        return results

    def train(self, jobs: Sequence[TrainJob], on_done: Callable[[TrainJob, dict[str, Any]], None]) -> None:
        for job in jobs:
            on_done(job, run_training(job.command, str(job.run_dir), job.threads))

    def close(self) -> None:
        pass


def check_address(address: str, timeout: float = 5.0) -> None:
    """Refuse, in one line, a Ray address that is malformed or where nothing listens (``ray.init`` would
    wait for minutes). :param address: ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``. :param timeout: s."""
    if address == "auto":
        return
    m = _ADDRESS.match(address)
    if m is None or not 0 < int(m.group(2)) < 65536:
        raise ValueError(f"bad Ray address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    host, port = m.group(1).strip("[]"), int(m.group(2))
    try:
        with socket.create_connection((host, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(f"no Ray cluster reachable at {address} ({exc.strerror or exc})") from None


def _play_timed(job: Chunk) -> tuple[EpisodeOutcomes, float]:
    """A Ray task: :func:`~effcomm.evaluation.play_chunk` and the seconds it took."""
    from effcomm.allocator import tune_malloc

    t0 = time.perf_counter()
    tune_malloc()  # as the local workers do (never changes a result)
    out = play_chunk(job)
    return out, time.perf_counter() - t0


def _task_spec(spec: str) -> str:
    """A checkpoint path made absolute for the tasks (which may not run in this folder)."""
    return str(Path(spec).resolve()) if Path(spec).is_file() else spec


class RayBackend:
    """Ray tasks: evaluation chunks (one CPU each) and training runs (``threads`` CPUs each).

    Connects to ``address`` (or ``RAY_ADDRESS``) if given, else starts a local Ray instance with
    ``num_cpus`` CPUs (default: all); an instance this process already runs is used as it is.

    :param address: ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT`` of a running cluster.
    :param num_cpus: CPUs of a local instance (ignored when connecting to a cluster).
    """

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        address = address if address is not None else (os.environ.get("RAY_ADDRESS") or None)
        if address is not None:
            check_address(address)
        if num_cpus is not None:
            check_counts(1, 0, 1, num_cpus)
        try:
            import ray
        except ImportError:
            raise ValueError("--backend ray needs Ray: pip install -e '.[ray]' -c constraints.txt") from None
        self._ray = ray
        self._owns = not ray.is_initialized()
        if not self._owns:
            return
        options: dict[str, Any] = {"logging_level": "WARNING", "log_to_driver": False}
        try:
            if address is None:
                ray.init(num_cpus=num_cpus, include_dashboard=False, **options)
            else:
                ray.init(address=address, **options)
        except ConnectionError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"cannot connect to Ray at {address}: {msg}") from None

    def _gather(self, refs: dict[Any, Any]) -> Generator[tuple[Any, Any], None, None]:
        """``(key, value)`` of each task as it finishes; the unfinished ones are cancelled on any exit."""
        ray = self._ray
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    yield refs[ref], ray.get(ref)
        finally:
            for ref in pending:
                ray.cancel(ref)

    def evaluate(
        self,
        points: Sequence[EvalPoint],
        rules: Sequence[StoppingRule],
        seed: int,
        chunk_size: int,
        on_result: Callable[[int, EvalResult], None],
        states: Sequence[Path | None] | None = None,
    ) -> list[EvalResult]:
        """Fixed counts: every chunk of every point submitted at once. Sequential rules: each point runs in
        rounds (:class:`~effcomm.stopping.BlockRun`), its next round submitted when its last one is in, its
        chunks spread over the cluster's CPUs shared by the points still running. A task whose worker dies
        is run again (up to :data:`RAY_TASK_RETRIES` times). ``states`` is not used: the points' episodes
        live on the cluster, and a point is kept (by :func:`sweep_eval`) once it is finished."""
        ray = self._ray
        task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(_play_timed)
        cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
        specs = [_task_spec(p.policy) for p in points]
        runs: list[BlockRun | None] = [BlockRun(r) if r.sequential else None for r in rules]
        fixed_parts: list[dict[int, Any]] = [{} for _ in points]
        fixed_left = [0] * len(points)
        seconds = [0.0] * len(points)
        results: list[EvalResult | None] = [None] * len(points)
        refs: dict[Any, tuple[int, int]] = {}

        def submit(i: int, ranges: Sequence[tuple[int, int]]) -> None:
            for start, stop in ranges:
                refs[task.remote((specs[i], points[i].config, seed, start, stop))] = (i, start)

        def finish(i: int, parts: Sequence[EpisodeOutcomes], stop: str) -> None:
            # `seconds` of a Ray point: the sum of its tasks' times (they may run side by side).
            r, _ = summarize(points[i].policy, points[i].config, seed, parts, seconds[i], rules[i], stop)
            results[i] = r
            on_result(i, r)

        for i, rule in enumerate(rules):
            run = runs[i]
            if run is None:
                ranges = list(episode_chunks(rule.max_episodes, chunk_size))
                fixed_left[i] = len(ranges)
                submit(i, ranges)
        sequential = [i for i, run in enumerate(runs) if run is not None]
        lanes = max(1, cpus // max(1, len(sequential)))
        for i in sequential:
            run = runs[i]
            assert run is not None
            submit(i, run.plan(lanes, chunk_size))
        try:
            while refs:
                [ref], _ = ray.wait(list(refs), num_returns=1)
                i, start = refs.pop(ref)
                out, took = ray.get(ref)
                seconds[i] += took
                run = runs[i]
                if run is None:
                    fixed_parts[i][start] = out
                    fixed_left[i] -= 1
                    if fixed_left[i] == 0:
                        finish(i, [fixed_parts[i][k] for k in sorted(fixed_parts[i])], "fixed")
                        fixed_parts[i] = {}
                    continue
                run.add(start, out)
                if run.done:
                    for other in [r for r, (j, _) in refs.items() if j == i]:
                        ray.cancel(other)  # played beyond the stop: dropped
                        del refs[other]
                    assert run.stop is not None
                    finish(i, run.parts, run.stop)
                elif not any(j == i for j, _ in refs.values()):
                    running = sum(1 for j in sequential if results[j] is None)
                    submit(i, run.plan(max(1, cpus // max(1, running)), chunk_size))
        finally:
            for ref in refs:
                ray.cancel(ref)
        return [r for r in results if r is not None]

    def train(self, jobs: Sequence[TrainJob], on_done: Callable[[TrainJob, dict[str, Any]], None]) -> None:
        if not jobs:
            return
        cpus = self._ray.cluster_resources().get("CPU", 0)
        need = max(job.threads for job in jobs)
        if need > cpus:
            raise ValueError(f"a run asks for {need} CPUs (--threads) but the Ray cluster has {cpus:g}")
        task = self._ray.remote(run_training)
        refs = {
            task.options(num_cpus=job.threads).remote(job.command, str(job.run_dir), job.threads): job
            for job in jobs
        }
        with closing(self._gather(refs)) as finished:
            for job, outcome in finished:
                on_done(job, outcome)

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


def make_backend(name: str, address: str | None = None, workers: int | None = None) -> Backend:
    """The backend a name gives.

    :param name: ``local`` or ``ray``. :param address: a Ray cluster (``ray`` only).
    :param workers: ``local``: processes per point (default 1); ``ray``: CPUs of a local instance.
    :raises ValueError: unknown name, an address without Ray, a bad address (one line).
    """
    if name == "local":
        if address is not None:
            raise ValueError("--address needs --backend ray")
        return LocalBackend(workers or 1)
    if name == "ray":
        return RayBackend(address, workers)
    raise ValueError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")


@contextmanager
def _bar(total: int, progress: bool, desc: str) -> Iterator[Any]:
    if not progress:
        yield None
        return
    from tqdm.auto import tqdm

    bar = tqdm(total=total, unit="point", desc=desc)
    try:
        yield bar
    finally:
        bar.close()


def sweep_eval(
    points: Sequence[EvalPoint],
    episodes: int | None,
    seed: int,
    backend: Backend,
    chunk_size: int = DEFAULT_CHUNK,
    progress: bool = False,
    on_result: Callable[[EvalResult], None] | None = None,
    stopping: StoppingRule | None = None,
    caps: Mapping[str, int] | None = None,
    out: str | os.PathLike[str] | None = None,
    reuse: bool = True,
) -> list[EvalResult]:
    """Evaluate every point on ``backend`` over the same ``episodes`` episodes of ``seed`` (or those a
    stopping rule asks for).

    With ``out``, the sweep survives being killed: each finished point is saved at once in
    :func:`points_folder` (one JSON file, written atomically, under :func:`sweep_point_key`), the CSV is
    rewritten (atomically) with the rows finished so far, in grid order, and a later run reuses every
    saved point whose key is unchanged, so it plays only the points (on the local backend, the episodes)
    not yet finished and writes the CSV an uninterrupted run writes (``seconds`` aside: a reused row keeps
    the time it took when it was made).

    :param points: the grid (:func:`eval_points`). :param episodes: episodes per point (a fixed count;
        None with ``stopping``). :param seed: seed.
    :param backend: where to play. :param chunk_size: episodes per unit of work (whole blocks; never
        changes a result). :param progress: a progress bar over the points (stderr).
    :param on_result: called with each point's result as it finishes.
    :param stopping: a :class:`~effcomm.stopping.StoppingRule` instead of ``episodes``.
    :param caps: per policy spec, another cap (a fixed rule: another count) for its points.
    :param out: the CSV (:func:`write_csv`), written as the points finish; None: no file, nothing kept.
    :param reuse: reuse the points saved beside ``out`` (False: evaluate every point again).
    :return: the results in grid order.
    """
    rule = stopping_rule(episodes, stopping)
    check_counts(rule.max_episodes, seed, chunk_size, 1)
    if not points:
        raise ValueError("empty grid: no point to evaluate")
    rules = per_scheme_rules(rule, [p.policy for p in points], caps or {})
    folder = points_folder(out) if out is not None else None
    keys = [sweep_point_key(p, r, seed) for p, r in zip(points, rules, strict=True)] if folder else []
    results: list[EvalResult | None] = [None] * len(points)
    if folder is not None and reuse:
        results = [load_point(folder, key) for key in keys]
    todo = [i for i, r in enumerate(results) if r is None]
    with _bar(len(points), progress, "sweep eval") as bar:

        def show(r: EvalResult) -> None:
            if bar is not None:
                bar.update()
            if on_result is not None:
                on_result(r)

        def done(j: int, r: EvalResult) -> None:
            i = todo[j]
            results[i] = r
            if folder is not None and out is not None:
                save_point(folder, keys[i], r)
                _state_file(folder, keys[i]).unlink(missing_ok=True)  # the point's JSON holds it now
                write_csv(out, [r for r in results if r is not None])
            show(r)

        for r in results:
            if r is not None:
                show(r)
        if out is not None and len(todo) < len(points):
            write_csv(out, [r for r in results if r is not None])
        states = None
        if folder is not None:
            states = [_state_file(folder, keys[i]) for i in todo]
            if not reuse:
                for path in states:
                    path.unlink(missing_ok=True)  # evaluated again from the first episode
        if todo:
            backend.evaluate(
                [points[i] for i in todo], [rules[i] for i in todo], seed, chunk_size, done, states
            )
    missing = [i for i, r in enumerate(results) if r is None]
    if missing:
        raise RuntimeError(f"{len(missing)} of {len(points)} points were not evaluated")
    return [r for r in results if r is not None]


def points_folder(out: str | os.PathLike[str]) -> Path:
    """Where a sweep writing the CSV ``out`` keeps its finished points: ``sweep.csv`` -> ``sweep.points/``
    beside it (one JSON file per point; an unfinished local point's ``.npz`` state)."""
    path = Path(out)
    return path.with_name(path.stem + ".points")


def sweep_point_key(point: EvalPoint, rule: StoppingRule, seed: int) -> dict[str, Any]:
    """What identifies a finished point of a sweep: :func:`~effcomm.curves.point_key` (spec, checkpoint
    SHA-256, game, rule, seed) and :data:`~effcomm.evaluation.EVALUATION_VERSION`."""
    return {**point_key(point.policy, point.config, rule, seed), "version": EVALUATION_VERSION}


def _state_file(folder: Path, key: dict[str, Any]) -> Path:
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:24]
    return folder / f"{name}.npz"


def write_csv(path: str | os.PathLike[str], results: Sequence[EvalResult]) -> Path:
    """Write the results, one row each, to ``path`` atomically (columns :data:`SWEEP_CSV_FIELDS`; the
    channel's columns only when a row's channel is not AWGN, so AWGN sweeps keep their columns).

    :param path: the CSV file. :param results: the rows.
    """
    columns = SWEEP_CSV_FIELDS
    if all("channel" not in r.config for r in results):  # AWGN configs name no channel (to_dict)
        columns = tuple(f for f in columns if f not in CHANNEL_FIELDS)
    return atomic_write_text(path, results_csv(results, columns))


def _number(x: float) -> str:
    text = f"{x:g}"
    return text if float(text) == x else repr(float(x))


def run_folder(
    log_folder: str | os.PathLike[str], env_id: str, snr_db: float, steps_max: int, seed: int, context: bool
) -> Path:
    """``<log_folder>/rmaddpg/<EnvName>_snr<S>_T<N>_seed<K>[_nocontext]`` (``EnvName`` without the
    ``effcomm/`` prefix; ``S`` as short as it stays exact).

    :param log_folder: root. :param env_id: the env id. :param snr_db: SNR (dB). :param steps_max: episode
        length. :param seed: seed. :param context: whether the scout observes ξ.
    """
    name = f"{env_id.split('/', 1)[-1]}_snr{_number(snr_db + 0.0)}_T{steps_max}_seed{seed}"
    return Path(log_folder) / "rmaddpg" / (name if context else name + "_nocontext")


def run_state(run_dir: Path) -> str:
    """What a run folder holds: ``finished`` (its final model and a config recording the end),
    ``warm_start`` (an interrupted warm start), ``interrupted`` (a run stopped by Ctrl-C) or ``new``
    (anything else: the run starts again).

    :param run_dir: the folder.
    """
    import yaml

    if (run_dir / FINAL_MODEL).is_file():
        try:
            record = yaml.safe_load((run_dir / CONFIG).read_text())
        except (OSError, yaml.YAMLError):
            record = None
        if isinstance(record, dict) and record.get("finished"):
            return "finished"
    if (run_dir / WARM_START_CHECKPOINT).is_file():
        return "warm_start"
    if (run_dir / INTERRUPTED_MODEL).is_file():
        return "interrupted"
    return "new"


def effcomm_command() -> list[str]:
    """How to run ``effcomm`` with this interpreter: its console script beside it, else ``-m effcomm.cli``."""
    script = Path(sys.executable).with_name("effcomm")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "effcomm.cli"]


def train_jobs(
    snrs: Sequence[float],
    steps_list: Sequence[int],
    seeds: Sequence[int],
    context: bool = True,
    env_id: str | None = None,
    hyperparams: Sequence[str] = (),
    hyperparams_file: str | os.PathLike[str] | None = None,
    threads: int = 1,
    log_folder: str | os.PathLike[str] = TRAIN_LOG_FOLDER,
) -> list[TrainJob]:
    """The runs of a training grid (SNR-major, then steps_max, then seed), each with its folder, its
    ``effcomm train`` command (paths absolute: a Ray task may run elsewhere) and what it continues.

    :param snrs: SNRs (dB). :param steps_list: episode lengths. :param seeds: seeds.
    :param context: whether the scout observes ξ. :param env_id: the env id (default :data:`TRAIN_ENV_ID`,
        or :data:`TRAIN_ENV_ID_NO_CONTEXT` without context). :param hyperparams: ``KEY=VALUE`` overrides.
    :param hyperparams_file: a hyperparameters YAML file. :param threads: torch threads per run.
    :param log_folder: root of the run folders.
    :raises ValueError: an empty or repeated axis, a bad seed, env id or game parameter (one line).
    """
    from effcomm.envs.vec_env import config_for_env_id

    _check_axes(snr_db=snrs, steps_max=steps_list, seeds=seeds)
    for seed in seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seeds must be non-negative integers, got {seed!r}")
    check_counts(1, 0, 1, threads)
    env = env_id or (TRAIN_ENV_ID if context else TRAIN_ENV_ID_NO_CONTEXT)
    for s in snrs:
        for n in steps_list:
            config_for_env_id(env, snr_db=s, steps_max=n, context=context)  # validates the point
    extra: list[str] = []
    if not context:
        extra.append("--no-context")
    if hyperparams_file is not None:
        if not Path(hyperparams_file).is_file():
            raise ValueError(f"{hyperparams_file}: hyperparameters file not found")
        extra += ["--hyperparams-file", str(Path(hyperparams_file).resolve())]
    jobs = []
    for s in snrs:
        for n in steps_list:
            for seed in seeds:
                run_dir = run_folder(log_folder, env, s, n, seed, context)
                state = run_state(run_dir)
                resume = {
                    "warm_start": run_dir / WARM_START_CHECKPOINT,
                    "interrupted": run_dir / INTERRUPTED_MODEL,
                }.get(state)
                command = [
                    *effcomm_command(),
                    "train",
                    "--env-id",
                    env,
                    "--run-dir",
                    str(run_dir.resolve()),
                    "--seed",
                    str(seed),
                    f"--snr-db={float(s)!r}",
                    "--steps-max",
                    str(n),
                    "--threads",
                    str(threads),
                    *extra,
                    *(["--resume", str(resume.resolve())] if resume is not None else []),
                    *(["--hyperparams", *hyperparams] if hyperparams else []),
                ]
                jobs.append(TrainJob(float(s), n, seed, context, run_dir, tuple(command), threads, resume))
    return jobs


def run_training(command: Sequence[str], run_dir: str, threads: int = 1) -> dict[str, Any]:
    """Run one ``effcomm train`` command, its output appended to ``run_dir/train.log`` (also a Ray task).
    An interrupt is passed on to the run, which then saves what it has (``effcomm train``'s Ctrl-C).

    :param command: the command line. :param run_dir: the run's folder (created).
    :param threads: the run's threads (``OMP_NUM_THREADS`` unless set).
    :return: ``returncode``, ``seconds`` and ``error`` (the run's last ``error:`` line, or None).
    """
    folder = Path(run_dir)
    folder.mkdir(parents=True, exist_ok=True)
    env = {**os.environ}
    env.setdefault("OMP_NUM_THREADS", str(threads))
    t0 = time.perf_counter()
    log_path = folder / TRAIN_LOG
    with open(log_path, "ab") as log:
        proc = subprocess.Popen(list(command), stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            returncode = proc.wait()
        except KeyboardInterrupt:
            proc.send_signal(signal.SIGINT)
            proc.wait()
            raise
    error = None
    if returncode != 0:
        lines = [ln for ln in log_path.read_text(errors="replace").splitlines() if "error:" in ln]
        error = lines[-1].split("error:", 1)[1].strip() if lines else f"exit code {returncode}"
    return {"returncode": returncode, "seconds": round(time.perf_counter() - t0, 1), "error": error}


def sweep_train(
    jobs: Sequence[TrainJob],
    backend: Backend,
    progress: bool = False,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs whose folder holds no finished run on ``backend``; one record per job, as it ends
    (``status``: ``skipped``, ``trained`` or ``failed``).

    :param jobs: the grid (:func:`train_jobs`). :param backend: where to train.
    :param progress: a progress bar over the points (stderr). :param on_record: called with each record.
    :raises ValueError: a run refused its options (``effcomm train`` exit code 2): the sweep stops, since
        every run shares them.
    :return: the records, in the order the runs ended.
    """
    if not jobs:
        raise ValueError("empty grid: no run to train")
    records: list[dict[str, Any]] = []
    with _bar(len(jobs), progress, "sweep train") as bar:

        def emit(record: dict[str, Any]) -> None:
            records.append(record)
            if bar is not None:
                bar.update()
            if on_record is not None:
                on_record(record)

        def done(job: TrainJob, outcome: dict[str, Any]) -> None:
            if outcome["returncode"] == 2:
                raise ValueError(f"{job.run_dir}: {outcome['error']}")
            emit(job.record("trained" if outcome["returncode"] == 0 else "failed", **outcome))

        todo = []
        for job in jobs:
            if run_state(job.run_dir) == "finished":
                emit(job.record("skipped"))
            else:
                todo.append(job)
        backend.train(todo, done)
    return records
