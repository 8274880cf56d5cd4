"""Decentralized execution of a trained R-MADDPG checkpoint (paper Sec. IV-B, "During testing …").

:func:`load_batched_policy` turns an ``RMADDPG`` zip into a :class:`effcomm.policies.BatchedPolicy`: the
trained guide π_θ1 and scout π_θ2 run as *separate* callables, each on its own observation (o₁ = (p, g),
o₂ = (m̂, p, ξ)) and its own memory (b₁, b₂), batched in torch under ``no_grad``; the environment, not the
policy, applies the channel and its noise. :func:`play_episodes` runs any batched policy over a fixed
set of episodes and reports p_fail and the learning diagnostics used during training (median final
distance, fraction of episodes that reach ξ = 1).
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, GuideScoutGame, ScoutObservation, linf
from effcomm.evaluation import episode_chunks, run_episodes, wilson_interval

if TYPE_CHECKING:
    from agents.rmaddpg import RMADDPG, RMADDPGPolicy


RMADDPG_POLICY_MODULE = "agents.rmaddpg.policies"


class RMADDPGBatchedPolicy:
    """The guide and scout of an :class:`~agents.rmaddpg.policies.RMADDPGPolicy` as separate agents.

    :param policy: the trained policy (its online actors are used; the critic is not).
    :param name: name reported by the evaluator.
    """

    def __init__(self, policy: RMADDPGPolicy, name: str = "rmaddpg") -> None:
        self.policy = policy
        self.name = name
        self._b1 = torch.zeros((0, policy.gru_size))
        self._b2 = torch.zeros((0, policy.gru_size))
        self._k = policy.k

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Zero memories for ``n`` episodes. The network keeps the world size and k it was trained with.

        :param n: number of episodes. :param config: the game's parameters (its k scales the steps).
        """
        self._b1 = torch.zeros((n, self.policy.gru_size))
        self._b2 = torch.zeros((n, self.policy.gru_size))
        self._k = float(config.k)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """π_θ1: complex messages ``(n,)`` (|m| ≤ 1) from o₁ = (p, g) and the guide's memory b₁."""
        x = torch.from_numpy(np.stack([obs.px, obs.py, obs.gx, obs.gy], axis=1).astype(np.float32))
        with torch.no_grad():
            m, self._b1 = self.policy.guide(x, self._b1)
        m64 = m.numpy().astype(np.float64)
        return m64[:, 0] + 1j * m64[:, 1]

    def scout(self, obs: ScoutObservation) -> np.ndarray:
        """π_θ2: steps ``(n, 2)`` in world units from o₂ = (m̂, p, ξ) and the scout's memory b₂ (never g)."""
        mhat = np.stack([obs.mhat.real, obs.mhat.imag], axis=1).astype(np.float32)
        scout_obs = np.stack([obs.px, obs.py, np.asarray(obs.xi, dtype=np.float64)], axis=1)
        with torch.no_grad():
            a, self._b2 = self.policy.scout(
                torch.from_numpy(mhat), torch.from_numpy(scout_obs.astype(np.float32)), self._b2
            )
        return self._k * a.numpy().astype(np.float64)

    def keep(self, mask: np.ndarray) -> None:
        """Drop the memories of the episodes that ended. :param mask: ``(n,)`` True for the ones kept."""
        idx = torch.from_numpy(np.flatnonzero(mask))
        self._b1 = self._b1.index_select(0, idx)
        self._b2 = self._b2.index_select(0, idx)


def _fail(path: Path, why: str) -> ValueError:
    return ValueError(f"{path}: {why}")


