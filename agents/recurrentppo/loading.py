"""Decentralized execution of a RecurrentPPO checkpoint of the turn-taking face (``effcomm eval --policy``).

:class:`RecurrentPPOBatchedPolicy` plays a trained :class:`~agents.recurrentppo.policies.TurnLstmPolicy`
as a :class:`effcomm.policies.BatchedPolicy` through :func:`effcomm.runner.run_episodes`: ``guide(o₁)``
and ``scout(o₂)`` build the turn observations of :mod:`agents.recurrentppo.env` (so the numbers are the
training face's), run the actor on all running episodes at once (one batched LSTM step under
``inference_mode``) and take the deterministic action (the Gaussian's mean, clipped to the box, as SB3's
``predict(deterministic=True)``); the guide's is the message ``Re m + i Im m`` (the game projects it onto
the unit disk and applies the channel), the scout's the move ``k·a``. The scout's call receives a
:class:`~effcomm.envs.game.ScoutObservation`, which has no treasure field, and updates only the scout's
half of the memory.

Importing this module registers the loader ``recurrentppo`` with the core
(:func:`effcomm.policies.register_loader`); :func:`register` is also the entry point
``effcomm.loaders: recurrentppo``. It claims the ``.zip`` files whose SB3 ``data`` names this package's
policy class and leaves every other zip (R-MADDPG's) to the other loaders.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from agents.loading import checkpoint_policy_module
from agents.recurrentppo.env import guide_turn_obs, scout_turn_obs
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.policies import register_loader

if TYPE_CHECKING:
    from sb3_contrib import RecurrentPPO

    from agents.recurrentppo.policies import TurnLstmPolicy

#: The module of the policy class this loader reads (recorded in every checkpoint's ``data``).
POLICY_MODULE = "agents.recurrentppo.policies"


class RecurrentPPOBatchedPolicy:
    """The guide and scout of a :class:`~agents.recurrentppo.policies.TurnLstmPolicy`, batched.

    :param policy: the trained policy (its actor; the critic is not used).
    :param name: name reported by the evaluator.
    """

    def __init__(self, policy: TurnLstmPolicy, name: str = "recurrentppo") -> None:
        self.policy = policy
        self.name = name
        self.device = policy.device
        self._k = policy.k
        self._state = self._zeros(0)

    def _zeros(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        shape = (1, n, self.policy.lstm_actor.hidden_size)
        return torch.zeros(shape, device=self.device), torch.zeros(shape, device=self.device)

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        """Zero memories for ``n`` episodes of ``config``, whose world (H, W, k) must be the one the
        networks were trained for (SNR, steps_max and context may differ: the game applies them).

        :param n: number of episodes. :param config: the game's parameters.
        :raises ValueError: the checkpoint's world differs from the game's.
        """
        trained = (*self.policy.world, self.policy.k)
        wanted = (float(config.height), float(config.width), float(config.k))
        if trained != wanted:
            raise ValueError(
                f"checkpoint {self.name} was built for another world than the game's: "
                f"(H, W, k) {trained} vs {wanted}"
            )
        self._state = self._zeros(n)
        self._k = float(config.k)

    def _act(self, rows: np.ndarray) -> np.ndarray:
        """Deterministic actions ``(n, 2)`` in ``[-1, 1]`` for turn observations ``rows``, one LSTM step."""
        obs = torch.from_numpy(rows).to(self.device)
        starts = torch.zeros(rows.shape[0], device=self.device)
        with torch.inference_mode():
            distribution, (h, c) = self.policy.get_distribution(obs, self._state, starts)
            self._state = (h, c)
            actions = distribution.get_actions(deterministic=True)
        return np.clip(actions.cpu().numpy().astype(np.float64), -1.0, 1.0)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """Messages ``(n,)`` from o₁ = (p, g) and the guide's memory b₁."""
        a = self._act(guide_turn_obs(obs.px, obs.py, obs.gx, obs.gy))
        return a[:, 0] + 1j * a[:, 1]

    def scout(self, obs: ScoutObservation) -> np.ndarray:
        """Steps ``(n, 2)`` in world units from o₂ = (m̂, p, ξ) and the scout's memory b₂ (never g)."""
        return self._k * self._act(scout_turn_obs(obs.mhat, obs.px, obs.py, obs.xi))

    def keep(self, mask: np.ndarray) -> None:
        """Drop the memories of the episodes that ended. :param mask: ``(n,)`` True for the ones kept."""
        idx = torch.from_numpy(np.flatnonzero(mask)).to(self.device)
        self._state = (self._state[0].index_select(1, idx), self._state[1].index_select(1, idx))


def load_recurrentppo(path: str | Path) -> RecurrentPPO:
    """Load a RecurrentPPO checkpoint of the turn-taking face, with a one-line ``ValueError`` otherwise.

    :param path: the ``.zip`` written by ``effcomm train --algo recurrentppo`` (``RecurrentPPO.save``).
    :raises ValueError: missing, unreadable or truncated file, or another learner's checkpoint.
    """
    from sb3_contrib import RecurrentPPO

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: checkpoint not found")
    try:
        with zipfile.ZipFile(p) as archive:
            bad = archive.testzip()
    except (zipfile.BadZipFile, EOFError, OSError) as exc:
        raise ValueError(f"{p}: unreadable or truncated checkpoint ({type(exc).__name__}: {exc})") from None
    if bad is not None:
        raise ValueError(f"{p}: corrupt checkpoint (bad member {bad})")
    module = checkpoint_policy_module(p)
    if module != POLICY_MODULE:
        raise ValueError(f"{p}: not a RecurrentPPO checkpoint of the turn-taking face (policy from {module})")
    try:
        return RecurrentPPO.load(p, device="cpu")
    except Exception as exc:  # noqa: BLE001 - any failure to rebuild is a bad checkpoint
        raise ValueError(f"{p}: cannot load RecurrentPPO checkpoint ({type(exc).__name__}: {exc})") from None


def load_batched_policy(path: str | Path) -> RecurrentPPOBatchedPolicy:
    """``effcomm eval --policy PATH.zip``: the checkpoint's guide and scout as a batched policy.

    :param path: RecurrentPPO checkpoint. :raises ValueError: see :func:`load_recurrentppo`.
    """
    import multiprocessing

    if multiprocessing.parent_process() is not None:
        torch.set_num_threads(1)  # an evaluator worker: one thread each, the workers share the cores
    model = load_recurrentppo(path)
    model.policy.set_training_mode(False)
    return RecurrentPPOBatchedPolicy(model.policy, name=f"recurrentppo:{Path(path).name}")  # type: ignore[arg-type]


def is_recurrentppo_checkpoint(spec: str) -> bool:
    """Whether ``spec`` is a readable ``.zip`` saved with this package's policy (reads its ``data``).

    :param spec: a ``--policy`` spec.
    """
    return Path(spec).suffix == ".zip" and checkpoint_policy_module(spec) == POLICY_MODULE


def register() -> None:
    """Register the ``recurrentppo`` checkpoint loader with :mod:`effcomm.policies` (idempotent; the
    ``effcomm.loaders`` entry point)."""
    register_loader(
        "recurrentppo", is_recurrentppo_checkpoint, load_batched_policy, "RecurrentPPO turn-taking *.zip"
    )


register()


__all__ = [
    "POLICY_MODULE",
    "RecurrentPPOBatchedPolicy",
    "is_recurrentppo_checkpoint",
    "load_batched_policy",
    "load_recurrentppo",
    "register",
]
