"""Heuristic (hand-designed) schemes, and the one place where the built-in policies are registered.

:mod:`effcomm.policies` imports this package (``BUILTIN_MODULES``) the first time its registry is used.
"""

from __future__ import annotations

from effcomm.heuristics.halves import DecentralizedHC, GuideHalf, PublicRules, ScoutHalf
from effcomm.heuristics.hc import HCOptions, HeuristicMMSE, HeuristicTwoPhase
from effcomm.heuristics.search import HeuristicSearch, SearchOptions
from effcomm.heuristics.search_halves import DecentralizedSearch, SearchRules
from effcomm.policies import BatchedPolicy, register_policy

__all__ = [
    "DecentralizedHC",
    "DecentralizedSearch",
    "GuideHalf",
    "HCOptions",
    "HeuristicMMSE",
    "HeuristicSearch",
    "HeuristicTwoPhase",
    "PublicRules",
    "ScoutHalf",
    "SearchOptions",
    "SearchRules",
    "make_hc",
    "make_search",
]


def make_hc(options: HCOptions, mmse: bool = False) -> BatchedPolicy:
    """HC (2 Phase) (HC (MMSE) with ``mmse=True``) under ``options.info``: the shared-knowledge scheme
    (``"shared"``, the default) or the one whose halves share nothing (``"decentralized"``)."""
    if options.info == "decentralized":
        return DecentralizedHC(two_phase=options.two_phase and not mmse, pilot=options.pilot)
    return HeuristicMMSE(options) if mmse else HeuristicTwoPhase(options)


register_policy("hc-mmse", lambda **options: make_hc(HCOptions(**options), mmse=True))
register_policy("hc-2phase", lambda **options: make_hc(HCOptions(**options)))


def make_search(options: SearchOptions) -> BatchedPolicy:
    """HC (Search) under ``options.info``: the one whose halves share nothing (``"decentralized"``, the
    default; of the options, ``search``, ``xi_split``, ``split_below`` and ``backend`` apply to it) or
    the shared-knowledge scheme (``"shared"``)."""
    if options.info == "decentralized":
        rules = SearchRules(search=options.search, xi_split=options.xi_split, split_below=options.split_below)
        return DecentralizedSearch(rules, options.backend)
    return HeuristicSearch(options)


register_policy("hc-search", lambda **options: make_search(SearchOptions(**options)))