def load_rmaddpg(path: str | Path) -> RMADDPG:
    """Load an R-MADDPG checkpoint, with a one-line ``ValueError`` for anything that is not one.

    :param path: the ``.zip`` written by ``RMADDPG.save`` (or the training CLI).
    :raises ValueError: missing file, not a readable zip (e.g. truncated), or another algorithm's model.
    """
    from agents.rmaddpg import RMADDPG

    p = Path(path)
    if not p.is_file():
        raise _fail(p, "checkpoint not found")
    try:
        with zipfile.ZipFile(p) as archive:
            bad = archive.testzip()
            if bad is not None:
                raise _fail(p, f"corrupt checkpoint (bad member {bad})")
            names = set(archive.namelist())
            if "data" not in names or "policy.pth" not in names:
                raise _fail(p, "not a Stable-Baselines3 checkpoint (no data/policy.pth)")
            data = json.loads(archive.read("data").decode("utf-8"))
    except (zipfile.BadZipFile, EOFError, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(p, f"unreadable or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    policy = data.get("policy_class", {})
    module = policy.get("__module__", "?") if isinstance(policy, dict) else "?"
    name = data.get("algorithm_name", RMADDPG.algorithm_name)
    if name != RMADDPG.algorithm_name or module != RMADDPG_POLICY_MODULE:
        raise _fail(p, f"not an R-MADDPG checkpoint (policy from {module})")
    try:
        return RMADDPG.load(p, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any failure to rebuild is a bad checkpoint
        raise _fail(p, f"cannot load R-MADDPG checkpoint ({type(exc).__name__}: {exc})") from None


def load_batched_policy(path: str | Path) -> RMADDPGBatchedPolicy:
    """``effcomm eval --policy PATH.zip``: the checkpoint's guide and scout as a batched policy.

    :param path: R-MADDPG checkpoint.
    :raises ValueError: see :func:`load_rmaddpg`.
    """
    model = load_rmaddpg(path)
    model.policy.set_training_mode(False)
    return RMADDPGBatchedPolicy(model.policy, name=f"rmaddpg:{Path(path).name}")


@dataclass
class PlayResult:
    """Outcome of :func:`play_episodes` over a fixed episode set."""

    episodes: int
    failures: int
    p_fail: float
    ci95: tuple[float, float]
    mean_steps: float
    median_final_distance: float
    frac_reached_xi: float

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def play_episodes(
    policy: Any, config: GuideScoutConfig, episodes: int, seed: int, chunk_size: int = 65536
) -> PlayResult:
    """Run a :class:`~effcomm.policies.BatchedPolicy` decentrally on episodes ``0 … episodes-1`` of ``seed``
    (the evaluator's episode loop), also measuring the final l∞ distance and whether ξ = 1 was reached.

    :param policy: the batched policy (``reset``/``guide``/``scout``/``keep``).
    :param config: the game.
    :param episodes: number of episodes.
    :param seed: episode stream.
    :param chunk_size: episodes per batch (rounded to whole stream blocks).
    """
    steps_all, arrived_all, dist_all, xi_all = [], [], [], []
    for start, stop in episode_chunks(episodes, chunk_size):
        n = stop - start
        reached = np.zeros(n, dtype=bool)
        final = np.full(n, np.nan)

        def track(
            game: GuideScoutGame, _policy: Any, _m: np.ndarray, _a: Any, reached: np.ndarray = reached,
            final: np.ndarray = final,
        ) -> None:
            d = linf(game.gx - game.px, game.gy - game.py)
            live = game.live
            reached[game.ids[live]] |= d[live] <= config.k / 2.0
            ended = game.just_finished
            final[game.ids[ended]] = d[ended]

        out = run_episodes(policy, config, seed, start, stop, on_step=track)
        steps_all.append(out.steps)
        arrived_all.append(out.arrived)
        dist_all.append(final)
        xi_all.append(reached)
    arrived = np.concatenate(arrived_all)
    failures = int((~arrived).sum())
    return PlayResult(
        episodes=int(episodes),
        failures=failures,
        p_fail=failures / max(episodes, 1),
        ci95=wilson_interval(failures, episodes),
        mean_steps=float(np.concatenate(steps_all).mean()),
        median_final_distance=float(np.nanmedian(np.concatenate(dist_all))),
        frac_reached_xi=float(np.concatenate(xi_all).mean()),
    )
