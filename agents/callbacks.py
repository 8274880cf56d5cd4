"""Training callbacks: atomic checkpoints and a periodic batched, decentralized evaluation of p_fail.

At each evaluation :class:`BatchedEvalCallback` also logs, to TensorBoard only, P_fail's Wilson interval and
two small pictures of the current policy (:class:`EvalImages`): the guide's constellation split by ξ and
coloured by the phase of g − p (the data of :func:`effcomm.constellations.collect_messages`), and one
evaluation episode drawn by :class:`effcomm.render.FrameRenderer`.
"""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import Image, Logger

from agents.loading import RMADDPGBatchedPolicy, play_episodes
from effcomm.envs.config import GuideScoutConfig
from effcomm.io import atomic_write_bytes, atomic_write_text


def save_atomic(model: BaseAlgorithm, path: str | Path) -> Path:
    """``model.save`` into memory, then an atomic write, so a crash never leaves a truncated zip.

    :param model: the algorithm. :param path: destination (``.zip`` added if missing).
    """
    path = Path(path)
    if path.suffix != ".zip":
        path = path.with_name(path.name + ".zip")
    buffer = io.BytesIO()
    model.save(buffer)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def append_csv_row(path: Path, row: dict[str, Any]) -> None:
    """Append ``row`` to the CSV at ``path`` (header first when the file is new; the row's keys are the
    columns). :param path: the CSV. :param row: one evaluation."""
    new = not path.exists()
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(row))
        if new:
            writer.writeheader()
        writer.writerow(row)


def set_aside_rows_after(path: Path, timesteps: int, column: str = "timesteps") -> int:
    """Move the rows of the evaluations CSV at ``path`` made after ``timesteps`` to
    ``<stem>_abandoned.csv`` beside it (appended; both files written atomically); return how many moved.

    A run resumed from a checkpoint older than its last evaluation repeats those timesteps: the rows of the
    abandoned continuation are kept, apart, so ``evaluations.csv`` is one trajectory.

    :param path: the ``evaluations.csv``. :param timesteps: the resumed checkpoint's ``num_timesteps``.
    :param column: the column counting progress (``warm_updates`` in ``warm_start_evaluations.csv``).
    """
    if not path.exists():
        return 0
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        fields, rows = list(reader.fieldnames or []), list(reader)
    later = [row for row in rows if int(row[column]) > timesteps]
    if not later:
        return 0
    aside = path.with_name(f"{path.stem}_abandoned.csv")
    previous = aside.read_text() if aside.exists() else ""

    def text(header: bool, chosen: list[dict[str, str]]) -> str:
        out = io.StringIO()
        writer = csv.DictWriter(out, fieldnames=fields, lineterminator="\r\n")
        if header:
            writer.writeheader()
        writer.writerows(chosen)
        return out.getvalue()

    atomic_write_text(aside, previous + text(not previous, later))
    atomic_write_text(path, text(True, [row for row in rows if int(row[column]) <= timesteps]))
    return len(later)


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's :class:`CheckpointCallback`, writing each checkpoint atomically (temp file + rename)."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            path = self._checkpoint_path(extension="zip")
            save_atomic(self.model, path)
            if self.verbose >= 2:
                print(f"Saving model checkpoint to {path}")
        return True


#: Output formats an image is not written to (SB3 writes images to TensorBoard only).
IMAGE_EXCLUDE = ("stdout", "log", "json", "csv")


