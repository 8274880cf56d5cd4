"""HC (Search)'s numpy backend: the readable whole-array reference of the phase-2 step.

Every step runs a few dozen whole-array passes over the ``(rows, S)`` per-axis weights of the store
(:class:`~effcomm.heuristics.search_store.SearchStore`): ξ and likelihood updates, the
exclusion-corrected marginals and their cumulative sums for the symbol cuts and the ξ-split cut, and the
exact best-unvisited search by rank pairs. The compiled backend
(:mod:`effcomm.heuristics.search_kernels`) does the same work one row at a time and plays the same
episodes (``tests/test_search.py``). The scheme itself is described in :mod:`effcomm.heuristics.search`.

The functions :func:`residual_factors`, :func:`add_gaussian`, :func:`add_clipped` and
:func:`renormalise` are used by both backends.
"""

from __future__ import annotations

import numpy as np

from effcomm.heuristics.search_store import (
    DIAG,
    Entry,
    SearchParams,
    SearchStore,
    StepObs,
    StepOut,
    StoreArrays,
    move_rows_numpy,
)

#: Visited-count buckets for the exact best-unvisited search (rank pairs with (a+1)(b+1) ≤ V+1).
_V_BUCKETS = (0, 2, 5, 11, 23, 47, 95)


def residual_factors(amp: np.ndarray, mh: np.ndarray, noise_var: float) -> tuple[np.ndarray, ...]:
    """Per-axis log-likelihood gains ``c`` of the ``+A`` cells and the factors ``exp(-|c|)``.

    log N(m̂; s(c), σ²) = const + 2 Re(m̂ s̄(c))/σ²; with s = ±A per axis, the cells with +A gain
    c = 4Am̂/σ² in log-weight over the others: the side the symbol speaks against is multiplied by
    exp(-|c|) (never overflows), then each axis is rescaled to a largest weight of 1.

    :param amp: ``(m, 2)`` amplitudes of the symbol map the symbols were sent with.
    :param mh: ``(m,)`` received symbols.
    :param noise_var: σ_z².
    """
    scale = 4.0 / noise_var
    cx = scale * amp[:, 0] * mh.real
    cy = scale * amp[:, 1] * mh.imag
    return cx, cy, np.exp(-np.abs(cx)), np.exp(-np.abs(cy))


def add_gaussian(
    a: StoreArrays, px: np.ndarray, py: np.ndarray, mh: np.ndarray, d: np.ndarray,
    noise_var: float | np.ndarray, floor: float,
) -> None:
    """``residual=False``: HC's message ``d·(g − p)`` with the shared gain ``d``: ``ĝ = p + m̂/d``,
    per-axis precision ``2d²/σ²``, folded into the weights in the log domain.

    :param a: store rows (views).
    :param px: positions of their episodes, x (with ``py``, ``mh``, ``d``: per store row).
    :param noise_var: σ², one for the game or one per store row (an equalised fading channel).
    :param floor: weights below it become 0.
    """
    half_prec = (1.0 / noise_var) * d * d
    idx = np.arange(a.Px.shape[1], dtype=np.float64)[None, :]
    for w, g in ((a.Px, px + mh.real / d - a.ox), (a.Py, py + mh.imag / d - a.oy)):
        with np.errstate(divide="ignore"):
            lw = np.log(w)
        lw -= half_prec[:, None] * (idx - g[:, None]) ** 2
        lw -= lw.max(axis=1, keepdims=True)
        np.exp(lw, out=w)
        w[w < floor] = 0.0


def add_clipped(
    a: StoreArrays, px: np.ndarray, py: np.ndarray, mh: np.ndarray, d: np.ndarray,
    noise_var: float | np.ndarray, floor: float,
) -> None:
    """``info=decentralized``'s phase-2 symbol, ``A·(clip(d·(g_x − p_x), ±1) + j·clip(d·(g_y − p_y), ±1))``
    (``A`` = DIAG, ``d`` the public gain): the exact log-likelihood ``−(m̂_x − s_x(c))²/σ²`` of every
    cell ``c`` per axis (the per-axis noise variance is σ²/2), folded into the weights in the log domain.

    :param a: store rows (views).
    :param px: positions of their episodes, x (with ``py``, ``mh``, ``d``: per store row).
    :param noise_var: σ², one for the game or one per store row (an equalised fading channel).
    :param floor: weights below it become 0.
    """
    idx = np.arange(a.Px.shape[1], dtype=np.float64)[None, :]
    inv_var = 1.0 / noise_var
    if np.ndim(inv_var):
        inv_var = np.asarray(inv_var)[:, None]
    for w, o, p, m in ((a.Px, a.ox, px, mh.real), (a.Py, a.oy, py, mh.imag)):
        s = DIAG * np.clip(d[:, None] * (o[:, None] + idx - p[:, None]), -1.0, 1.0)
        with np.errstate(divide="ignore"):
            lw = np.log(w)
        lw -= inv_var * (m[:, None] - s) ** 2
        lw -= lw.max(axis=1, keepdims=True)
        np.exp(lw, out=w)
        w[w < floor] = 0.0


