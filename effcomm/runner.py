"""The episode loop: a :class:`~effcomm.policies.BatchedPolicy` plays a range of episodes of a seed.

This is the one loop through which every scheme is played (the evaluator, rollouts, a policy's own
``warm_up``, the agents' in-training evaluation): it imports only the game and the policy interface, so
heuristics and agents can use it without importing the evaluator (:mod:`effcomm.evaluation`).

Each step (paper Sec. III): the guide acts on o₁ = (p, g), the game applies the channel
``m̂ = P(m) + z``, the scout acts on o₂ = (m̂, p, ξ), the game moves the scout; episodes that ended
are dropped from the game and from the policy's memory in batches (:data:`DROP_FRACTION`), and between
drops a policy that defines ``mark_finished`` is told which of its rows have ended.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import EpisodeOutcomes, GuideScoutGame
from effcomm.policies import BatchedPolicy

__all__ = ["DROP_FRACTION", "StepHook", "run_episodes"]

#: Finished episodes are dropped from the working arrays once they are this fraction of the rows: small,
#: since a learned policy's rows cost far more than copying the arrays (at 0.2 about 4.6 % of a
#: checkpoint's actor rows were episodes already ended, at 0.02 about 0.2 %; the heuristics play no
#: slower, docs/results/speed-learners.md). Which rows are dropped when changes no episode.
DROP_FRACTION = 0.02

#: ``on_step(game, policy, m, a)``: called after each move with the game, the policy, the guide's
#: messages and the scout's actions of that step, before finished episodes are dropped.
StepHook = Callable[[GuideScoutGame, BatchedPolicy, np.ndarray, Any], None]


def run_episodes(
    policy: BatchedPolicy,
    config: GuideScoutConfig,
    seed: int,
    start: int,
    stop: int,
    on_step: StepHook | None = None,
) -> EpisodeOutcomes:
    """Play episodes ``start … stop-1`` of ``seed`` with ``policy`` through the decentralized game.

    Each step: the guide acts on o₁, the game applies the channel, the scout acts on o₂, the game moves
    the scout; episodes that ended are dropped from the game and from the policy's memory.

    :param policy: the scheme.
    :param config: game parameters.
    :param seed: run seed.
    :param start: first episode index (a multiple of :data:`~effcomm.envs.streams.BLOCK`).
    :param stop: one past the last episode index.
    :param on_step: called as ``on_step(game, policy, m, a)`` after each move, before finished
        episodes are dropped (used to trace rollouts and to measure diagnostics). ``game.ids`` are
        the running episodes' indices relative to ``start``.
    :returns: the per-episode outcomes of episodes ``start … stop-1``, in episode order.
    """
    game = GuideScoutGame.from_seed(config, seed, start, stop, compute_reward=False)
    policy.reset(stop - start, config)
    mark_finished = getattr(policy, "mark_finished", None)
    for _ in range(config.steps_max):
        m = policy.guide(game.guide_observation())
        game.transmit(m)
        a = policy.scout(game.scout_observation())
        game.move(a)
        if on_step is not None:
            on_step(game, policy, m, a)
        keep = game.drop_finished(DROP_FRACTION)
        if game.n_live == 0:
            break
        if keep is not None:
            policy.keep(keep)
        elif mark_finished is not None and game.n_live < game.n_running:
            mark_finished(~game.live)  # ended, not yet dropped: their actions are ignored
    return game.outcomes
