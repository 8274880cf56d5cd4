"""Training callbacks: atomic checkpoints and a periodic batched, decentralized evaluation of p_fail."""

from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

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


class AtomicCheckpointCallback(CheckpointCallback):
    """SB3's :class:`CheckpointCallback`, writing each checkpoint atomically (temp file + rename)."""

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            path = self._checkpoint_path(extension="zip")
            save_atomic(self.model, path)
            if self.verbose >= 2:
                print(f"Saving model checkpoint to {path}")
        return True


class BatchedEvalCallback(BaseCallback):
    """Every ``eval_freq`` vector steps, evaluate the guide and scout decentrally on a fixed episode set.

    Logs ``eval/p_fail``, ``eval/median_final_distance``, ``eval/frac_reached_xi`` and ``eval/mean_steps``,
    appends a row to ``evaluations.csv`` and keeps ``best_model.zip`` (lowest p_fail; ties broken by the
    median final distance) with ``best_model.json``.

    :param config: the game to evaluate on.
    :param n_episodes: size of the fixed evaluation set.
    :param seed: episode stream of the evaluation set (keep it apart from the final evaluation's).
    :param eval_freq: evaluate every this many calls (vector steps).
    :param log_dir: where ``best_model.zip``, ``best_model.json`` and ``evaluations.csv`` go.
    :param verbose: print each evaluation if >= 1.
    """

    def __init__(
        self,
        config: GuideScoutConfig,
        n_episodes: int,
        seed: int,
        eval_freq: int,
        log_dir: str | Path,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.config = config
        self.n_episodes = n_episodes
        self.eval_seed = seed
        self.eval_freq = eval_freq
        self.log_dir = Path(log_dir)
        self.best: tuple[float, float] | None = None
        self.last: dict[str, Any] = {}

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
        batched = RMADDPGBatchedPolicy(policy)  # type: ignore[arg-type]
        result = play_episodes(batched, self.config, self.n_episodes, self.eval_seed)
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
        for key in ("p_fail", "median_final_distance", "frac_reached_xi", "mean_steps"):
            self.logger.record(f"eval/{key}", row[key])
        return row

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
        csv_path = self.log_dir / "evaluations.csv"
        new = not csv_path.exists()
        with csv_path.open("a", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)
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
