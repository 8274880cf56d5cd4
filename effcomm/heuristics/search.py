"""HC (Search): HC (2 Phase) with a termination-aware, exactly decoded phase 2 and ξ splits.

The scheme is HC (2 Phase) (:mod:`effcomm.heuristics.hc`, Algorithm 1) with three ideas, each behind its
own option (all on by default; with all off it is HC (2 Phase) exactly, episode for episode). Phase 1 is
HC's. When phase 2 starts (the step after ξ first becomes 1) the scout's belief becomes an explicit
posterior on the grid cells of the context box ``‖g − p‖∞ ≤ k/2`` it has just learnt about: per-axis
log-weights ``Lx``, ``Ly`` over the ``2R+1`` cells around ``rint(p)`` (``R = ⌈k/2⌉``), initialised with
HC's Gaussian likelihood ``N(μ, 1/Λ)`` of everything received so far, restricted to the box, times the
indicator of the cells not yet excluded (a short list of visited cells)::

    π(i, j) ∝ exp(Lx[i] + Ly[j]) · 1{(i, j) not visited}

(stored as per-axis weights ``Px = exp(Lx − max Lx)``, ``Py`` likewise, largest weight 1; weights
below 10⁻¹⁵⁰ are set to 0).

Every later observation keeps this form exactly: per-axis likelihoods add to ``Lx``, ``Ly`` (the noise is
circular and every symbol is a sum of an x part and a y part), ξ = 1 cuts both axes to the box, ξ = 0
cuts one axis when the other axis lies wholly inside the box (otherwise, about once in 36 000 phase-2
steps at 0 dB, it is left out: the posterior is then exact given the observations it uses), and
termination appends a cell to the visited list. The support of each axis
stays an interval (the box is as wide as the support can be), kept as two indices.

1. ``search`` — termination-aware search: while the episode goes on the scout knows ``g ≠ rint(p)`` for
   every position ``p`` it has stood on in phase 2; those cells are excluded and the scout moves to the
   most probable cell not yet visited (exact, from the per-axis rank orders). Off: the per-axis mode.
2. ``residual`` — residual signalling at full power with exact decoding. At the end of each step the
   scout cuts each axis's marginal (visited cells, including the one it is moving to, excluded) where
   the mass below is closest to one half; the guide, which knows the scout's belief, sends ``±A`` per
   axis for the side ``g`` is on (``A = 1/√2`` on both axes; ``1`` on one axis when the other is decided),
   so each symbol carries up to one bit per axis whatever the distance to the treasure, and the scout
   adds the exact log-likelihood ``−|m̂ − s(c)|²/σ_z²`` of every candidate ``c``. On an axis being
   ξ-split (option 3) the map has three cuts (the median of each half), so that the symbol is balanced
   whichever half ξ keeps. Off: the guide keeps HC's phase-2 message ``d·(g − p)`` (gain recursion,
   genie power rule) and the scout folds HC's Gaussian likelihood of ``ĝ = p + m̂/d`` into the grid
   posterior (the shared gain ``d`` as in HC).
3. ``xi_split`` — ξ as a search signal: when the most probable unvisited cell has probability below
   ``split_below`` (and it is not the last step) the scout stands where one edge of its context box cuts
   one axis's marginal closest to one half, with the other axis wholly inside the box, and folds the
   observed ξ in exactly: up to one bit per step from the environment.

Code: the options are :class:`SearchOptions`; the phase-2 store and the backends' interface are in
:mod:`effcomm.heuristics.search_store`; the numpy backend (the readable reference) in
:mod:`effcomm.heuristics.search_numpy`; the compiled backend (numba, the default; the same episodes) in
:mod:`effcomm.heuristics.search_kernels`. This module holds the policy, which sequences them.

What each agent knows (docs/search.md): the guide reads o₁ = (p, g), the scout o₂ = (m̂, p, ξ). As in HC,
the guide knows the scout's belief (HC's guide uses ``b₁``, ``b₂``; here also the per-axis cuts the scout
computed) and, in phase 1 and with ``residual=false``, HC's gain ``d`` is shared. In phase 2 with
``residual`` on, nothing that depends on ``g`` reaches the scout except through the channel.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Literal

import numpy as np

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.heuristics.hc import HCOptions, HeuristicTwoPhase
from effcomm.heuristics.search_store import (
    DECIDED,
    DIAG,
    W_FLOOR,
    Entry,
    SearchBackend,
    SearchParams,
    SearchStore,
    StepObs,
    StepOut,
)

Backend = Literal["numba", "numpy"]

__all__ = ["HeuristicSearch", "SearchOptions", "make_backend"]


def make_backend(name: Backend) -> SearchBackend:
    """The backend of that name: ``"numba"`` (compiled kernels) or ``"numpy"`` (the reference).

    :param name: the option ``backend``.
    """
    if name == "numpy":
        from effcomm.heuristics.search_numpy import NumpyBackend

        return NumpyBackend()
    if name == "numba":
        from effcomm.heuristics.search_kernels import CompiledBackend

        return CompiledBackend()
    raise ValueError(f"backend must be 'numba' or 'numpy', got {name!r}")


@dataclass(frozen=True)
class SearchOptions(HCOptions):
    """Options of HC (Search) (see the module docstring); HC's options (:class:`HCOptions`) apply to
    its phase 1 and, with the ideas off, to phase 2. All three ideas off is HC (2 Phase) exactly.

    :param search: termination-aware search (never revisit a cell in phase 2).
    :param residual: full-power, posterior-balanced residual symbols with exact decoding in phase 2.
    :param xi_split: ξ splits when the best unvisited cell has probability below ``split_below``.
    :param split_below: ξ-split threshold on the largest cell probability, in [0, 1].
    :param backend: ``"numba"`` (default): the phase-2 store is updated by the compiled per-episode
        kernels of :mod:`effcomm.heuristics.search_kernels`; ``"numpy"``: the whole-array reference
        :mod:`effcomm.heuristics.search_numpy`. Both give the same outcomes, episode for episode.
    """

    search: bool = True
    residual: bool = True
    xi_split: bool = True
    split_below: float = 0.3
    backend: Backend = "numba"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.two_phase is not True:
            raise ValueError(f"HC (Search) has two phases: two_phase must be true, got {self.two_phase!r}")
        for name in ("search", "residual", "xi_split"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        try:
            split_below = float(self.split_below)
        except (TypeError, ValueError):
            raise ValueError(f"split_below must be a number, got {self.split_below!r}") from None
        if not 0.0 <= split_below <= 1.0:
            raise ValueError(f"split_below must be in [0, 1], got {self.split_below!r}")
        object.__setattr__(self, "split_below", split_below)
        if self.backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {self.backend!r}")

    @property
    def active(self) -> bool:
        """Whether any idea is on (all off: exactly HC (2 Phase))."""
        return self.search or self.residual or self.xi_split


class HeuristicSearch(HeuristicTwoPhase):
    """HC (Search) over a batch of episodes (the :class:`BatchedPolicy` interface); see the module doc.

    Memory beyond HC's: per episode, whether it is in the grid-posterior phase (``win``) and two
    diagnostics; the phase-2 store (:class:`~effcomm.heuristics.search_store.SearchStore`, ``store``).

    :param options: the scheme's options (default: all ideas on, compiled backend).
    """

    name = "hc-search"
    options: SearchOptions

    def __init__(self, options: SearchOptions | None = None) -> None:
        super().__init__(options or SearchOptions())
        self.name = "hc-search"
        self._backend = make_backend(self.options.backend)

    def warm_up(self, config: GuideScoutConfig) -> None:
        """Load (or compile, the first time) the compiled kernels by playing a few episodes, so that
        worker processes forked afterwards start with them (the evaluator calls this)."""
        if not (self._backend.compiled and self.options.active):
            return
        from effcomm.runner import run_episodes

        run_episodes(copy.copy(self), config, 0, 0, 256)  # a copy: reset() rebinds all of its state

    # -- BatchedPolicy ----------------------------------------------------------------------------
    def reset(self, n: int, config: GuideScoutConfig) -> None:
        super().reset(n, config)
        opts = self.options
        half_k = config.k / 2.0
        radius = int(np.ceil(half_k))  # the window rint(p) ± R holds every cell of the context box
        self.params = SearchParams(
            context=bool(config.context), search=opts.search, residual=opts.residual,
            split_below=opts.split_below, half_k=half_k, radius=float(radius), k=float(config.k),
            height=float(config.height), width=float(config.width), noise_var=float(config.noise_var),
            diag=DIAG, decided=DECIDED, floor=W_FLOOR,
        )
        self.win = np.zeros(n, dtype=bool)  # the grid posterior is in use (phase 2, an idea on)
        self.splits = np.zeros(n, dtype=np.int64)  # ξ-split steps taken (diagnostics)
        self.vis_total = np.zeros(n, dtype=np.int64)  # cells excluded by termination (diagnostics)
        try:
            self.store = SearchStore(n, 2 * radius + 1, self._backend.move_rows)
        except ValueError:
            raise ValueError(f"k = {config.k} too large for the visited lists (2⌈k/2⌉+1 ≤ 127)") from None
        self._finished: np.ndarray | None = None  # rows whose episodes ended (mark_finished)

    def mark_finished(self, finished: np.ndarray) -> None:
        """Rows whose episodes have ended (until the next :meth:`keep`): they do not enter phase 2, and
        the compiled backend skips their phase-2 work (the game ignores their actions)."""
        self._finished = finished

    def keep(self, mask: np.ndarray) -> None:
        self._finished = None
        super().keep(mask)
        idx = np.flatnonzero(mask)
        self.win = self.win[idx]
        self.splits = self.splits[idx]
        self.vis_total = self.vis_total[idx]
        self.store.keep(mask)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """HC's message; with ``residual`` in phase 2, the symbol of ``g`` under the scout's symbol map."""
        m = super().guide(obs)
        if self.options.residual and len(self.store):
            self._backend.guide(self.store, obs.gx, obs.gy, m)
        return m

    def scout(self, obs: ScoutObservation) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """HC's scout plus the ideas; reads only o₂ = (m̂, p, ξ), its own memory and the shared gain.

        The store rows already in phase 2 are updated with this step's observation and choose their
        move; then the episodes whose phase 2 starts now enter the store and choose theirs (rows are
        independent, so the order changes nothing)."""
        if not self.options.active:
            return super().scout(obs)
        store, prm = self.store, self.params
        # HC's sufficient statistics are not fed the residual symbols (they are not HC messages).
        self.frozen = store.a.wrow if prm.residual else None
        ax, ay = super().scout(obs)
        self.frozen = None
        skip = self._finished if self._finished is not None else np.zeros(obs.px.size, dtype=bool)
        step_obs = StepObs(obs.px, obs.py, obs.xi, obs.mhat, self.d_used, skip)
        out = StepOut(ax, ay, self.splits, self.vis_total)
        want_split = self.options.xi_split and prm.context and self.t < self.config.steps_max
        n_old = len(store)
        if n_old:
            self._backend.step(store, 0, n_old, True, want_split, step_obs, prm, out)
        entering = self.scout_phase2 & ~self.win & ~skip  # an ended episode does not start phase 2
        new = np.flatnonzero(entering)
        if new.size:
            self.win[new] = True
            if prm.search:
                self.vis_total[new] += 1  # g is not at rint(p⁽ᵗ⁻¹⁾), window cell (R, R) of every new row
            self._backend.enter(store, new, Entry(obs.px, obs.py, self.lam, self.wx, self.wy), prm)
            self._backend.step(store, n_old, len(store), False, want_split, step_obs, prm, out)
        return ax, ay

    def diagnostics(self) -> dict[str, np.ndarray]:
        d = super().diagnostics()
        d["visited"] = self.vis_total.copy()
        d["splits"] = self.splits.copy()
        return d

    # -- the grid posterior (diagnostics and tests) ---------------------------------------------------
    def posterior(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense grid posterior of episodes ``rows`` (in the grid-posterior phase): ``(π, x0, y0)``, ``π``
        of shape ``(rows, S, S)`` over the cells ``(x0 + i, y0 + j)``; visited cells have probability 0."""
        a = self.store.a
        pos = self.store.rows_of(rows, self.win.shape[0])
        p = a.Px[pos][:, :, None] * a.Py[pos][:, None, :]
        for r, q in enumerate(pos):
            n = a.vn[q]
            p[r, a.vi[q, :n], a.vj[q, :n]] = 0.0
        return p / p.sum(axis=(1, 2), keepdims=True), a.ox[pos].copy(), a.oy[pos].copy()

    def visited_cells(self, row: int) -> np.ndarray:
        """Grid cells excluded by termination for episode ``row`` (``(V, 2)``; tests)."""
        a = self.store.a
        q = int(self.store.rows_of(np.array([row]), self.win.shape[0])[0])
        n = a.vn[q]
        return np.stack([a.ox[q] + a.vi[q, :n], a.oy[q] + a.vj[q, :n]], axis=1)