def renormalise(a: StoreArrays, floor: float) -> None:
    """Largest weight exactly 1 again on each axis (ξ may have cut the largest), weights below
    ``floor`` set to 0."""
    for w in (a.Px, a.Py):
        w /= w.max(axis=1, keepdims=True)
        w[w < floor] = 0.0


def xi_update(a: StoreArrays, px: np.ndarray, py: np.ndarray, xi: np.ndarray, half_k: float) -> None:
    """Fold ξ observed at ``p`` into the support intervals (and weights) of store rows ``a``: ξ = 1 cuts
    both axes to the context box; ξ = 0 cuts one axis when the other lies wholly inside the box."""
    sup = a.sup
    bx0, bx1 = np.ceil(px - half_k) - a.ox, np.floor(px + half_k) - a.ox  # the box in window indices
    by0, by1 = np.ceil(py - half_k) - a.oy, np.floor(py + half_k) - a.oy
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
    idx = np.arange(a.Px.shape[1], dtype=np.float64)[None, :]
    wx, wy = a.Px[changed], a.Py[changed]
    wx[(idx < s[:, 0:1]) | (idx > s[:, 1:2])] = 0.0
    wy[(idx < s[:, 2:3]) | (idx > s[:, 3:4])] = 0.0
    a.Px[changed], a.Py[changed] = wx, wy
    a.sup[changed] = s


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


