"""Heuristic (hand-designed) schemes, and the one place where the built-in policies are registered.

:mod:`effcomm.policies` imports this package (``BUILTIN_MODULES``) the first time its registry is used.
"""

from __future__ import annotations

from effcomm.heuristics.hc import HCOptions, HeuristicMMSE, HeuristicTwoPhase
from effcomm.heuristics.search import HeuristicSearch, SearchOptions
from effcomm.policies import register_policy

__all__ = ["HCOptions", "HeuristicMMSE", "HeuristicSearch", "HeuristicTwoPhase", "SearchOptions"]

register_policy("hc-mmse", lambda **options: HeuristicMMSE(HCOptions(**options)))
register_policy("hc-2phase", lambda **options: HeuristicTwoPhase(HCOptions(**options)))
register_policy("hc-search", lambda **options: HeuristicSearch(SearchOptions(**options)))
