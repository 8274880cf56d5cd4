"""HC (Search) with ``info=decentralized``: a guide half and a scout half that share nothing.

Phase 1 is decentralized HC (2 Phase)'s (:mod:`effcomm.heuristics.halves`: the public record, the public
gain, the clip-aware decoder and the stall rule). Phase 2 starts, as there, on the step after ξ first
becomes 1; from the step after that on (the first phase-2 message is still HC's, folded into the
scout's Gaussian before it enters the grid posterior), the symbols are a map the guide computes from
o₁ = (g, p) alone, referenced to the scout's position with a public gain ``d₂`` (``phase2_gain``)::

    m = A·(clip(d₂·(g_x − p_x), −1, 1) + j·clip(d₂·(g_y − p_y), −1, 1)),   A = 1/√2,

so ``|m|² ≤ 1`` exactly and, per axis, the symbol says "below / here / above" (at ``d₂ = 2`` every
offset of half a cell or more is at full amplitude). The map is per axis, so the scout's grid posterior
keeps HC (Search)'s product form and its exact per-axis log-likelihood
``−(m̂_x − A·clip(d₂·(c_x − p_x), ±1))²/σ²`` is
:func:`~effcomm.heuristics.search_numpy.add_clipped`. The scout's side of HC (Search)'s phase 2 is kept
as it is: the grid posterior on the context box (entered from the phase-1 Gaussian, its variance at
least ``entry_var`` because the decentralized phase-1 estimate may be biased), the exclusion of the
cells stood on (termination), the move to the most probable unvisited cell and the ξ splits; they read
only o₂. HC (Search)'s residual symbols (``residual``) need the scout's posterior at the guide, and its
phase-1 options (``reference``, ``xi_phase1``, ``gain_scale``) HC's shared gain: they do not apply.

:class:`SearchGuideHalf` and :class:`SearchScoutHalf` are the halves; :class:`DecentralizedSearch` is the
:class:`~effcomm.policies.BatchedPolicy` wrapper that owns one of each and forwards.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from effcomm.channel import equalise, make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.heuristics.halves import GuideHalf, Halves, PublicRules, ScoutHalf
from effcomm.heuristics.search import Backend, make_backend
from effcomm.heuristics.search_store import DIAG, Entry, SearchStore, StepObs, StepOut, search_params

__all__ = ["DecentralizedSearch", "SearchGuideHalf", "SearchRules", "SearchScoutHalf"]


@dataclass(frozen=True)
class SearchRules:
    """The public rules of decentralized HC (Search): phase 1's (:class:`PublicRules`) and phase 2's.
    Chosen on seed 1 (docs/results/heuristics/shared-vs-decentralized.md), never on seed 0.

    :param phase1: decentralized HC's constants.
    :param phase2_gain: ``d₂``, the public gain of the phase-2 map.
    :param entry_var: the smallest per-axis variance of the phase-1 Gaussian the grid posterior starts
        from.
    :param search: exclude the cells stood on (HC (Search)'s ``search``).
    :param xi_split: ξ splits (HC (Search)'s ``xi_split``) below ``split_below``.
    :param split_below: the ξ-split threshold on the best cell's probability.
    """

    phase1: PublicRules = PublicRules()
    phase2_gain: float = 2.0
    entry_var: float = 1000.0
    search: bool = True
    xi_split: bool = True
    split_below: float = 0.3

    def __post_init__(self) -> None:
        if not (self.phase2_gain > 0.0 and self.entry_var > 0.0):
            raise ValueError("phase2_gain and entry_var must be > 0")
        if not 0.0 <= self.split_below <= 1.0:
            raise ValueError(f"split_below must be in [0, 1], got {self.split_below!r}")


def phase2_symbols(gain: float, ux: np.ndarray, uy: np.ndarray) -> np.ndarray:
    """The phase-2 map ``A·(clip(d₂u_x, ±1) + j·clip(d₂u_y, ±1))`` of the offsets ``u = g − p``."""
    m = np.empty(ux.shape[0], dtype=np.complex128)
    m.real = DIAG * np.clip(gain * ux, -1.0, 1.0)
    m.imag = DIAG * np.clip(gain * uy, -1.0, 1.0)
    return m


class SearchGuideHalf:
    """The guide of decentralized HC (Search): reads o₁ = (g, p) only.

    :param rules: the public rules.
    """

    def __init__(self, rules: SearchRules) -> None:
        self.rules = rules
        self.hc = GuideHalf(True, rules.phase1)

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.hc.reset(n, config)
        self.win = np.zeros(n, dtype=bool)  # the scout is in the grid-posterior phase

    def keep(self, idx: np.ndarray) -> None:
        self.hc.keep(idx)
        self.win = self.win.take(idx)

    def act(self, obs: GuideObservation) -> np.ndarray:
        m = self.hc.act(obs)  # phase 1 (and the public record, every row)
        rows = np.flatnonzero(self.win)
        if rows.size:
            m[rows] = phase2_symbols(
                self.rules.phase2_gain, obs.gx[rows] - obs.px[rows], obs.gy[rows] - obs.py[rows]
            )
        self.win |= self.hc.record.phase2  # the scout enters the grid posterior at this step
        return m


class SearchScoutHalf:
    """The scout of decentralized HC (Search): reads o₂ = (m̂, p, ξ) only (and termination, through the
    rows the evaluator marks as finished and drops).

    :param rules: the public rules. :param backend: the phase-2 store's backend (same episodes).
    """

    def __init__(self, rules: SearchRules, backend: Backend = "numba") -> None:
        self.rules = rules
        self.hc = ScoutHalf(True, rules.phase1)
        self.backend = make_backend(backend)

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.channel = make_channel(config)
        self.channel.require_coherent("hc-search")
        self.config = config
        self.hc.reset(n, config)
        r = self.rules
        self.params = prm = search_params(config, r.search, False, r.split_below, clipped=True)
        radius = int(prm.radius)
        self.t = 0
        self.win = np.zeros(n, dtype=bool)
        self.splits = np.zeros(n, dtype=np.int64)
        self.visits = np.zeros(n, dtype=np.int64)
        self.store = SearchStore(n, 2 * radius + 1, self.backend.move_rows)
        self._finished: np.ndarray | None = None

    def mark_finished(self, finished: np.ndarray) -> None:
        self._finished = finished

    def keep(self, idx: np.ndarray) -> None:
        mask = np.zeros(self.win.shape[0], dtype=bool)
        mask[idx] = True
        self._finished = None
        self.hc.keep(idx)
        self.win, self.splits, self.visits = self.win[idx], self.splits[idx], self.visits[idx]
        self.store.keep(mask)

    def act(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        ax, ay = self.hc.act(obs)  # phase 1 (its state for grid-posterior rows is not used)
        self.t += 1
        store, prm = self.store, self.params
        n = obs.px.shape[0]
        skip = self._finished if self._finished is not None else np.zeros(n, dtype=bool)
        gain = np.full(n, self.rules.phase2_gain)
        mhat, noise_var = obs.mhat, None
        gain_h = self.channel.coherent_gain(obs.h, "hc-search")
        if gain_h is not None:  # fading with CSI: the grid posterior reads m̂/h, noise variance σ²/|h|²
            mhat, gain2 = equalise(obs.mhat, gain_h)
            with np.errstate(divide="ignore"):
                noise_var = self.params.noise_var / gain2
        step_obs = StepObs(obs.px, obs.py, obs.xi, mhat, gain, skip)
        out = StepOut(ax, ay, self.splits, self.visits)
        want_split = self.rules.xi_split and prm.context and self.t < self.config.steps_max
        n_old = len(store)
        if n_old:
            self.backend.step(store, 0, n_old, True, want_split, step_obs, prm, out, noise_var)
        new = np.flatnonzero(self.hc.record.phase2 & ~self.win & ~skip)
        if new.size:
            self.win[new] = True
            if prm.search:
                self.visits[new] += 1
            h = self.hc
            lam = np.minimum(h.lam, 1.0 / self.rules.entry_var)  # the mean kept, the variance widened
            scale = lam / h.lam
            self.backend.enter(store, new, Entry(obs.px, obs.py, lam, h.wx * scale, h.wy * scale), prm)
            self.backend.step(store, n_old, len(store), False, want_split, step_obs, prm, out, noise_var)
        return ax, ay


class DecentralizedSearch(Halves):
    """HC (Search) with ``info=decentralized``: the :class:`BatchedPolicy` the evaluator calls, owning a
    :class:`SearchGuideHalf` and a :class:`SearchScoutHalf` that share no state.

    :param rules: the public rules. :param backend: the scout's phase-2 backend.
    """

    name = "hc-search:info=decentralized"
    scout_half: SearchScoutHalf

    def __init__(self, rules: SearchRules | None = None, backend: Backend = "numba") -> None:
        self.rules = rules or SearchRules()
        self.backend = backend
        self.guide_half = SearchGuideHalf(self.rules)
        self.scout_half = SearchScoutHalf(self.rules, backend)

    def warm_up(self, config: GuideScoutConfig) -> None:
        """Compile (or load) the phase-2 kernels before worker processes are forked."""
        if not self.scout_half.backend.compiled:
            return
        from effcomm.runner import run_episodes

        run_episodes(copy.deepcopy(self), config, 0, 0, 256)

    def mark_finished(self, finished: np.ndarray) -> None:
        """Rows whose episodes have ended (termination, which the scout observes): they do not enter
        the grid posterior."""
        self.scout_half.mark_finished(finished)