class EvalImages:
    """Two small RGB pictures of a policy for TensorBoard, drawn on canvases laid out once (blitting).

    * :meth:`constellation`: the guide's messages on the complex plane over ``episodes`` played episodes
      (:func:`effcomm.constellations.collect_messages`: episodes ``0 … episodes-1`` of ``seed``), one panel
      per context bit ξ = 0 / 1, each message coloured by the direction (phase) of u = g − p the guide
      saw — the top row of ``effcomm constellations``' figure. That figure's constrained layout costs about
      a second per call; this one is laid out once and redrawn in tens of milliseconds.
    * :meth:`rollout`: the last frame of one episode (:class:`effcomm.render.FrameRenderer` via
      :func:`effcomm.render.trace_frames`): the scout's path, the treasure, the ξ window and the messages.
      The episode is episode 0 of a one-episode run of ``seed`` (played by the evaluator's loop,
      :func:`effcomm.runner.run_episodes`; its channel noise is not that of the evaluator's episode 0 of a
      longer run, see :func:`effcomm.rollout.trace_episode`, which plays a whole block for that).

    :param config: the game.
    :param seed: episode stream (the in-training evaluation set's).
    :param episodes: episodes played for the constellation.
    :param max_points: messages drawn per panel at most (a seeded random subset).
    :param size: pixel size ``(width, height)`` of each picture.
    """

    def __init__(
        self,
        config: GuideScoutConfig,
        seed: int,
        episodes: int = 128,
        max_points: int = 1500,
        size: tuple[int, int] = (480, 240),
    ) -> None:
        if episodes < 1 or max_points < 1:
            raise ValueError(f"episodes and max_points must be >= 1, got {episodes}, {max_points}")
        from effcomm.channel import make_channel

        self.config = config
        self.channel = make_channel(config)
        self.seed = seed
        self.episodes = episodes
        self.max_points = max_points
        self.size = size
        self._constellation: dict[str, Any] | None = None
        self._frames: Any = None

    def _require_symbols(self) -> None:
        """Refuse, in one line, a binary channel: the pictures draw complex symbols."""
        channel = self.channel
        if channel.bits:
            raise ValueError(
                f"EvalImages draws complex symbols: the {channel.describe()} channel's messages are "
                f"{channel.bits} signs a step"
            )

    def _constellation_canvas(self) -> dict[str, Any]:
        """The constellation's figure, laid out and drawn once; the artists that change are animated."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle

        dpi = 80
        fig = Figure(figsize=(self.size[0] / dpi, self.size[1] / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        axes = fig.subplots(1, 2, sharex=True, sharey=True)
        fig.subplots_adjust(left=0.08, right=0.86, bottom=0.12, top=0.84, wspace=0.12)
        scatters, titles = [], []
        for col, ax in enumerate(axes):
            ax.add_patch(Circle((0.0, 0.0), 1.0, fill=False, ls=":", ec="k", lw=0.8))
            ax.axhline(0.0, color="0.85", lw=0.5)
            ax.axvline(0.0, color="0.85", lw=0.5)
            sc = ax.scatter(
                np.zeros(0), np.zeros(0), c=np.zeros(0), cmap="twilight", vmin=-np.pi, vmax=np.pi, s=3, lw=0
            )
            ax.set_xlim(-1.1, 1.1)
            ax.set_ylim(-1.1, 1.1)
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            ax.set_xlabel("Re m", fontsize=7)
            if col == 0:
                ax.set_ylabel("Im m", fontsize=7)
            title = ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", va="bottom", size=7)
            scatters.append(sc)
            titles.append(title)
        cax = fig.add_axes((0.88, 0.12, 0.025, 0.72))
        cb = fig.colorbar(scatters[0], cax=cax)
        cb.set_label("phase of g − p (rad)", fontsize=6)
        cb.ax.tick_params(labelsize=6)
        head = fig.text(0.5, 0.985, "", ha="center", va="top", size=7)
        dynamic = [*scatters, *titles, head]
        for artist in dynamic:
            artist.set_animated(True)
        canvas.draw()
        return {
            "fig": fig,
            "canvas": canvas,
            "scatters": scatters,
            "titles": titles,
            "head": head,
            "dynamic": dynamic,
            "background": canvas.copy_from_bbox(fig.bbox),
        }

    def constellation(self, policy: Any, label: str = "") -> np.ndarray:
        """The guide's constellation of ``policy`` as an ``(H, W, 3) uint8`` array.

        :param policy: a :class:`~effcomm.policies.BatchedPolicy` (e.g. the training model's actors).
        :param label: text above the panels (e.g. the training step).
        """
        self._require_symbols()
        from effcomm.constellations import collect_messages

        messages = collect_messages(policy, self.config, self.episodes, self.seed)
        if self._constellation is None:
            self._constellation = self._constellation_canvas()
        c = self._constellation
        rng = np.random.default_rng(self.seed)
        angle = np.arctan2(messages.uy, messages.ux)
        power = messages.m.real**2 + messages.m.imag**2
        for value, sc, title in zip((False, True), c["scatters"], c["titles"], strict=True):
            idx = np.flatnonzero(messages.xi == value)
            shown = rng.permutation(idx)[: self.max_points]
            sc.set_offsets(np.column_stack([messages.m.real[shown], messages.m.imag[shown]]).reshape(-1, 2))
            sc.set_array(angle[shown])
            mean_p = f", mean |m|² {power[idx].mean():.2f}" if idx.size else ""
            title.set_text(f"ξ = {int(value)}: {idx.size} messages{mean_p}")
        snr = f"SNR {self.config.snr_db:g} dB, {self.episodes} episodes"
        c["head"].set_text(f"guide's messages {label} ({snr})" if label else f"guide's messages ({snr})")
        return self._blit(c)

    @staticmethod
    def _blit(c: dict[str, Any]) -> np.ndarray:
        """Restore the drawn background, draw the changing artists, return the RGB pixels.

        :param c: a canvas of :meth:`_constellation_canvas`.
        """
        c["canvas"].restore_region(c["background"])
        for artist in c["dynamic"]:
            c["fig"].draw_artist(artist)
        return np.ascontiguousarray(np.asarray(c["canvas"].buffer_rgba())[..., :3])

    def rollout(self, policy: Any, label: str = "") -> np.ndarray:
        """The last frame of one episode played by ``policy``, ``(H, W, 3) uint8``.

        :param policy: a :class:`~effcomm.policies.BatchedPolicy`.
        :param label: frame title.
        """
        self._require_symbols()
        from effcomm.channel import project_unit_disk
        from effcomm.render import FrameRenderer, trace_frames
        from effcomm.rollout import Trace
        from effcomm.runner import run_episodes

        config = self.config
        trace = Trace(treasure=np.zeros(2), start=np.asarray(config.start, dtype=np.float64))

        def record(game: Any, _policy: Any, m: np.ndarray, _a: Any) -> None:
            if game.ids.size == 0 or game.ids[0] != 0 or not game.live[0]:
                return
            trace.treasure = np.array([game.gx[0], game.gy[0]], dtype=np.float64)
            trace.positions.append(np.array([game.px[0], game.py[0]], dtype=np.float64))
            trace.messages.append(complex(project_unit_disk(np.asarray(m[0:1]))[0]))
            trace.received.append(complex(game.mhat[0]))
            trace.xi.append(bool(game.xi[0]))

        outcomes = run_episodes(policy, config, self.seed, 0, 1, on_step=record)
        trace.arrived = bool(outcomes.arrived[0])
        trace.steps = len(trace.positions)
        if self._frames is None:
            self._frames = FrameRenderer(config, size=self.size)
        result = "arrived" if trace.arrived else "failed"
        title = f"one episode {label}: {result}" if label else f"one episode: {result}"
        return self._frames.draw(trace_frames(trace, title=title)[-1])

    def close(self) -> None:
        """Release the figures."""
        if self._constellation is not None:
            self._constellation["fig"].clear()
            self._constellation = None
        if self._frames is not None:
            self._frames.close()
            self._frames = None


def record_evaluation(logger: Logger, row: dict[str, Any]) -> None:
    """Log an evaluation's row: ``eval/p_fail`` with its Wilson 95 % interval (``eval/p_fail_ci_low``,
    ``eval/p_fail_ci_high``), ``eval/median_final_distance``, ``eval/frac_reached_xi``, ``eval/mean_steps``.

    :param logger: SB3's logger. :param row: the evaluation (:class:`BatchedEvalCallback`'s row keys).
    """
    for key in ("p_fail", "median_final_distance", "frac_reached_xi", "mean_steps"):
        logger.record(f"eval/{key}", row[key])
    logger.record("eval/p_fail_ci_low", row["ci95_low"])
    logger.record("eval/p_fail_ci_high", row["ci95_high"])


def record_pictures(logger: Logger, images: EvalImages, policy: Any, label: str) -> None:
    """Log the constellation and rollout pictures of ``policy`` (TensorBoard only) and their cost:
    ``eval/constellation``, ``eval/rollout``, ``eval/image_seconds``.

    :param logger: SB3's logger. :param images: the pictures' canvases.
    :param policy: a :class:`~effcomm.policies.BatchedPolicy`. :param label: e.g. the training step.
    """
    start = time.perf_counter()
    constellation = images.constellation(policy, label)
    rollout = images.rollout(policy, label)
    logger.record("eval/constellation", Image(constellation, "HWC"), exclude=IMAGE_EXCLUDE)
    logger.record("eval/rollout", Image(rollout, "HWC"), exclude=IMAGE_EXCLUDE)
    logger.record("eval/image_seconds", time.perf_counter() - start, exclude=("stdout", "log"))


class BatchedEvalCallback(BaseCallback):
    """Every ``eval_freq`` vector steps, evaluate the guide and scout decentrally on a fixed episode set.

    Logs ``eval/p_fail`` with its Wilson 95 % interval (``eval/p_fail_ci_low``, ``eval/p_fail_ci_high``),
    ``eval/median_final_distance``, ``eval/frac_reached_xi`` and ``eval/mean_steps``, appends a row to
    ``evaluations.csv`` and keeps ``best_model.zip`` (lowest p_fail; ties broken by the median final
    distance) with ``best_model.json``. With ``images`` it also logs two pictures to TensorBoard only
    (:class:`EvalImages`): ``eval/constellation`` and ``eval/rollout``, and their cost
    ``eval/image_seconds`` (a few hundred milliseconds at most; not part of the row's ``seconds``).

    :param config: the game to evaluate on.
    :param n_episodes: size of the fixed evaluation set.
    :param seed: episode stream of the evaluation set (keep it apart from the final evaluation's).
    :param eval_freq: evaluate every this many calls (vector steps).
    :param log_dir: where ``best_model.zip``, ``best_model.json`` and ``evaluations.csv`` go.
    :param verbose: print each evaluation if >= 1.
    :param images: log the constellation and rollout pictures at each evaluation.
    :param image_episodes: episodes played for the constellation picture.
    """

    def __init__(
        self,
        config: GuideScoutConfig,
        n_episodes: int,
        seed: int,
        eval_freq: int,
        log_dir: str | Path,
        verbose: int = 0,
        images: bool = True,
        image_episodes: int = 128,
    ) -> None:
        super().__init__(verbose)
        self.config = config
        self.n_episodes = n_episodes
        self.eval_seed = seed
        self.eval_freq = eval_freq
        self.log_dir = Path(log_dir)
        self.best: tuple[float, float] | None = None
        self.last: dict[str, Any] = {}
        self.images = EvalImages(config, seed, episodes=image_episodes) if images else None

    def _init_callback(self) -> None:
        self.log_dir.mkdir(parents=True, exist_ok=True)
        best_json = self.log_dir / "best_model.json"
        if best_json.exists():  # resumed run: keep the previous best
            previous = json.loads(best_json.read_text())
            self.best = (previous["p_fail"], previous["median_final_distance"])

    def evaluate(self) -> dict[str, Any]:
        """Run the evaluation now and return its row (also logged)."""
        policy = self.model.policy
        policy.set_training_mode(False)
        start = time.perf_counter()
        result = play_episodes(self.batched_policy(policy), self.config, self.n_episodes, self.eval_seed)
        row = {
            "timesteps": self.num_timesteps,
            "updates": getattr(self.model, "_n_updates", 0),
            "train_episodes": getattr(self.model, "_episode_num", 0),
            **{k: v for k, v in result.to_dict().items() if k != "ci95"},
            "ci95_low": result.ci95[0],
            "ci95_high": result.ci95[1],
            "seconds": round(time.perf_counter() - start, 3),
            "wall": round(time.time(), 1),
        }
        record_evaluation(self.logger, row)
        if self.images is not None:
            self.record_images(policy)
        return row

    def batched_policy(self, policy: Any) -> Any:
        """The model's policy as the :class:`~effcomm.policies.BatchedPolicy` that is evaluated (R-MADDPG's
        actors here; another learner's callback overrides it). :param policy: ``self.model.policy``."""
        return RMADDPGBatchedPolicy(policy)

    def record_images(self, policy: Any) -> None:
        """Log the constellation and rollout pictures of ``policy`` (TensorBoard only).

        :param policy: the model's :class:`~agents.rmaddpg.policies.RMADDPGPolicy`.
        """
        assert self.images is not None
        label = f"@ {self.num_timesteps} steps"
        record_pictures(self.logger, self.images, self.batched_policy(policy), label)

    def _on_training_end(self) -> None:
        """Release the pictures' figures (made again if the callback evaluates later)."""
        if self.images is not None:
            self.images.close()

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.n_calls % self.eval_freq != 0:
            return True
        self.evaluate_and_record()
        self.logger.dump(self.num_timesteps)
        return True

    def evaluate_and_record(self) -> dict[str, Any]:
        """Evaluate now, append the row to ``evaluations.csv`` and keep the best model; returns the row."""
        row = self.evaluate()
        self.last = row
        append_csv_row(self.log_dir / "evaluations.csv", row)
        key = (row["p_fail"], row["median_final_distance"])
        if self.best is None or key < self.best:
            self.best = key
            save_atomic(self.model, self.log_dir / "best_model.zip")
            atomic_write_text(self.log_dir / "best_model.json", json.dumps(row, indent=2) + "\n")
        self.logger.record("eval/best_p_fail", self.best[0])
        if self.verbose >= 1:
            print(
                f"eval @ {row['timesteps']} steps / {row['updates']} updates: p_fail {row['p_fail']:.4g} "
                f"(best {self.best[0]:.4g}), median dist {row['median_final_distance']:.3g}, "
                f"xi reached {row['frac_reached_xi']:.3f}, {row['seconds']:.1f}s",
                flush=True,
            )
        return row
