"""Heuristic (hand-designed) schemes; importing this registers them as policies."""

from __future__ import annotations

from effcomm.heuristics.hc import HCOptions, HeuristicMMSE, HeuristicTwoPhase
from effcomm.policies import register_policy

register_policy("hc-mmse", lambda **options: HeuristicMMSE(HCOptions(**options)))
register_policy("hc-2phase", lambda **options: HeuristicTwoPhase(HCOptions(**options)))

from effcomm.heuristics.search import HeuristicSearch  # noqa: E402  (registers hc-search)

__all__ = ["HCOptions", "HeuristicMMSE", "HeuristicSearch", "HeuristicTwoPhase"]
