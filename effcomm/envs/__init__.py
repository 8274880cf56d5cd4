"""Environments: the guide–scout MA-POMDP (paper Sec. III) and its Gymnasium registrations."""

from __future__ import annotations

from typing import Any

import gymnasium

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import (
    EpisodeOutcomes,
    GuideObservation,
    GuideScoutGame,
    ScoutObservation,
    StepResult,
)
from effcomm.envs.guide_scout import GuideScoutEnv
from effcomm.envs.rules import context_bit, shaping_reward

ENV_IDS: dict[str, dict[str, Any]] = {
    # The paper's setting (Sec. V): 512×512, k = 32, steps_max = 45, SNR 0 dB.
    "effcomm/GuideScout-v0": {},
    # The paper's no-context ablation (the scout does not observe ξ).
    "effcomm/GuideScoutNoContext-v0": {"context": False},
    # A small world for smoke tests and quick experiments.
    "effcomm/GuideScoutSmall-v0": {"height": 32, "width": 32, "k": 4.0, "steps_max": 20, "snr_db": 10.0},
    # One SNR-conditioned agent for every SNR of Fig. 1: each episode draws its SNR uniformly from
    # [−10, 5) dB and both agents observe it (obs["snr_db"]); evaluate its checkpoint at any fixed --snr-db.
    "effcomm/GuideScoutSNR-v0": {"snr_db_range": (-10.0, 5.0), "observe_snr": True},
}


def register_envs() -> None:
    """Register the Gymnasium ids in :data:`ENV_IDS` (idempotent; done on import)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="effcomm.envs.guide_scout:GuideScoutEnv", kwargs=kwargs)


register_envs()

__all__ = [
    "ENV_IDS",
    "EpisodeOutcomes",
    "GuideObservation",
    "GuideScoutConfig",
    "GuideScoutEnv",
    "GuideScoutGame",
    "ScoutObservation",
    "StepResult",
    "context_bit",
    "register_envs",
    "shaping_reward",
]