def _listed(a: StoreArrays, pos: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Whether window cell ``(i, j)`` is on the visited list of store rows ``pos``."""
    listed = np.arange(a.vi.shape[1])[None, :] < a.vn[pos][:, None]
    listed &= a.vi[pos] == i[:, None]
    listed &= a.vj[pos] == j[:, None]
    return listed.any(axis=1)


def _top(e: np.ndarray, kk: int) -> np.ndarray:
    """Indices of the ``kk`` largest entries of each row, largest first."""
    if kk >= e.shape[1] // 2:
        return np.argsort(-e, axis=1, kind="stable")[:, :kk]
    part = np.argpartition(-e, kk - 1, axis=1)[:, :kk]
    order = np.argsort(-np.take_along_axis(e, part, axis=1), axis=1, kind="stable")
    return np.take_along_axis(part, order, axis=1)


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


class NumpyBackend:
    """The whole-array reference (:class:`~effcomm.heuristics.search_store.SearchBackend`)."""

    compiled = False

    def move_rows(self, fields: tuple[np.ndarray, ...], src: np.ndarray, dst: np.ndarray) -> None:
        move_rows_numpy(fields, src, dst)

    def guide(self, store: SearchStore, gx: np.ndarray, gy: np.ndarray, m: np.ndarray) -> None:
        """``m[wrow] = A_x·s_x + j·A_y·s_y``, the signs of the treasure's cell under each row's map."""
        a = store.a
        rows = a.wrow
        i = gx[rows] - a.ox
        j = gy[rows] - a.oy
        plus_x = i > a.cut[:, 0]
        plus_y = j > a.cut[:, 1]
        for axis, plus, c in ((0, plus_x, i), (1, plus_y, j)):
            sp = np.flatnonzero(a.sax == axis)
            if sp.size:
                plus[sp] = (c[sp, None] > a.c3[sp]).sum(axis=1) % 2 == 1
        sx, sy = np.where(plus_x, 1.0, -1.0), np.where(plus_y, 1.0, -1.0)
        m[rows] = a.amp[:, 0] * sx + 1j * (a.amp[:, 1] * sy)

    def enter(self, store: SearchStore, rows: np.ndarray, e: Entry, prm: SearchParams) -> None:
        """New store rows: HC's Gaussian ``N(μ, 1/Λ)`` restricted to the context box just observed."""
        new = store.extend(rows.size)
        hh, ww, half_k, rad = prm.height, prm.width, prm.half_k, prm.radius
        px, py = e.px[rows], e.py[rows]
        lam = e.lam[rows]
        mux, muy = e.wx[rows] / lam, e.wy[rows] / lam
        ox = np.rint(px) - rad
        oy = np.rint(py) - rad
        sup = np.stack([
            np.maximum(np.ceil(px - half_k), 0.0) - ox, np.minimum(np.floor(px + half_k), hh) - ox,
            np.maximum(np.ceil(py - half_k), 0.0) - oy, np.minimum(np.floor(py + half_k), ww) - oy,
        ], axis=1)
        new.wrow[:] = rows
        new.ox[:], new.oy[:], new.sup[:] = ox, oy, sup
        idx = np.arange(store.size, dtype=np.float64)[None, :]
        lx = -0.5 * lam[:, None] * (ox[:, None] + idx - mux[:, None]) ** 2
        ly = -0.5 * lam[:, None] * (oy[:, None] + idx - muy[:, None]) ** 2
        lx[(idx < sup[:, 0:1]) | (idx > sup[:, 1:2])] = -np.inf
        ly[(idx < sup[:, 2:3]) | (idx > sup[:, 3:4])] = -np.inf
        for w, lg in ((new.Px, lx), (new.Py, ly)):  # weights, largest 1 (0 outside the support)
            np.exp(lg - lg.max(axis=1, keepdims=True), out=w)
            w[w < prm.floor] = 0.0
        new.vi[:] = 0
        new.vj[:] = 0
        new.vn[:] = 0
        new.cut[:] = 0.0
        new.c3[:] = 0.0
        new.sax[:] = -1
        new.amp[:] = 0.0
        new.mode[:] = 0
        if prm.search:  # the episode goes on: g is not at rint(p), window cell (R, R)
            new.vi[:, 0] = int(rad)
            new.vj[:, 0] = int(rad)
            new.vn[:] = 1

    def step(
        self, store: SearchStore, r0: int, r1: int, update: bool, want_split: bool, obs: StepObs,
        prm: SearchParams, out: StepOut, noise_var: np.ndarray | None = None,
    ) -> None:
        if prm.search:
            store.reserve_visit(r0, r1)
        a = store.view(r0, r1)
        if update:
            self._update(a, obs, prm, noise_var)
        self._choose(a, obs, want_split, prm, out)

    # -- the update ---------------------------------------------------------------------------------
    def _update(
        self, a: StoreArrays, obs: StepObs, prm: SearchParams, noise_var: np.ndarray | None = None
    ) -> None:
        """Fold ξ⁽ᵗ⁻¹⁾ and this step's symbol into the grid posterior (exact)."""
        rows = a.wrow
        px, py = obs.px[rows], obs.py[rows]
        mh = obs.mhat[rows]
        if prm.context:
            xi_update(a, px, py, obs.xi[rows], prm.half_k)
        if prm.residual:
            cx, cy, fx, fy = residual_factors(a.amp, mh, prm.noise_var)
            idx = np.arange(a.Px.shape[1], dtype=np.float64)
            for axis, w, c, f in ((0, a.Px, cx, fx), (1, a.Py, cy, fy)):
                plus = idx[None, :] > a.cut[:, axis:axis + 1]
                sp = np.flatnonzero(a.sax == axis)
                if sp.size:
                    plus[sp] = _parity_plus(idx, a.c3[sp])
                lose = plus == (c < 0.0)[:, None]
                w *= np.where(lose, f[:, None], 1.0)
        else:
            likelihood = add_clipped if prm.clipped else add_gaussian
            var = prm.noise_var if noise_var is None else noise_var[rows]
            likelihood(a, px, py, mh, obs.d[rows], var, prm.floor)
        renormalise(a, prm.floor)

    # -- the choice of the move -----------------------------------------------------------------------
    def _choose(
        self, a: StoreArrays, obs: StepObs, want_split: bool, prm: SearchParams, out: StepOut
    ) -> None:
        """Target of the move (best unvisited cell or a ξ-split position) for every row of ``a``; records
        the landing cell and computes the symbol map of the next step."""
        rows = a.wrow
        px, py = obs.px[rows], obs.py[rows]
        s = a.Px.shape[1]
        ex, ey = a.Px, a.Py
        zx, zy = ex.sum(axis=1), ey.sum(axis=1)
        m = rows.size
        ar = np.arange(m)
        bi, bj, bw = self._best_unvisited(a, prm.search)
        tx, ty = a.ox + bi, a.oy + bj
        split_axis = np.full(m, -1, dtype=np.int64)
        split_cut = np.zeros(m)
        if prm.residual or want_split:
            mx, my, z = self._marginals(a, prm.search, zx, zy)
        if want_split:
            cand = np.flatnonzero(bw < prm.split_below * z)
            if cand.size:
                sx, sy, axis, cut, ok = self._split(
                    a, prm, cand, mx[cand], my[cand], z[cand], px[cand], py[cand]
                )
                use = cand[ok]
                tx[use], ty[use] = sx[ok], sy[ok]
                split_axis[use], split_cut[use] = axis[ok], cut[ok]
                out.splits[rows[use]] += 1
        k = prm.k
        land_x = np.clip(px + np.clip(tx - px, -k, k), 0.0, prm.height)
        land_y = np.clip(py + np.clip(ty - py, -k, k), 0.0, prm.width)
        if prm.residual:
            if prm.search:
                # The landing cell is excluded next step if the episode goes on (unless listed already).
                li = np.rint(land_x) - a.ox
                lj = np.rint(land_y) - a.oy
                inw = (li >= 0) & (li < s) & (lj >= 0) & (lj < s)
                li = np.clip(li, 0, s - 1).astype(np.int64)
                lj = np.clip(lj, 0, s - 1).astype(np.int64)
                e = np.flatnonzero(inw & ~_listed(a, ar, li, lj))
                w = ex[e, li[e]] * ey[e, lj[e]]
                mx[e, li[e]] -= w
                my[e, lj[e]] -= w
                z[e] -= w
            self._symbol_map(a, prm, mx, my, z, split_axis, split_cut)
        if prm.search:
            self._visit(a, out, land_x, land_y)
        out.ax[rows] = tx - px
        out.ay[rows] = ty - py

    @staticmethod
    def _visit(a: StoreArrays, out: StepOut, px: np.ndarray, py: np.ndarray) -> None:
        """Append ``rint(p)`` (if in the window and not listed yet) to the visited lists (room for it
        was reserved before the step)."""
        s = a.Px.shape[1]
        pos = np.arange(a.wrow.size)
        i = np.rint(px) - a.ox
        j = np.rint(py) - a.oy
        ok = (i >= 0) & (i < s) & (j >= 0) & (j < s)
        i = np.clip(i, 0, s - 1).astype(np.int64)
        j = np.clip(j, 0, s - 1).astype(np.int64)
        ok &= ~_listed(a, pos, i, j)
        pos, i, j = pos[ok], i[ok], j[ok]
        if pos.size == 0:
            return
        n = a.vn[pos]
        a.vi[pos, n] = i
        a.vj[pos, n] = j
        a.vn[pos] = n + 1
        out.visits[a.wrow[pos]] += 1

    @staticmethod
    def _best_unvisited(a: StoreArrays, search: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Window indices and weight of the most probable unvisited cell of every row (exact)."""
        ex, ey = a.Px, a.Py
        m, s = ex.shape
        ar = np.arange(m)
        bi, bj = np.argmax(ex, axis=1), np.argmax(ey, axis=1)
        if search:
            sub = np.flatnonzero(_listed(a, ar, bi, bj))
            if sub.size:
                nv = a.vn[sub]
                bucket = np.searchsorted(np.array(_V_BUCKETS), nv)
                for b in np.unique(bucket):
                    sel = sub[bucket == b]
                    v = _V_BUCKETS[b] if b < len(_V_BUCKETS) else int(a.vn[sel].max())
                    pa, pb = _rank_pairs(v, s)
                    kk = int(max(pa.max(), pb.max())) + 1
                    ordx, ordy = _top(ex[sel], kk), _top(ey[sel], kk)
                    ci, cj = ordx[:, pa], ordy[:, pb]
                    r = sel[:, None]
                    w = ex[r, ci] * ey[r, cj]
                    hit = a.vi[sel][:, None, :] == ci[:, :, None]
                    hit &= a.vj[sel][:, None, :] == cj[:, :, None]
                    hit &= np.arange(a.vi.shape[1])[None, None, :] < a.vn[sel][:, None, None]
                    hit = hit.any(axis=2)
                    w[hit] = -1.0
                    q = np.argmax(w, axis=1)
                    a2 = np.arange(sel.size)
                    bi[sel], bj[sel] = ci[a2, q], cj[a2, q]
        return bi, bj, ex[ar, bi] * ey[ar, bj]

    @staticmethod
    def _marginals(
        a: StoreArrays, search: bool, zx: np.ndarray, zy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-axis marginals and normaliser of the posterior, visited cells excluded."""
        ex, ey = a.Px, a.Py
        mx = ex * zy[:, None]
        my = ey * zx[:, None]
        z = zx * zy
        vm = int(a.vn.max(initial=0))
        if search and vm:
            rr, cc = np.nonzero(np.arange(vm)[None, :] < a.vn[:, None])
            ii, jj = a.vi[rr, cc], a.vj[rr, cc]
            w = ex[rr, ii] * ey[rr, jj]
            np.subtract.at(mx, (rr, ii), w)
            np.subtract.at(my, (rr, jj), w)
            z = z - np.bincount(rr, weights=w, minlength=ex.shape[0])
        return mx, my, z

    @staticmethod
    def _symbol_map(
        a: StoreArrays, prm: SearchParams, mx: np.ndarray, my: np.ndarray, z: np.ndarray,
        split_axis: np.ndarray, split_cut: np.ndarray,
    ) -> None:
        """Per-axis cuts and amplitudes of the next step's symbol (stored in the scout's memory)."""
        m, s = mx.shape
        z = np.maximum(z, 1e-300)
        zero = np.zeros(m)
        last = np.full(m, s - 2.0)
        for axis, mm in ((0, mx), (1, my)):
            c = np.cumsum(mm, axis=1)
            a.cut[:, axis] = _nearest_cut(c, 0.5 * z, zero, last)
            sp = np.flatnonzero(split_axis == axis)
            if sp.size:
                # This axis is ξ-split at split_cut a: balance each half on its own (three cuts). A side
                # with one cell gets no cut of its own (c1 = -1 or c2 = s + 1).
                at = split_cut[sp]
                cs = c[sp]
                fa = cs[np.arange(sp.size), at.astype(np.int64)]
                c1 = _nearest_cut(cs, 0.5 * fa, zero[sp], np.maximum(at - 1, 0.0))
                c2 = _nearest_cut(cs, 0.5 * (fa + z[sp]), at + 1, last[sp])
                c1 = np.where(at >= 1, c1, -1.0)
                c2 = np.where(at + 1 <= s - 2, c2, s + 1.0)
                a.c3[sp] = np.stack([c1, at, c2], axis=1)
        a.sax[...] = split_axis
        dx = mx.max(axis=1) >= (1.0 - prm.decided) * z
        dy = my.max(axis=1) >= (1.0 - prm.decided) * z
        amp = np.full((m, 2), prm.diag)
        amp[dx & ~dy] = (0.0, 1.0)
        amp[dy & ~dx] = (1.0, 0.0)
        a.amp[...] = amp

    @staticmethod
    def _split(
        a: StoreArrays, prm: SearchParams, pos: np.ndarray, mx: np.ndarray, my: np.ndarray, z: np.ndarray,
        px: np.ndarray, py: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stand so that a box edge cuts one axis's marginal closest to half, the other axis inside.

        Returns the position, the axis cut (0: x, 1: y), the cut (window index; cells ``≤`` it on one
        side) and whether a split was possible."""
        n = mx.shape[0]
        half_k, k = prm.half_k, prm.k
        sup = a.sup[pos]
        ox, oy = a.ox[pos], a.oy[pos]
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
            size_cut = prm.height if axis == 0 else prm.width
            size_oth = prm.width if axis == 0 else prm.height
            c = np.cumsum(m, axis=1)
            cut = _nearest_cut(c, 0.5 * z, lo, np.maximum(hi - 1, lo))
            e = np.where(hi > lo, np.abs(c[ar, cut] / z - 0.5), np.inf)
            at = o_cut + cut
            # box edge at a (inside: ≤ a) or at a+1 (inside: > a)
            cand = np.stack([at - half_k, at + 1 + half_k], axis=1)
            dist = np.abs(cand - p_cut[:, None])
            dist = np.where((cand >= 0) & (cand <= size_cut) & (dist <= k), dist, np.inf)
            pick = np.argmin(dist, axis=1)
            pos_cut = cand[ar, pick]
            # Other axis: its whole support inside the box, as near the current position as possible.
            lo_c = np.maximum(o_oth + hi_o - half_k, 0.0)
            hi_c = np.minimum(o_oth + lo_o + half_k, size_oth)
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
