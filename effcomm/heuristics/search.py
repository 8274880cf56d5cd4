"""HC (Search): HC (2 Phase) with phase-1 options, a termination-aware, exactly decoded phase 2 and ξ splits.

This module is HC (Search) with the paper's shared knowledge, ``hc-search:info=shared``; the spec
``hc-search`` alone is the decentralized scheme (:mod:`effcomm.heuristics.search_halves`).

The scheme is HC (2 Phase) (:mod:`effcomm.heuristics.hc`, Algorithm 1) with six ideas, each behind its
own option: three for phase 1 (:mod:`effcomm.heuristics.search_phase1`) and three for phase 2. With all
off it is HC (2 Phase) exactly, episode for episode; with the phase-1 options off it is HC (2 Phase)'s
phase 1 followed by the phase-2 options
(``hc-search:info=shared,reference=false,xi_phase1=false,gain_scale=1``).

Phase 1 (HC's Gaussian belief ``N(μ, 1/Λ)`` per axis and moves towards its grid mean ``b₂``):

* ``reference`` — the guide sends ``d·(g − q)``, the error of the scout's estimate ``q = b₂`` rather
  than of its position; the scout's moves make ``q`` observable (it steps onto ``q`` when within reach,
  otherwise a step a hair shorter than ``k`` whose length encodes how far ``q`` is), and the gain is
  ``gain_scale/σ_q`` with ``σ_q`` from the precision of the messages the guide itself sent. The scout
  forms ``ĝ = q + m̂/d`` (HC's genie power rule ``d ≤ 1/|g − q|``; the scout knows the ``d`` used).
* ``xi_phase1`` — the scout folds every phase-1 ξ = 0 into its belief: the Gaussian times the indicator
  of "outside the context box", moment-matched back to a Gaussian. A belief that is narrow but wrong
  (the scout stands on its estimate and still ξ = 0) is widened, so that the next messages move it.
* ``gain_scale`` — a factor on the phase-1 nominal gain (more of the per-use power ``|m|² ≤ 1``).

Phase 2 starts on the step after ξ first becomes 1. Then the scout's belief becomes an explicit
posterior on the grid cells of the context box ``‖g − p‖∞ ≤ k/2`` it has just learnt about: per-axis
log-weights ``Lx``, ``Ly`` over the ``2R+1`` cells around ``rint(p)`` (``R = ⌈k/2⌉``), initialised with
the phase-1 Gaussian ``N(μ, 1/Λ)``, restricted to the box, times the indicator of the cells not yet
excluded (a short list of visited cells)::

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

Code: the options are :class:`SearchOptions`; the phase-1 functions are in
:mod:`effcomm.heuristics.search_phase1`; the phase-2 store and the backends' interface in
:mod:`effcomm.heuristics.search_store`; the numpy backend (the readable reference) in
:mod:`effcomm.heuristics.search_numpy`; the compiled backend (numba, the default; the same episodes) in
:mod:`effcomm.heuristics.search_kernels`. This module holds the policy, which sequences them.

What each agent knows (docs/search.md): the guide reads o₁ = (p, g), the scout o₂ = (m̂, p, ξ). In
phase 1 with ``reference`` the guide reads nothing of the scout's memory: the estimate it refers to is
decoded from the positions it sees, the gain from its own past messages (its memory: the position it
saw last, the precision it sent); without it, HC's guide reads the scout's ``b₁``, ``b₂``. In phase 2
the guide knows the scout's belief (the per-axis cuts the scout computed). HC's genie gain ``d`` is
shared in phase 1 and, with ``residual=false``, in phase 2; with ``residual`` on, nothing that depends on
``g`` reaches the scout in phase 2 except through the channel.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Literal

import numpy as np

from effcomm.channel import make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.heuristics.hc import _UNIT, HCOptions, HeuristicTwoPhase, InfoRule
from effcomm.heuristics.search_phase1 import (
    decode_target,
    encode_step,
    outside_box_moments,
    prior_variance,
    reference_variance,
)
from effcomm.heuristics.search_store import (
    Entry,
    SearchBackend,
    SearchStore,
    StepObs,
    StepOut,
    search_params,
)

#: Why the shared-knowledge HC (Search) refuses other channels.
_AWGN_ONLY = "its residual symbols and estimate-referenced phase 1 are decoded for m̂ = m + z"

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
    :param reference: phase-1 messages ``d·(g − q)`` referenced to the scout's estimate ``q``, which
        its moves make observable, with the gain from the precision the guide has sent
        (:mod:`effcomm.heuristics.search_phase1`). Off by default: with ``xi_phase1`` and
        ``gain_scale=2`` on it is no better at −5 dB and worse at −2.5 dB
        (docs/results/heuristics/search-phase1.md, measured on seed 1, not the figures' seed 0).
    :param gain_scale: factor on the phase-1 nominal gain (> 0; HC's with ``reference=false``).
    :param xi_phase1: the phase-1 belief takes in every ξ = 0 (moment-matched Gaussian).
    :param info: ``"decentralized"`` (the default: the halves share nothing but the channel and the
        scout's moves, :mod:`effcomm.heuristics.search_halves`; of the options above, ``search``,
        ``xi_split``, ``split_below`` and ``backend`` apply, and setting one of ``reference``, ``power``,
        ``residual``, ``xi_phase1``, ``gain_scale`` is an error) or ``"shared"`` (the scheme of this
        module, with the paper's shared knowledge: the scout knows the gain used and the guide reads the
        scout's belief). Unlike HC (MMSE) and HC (2 Phase), whose default is ``"shared"``.

    The three phase-1 options off (``reference=false, xi_phase1=false, gain_scale=1``) is phase 1 of
    HC (2 Phase) exactly: HC (Search) is then HC (2 Phase)'s phase 1 followed by the phase-2 options.
    """

    search: bool = True
    residual: bool = True
    xi_split: bool = True
    split_below: float = 0.3
    backend: Backend = "numba"
    reference: bool = False
    gain_scale: float = 2.0
    xi_phase1: bool = True
    info: InfoRule = "decentralized"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.two_phase is not True:
            raise ValueError(f"HC (Search) has two phases: two_phase must be true, got {self.two_phase!r}")
        for name in ("search", "residual", "xi_split", "reference", "xi_phase1"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        try:
            split_below = float(self.split_below)
        except (TypeError, ValueError):
            raise ValueError(f"split_below must be a number, got {self.split_below!r}") from None
        if not 0.0 <= split_below <= 1.0:
            raise ValueError(f"split_below must be in [0, 1], got {self.split_below!r}")
        object.__setattr__(self, "split_below", split_below)
        try:
            gain_scale = float(self.gain_scale)
        except (TypeError, ValueError):
            raise ValueError(f"gain_scale must be a number, got {self.gain_scale!r}") from None
        if not (gain_scale > 0.0 and np.isfinite(gain_scale)):
            raise ValueError(f"gain_scale must be positive and finite, got {self.gain_scale!r}")
        object.__setattr__(self, "gain_scale", gain_scale)
        if self.backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {self.backend!r}")
        if self.info == "decentralized":
            defaults = SearchOptions.__dataclass_fields__
            only_shared = [
                name
                for name in ("reference", "power", "residual", "xi_phase1", "gain_scale")
                if getattr(self, name) != defaults[name].default
            ]
            if only_shared:
                raise ValueError(
                    f"{', '.join(only_shared)}: options of hc-search:info=shared only "
                    "(hc-search is info=decentralized unless info=shared is given)"
                )

    @property
    def phase1_active(self) -> bool:
        """Whether a phase-1 option is on (all off: HC's phase 1 exactly)."""
        return self.reference or self.xi_phase1

    @property
    def active(self) -> bool:
        """Whether any idea is on (all off: exactly HC (2 Phase))."""
        return self.search or self.residual or self.xi_split


class HeuristicSearch(HeuristicTwoPhase):
    """HC (Search) over a batch of episodes (the :class:`BatchedPolicy` interface); see the module doc.

    Memory beyond HC's: per episode, whether it is in the grid-posterior phase (``win``) and two
    diagnostics; the phase-2 store (:class:`~effcomm.heuristics.search_store.SearchStore`, ``store``).

    :param options: the scheme's options (default: :class:`SearchOptions`' defaults with
        ``info="shared"``, compiled backend); ``info`` must be ``"shared"``.
    """

    name = "hc-search:info=shared"
    options: SearchOptions

    def __init__(self, options: SearchOptions | None = None) -> None:
        super().__init__(options or SearchOptions(info="shared"))
        self.name = "hc-search:info=shared"
        self._backend = make_backend(self.options.backend)

    @property
    def shared_knowledge(self) -> str:
        """What the halves share beyond the channel (:mod:`effcomm.policies`): with ``power="genie"`` the
        scout knows the gain used, and the guide reads the scout's belief (HC's gain without
        ``reference``; the scout's phase-2 cuts with ``residual``)."""
        opts = self.options
        items = ["the scout knows the gain used"] if opts.power == "genie" else []
        if opts.residual or not opts.reference:
            items.append("the guide reads the scout's belief")
        return "; ".join(items)

    def warm_up(self, config: GuideScoutConfig) -> None:
        """Load (or compile, the first time) the compiled kernels by playing a few episodes, so that
        worker processes forked afterwards start with them (the evaluator calls this)."""
        opts = self.options
        if not ((self._backend.compiled and opts.active) or opts.phase1_active):  # phase 1: compiled too
            return
        from effcomm.runner import run_episodes

        run_episodes(copy.copy(self), config, 0, 0, 256)  # a copy: reset() rebinds all of its state

    # -- BatchedPolicy ----------------------------------------------------------------------------
    def reset(self, n: int, config: GuideScoutConfig) -> None:
        make_channel(config).require_awgn("hc-search:info=shared", _AWGN_ONLY)
        super().reset(n, config)
        opts = self.options
        self.params = search_params(config, opts.search, opts.residual, opts.split_below)
        radius = int(self.params.radius)
        self.win = np.zeros(n, dtype=bool)  # the grid posterior is in use (phase 2, an idea on)
        self.splits = np.zeros(n, dtype=np.int64)  # ξ-split steps taken (diagnostics)
        self.vis_total = np.zeros(n, dtype=np.int64)  # cells excluded by termination (diagnostics)
        # The estimate-referenced phase 1 (option reference): the guide's own memory (the position it
        # saw last step, the precision of the messages it sent) and the scout's (its last position).
        start_x, start_y = config.start
        self.g_prev_x, self.g_prev_y = np.full(n, start_x), np.full(n, start_y)
        self.g_lam = np.zeros(n)
        self.s_prev_x, self.s_prev_y = np.full(n, start_x), np.full(n, start_y)
        self._v0 = (prior_variance(float(config.height)), prior_variance(float(config.width)))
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
        for name in ("g_prev_x", "g_prev_y", "g_lam", "s_prev_x", "s_prev_y"):
            setattr(self, name, getattr(self, name)[idx])
        self.store.keep(mask)

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """HC's message; with ``residual`` in phase 2, the symbol of ``g`` under the scout's symbol map."""
        m = super().guide(obs)
        if self.options.reference:
            self._guide_reference(obs, m)
        if self.options.residual and len(self.store):
            self._backend.guide(self.store, obs.gx, obs.gy, m)
        return m

    def scout(self, obs: ScoutObservation) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """HC's scout plus the ideas; reads only o₂ = (m̂, p, ξ), its own memory and the shared gain.

        The store rows already in phase 2 are updated with this step's observation and choose their
        move; then the episodes whose phase 2 starts now enter the store and choose theirs (rows are
        independent, so the order changes nothing)."""
        opts = self.options
        if opts.phase1_active:
            ax, ay = self._scout_phase1(obs)
            if not opts.active:
                return ax, ay
        elif not opts.active:
            return super().scout(obs)
        else:
            # HC's sufficient statistics are not fed the residual symbols (they are not HC messages).
            self.frozen = self.store.a.wrow if self.params.residual else None
            ax, ay = super().scout(obs)
            self.frozen = None
        store, prm = self.store, self.params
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

    # -- the estimate-referenced phase 1 (option reference) -----------------------------------------
    def _reference(
        self, prev_x: np.ndarray, prev_y: np.ndarray, px: np.ndarray, py: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The scout's estimate after the last step, from its last two positions (both agents see them)."""
        k = self.config.k
        return decode_target(prev_x, px, k), decode_target(prev_y, py, k)

    def _phase1_gain(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """HC's phase-1 nominal gain times ``gain_scale``; with ``reference`` instead
        ``gain_scale / σ_q``, ``σ_q²`` the variance of the belief the messages sent so far leave (the
        uniform prior's variance combined with the precision ``2d²/σ_z²`` of each message, per axis):
        the guide's own memory, no read of the scout's."""
        if self.options.reference:
            return self.options.gain_scale / np.sqrt(reference_variance(self.g_lam, *self._v0))
        d = super()._phase1_gain(px, py)
        return d if self.options.gain_scale == 1.0 else d * self.options.gain_scale

    def _guide_reference(self, obs: GuideObservation, m: np.ndarray) -> None:
        """Phase-1 rows: ``m = d·(g − q)``, ``q`` the scout's estimate decoded from its last move and
        ``d = min(d_nom, 1/|g − q|)`` (HC's genie power rule; the scout knows the ``d`` used)."""
        qx, qy = self._reference(self.g_prev_x, self.g_prev_y, obs.px, obs.py)
        self.g_prev_x, self.g_prev_y = obs.px.copy(), obs.py.copy()
        rows = np.flatnonzero(~self.guide_phase2)
        if not rows.size:
            return
        ux = obs.gx[rows] - qx[rows]
        uy = obs.gy[rows] - qy[rows]
        d = np.minimum(self.d_nominal[rows], _UNIT / np.maximum(np.sqrt(ux * ux + uy * uy), 1e-300))
        m[rows] = d * ux + 1j * (d * uy)
        self.d_used[rows] = d
        self.g_lam[rows] += (2.0 / self.noise_var) * (d * d)

    def _scout_phase1(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        """HC's scout with the phase-1 options: with ``reference`` the estimates are ``ĝ = q + m̂/d`` and
        the moves encode the new estimate; with ``xi_phase1`` the belief first takes in ξ = 0."""
        opts = self.options
        phase2 = self.scout_phase2 | obs.xi if self.t > 0 else self.scout_phase2
        rows = np.flatnonzero(~phase2)
        mhat = obs.mhat
        if opts.reference:
            qx, qy = self._reference(self.s_prev_x, self.s_prev_y, obs.px, obs.py)
            self.s_prev_x, self.s_prev_y = obs.px.copy(), obs.py.copy()
            if rows.size:  # HC's update reads ĝ = p + m̂'/d: m̂' = m̂ + d·(q − p) makes it q + m̂/d
                mhat = mhat.copy()
                d = self.d_used[rows]
                mhat[rows] += d * (qx[rows] - obs.px[rows]) + 1j * (d * (qy[rows] - obs.py[rows]))
        if opts.xi_phase1 and self.t > 0 and self.config.context and rows.size:
            self._xi_zero_update(obs, rows)  # phase-1 rows have ξ = 0
        if opts.active:
            self.frozen = self.store.a.wrow if self.params.residual else None
        ax, ay = super().scout(ScoutObservation(mhat, obs.px, obs.py, obs.xi))
        self.frozen = None
        if opts.reference and rows.size:
            k = self.config.k
            ax[rows] = encode_step(self.b2x[rows] - obs.px[rows], k)
            ay[rows] = encode_step(self.b2y[rows] - obs.py[rows], k)
        return ax, ay

    def _xi_zero_update(self, obs: ScoutObservation, rows: np.ndarray) -> None:
        """ξ = 0 at p in phase 1 (rows ``rows``): the belief becomes the moment-matched Gaussian of
        itself outside the context box (:func:`~effcomm.heuristics.search_phase1.outside_box_moments`)."""
        c = self.config
        lam, wx, wy = outside_box_moments(
            self.lam[rows],
            self.wx[rows],
            self.wy[rows],
            obs.px[rows],
            obs.py[rows],
            c.k / 2.0,
            float(c.height),
            float(c.width),
        )
        self.lam[rows], self.wx[rows], self.wy[rows] = lam, wx, wy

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
