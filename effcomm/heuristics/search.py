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

What each agent knows (docs/search.md): the guide reads o₁ = (p, g), the scout o₂ = (m̂, p, ξ). As in HC,
the guide knows the scout's belief (HC's guide uses ``b₁``, ``b₂``; here also the per-axis cuts the scout
computed) and, in phase 1 and with ``residual=false``, HC's gain ``d`` is shared. In phase 2 with
``residual`` on, nothing that depends on ``g`` reaches the scout except through the channel.
"""

from __future__ import annotations

import copy
from typing import Literal

import numpy as np

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation
from effcomm.heuristics.hc import GainRule, HCOptions, HeuristicTwoPhase, PowerRule

Backend = Literal["numba", "numpy"]

__all__ = ["HeuristicSearch"]

#: Per-axis amplitude when both axes are signalled: 2·_DIAG² ≤ 1 exactly in floating point.
_DIAG = float(np.nextafter(np.sqrt(0.5), 0.0))
_NEG = -np.inf
#: Per-axis weights below this (relative to the largest, 1) are set to 0 (less than 1e-150 of the mass;
#: keeps products of weights out of the slow subnormal range).
_W_FLOOR = 1e-150
#: Visited-count buckets for the exact best-unvisited search (rank pairs with (a+1)(b+1) ≤ V+1).
_V_BUCKETS = (0, 2, 5, 11, 23, 47, 95)
#: An axis whose largest marginal probability exceeds 1 − _DECIDED gets no power.
_DECIDED = 1e-12
#: Fields of the phase-2 store (one row per episode in the grid-posterior phase, episode index wrow).
_FIELDS = ("wrow", "Px", "Py", "ox", "oy", "sup", "vi", "vj", "vn", "cut", "c3", "sax", "amp", "mode")


def _as_bool(value: bool | str, name: str) -> bool:
    if isinstance(value, bool):
        return value
    raise ValueError(f"{name} must be true or false, got {value!r}")


def _rank_pairs(v: int, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Rank pairs ``(a, b)`` with ``(a+1)(b+1) ≤ v+1``: with ``v`` visited cells, the best unvisited cell
    of a product posterior has its per-axis ranks among them (all cells with both ranks at most its own
    are at least as probable, so all of them but it are visited)."""
    a, b = [], []
    for i in range(min(v + 1, s)):
        for j in range(min((v + 1) // (i + 1), s)):
            a.append(i)
            b.append(j)
    return np.array(a, dtype=np.int64), np.array(b, dtype=np.int64)


def _parity_plus(idx: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    """True per window index where an odd number of the row's three cuts lie below it (symbol +A)."""
    i = idx[None, :]
    return (i > cuts[:, 0:1]) ^ (i > cuts[:, 1:2]) ^ (i > cuts[:, 2:3])


class HeuristicSearch(HeuristicTwoPhase):
    """HC (Search) over a batch of episodes (the :class:`BatchedPolicy` interface); see the module doc.

    :param search: termination-aware search (never revisit a cell in phase 2).
    :param residual: full-power, posterior-balanced residual symbols with exact decoding in phase 2.
    :param xi_split: ξ splits when the best unvisited cell has probability below ``split_below``.
    :param split_below: ξ-split threshold on the largest cell probability.
    :param gain: HC phase-1 gain rule.
    :param power: HC per-use power rule.
    :param backend: ``"numba"`` (default): the phase-2 store is updated by the compiled per-episode
        kernels of :mod:`effcomm.heuristics.search_kernels`; ``"numpy"``: the whole-array reference
        implementation in this module. Both give the same outcomes, episode for episode.
    """

    name = "hc-search"

    def __init__(
        self,
        search: bool = True,
        residual: bool = True,
        xi_split: bool = True,
        split_below: float | str = 0.3,
        gain: GainRule = "rms",
        power: PowerRule = "genie",
        backend: Backend = "numba",
    ) -> None:
        super().__init__(HCOptions(two_phase=True, gain=gain, power=power))
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        self.backend = backend
        self.name = "hc-search"
        self.search = _as_bool(search, "search")
        self.residual = _as_bool(residual, "residual")
        self.xi_split = _as_bool(xi_split, "xi_split")
        self.split_below = float(split_below)
        if not 0.0 <= self.split_below <= 1.0:
            raise ValueError(f"split_below must be in [0, 1], got {split_below!r}")

    def warm_up(self, config: GuideScoutConfig) -> None:
        """Load (or compile, the first time) the compiled kernels by playing a few episodes, so that
        worker processes forked afterwards start with them (the evaluator calls this)."""
        if self.backend != "numba" or not self.active:
            return
        from effcomm.runner import run_episodes

        run_episodes(copy.copy(self), config, 0, 0, 256)  # a copy: reset() rebinds all of its state

    @property
    def active(self) -> bool:
        """Whether any option is on (all off: exactly HC (2 Phase))."""
        return self.search or self.residual or self.xi_split

    # -- BatchedPolicy ----------------------------------------------------------------------------
    def reset(self, n: int, config: GuideScoutConfig) -> None:
        super().reset(n, config)
        self.h = config.k / 2.0
        self.R = int(np.ceil(self.h))  # the window rint(p) ± R holds every cell of the context box
        self.S = 2 * self.R + 1
        self._idx = np.arange(self.S, dtype=np.float64)
        self.win = np.zeros(n, dtype=bool)  # the grid posterior is in use (phase 2, an option on)
        self.splits = np.zeros(n, dtype=np.int64)  # ξ-split steps taken (diagnostics)
        self.vis_total = np.zeros(n, dtype=np.int64)  # cells excluded by termination (diagnostics)
        s = self.S
        # The phase-2 store, one row per episode with win set (episode index wrow, rows in no order):
        self.wrow = np.zeros(0, dtype=np.int64)
        self.Px = np.zeros((0, s))  # per-axis weights over window cells ox + i, oy + j (largest: 1)
        self.Py = np.zeros((0, s))
        self.ox = np.zeros(0)
        self.oy = np.zeros(0)
        self.sup = np.zeros((0, 4))  # support intervals [lo_x, hi_x, lo_y, hi_y] in window indices
        self.vi = np.zeros((0, 8), dtype=np.int8)  # visited cells (window indices), vn of them
        self.vj = np.zeros((0, 8), dtype=np.int8)
        self.vn = np.zeros(0, dtype=np.int64)
        if s > 127:
            raise ValueError(f"k = {config.k} too large for the visited lists (2⌈k/2⌉+1 ≤ 127)")
        # The scout's symbol map for the next step: one cut per axis (+A above it), or on the axis
        # ``sax`` being ξ-split three cuts ``c3`` (+A where an odd number lie below), and amplitudes.
        self.cut = np.zeros((0, 2))
        self.c3 = np.zeros((0, 3))
        self.sax = np.zeros(0, dtype=np.int64)
        self.amp = np.zeros((0, 2))
        self.mode = np.zeros((0, 2), dtype=np.int64)  # first index of the largest weight (numba backend)
        self._buf: dict[str, np.ndarray] = {}  # the buffers behind the store's fields
        self._capacity = n
        # scratch of the compiled step: per-axis marginals, their cumulative sums, flags per window index
        self._scratch = (np.empty((2, s)), np.empty((2, s)), np.zeros((2, s), dtype=bool))
        self._finished: np.ndarray | None = None  # rows whose episodes ended (mark_finished)

    def mark_finished(self, finished: np.ndarray) -> None:
        """Rows whose episodes have ended (until the next :meth:`keep`): the compiled backend skips
        their phase-2 work (the game ignores their actions)."""
        self._finished = finished

    def keep(self, mask: np.ndarray) -> None:
        self._finished = None
        wk = mask[self.wrow]
        super().keep(mask)
        idx = np.flatnonzero(mask)
        self.win = self.win[idx]
        self.splits = self.splits[idx]
        self.vis_total = self.vis_total[idx]
        if not wk.all():
            # Compact the store in place in its buffers (see _store_extend): the rows kept from the tail
            # fill the holes left in the front (store rows are in no particular order).
            n_keep = int(wk.sum())
            holes = np.flatnonzero(~wk[:n_keep])
            movers = np.flatnonzero(wk[n_keep:]) + n_keep
            if self.backend == "numba":
                from effcomm.heuristics import search_kernels as kern

                rows_as_bytes = tuple(
                    getattr(self, name).view(np.uint8).reshape(self.wrow.shape[0], -1) for name in _FIELDS
                )
                kern.move_rows(rows_as_bytes, movers, holes)
            for name in _FIELDS:
                if self.backend != "numba":
                    cur = getattr(self, name)
                    cur[holes] = cur[movers]
                setattr(self, name, self._buf[name][:n_keep])
        self.wrow[...] = (np.cumsum(mask) - 1)[self.wrow]

    def guide(self, obs: GuideObservation) -> np.ndarray:
        """HC's message; with ``residual`` in phase 2, the symbol of ``g`` under the scout's symbol map."""
        m = super().guide(obs)
        if not (self.residual and self.win.any()):
            return m
        rows = self.wrow
        if self.backend == "numba":
            from effcomm.heuristics import search_kernels as kern

            kern.guide_symbols(obs.gx, obs.gy, rows, self.ox, self.oy, self.cut, self.c3, self.sax, self.amp,
                               m)
            return m
        i = obs.gx[rows] - self.ox
        j = obs.gy[rows] - self.oy
        plus_x = i > self.cut[:, 0]
        plus_y = j > self.cut[:, 1]
        for axis, plus, c in ((0, plus_x, i), (1, plus_y, j)):
            sp = np.flatnonzero(self.sax == axis)
            if sp.size:
                plus[sp] = (c[sp, None] > self.c3[sp]).sum(axis=1) % 2 == 1
        sx, sy = np.where(plus_x, 1.0, -1.0), np.where(plus_y, 1.0, -1.0)
        m[rows] = self.amp[:, 0] * sx + 1j * (self.amp[:, 1] * sy)
        return m

    def scout(self, obs: ScoutObservation) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """HC's scout plus the options; reads only o₂ = (m̂, p, ξ), its own memory and the shared gain."""
        if not self.active:
            return super().scout(obs)
        old = self.wrow.copy()
        # HC's sufficient statistics are not fed the residual symbols (they are not HC messages).
        self.frozen = old if self.residual else None
        ax, ay = super().scout(obs)
        self.frozen = None
        compiled = self.backend == "numba"
        fused = compiled and self.residual  # the compiled step folds _update into the same pass
        n_old = old.size
        if n_old and not fused:
            self._update(old, obs)
        if n_old and fused:  # rows are independent: the old rows' step may run before _enter
            self._step_compiled(0, n_old, obs, True, ax, ay)
        entering = self.scout_phase2 & ~self.win
        if compiled and self._finished is not None:
            entering &= ~self._finished  # an ended episode does not start phase 2 (it is ignored)
        new = np.flatnonzero(entering)
        if new.size:
            self._enter(new, obs)
        rows = self.wrow
        if compiled:
            start = n_old if fused else 0
            if rows.size > start:
                self._step_compiled(start, rows.size, obs, False, ax, ay)
        elif rows.size:
            px, py = obs.px[rows], obs.py[rows]
            tx, ty = self._choose(rows, px, py)
            ax[rows] = tx - px
            ay[rows] = ty - py
        return ax, ay

    def diagnostics(self) -> dict[str, np.ndarray]:
        d = super().diagnostics()
        d["visited"] = self.vis_total.copy()
        d["splits"] = self.splits.copy()
        return d

    # -- the grid posterior ---------------------------------------------------------------------------
    def posterior(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Dense grid posterior of episodes ``rows`` (in the grid-posterior phase): ``(π, x0, y0)``, ``π``
        of shape ``(rows, S, S)`` over the cells ``(x0 + i, y0 + j)``; visited cells have probability 0."""
        pos = self._pos(rows)
        p = self.Px[pos][:, :, None] * self.Py[pos][:, None, :]
        for r, q in enumerate(pos):
            n = self.vn[q]
            p[r, self.vi[q, :n], self.vj[q, :n]] = 0.0
        return p / p.sum(axis=(1, 2), keepdims=True), self.ox[pos].copy(), self.oy[pos].copy()

    def visited_cells(self, row: int) -> np.ndarray:
        """Grid cells excluded by termination for episode ``row`` (``(V, 2)``; tests)."""
        q = int(self._pos(np.array([row]))[0])
        n = self.vn[q]
        return np.stack([self.ox[q] + self.vi[q, :n], self.oy[q] + self.vj[q, :n]], axis=1)

    def _pos(self, rows: np.ndarray) -> np.ndarray:
        inv = np.full(self.win.shape[0], -1, dtype=np.int64)
        inv[self.wrow] = np.arange(self.wrow.size)
        pos = inv[rows]
        if (pos < 0).any():
            raise ValueError("episode not in the grid-posterior phase")
        return pos

    def _enter(self, rows: np.ndarray, obs: ScoutObservation) -> None:
        """Phase 2 starts: HC's Gaussian restricted to the context box just observed (ξ = 1)."""
        self.win[rows] = True
        if self.search:
            self.vis_total[rows] += 1  # g is not at rint(p⁽ᵗ⁻¹⁾), window cell (R, R) of every new row
        n_old = self.wrow.shape[0]
        new = self._store_extend(rows.size)  # views of the new store rows
        hh, ww, h = float(self.config.height), float(self.config.width), self.h
        if self.backend == "numba":
            from effcomm.heuristics import search_kernels as kern

            # everything but exp (numpy's, as in the reference); the step that follows floors the weights
            kern.enter_rows(
                rows, obs.px, obs.py, self.lam, self.wx, self.wy, n_old, self.wrow, self.Px, self.Py,
                self.ox, self.oy, self.sup, self.vi, self.vj, self.vn, self.cut, self.c3, self.sax, self.amp,
                self.mode, (float(self.R), h, hh, ww, self.search),
            )
            np.exp(new["Px"], out=new["Px"])
            np.exp(new["Py"], out=new["Py"])
            return
        px, py = obs.px[rows], obs.py[rows]
        lam = self.lam[rows]
        mux, muy = self.wx[rows] / lam, self.wy[rows] / lam
        ox = np.rint(px) - self.R
        oy = np.rint(py) - self.R
        sup = np.stack([
            np.maximum(np.ceil(px - h), 0.0) - ox, np.minimum(np.floor(px + h), hh) - ox,
            np.maximum(np.ceil(py - h), 0.0) - oy, np.minimum(np.floor(py + h), ww) - oy,
        ], axis=1)
        new["wrow"][:] = rows
        new["ox"][:], new["oy"][:], new["sup"][:] = ox, oy, sup
        idx = self._idx[None, :]
        lx = -0.5 * lam[:, None] * (ox[:, None] + idx - mux[:, None]) ** 2
        ly = -0.5 * lam[:, None] * (oy[:, None] + idx - muy[:, None]) ** 2
        lx[(idx < sup[:, 0:1]) | (idx > sup[:, 1:2])] = _NEG
        ly[(idx < sup[:, 2:3]) | (idx > sup[:, 3:4])] = _NEG
        for w, lg in ((new["Px"], lx), (new["Py"], ly)):  # weights, largest 1 (0 outside the support)
            np.exp(lg - lg.max(axis=1, keepdims=True), out=w)
            w[w < _W_FLOOR] = 0.0
        new["vi"][:] = 0
        new["vj"][:] = 0
        new["vn"][:] = 0
        new["cut"][:] = 0.0
        new["c3"][:] = 0.0
        new["sax"][:] = -1
        new["amp"][:] = 0.0
        new["mode"][:] = 0
        if self.search:
            new["vi"][:, 0] = self.R
            new["vj"][:, 0] = self.R
            new["vn"][:] = 1

    def _store_extend(self, n: int) -> dict[str, np.ndarray]:
        """Add ``n`` rows (uninitialised) to the phase-2 store and return views of them. Each field is a
        prefix view of a buffer with a row for every episode of the batch (a store never holds more), so
        entering episodes do not copy the store."""
        n_old = self.wrow.shape[0]
        n_new = n_old + n
        views = {}
        for name in _FIELDS:
            cur = getattr(self, name)
            buf = self._buf.get(name)
            if buf is None or buf.shape[0] < n_new or buf.shape[1:] != cur.shape[1:]:
                grown = np.empty((max(n_new, self._capacity),) + cur.shape[1:], dtype=cur.dtype)
                grown[:n_old] = cur
                self._buf[name] = buf = grown
            setattr(self, name, buf[:n_new])
            views[name] = buf[n_old:n_new]
        return views

    def _grow_visited(self) -> None:
        """Double the capacity of the visited lists (``vi``, ``vj``)."""
        for name in ("vi", "vj"):
            cur = getattr(self, name)
            wide = np.zeros((self._buf[name].shape[0], 2 * cur.shape[1]), dtype=cur.dtype)
            wide[: cur.shape[0], : cur.shape[1]] = cur
            self._buf[name] = wide
            setattr(self, name, wide[: cur.shape[0]])

    def _update(self, rows: np.ndarray, obs: ScoutObservation) -> None:
        """Fold ξ⁽ᵗ⁻¹⁾ and this step's symbol into the grid posterior (the whole store; exact)."""
        px, py = obs.px[rows], obs.py[rows]
        mh = obs.mhat[rows]
        xi = obs.xi[rows]
        if self.residual:
            cx, cy, fx, fy = self._residual_factors(self.amp, mh)
        if self.backend == "numba":  # residual=False here (the fused compiled step does the rest)
            from effcomm.heuristics import search_kernels as kern

            if self.config.context:
                kern.xi_update(self.Px, self.Py, self.sup, self.ox, self.oy, px, py, xi, self.h)
        elif self.config.context:
            self._xi_update(px, py, xi)
        if self.residual:
            idx = self._idx[None, :]
            for axis, w, c, f in ((0, self.Px, cx, fx), (1, self.Py, cy, fy)):
                plus = idx > self.cut[:, axis:axis + 1]
                sp = np.flatnonzero(self.sax == axis)
                if sp.size:
                    plus[sp] = _parity_plus(self._idx, self.c3[sp])
                lose = plus == (c < 0.0)[:, None]
                w *= np.where(lose, f[:, None], 1.0)
        else:
            self._add_gaussian(px, py, mh, rows)
        for w in (self.Px, self.Py):  # largest weight exactly 1 again (ξ may have cut the largest)
            w /= w.max(axis=1, keepdims=True)
            w[w < _W_FLOOR] = 0.0

    def _residual_factors(self, amp: np.ndarray, mh: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per-axis log-likelihood gains ``c`` of the ``+A`` cells and the factors ``exp(-|c|)``.

        log N(m̂; s(c), σ²) = const + 2 Re(m̂ s̄(c))/σ²; with s = ±A per axis, the cells with +A gain
        c = 4Am̂/σ² in log-weight over the others: the side the symbol speaks against is multiplied by
        exp(-|c|) (never overflows), then each axis is rescaled to a largest weight of 1."""
        scale = 4.0 / self.noise_var
        cx = scale * amp[:, 0] * mh.real
        cy = scale * amp[:, 1] * mh.imag
        return cx, cy, np.exp(-np.abs(cx)), np.exp(-np.abs(cy))

    def _add_gaussian(self, px: np.ndarray, py: np.ndarray, mh: np.ndarray, rows: np.ndarray) -> None:
        """``residual=False``: HC's message ``d·(g − p)`` with the shared gain ``d``: ``ĝ = p + m̂/d``,
        per-axis precision ``2d²/σ²``, folded in the log domain (both backends run this code)."""
        d = self.d_used[rows]
        half_prec = (1.0 / self.noise_var) * d * d
        idx = self._idx[None, :]
        for w, g in ((self.Px, px + mh.real / d - self.ox), (self.Py, py + mh.imag / d - self.oy)):
            with np.errstate(divide="ignore"):
                lw = np.log(w)
            lw -= half_prec[:, None] * (idx - g[:, None]) ** 2
            lw -= lw.max(axis=1, keepdims=True)
            np.exp(lw, out=w)
            w[w < _W_FLOOR] = 0.0

    def _xi_update(self, px: np.ndarray, py: np.ndarray, xi: np.ndarray) -> None:
        """Fold ξ observed at ``p`` into the support intervals (and log-weights) of the store."""
        h = self.h
        sup = self.sup
        bx0, bx1 = np.ceil(px - h) - self.ox, np.floor(px + h) - self.ox  # the box in window indices
        by0, by1 = np.ceil(py - h) - self.oy, np.floor(py + h) - self.oy
        new = sup.copy()
        # ξ = 1: both axes inside the box.
        new[:, 0] = np.where(xi, np.maximum(sup[:, 0], bx0), sup[:, 0])
        new[:, 1] = np.where(xi, np.minimum(sup[:, 1], bx1), sup[:, 1])
        new[:, 2] = np.where(xi, np.maximum(sup[:, 2], by0), sup[:, 2])
        new[:, 3] = np.where(xi, np.minimum(sup[:, 3], by1), sup[:, 3])
        # ξ = 0 with one axis wholly inside the box: the other axis is outside it (the box covers one end
        # of the support, since the support is never wider than the box).
        y_in = (sup[:, 2] >= by0) & (sup[:, 3] <= by1)
        x_in = (sup[:, 0] >= bx0) & (sup[:, 1] <= bx1)
        cut_x = ~xi & y_in
        cut_y = ~xi & ~y_in & x_in
        for cut, lo, hi, b0, b1 in ((cut_x, 0, 1, bx0, bx1), (cut_y, 2, 3, by0, by1)):
            low_end = cut & (b0 <= sup[:, lo])
            high_end = cut & ~low_end & (b1 >= sup[:, hi])
            new[:, lo] = np.where(low_end, np.maximum(sup[:, lo], b1 + 1), new[:, lo])
            new[:, hi] = np.where(high_end, np.minimum(sup[:, hi], b0 - 1), new[:, hi])
        changed = np.flatnonzero((new != sup).any(axis=1))
        if changed.size == 0:
            return
        s = new[changed]
        idx = self._idx[None, :]
        wx, wy = self.Px[changed], self.Py[changed]
        wx[(idx < s[:, 0:1]) | (idx > s[:, 1:2])] = 0.0
        wy[(idx < s[:, 2:3]) | (idx > s[:, 3:4])] = 0.0
        self.Px[changed], self.Py[changed] = wx, wy
        self.sup[changed] = s

    def _listed(self, pos: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Whether window cell ``(i, j)`` is on the visited list of store rows ``pos``."""
        listed = np.arange(self.vi.shape[1])[None, :] < self.vn[pos][:, None]
        listed &= self.vi[pos] == i[:, None]
        listed &= self.vj[pos] == j[:, None]
        return listed.any(axis=1)

    def _visit(self, pos: np.ndarray, rows: np.ndarray, px: np.ndarray, py: np.ndarray) -> None:
        """Append ``rint(p)`` (if in the window and not listed yet) to the visited lists of ``pos``."""
        i = np.rint(px) - self.ox[pos]
        j = np.rint(py) - self.oy[pos]
        ok = (i >= 0) & (i < self.S) & (j >= 0) & (j < self.S)
        i = np.clip(i, 0, self.S - 1).astype(np.int64)
        j = np.clip(j, 0, self.S - 1).astype(np.int64)
        ok &= ~self._listed(pos, i, j)
        pos, rows, i, j = pos[ok], rows[ok], i[ok], j[ok]
        if pos.size == 0:
            return
        n = self.vn[pos]
        if n.max() >= self.vi.shape[1]:
            self._grow_visited()
        self.vi[pos, n] = i
        self.vj[pos, n] = j
        self.vn[pos] = n + 1
        self.vis_total[rows] += 1

    def _best_unvisited(self, ex: np.ndarray, ey: np.ndarray):
        """Window indices and weight of the most probable unvisited cell of every store row (exact)."""
        m = ex.shape[0]
        ar = np.arange(m)
        bi, bj = np.argmax(ex, axis=1), np.argmax(ey, axis=1)
        if self.search:
            sub = np.flatnonzero(self._listed(ar, bi, bj))
            if sub.size:
                nv = self.vn[sub]
                bucket = np.searchsorted(np.array(_V_BUCKETS), nv)
                for b in np.unique(bucket):
                    sel = sub[bucket == b]
                    v = _V_BUCKETS[b] if b < len(_V_BUCKETS) else int(self.vn[sel].max())
                    pa, pb = _rank_pairs(v, self.S)
                    kk = int(max(pa.max(), pb.max())) + 1
                    ordx, ordy = self._top(ex[sel], kk), self._top(ey[sel], kk)
                    ci, cj = ordx[:, pa], ordy[:, pb]
                    r = sel[:, None]
                    w = ex[r, ci] * ey[r, cj]
                    hit = self.vi[sel][:, None, :] == ci[:, :, None]
                    hit &= self.vj[sel][:, None, :] == cj[:, :, None]
                    hit &= np.arange(self.vi.shape[1])[None, None, :] < self.vn[sel][:, None, None]
                    hit = hit.any(axis=2)
                    w[hit] = -1.0
                    q = np.argmax(w, axis=1)
                    a2 = np.arange(sel.size)
                    bi[sel], bj[sel] = ci[a2, q], cj[a2, q]
        return bi, bj, ex[ar, bi] * ey[ar, bj]

    @staticmethod
    def _top(e: np.ndarray, kk: int) -> np.ndarray:
        """Indices of the ``kk`` largest entries of each row, largest first."""
        if kk >= e.shape[1] // 2:
            return np.argsort(-e, axis=1, kind="stable")[:, :kk]
        part = np.argpartition(-e, kk - 1, axis=1)[:, :kk]
        order = np.argsort(-np.take_along_axis(e, part, axis=1), axis=1, kind="stable")
        return np.take_along_axis(part, order, axis=1)

    def _marginals(self, ex, ey, zx, zy):
        """Per-axis marginals and normaliser of the posterior, visited cells excluded."""
        mx = ex * zy[:, None]
        my = ey * zx[:, None]
        z = zx * zy
        vm = int(self.vn.max(initial=0))
        if self.search and vm:
            rr, cc = np.nonzero(np.arange(vm)[None, :] < self.vn[:, None])
            ii, jj = self.vi[rr, cc], self.vj[rr, cc]
            w = ex[rr, ii] * ey[rr, jj]
            np.subtract.at(mx, (rr, ii), w)
            np.subtract.at(my, (rr, jj), w)
            z = z - np.bincount(rr, weights=w, minlength=ex.shape[0])
        return mx, my, z

    def _choose(self, rows: np.ndarray, px: np.ndarray, py: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Target of the move (best unvisited cell or a ξ-split position) for every store row; records
        the landing cell and computes the symbol map of the next step."""
        ex, ey = self.Px, self.Py
        zx, zy = ex.sum(axis=1), ey.sum(axis=1)
        m = rows.size
        ar = np.arange(m)
        bi, bj, bw = self._best_unvisited(ex, ey)
        tx, ty = self.ox + bi, self.oy + bj
        split_axis = np.full(m, -1, dtype=np.int64)
        split_cut = np.zeros(m)
        want_split = self.xi_split and self.config.context and self.t < self.config.steps_max
        if self.residual or want_split:
            mx, my, z = self._marginals(ex, ey, zx, zy)
        if want_split:
            cand = np.flatnonzero(bw < self.split_below * z)
            if cand.size:
                sx, sy, axis, cut, ok = self._split(cand, mx[cand], my[cand], z[cand], px[cand], py[cand])
                use = cand[ok]
                tx[use], ty[use] = sx[ok], sy[ok]
                split_axis[use], split_cut[use] = axis[ok], cut[ok]
                self.splits[rows[use]] += 1
        k = self.config.k
        land_x = np.clip(px + np.clip(tx - px, -k, k), 0.0, self.config.height)
        land_y = np.clip(py + np.clip(ty - py, -k, k), 0.0, self.config.width)
        if self.residual:
            if self.search:
                # The landing cell is excluded next step if the episode goes on (unless listed already).
                li = np.rint(land_x) - self.ox
                lj = np.rint(land_y) - self.oy
                inw = (li >= 0) & (li < self.S) & (lj >= 0) & (lj < self.S)
                li = np.clip(li, 0, self.S - 1).astype(np.int64)
                lj = np.clip(lj, 0, self.S - 1).astype(np.int64)
                e = np.flatnonzero(inw & ~self._listed(ar, li, lj))
                w = ex[e, li[e]] * ey[e, lj[e]]
                mx[e, li[e]] -= w
                my[e, lj[e]] -= w
                z[e] -= w
            self._symbol_map(mx, my, z, split_axis, split_cut)
        if self.search:
            self._visit(ar, rows, land_x, land_y)
        return tx, ty

    def _step_compiled(
        self, r0: int, r1: int, obs: ScoutObservation, update: bool, ax: np.ndarray, ay: np.ndarray
    ) -> None:
        """Store rows ``r0 … r1-1`` by the compiled kernel: with ``update`` (residual on) :meth:`_update`
        and :meth:`_choose` in one pass, else :meth:`_choose` (same results as the numpy methods); the
        actions of those episodes are written into ``ax``, ``ay``."""
        from effcomm.heuristics import search_kernels as kern

        m = r1 - r0
        if update:
            cx, cy, fx, fy = self._residual_factors(self.amp[r0:r1], obs.mhat[self.wrow[r0:r1]])
        else:
            cx = cy = fx = fy = np.zeros(m)
        if self.search and int(self.vn[r0:r1].max()) >= self.vi.shape[1]:
            self._grow_visited()
        skip = self._finished if self._finished is not None else np.zeros(obs.px.size, dtype=bool)
        c = self.config
        want_split = self.xi_split and c.context and self.t < c.steps_max
        flags = (update, bool(c.context), self.search, self.residual, bool(want_split))
        params = (self.split_below, self.h, float(c.k), float(c.height), float(c.width), _DIAG, _DECIDED)
        kern.step(
            self.Px, self.Py, self.ox, self.oy, self.sup, self.vi, self.vj, self.vn, self.cut, self.c3,
            self.sax, self.amp, self.mode, self.wrow, r0, r1, obs.px, obs.py, obs.xi, skip, cx, cy, fx, fy,
            flags, params, ax, ay, self.splits, self.vis_total, *self._scratch,
        )

    @staticmethod
    def _nearest_cut(c: np.ndarray, target: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Cut ``q`` in ``[lo, hi]`` (cells ``≤ q`` below) whose cumulative mass ``c[:, q]`` is closest to
        ``target``; ``c`` is non-decreasing along each row."""
        n = c.shape[0]
        ar = np.arange(n)
        q = (c < target[:, None]).sum(axis=1)  # first index with c ≥ target
        q = np.clip(q, lo, hi).astype(np.int64)
        qm = np.clip(q - 1, lo, hi).astype(np.int64)
        closer = np.abs(c[ar, qm] - target) < np.abs(c[ar, q] - target)
        return np.where(closer, qm, q)

    def _symbol_map(self, mx, my, z, split_axis, split_cut) -> None:
        """Per-axis cuts and amplitudes of the next step's symbol (stored in the scout's memory)."""
        m, s = mx.shape
        z = np.maximum(z, 1e-300)
        zero = np.zeros(m)
        last = np.full(m, s - 2.0)
        for axis, mm in ((0, mx), (1, my)):
            c = np.cumsum(mm, axis=1)
            self.cut[:, axis] = self._nearest_cut(c, 0.5 * z, zero, last)
            sp = np.flatnonzero(split_axis == axis)
            if sp.size:
                # This axis is ξ-split at split_cut a: balance each half on its own (three cuts). A side
                # with one cell gets no cut of its own (c1 = -1 or c2 = s + 1).
                a = split_cut[sp]
                cs = c[sp]
                fa = cs[np.arange(sp.size), a.astype(np.int64)]
                c1 = self._nearest_cut(cs, 0.5 * fa, zero[sp], np.maximum(a - 1, 0.0))
                c2 = self._nearest_cut(cs, 0.5 * (fa + z[sp]), a + 1, last[sp])
                c1 = np.where(a >= 1, c1, -1.0)
                c2 = np.where(a + 1 <= s - 2, c2, s + 1.0)
                self.c3[sp] = np.stack([c1, a, c2], axis=1)
        self.sax[...] = split_axis
        dx = mx.max(axis=1) >= (1.0 - _DECIDED) * z
        dy = my.max(axis=1) >= (1.0 - _DECIDED) * z
        amp = np.full((m, 2), _DIAG)
        amp[dx & ~dy] = (0.0, 1.0)
        amp[dy & ~dx] = (1.0, 0.0)
        self.amp[...] = amp

    def _split(self, pos, mx, my, z, px, py):
        """Stand so that a box edge cuts one axis's marginal closest to half, the other axis inside.

        Returns the position, the axis cut (0: x, 1: y), the cut (window index; cells ``≤`` it on one
        side) and whether a split was possible."""
        n, s = mx.shape
        h, k = self.h, self.config.k
        sup = self.sup[pos]
        ox, oy = self.ox[pos], self.oy[pos]
        best = np.full(n, np.inf)
        out_x, out_y = np.zeros(n), np.zeros(n)
        out_axis = np.zeros(n, dtype=np.int64)
        out_cut = np.zeros(n)
        ar = np.arange(n)
        for axis in (0, 1):
            m = mx if axis == 0 else my
            lo, hi = (sup[:, 0], sup[:, 1]) if axis == 0 else (sup[:, 2], sup[:, 3])
            lo_o, hi_o = (sup[:, 2], sup[:, 3]) if axis == 0 else (sup[:, 0], sup[:, 1])
            o_cut, o_oth = (ox, oy) if axis == 0 else (oy, ox)
            p_cut, p_oth = (px, py) if axis == 0 else (py, px)
            size_cut = self.config.height if axis == 0 else self.config.width
            size_oth = self.config.width if axis == 0 else self.config.height
            c = np.cumsum(m, axis=1)
            cut = self._nearest_cut(c, 0.5 * z, lo, np.maximum(hi - 1, lo))
            e = np.where(hi > lo, np.abs(c[ar, cut] / z - 0.5), np.inf)
            a = o_cut + cut
            cand = np.stack([a - h, a + 1 + h], axis=1)  # box edge at a (inside: ≤ a) or at a+1 (inside: > a)
            dist = np.abs(cand - p_cut[:, None])
            dist = np.where((cand >= 0) & (cand <= size_cut) & (dist <= k), dist, np.inf)
            pick = np.argmin(dist, axis=1)
            pos_cut = cand[ar, pick]
            # Other axis: its whole support inside the box, as near the current position as possible.
            lo_c = np.maximum(o_oth + hi_o - h, 0.0)
            hi_c = np.minimum(o_oth + lo_o + h, size_oth)
            pos_oth = np.clip(np.rint(p_oth), lo_c, hi_c)
            ok = np.isfinite(dist[ar, pick]) & (np.abs(pos_oth - p_oth) <= k) & (lo_c <= hi_c)
            e = np.where(ok, e, np.inf)
            better = e < best
            best = np.where(better, e, best)
            out_x = np.where(better, pos_cut if axis == 0 else pos_oth, out_x)
            out_y = np.where(better, pos_oth if axis == 0 else pos_cut, out_y)
            out_axis = np.where(better, axis, out_axis)
            out_cut = np.where(better, cut, out_cut)
        return out_x, out_y, out_axis, out_cut, np.isfinite(best)
