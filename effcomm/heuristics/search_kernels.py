"""HC (Search)'s compiled backend: numba per-episode kernels of the grid-posterior phase.

:class:`~effcomm.heuristics.search.HeuristicSearch` keeps, per episode in phase 2, per-axis weights
``Px``, ``Py`` over the ``S = 2R+1`` window cells (largest weight 1), a support interval per axis, a
visited list and the symbol map of the next step (:class:`~effcomm.heuristics.search_store.SearchStore`).
Its numpy backend (:mod:`effcomm.heuristics.search_numpy`) is the readable reference: every step runs a
few dozen whole-array passes over the ``(episodes, S)`` store. These kernels do the same work one episode
(one row) at a time, which keeps a row in cache and skips the work that only a few rows need; the
:class:`CompiledBackend` at the end is the thin layer that calls them.

The kernels take the store's arrays, the observation, the outputs and the parameters as the named tuples
of :mod:`effcomm.heuristics.search_store` (numba passes a named tuple field by field, so this costs
nothing); the scheme's constants come in :class:`~effcomm.heuristics.search_store.SearchParams` rather
than as compiled-in globals, so they are defined once and a cached kernel can never hold a stale copy.

They give *bit-identical* results to the numpy reference, so that the two backends play the same
episodes with the same outcomes (tested in ``tests/test_search.py``):

* every floating-point expression is evaluated in the same order as in the numpy code;
* sums over a row use numpy's pairwise order (:func:`_row_sum`), cumulative sums are sequential as in
  ``np.cumsum``, and the visited-cell corrections are applied in list order as ``np.subtract.at`` and
  ``np.bincount`` do;
* the only transcendental function, ``exp`` (one per row and axis per step), is evaluated by numpy
  and passed in (numba's ``exp`` differs from numpy's in the last bit for a few per cent of inputs).

The one documented difference: the best unvisited cell is found by a different exact search
(:func:`_best_unvisited`) than the reference's rank pairs, so the two may pick different cells when two
cells are *exactly* equally probable (probability zero for continuous noise; never seen in the tests).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

from effcomm.heuristics.search_numpy import add_clipped, add_gaussian, renormalise, residual_factors
from effcomm.heuristics.search_store import (
    Entry,
    SearchParams,
    SearchStore,
    StepObs,
    StepOut,
    StoreArrays,
)

# numpy's float semantics (no ZeroDivisionError checks); helpers are inlined into the kernels. All are
# compiled without numba's runtime (its option ``_nrt=False``, numba's own switch, used in its tests):
# the kernels allocate nothing (scratch comes from the caller), and with the runtime every array an
# inlined helper receives costs two atomic reference-count updates per call, about a seventh of the
# phase-2 time (seen with perf; benchmarks/bench_eval.py measures the whole).
_NO_RUNTIME: dict[str, Any] = {"_nrt": False}
_kernel = njit(cache=True, error_model="numpy", **_NO_RUNTIME)
_inline = njit(inline="always", cache=True, error_model="numpy", **_NO_RUNTIME)


@_inline
def _row_sum(a: np.ndarray, r: int) -> float:
    """Sum of row ``r`` of a C-contiguous 2-D array in numpy's pairwise order (rows of at most 128)."""
    n = a.shape[1]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[r, i]
        return res
    r0, r1, r2, r3 = a[r, 0], a[r, 1], a[r, 2], a[r, 3]
    r4, r5, r6, r7 = a[r, 4], a[r, 5], a[r, 6], a[r, 7]
    i = 8
    lim = n - n % 8
    while i < lim:
        r0 += a[r, i]
        r1 += a[r, i + 1]
        r2 += a[r, i + 2]
        r3 += a[r, i + 3]
        r4 += a[r, i + 4]
        r5 += a[r, i + 5]
        r6 += a[r, i + 6]
        r7 += a[r, i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[r, i]
        i += 1
    return res


@_inline
def _row_max(a: np.ndarray, r: int) -> float:
    """``a[r].max()`` (exact in any order; four accumulators so the loop pipelines)."""
    n = a.shape[1]
    m0 = m1 = m2 = m3 = -np.inf
    i = 0
    while i + 4 <= n:
        m0 = max(m0, a[r, i])
        m1 = max(m1, a[r, i + 1])
        m2 = max(m2, a[r, i + 2])
        m3 = max(m3, a[r, i + 3])
        i += 4
    while i < n:
        m0 = max(m0, a[r, i])
        i += 1
    return max(max(m0, m1), max(m2, m3))


@_inline
def _argmax(a: np.ndarray, r: int) -> int:
    """``np.argmax(a[r])``: the first index of the largest entry."""
    mx = _row_max(a, r)
    for i in range(a.shape[1]):
        if a[r, i] == mx:
            return i
    return 0


@_inline
def _listed(vi: np.ndarray, vj: np.ndarray, r: int, n: int, i: int, j: int) -> bool:
    """Whether window cell ``(i, j)`` is among the first ``n`` entries of row ``r``'s visited list."""
    for q in range(n):
        if vi[r, q] == i and vj[r, q] == j:
            return True
    return False


@_inline
def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` for scalars: ``min(max(x, lo), hi)`` (``hi`` when ``lo > hi``)."""
    return min(max(x, lo), hi)


@_inline
def _cumsum_stats(m: np.ndarray, out: np.ndarray, target: float) -> tuple[int, int, float, float]:
    """``out = np.cumsum(m, axis=1)`` for the two rows of ``m`` (both sequential chains in one loop)
    and, in the same pass, ``(out[a] < target).sum()`` and ``m[a].max()`` per row ``a``: counting while
    the sums are in registers avoids reading them back right after they were stored (vector loads of
    just-stored scalars stall)."""
    a0 = m[0, 0]
    a1 = m[1, 0]
    out[0, 0] = a0
    out[1, 0] = a1
    q0 = 1 if a0 < target else 0
    q1 = 1 if a1 < target else 0
    h0 = a0
    h1 = a1
    for i in range(1, m.shape[1]):
        v0 = m[0, i]
        v1 = m[1, i]
        a0 = a0 + v0
        a1 = a1 + v1
        out[0, i] = a0
        out[1, i] = a1
        q0 += a0 < target
        q1 += a1 < target
        h0 = max(h0, v0)
        h1 = max(h1, v1)
    return q0, q1, h0, h1


@_inline
def _count_below(c: np.ndarray, a: int, target: float) -> int:
    q = 0
    for i in range(c.shape[1]):
        q += c[a, i] < target
    return q


@_inline
def _cut(c: np.ndarray, a: int, q: int, target: float, lo: int, hi: int) -> int:
    """search.HeuristicSearch._nearest_cut for row ``a`` of ``c``, given ``q = (c[a] < target).sum()``
    (its bounds are whole numbers, so clipping in integers is the same)."""
    qi = min(max(q, lo), hi)
    qm = min(max(qi - 1, lo), hi)
    return qm if abs(c[a, qm] - target) < abs(c[a, qi] - target) else qi


@_inline
def _zero_outside(w: np.ndarray, r: int, lo: float, hi: float) -> None:
    for i in range(w.shape[1]):
        fi = float(i)
        if fi < lo or fi > hi:
            w[r, i] = 0.0


@_inline
def _xi_row(
    wx: np.ndarray, wy: np.ndarray, sup: np.ndarray, r: int, bx0: float, bx1: float, by0: float, by1: float,
    xi: bool,
) -> None:
    """search.HeuristicSearch._xi_update for row ``r``: the new support, and zero weight outside it."""
    s0, s1, s2, s3 = sup[r, 0], sup[r, 1], sup[r, 2], sup[r, 3]
    n0 = max(s0, bx0) if xi else s0
    n1 = min(s1, bx1) if xi else s1
    n2 = max(s2, by0) if xi else s2
    n3 = min(s3, by1) if xi else s3
    y_in = (s2 >= by0) and (s3 <= by1)
    x_in = (s0 >= bx0) and (s1 <= bx1)
    if not xi and y_in:
        if bx0 <= s0:
            n0 = max(s0, bx1 + 1)
        elif bx1 >= s1:
            n1 = min(s1, bx0 - 1)
    if not xi and not y_in and x_in:
        if by0 <= s2:
            n2 = max(s2, by1 + 1)
        elif by1 >= s3:
            n3 = min(s3, by0 - 1)
    if n0 != s0 or n1 != s1:
        _zero_outside(wx, r, n0, n1)
    if n2 != s2 or n3 != s3:
        _zero_outside(wy, r, n2, n3)
    sup[r, 0], sup[r, 1], sup[r, 2], sup[r, 3] = n0, n1, n2, n3


@_inline
def _plus(i: float, cut: float, c0: float, c1: float, c2: float, split: bool) -> bool:
    """Whether window cell ``i`` is on the ``+A`` side of an axis's symbol map: above ``cut``, or, on an
    axis being ξ-split, above an odd number of the three cuts ``c0, c1, c2``."""
    if split:
        return (i > c0) ^ (i > c1) ^ (i > c2)
    return i > cut


@_inline
def _residual_row(
    w: np.ndarray, r: int, c: float, f: float, cut: float, c0: float, c1: float, c2: float, split: bool,
    floor: float,
) -> None:
    """Multiply the side of row ``r``'s symbol map that the symbol speaks against by ``f = exp(-|c|)``;
    weights that end below ``floor`` become 0 (``floor = 0``: none)."""
    lose_plus = c < 0.0
    for i in range(w.shape[1]):
        v = w[r, i] * (f if _plus(float(i), cut, c0, c1, c2, split) == lose_plus else 1.0)
        w[r, i] = v if v >= floor else 0.0


@_inline
def _finish_row(w: np.ndarray, r: int, mx: float, floor: float) -> tuple[float, int]:
    """Rescale row ``r`` to a largest weight of exactly 1 (``w /= mx``, skipped when ``mx == 1``), set
    the weights below ``floor`` to 0, and return the row's sum (numpy's pairwise order, :func:`_row_sum`)
    and the first index of the largest weight (``np.argmax``; -1 if no weight is 1 after all).
    Written as separate branch-free loops, which the compiler vectorises."""
    n = w.shape[1]
    if mx != 1.0:
        for i in range(n):
            w[r, i] = w[r, i] / mx
    first = n
    for i in range(n):
        v = w[r, i]
        v = v if v >= floor else 0.0
        w[r, i] = v
        c = i if v == 1.0 else n
        first = c if c < first else first
    return _row_sum(w, r), (first if first < n else -1)


@_inline
def _update_axis(
    w: np.ndarray, r: int, residual: bool, c: float, f: float, cut: float, c0: float, c1: float, c2: float,
    split: bool, mode: int, floor: float,
) -> tuple[float, int]:
    """One axis of the numpy backend's update after ξ (the residual symbol, the rescaling to a largest
    weight of 1, the floor); returns the row's sum and the first index of its largest weight.

    ``mode`` is that index before the update (weight 1). When it keeps its weight (ξ did not cut it and
    the symbol speaks for its side) the largest weight stays 1 there, so the rescaling is the identity
    and only the multiplied side can fall below the floor: one pass instead of three."""
    intact = w[r, mode] == 1.0
    if residual and f != 1.0:
        if intact and _plus(float(mode), cut, c0, c1, c2, split) != (c < 0.0):
            _residual_row(w, r, c, f, cut, c0, c1, c2, split, floor)
            return _row_sum(w, r), mode
        _residual_row(w, r, c, f, cut, c0, c1, c2, split, 0.0)  # floored after the rescaling, as numpy
    elif intact:
        return _row_sum(w, r), mode
    return _finish_row(w, r, _row_max(w, r), floor)


@_kernel
def move_rows(fields: tuple, src: np.ndarray, dst: np.ndarray) -> None:
    """``a[dst] = a[src]`` for every array ``a`` of ``fields`` (2-D byte views of the store's fields, one
    row per store row); ``src`` and ``dst`` are disjoint."""
    for a in fields:
        for k in range(src.shape[0]):
            r, d = src[k], dst[k]
            for q in range(a.shape[1]):
                a[d, q] = a[r, q]


@_kernel
def guide_symbols(a: StoreArrays, gx: np.ndarray, gy: np.ndarray, m: np.ndarray) -> None:
    """The guide's phase-2 symbols (the numpy backend's ``guide``): for each store row, the treasure's
    window cell ``(gx - ox, gy - oy)`` under the row's symbol map gives a sign ±1 per axis, and
    ``m[wrow] = amp_x·s_x + j·amp_y·s_y`` (written as numpy evaluates that complex expression, signed
    zeros included)."""
    for r in range(a.wrow.shape[0]):
        er = a.wrow[r]
        c0, c1, c2 = a.c3[r, 0], a.c3[r, 1], a.c3[r, 2]
        sx = 1.0 if _plus(gx[er] - a.ox[r], a.cut[r, 0], c0, c1, c2, a.sax[r] == 0) else -1.0
        sy = 1.0 if _plus(gy[er] - a.oy[r], a.cut[r, 1], c0, c1, c2, a.sax[r] == 1) else -1.0
        re = a.amp[r, 0] * sx
        im = a.amp[r, 1] * sy
        m[er] = complex(re + (0.0 * im - 0.0), 0.0 + (0.0 + im))


@_inline
def _entry_axis(w: np.ndarray, r: int, o: float, mu: float, hl: float, lo: float, hi: float) -> None:
    """``w[r] = max(l - max(l), -700)`` with ``l = hl·(o + i - μ)²`` inside ``[lo, hi]``, ``-inf`` outside."""
    s = w.shape[1]
    mx = -np.inf
    for i in range(s):
        fi = float(i)
        if fi < lo or fi > hi:
            v = -np.inf
        else:
            t = (o + fi) - mu
            v = hl * (t * t)
        w[r, i] = v
        mx = max(mx, v)
    for i in range(s):
        w[r, i] = max(w[r, i] - mx, -700.0)


@_kernel
def enter_rows(a: StoreArrays, n0: int, rows: np.ndarray, e: Entry, prm: SearchParams) -> None:
    """The numpy backend's ``enter`` for episodes ``rows`` into store rows ``n0, n0+1, …``: the window
    origin, the support (the context box just observed), the log-weights of HC's Gaussian ``N(μ, 1/Λ)``
    minus their maximum, clamped at -700 (exponentiated afterwards by numpy; the clamped entries end
    below the floor either way), and the empty symbol map; with ``search`` the visited list holds the
    window centre ``(R, R)`` (the episode goes on: ``g ≠ rint(p)``)."""
    rad, half_k = prm.radius, prm.half_k
    for q in range(rows.shape[0]):
        ep = rows[q]
        r = n0 + q
        p_x, p_y, la = e.px[ep], e.py[ep], e.lam[ep]
        o_x = np.rint(p_x) - rad
        o_y = np.rint(p_y) - rad
        a.wrow[r] = ep
        a.ox[r] = o_x
        a.oy[r] = o_y
        a.sup[r, 0] = max(np.ceil(p_x - half_k), 0.0) - o_x
        a.sup[r, 1] = min(np.floor(p_x + half_k), prm.height) - o_x
        a.sup[r, 2] = max(np.ceil(p_y - half_k), 0.0) - o_y
        a.sup[r, 3] = min(np.floor(p_y + half_k), prm.width) - o_y
        hl = -0.5 * la
        _entry_axis(a.Px, r, o_x, e.wx[ep] / la, hl, a.sup[r, 0], a.sup[r, 1])
        _entry_axis(a.Py, r, o_y, e.wy[ep] / la, hl, a.sup[r, 2], a.sup[r, 3])
        for c in range(a.vi.shape[1]):
            a.vi[r, c] = 0
            a.vj[r, c] = 0
        a.vn[r] = 0
        if prm.search:
            a.vi[r, 0] = int(rad)
            a.vj[r, 0] = int(rad)
            a.vn[r] = 1
        a.cut[r, 0] = 0.0
        a.cut[r, 1] = 0.0
        a.c3[r, 0] = 0.0
        a.c3[r, 1] = 0.0
        a.c3[r, 2] = 0.0
        a.sax[r] = -1
        a.amp[r, 0] = 0.0
        a.amp[r, 1] = 0.0
        a.mode[r, 0] = 0
        a.mode[r, 1] = 0


@_kernel
def xi_update(a: StoreArrays, r0: int, r1: int, obs: StepObs, half_k: float) -> None:
    """The numpy backend's ξ update for store rows ``r0 … r1-1``, in place: fold ξ observed at ``p``
    into the supports and zero the weights outside them (:func:`_xi_row`). Used with
    ``residual=false``; with the residual symbols :func:`step` does it in its pass."""
    for r in range(r0, r1):
        er = a.wrow[r]
        bx0 = np.ceil(obs.px[er] - half_k) - a.ox[r]
        bx1 = np.floor(obs.px[er] + half_k) - a.ox[r]
        by0 = np.ceil(obs.py[er] - half_k) - a.oy[r]
        by1 = np.floor(obs.py[er] + half_k) - a.oy[r]
        _xi_row(a.Px, a.Py, a.sup, r, bx0, bx1, by0, by1, obs.xi[er])


@_inline
def _best_unvisited(
    ex: np.ndarray, ey: np.ndarray, vi: np.ndarray, vj: np.ndarray, r: int, nv: int, bj: int,
    flag: np.ndarray,
) -> tuple[int, int]:
    """The most probable cell ``(i, j)`` not on row ``r``'s visited list (weights ``ex[r, i]·ey[r, j]``;
    ``bj`` is the index of the largest ``ey``). In a window row ``i`` without visited cells the best
    cell is ``(i, bj)``; the few rows with visited cells are scanned with their visited cells skipped,
    unless even ``(i, bj)`` could not beat the best found so far. ``flag`` is scratch ``(2, S)`` of
    False (rows, columns; left so). Exact (the numpy backend finds the same cell by rank pairs; the two
    can differ only between exactly equally probable cells)."""
    s = ex.shape[1]
    for q in range(nv):
        flag[0, vi[r, q]] = True
    best_w = -1.0
    best_i = best_j = 0
    eb = ey[r, bj]
    for i in range(s):
        if not flag[0, i]:
            w = ex[r, i] * eb
            if w > best_w:
                best_w = w
                best_i, best_j = i, bj
    for i in range(s):
        # ex·ey[j] ≤ ex·ey[bj] (rounding is monotone): a row that cannot win is skipped
        if flag[0, i] and ex[r, i] * eb > best_w:
            for q in range(nv):
                if vi[r, q] == i:
                    flag[1, vj[r, q]] = True
            for j in range(s):
                if not flag[1, j]:
                    w = ex[r, i] * ey[r, j]
                    if w > best_w:
                        best_w = w
                        best_i, best_j = i, j
            for q in range(nv):
                if vi[r, q] == i:
                    flag[1, vj[r, q]] = False
    for q in range(nv):
        flag[0, vi[r, q]] = False
    return best_i, best_j


class Residual(NamedTuple):
    """This step's residual symbol per store row ``r`` (indexed ``r - r0``): the log-likelihood gains
    ``cx``, ``cy`` of the ``+A`` side and the factors ``fx = exp(-|cx|)``, ``fy``
    (:func:`~effcomm.heuristics.search_numpy.residual_factors`)."""

    cx: np.ndarray
    cy: np.ndarray
    fx: np.ndarray
    fy: np.ndarray


class Scratch(NamedTuple):
    """Scratch of :func:`step`, each ``(2, S)`` (one row per axis)."""

    mg: np.ndarray  #: the per-axis marginals (visited cells excluded)
    cum: np.ndarray  #: their cumulative sums, shared by the ξ split and the symbol map
    flag: np.ndarray  #: bool, False (left so): the best-unvisited search's marks


@_inline
def _split(
    a: StoreArrays, r: int, er: int, obs: StepObs, prm: SearchParams, cum: np.ndarray, qx: int, qy: int,
    z: float,
) -> tuple[float, float, int, float, float]:
    """The numpy backend's ξ split for store row ``r`` (episode ``er``), given the cumulative marginals
    ``cum`` and their counts below ``z/2``: the position, the axis and cut, and the score (``inf``: no
    split possible). Written with selects and non-short-circuit tests: these branches are
    unpredictable."""
    half_k, k = prm.half_k, prm.k
    best = np.inf
    out_x = out_y = out_cut = 0.0
    out_axis = 0
    for axis in range(2):
        if axis == 0:
            lo, hi, lo_o, hi_o = a.sup[r, 0], a.sup[r, 1], a.sup[r, 2], a.sup[r, 3]
            o_cut, o_oth, p_cut, p_oth = a.ox[r], a.oy[r], obs.px[er], obs.py[er]
            size_cut, size_oth = prm.height, prm.width
        else:
            lo, hi, lo_o, hi_o = a.sup[r, 2], a.sup[r, 3], a.sup[r, 0], a.sup[r, 1]
            o_cut, o_oth, p_cut, p_oth = a.oy[r], a.ox[r], obs.py[er], obs.px[er]
            size_cut, size_oth = prm.width, prm.height
        ct = _cut(cum, axis, qx if axis == 0 else qy, 0.5 * z, int(lo), int(max(hi - 1, lo)))
        e = abs(cum[axis, ct] / z - 0.5)
        e = e if hi > lo else np.inf
        at = o_cut + ct
        cand0 = at - half_k
        cand1 = at + 1 + half_k
        d0 = abs(cand0 - p_cut)
        d1 = abs(cand1 - p_cut)
        d0 = d0 if (cand0 >= 0) & (cand0 <= size_cut) & (d0 <= k) else np.inf
        d1 = d1 if (cand1 >= 0) & (cand1 <= size_cut) & (d1 <= k) else np.inf
        pick1 = d1 < d0
        pos_cut = cand1 if pick1 else cand0
        dmin = d1 if pick1 else d0
        lo_c = max(o_oth + hi_o - half_k, 0.0)
        hi_c = min(o_oth + lo_o + half_k, size_oth)
        pos_oth = _clip(np.rint(p_oth), lo_c, hi_c)
        ok = (dmin < np.inf) & (abs(pos_oth - p_oth) <= k) & (lo_c <= hi_c)
        e = e if ok else np.inf
        better = e < best
        best = e if better else best
        first_x = pos_cut if axis == 0 else pos_oth
        first_y = pos_oth if axis == 0 else pos_cut
        out_x = first_x if better else out_x
        out_y = first_y if better else out_y
        out_axis = axis if better else out_axis
        out_cut = float(ct) if better else out_cut
    return out_x, out_y, out_axis, out_cut, best


@_inline
def _symbol_map(
    a: StoreArrays, r: int, prm: SearchParams, cum: np.ndarray, mg: np.ndarray, z: float, split_axis: int,
    split_cut: float,
) -> None:
    """The numpy backend's symbol map for store row ``r`` from the marginals ``mg`` (landing cell
    already excluded) and their normaliser ``z``: one cut per axis where the mass below is closest to
    half, three on the ξ-split axis, and the amplitudes."""
    s = mg.shape[1]
    z = max(z, 1e-300)
    qx, qy, hx, hy = _cumsum_stats(mg, cum, 0.5 * z)
    for axis in range(2):
        a.cut[r, axis] = _cut(cum, axis, qx if axis == 0 else qy, 0.5 * z, 0, s - 2)
        if split_axis == axis:
            at = split_cut
            fa = cum[axis, int(at)]
            t1 = 0.5 * fa
            t2 = 0.5 * (fa + z)
            q1 = _count_below(cum, axis, t1)
            q2 = _count_below(cum, axis, t2)
            e1 = float(_cut(cum, axis, q1, t1, 0, int(max(at - 1, 0.0))))
            e2 = float(_cut(cum, axis, q2, t2, int(at) + 1, s - 2))
            a.c3[r, 0] = e1 if at >= 1 else -1.0
            a.c3[r, 1] = at
            a.c3[r, 2] = e2 if at + 1 <= s - 2 else s + 1.0
    a.sax[r] = split_axis
    dx = hx >= (1.0 - prm.decided) * z
    dy = hy >= (1.0 - prm.decided) * z
    if dx and not dy:
        a.amp[r, 0], a.amp[r, 1] = 0.0, 1.0
    elif dy and not dx:
        a.amp[r, 0], a.amp[r, 1] = 1.0, 0.0
    else:
        a.amp[r, 0], a.amp[r, 1] = prm.diag, prm.diag


@_kernel
def step(
    a: StoreArrays, r0: int, r1: int, do_update: bool, want_split: bool, obs: StepObs, res: Residual,
    prm: SearchParams, out: StepOut, scratch: Scratch,
) -> None:
    """One phase-2 step of store rows ``r0 … r1-1``: with ``do_update``, the numpy backend's update (ξ,
    the residual symbol, the renormalisation), then its choice of the move (the target, the landing
    cell, the next symbol map). ``res`` is indexed ``r - r0``; ``obs`` and ``out`` by the episode row
    ``wrow[r]``. Episodes in ``obs.skip`` have ended: their store rows are left as they are (action 0).

    Rows are addressed as ``a.Px[r, i]`` throughout, never as views ``a.Px[r]``: every view would cost
    two atomic reference-count updates. ``a.mode`` (per row and axis, the first index of the largest
    weight, 1) is kept up to date here. The caller guarantees the visited lists' capacity.

    :param want_split: ξ splits are allowed this step (option on, context, not the last step).
    """
    ex, ey, vi, vj = a.Px, a.Py, a.vi, a.vj
    mg, cum, flag = scratch.mg, scratch.cum, scratch.flag
    s = ex.shape[1]
    k = prm.k
    for r in range(r0, r1):
        j0 = r - r0
        er = a.wrow[r]
        if obs.skip[er]:
            out.ax[er] = 0.0
            out.ay[er] = 0.0
            continue
        nv = a.vn[r]
        if do_update:
            if prm.context:
                bx0 = np.ceil(obs.px[er] - prm.half_k) - a.ox[r]
                bx1 = np.floor(obs.px[er] + prm.half_k) - a.ox[r]
                by0 = np.ceil(obs.py[er] - prm.half_k) - a.oy[r]
                by1 = np.floor(obs.py[er] + prm.half_k) - a.oy[r]
                _xi_row(ex, ey, a.sup, r, bx0, bx1, by0, by1, obs.xi[er])
            c0, c1, c2 = a.c3[r, 0], a.c3[r, 1], a.c3[r, 2]
            sx, sy = a.sax[r] == 0, a.sax[r] == 1
            zx, bi = _update_axis(
                ex, r, prm.residual, res.cx[j0], res.fx[j0], a.cut[r, 0], c0, c1, c2, sx, a.mode[r, 0],
                prm.floor,
            )
            zy, bj = _update_axis(
                ey, r, prm.residual, res.cy[j0], res.fy[j0], a.cut[r, 1], c0, c1, c2, sy, a.mode[r, 1],
                prm.floor,
            )
        else:  # rows whose largest weight is already exactly 1 (just entered, or updated by numpy)
            zx, bi = _finish_row(ex, r, 1.0, prm.floor)
            zy, bj = _finish_row(ey, r, 1.0, prm.floor)
        if bi < 0:
            bi = _argmax(ex, r)
        if bj < 0:
            bj = _argmax(ey, r)
        a.mode[r, 0] = bi
        a.mode[r, 1] = bj
        # -- the most probable unvisited cell (exact) -----------------------------------------------------
        if prm.search and _listed(vi, vj, r, nv, bi, bj):
            bi, bj = _best_unvisited(ex, ey, vi, vj, r, nv, bj, flag)
        bw = ex[r, bi] * ey[r, bj]
        t_x = a.ox[r] + bi
        t_y = a.oy[r] + bj
        split_axis = -1
        split_cut = 0.0
        z = 0.0
        if prm.residual or want_split:
            for i in range(s):
                mg[0, i] = ex[r, i] * zy
                mg[1, i] = ey[r, i] * zx
            z = zx * zy
            acc = 0.0
            for q in range(nv):
                ii, jj = vi[r, q], vj[r, q]
                w = ex[r, ii] * ey[r, jj]
                mg[0, ii] -= w
                mg[1, jj] -= w
                acc += w
            z = z - acc
        # -- ξ split ----------------------------------------------------------------------------------------
        if want_split and bw < prm.split_below * z:
            qx, qy, _, _ = _cumsum_stats(mg, cum, 0.5 * z)
            out_x, out_y, out_axis, out_cut, best = _split(a, r, er, obs, prm, cum, qx, qy, z)
            if best < np.inf:
                t_x, t_y = out_x, out_y
                split_axis, split_cut = out_axis, out_cut
                out.splits[er] += 1
        p_x, p_y = obs.px[er], obs.py[er]
        out.ax[er] = t_x - p_x
        out.ay[er] = t_y - p_y
        land_x = _clip(p_x + _clip(t_x - p_x, -k, k), 0.0, prm.height)
        land_y = _clip(p_y + _clip(t_y - p_y, -k, k), 0.0, prm.width)
        li_f = np.rint(land_x) - a.ox[r]
        lj_f = np.rint(land_y) - a.oy[r]
        inw = li_f >= 0 and li_f < s and lj_f >= 0 and lj_f < s
        li = int(_clip(li_f, 0.0, s - 1.0))
        lj = int(_clip(lj_f, 0.0, s - 1.0))
        new_visit = prm.search and inw and not _listed(vi, vj, r, nv, li, lj)
        if prm.residual:
            if new_visit:
                # the landing cell is excluded next step if the episode goes on
                w = ex[r, li] * ey[r, lj]
                mg[0, li] -= w
                mg[1, lj] -= w
                z -= w
            _symbol_map(a, r, prm, cum, mg, z, split_axis, split_cut)
        if new_visit:
            vi[r, nv] = li
            vj[r, nv] = lj
            a.vn[r] = nv + 1
            out.visits[er] += 1


# -- the backend ------------------------------------------------------------------------------------------
_NO_RESIDUAL = Residual(*(np.zeros(0),) * 4)


class CompiledBackend:
    """The compiled backend (:class:`~effcomm.heuristics.search_store.SearchBackend`): the kernels above,
    plus numpy's ``exp`` and, with ``residual=false``, the numpy backend's Gaussian update."""

    compiled = True

    def __init__(self) -> None:
        self._scratch: Scratch | None = None

    def move_rows(self, fields: tuple[np.ndarray, ...], src: np.ndarray, dst: np.ndarray) -> None:
        move_rows(fields, src, dst)

    def guide(self, store: SearchStore, gx: np.ndarray, gy: np.ndarray, m: np.ndarray) -> None:
        guide_symbols(store.a, gx, gy, m)

    def enter(self, store: SearchStore, rows: np.ndarray, e: Entry, prm: SearchParams) -> None:
        n0 = len(store)
        new = store.extend(rows.size)
        # everything but exp (numpy's, as in the reference); the step that follows floors the weights
        enter_rows(store.a, n0, rows, e, prm)
        np.exp(new.Px, out=new.Px)
        np.exp(new.Py, out=new.Py)

    def step(
        self, store: SearchStore, r0: int, r1: int, update: bool, want_split: bool, obs: StepObs,
        prm: SearchParams, out: StepOut, noise_var: np.ndarray | None = None,
    ) -> None:
        if prm.search:
            store.reserve_visit(r0, r1)
        a = store.a
        res = _NO_RESIDUAL
        if update and not prm.residual:  # HC's Gaussian message: numpy, then the step without update
            v = store.view(r0, r1)
            rows = v.wrow
            if prm.context:
                xi_update(a, r0, r1, obs, prm.half_k)
            likelihood = add_clipped if prm.clipped else add_gaussian
            var = prm.noise_var if noise_var is None else noise_var[rows]
            likelihood(v, obs.px[rows], obs.py[rows], obs.mhat[rows], obs.d[rows], var, prm.floor)
            renormalise(v, prm.floor)
            update = False
        elif update:
            res = Residual(*residual_factors(a.amp[r0:r1], obs.mhat[a.wrow[r0:r1]], prm.noise_var))
        step(a, r0, r1, update, want_split, obs, res, prm, out, self._scratch_for(store.size))

    def _scratch_for(self, s: int) -> Scratch:
        if self._scratch is None or self._scratch.mg.shape[1] != s:
            self._scratch = Scratch(np.empty((2, s)), np.empty((2, s)), np.zeros((2, s), dtype=bool))
        return self._scratch

