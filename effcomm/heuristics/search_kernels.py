"""Compiled (numba) per-episode kernels of HC (Search)'s grid-posterior phase.

:class:`~effcomm.heuristics.search.HeuristicSearch` keeps, per episode in phase 2, per-axis weights
``Px``, ``Py`` over the ``S = 2R+1`` window cells (largest weight 1), a support interval per axis, a
visited list (and bit set) and the symbol map of the next step. Its numpy implementation
(``backend="numpy"``) is the readable reference: every step runs a few dozen whole-array passes over the
``(episodes, S)`` store. These kernels do the same work one episode (one row) at a time, which keeps a
row in cache and skips the work that only a few rows need.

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

import numpy as np
from numba import njit

# numpy's float semantics (no ZeroDivisionError checks); helpers are inlined into the kernels
_kernel = njit(cache=True, error_model="numpy")
_inline = njit(inline="always", cache=True, error_model="numpy")

_NEG = -np.inf


@_inline
def _row_sum(a: np.ndarray) -> float:
    """Sum of a contiguous row in numpy's pairwise order (rows of at most 128 entries)."""
    n = a.shape[0]
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    lim = n - n % 8
    while i < lim:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@_inline
def _row_max(a: np.ndarray) -> float:
    """``a.max()`` (exact in any order; four accumulators so the loop pipelines)."""
    n = a.shape[0]
    m0 = m1 = m2 = m3 = -np.inf
    i = 0
    while i + 4 <= n:
        m0 = max(m0, a[i])
        m1 = max(m1, a[i + 1])
        m2 = max(m2, a[i + 2])
        m3 = max(m3, a[i + 3])
        i += 4
    while i < n:
        m0 = max(m0, a[i])
        i += 1
    return max(max(m0, m1), max(m2, m3))


@_inline
def _argmax(a: np.ndarray) -> int:
    """``np.argmax``: the first index of the largest entry."""
    mx = _row_max(a)
    for i in range(a.shape[0]):
        if a[i] == mx:
            return i
    return 0


@_inline
def _listed(vir: np.ndarray, vjr: np.ndarray, n: int, i: int, j: int) -> bool:
    """Whether window cell ``(i, j)`` is among the first ``n`` entries of a visited list."""
    for q in range(n):
        if vir[q] == i and vjr[q] == j:
            return True
    return False


@_inline
def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` for scalars: ``min(max(x, lo), hi)`` (``hi`` when ``lo > hi``)."""
    return min(max(x, lo), hi)


@_inline
def _cumsum(m: np.ndarray, out: np.ndarray, start: int) -> None:
    """``out = np.cumsum(m)``, recomputed from index ``start`` on (``out[:start]`` is up to date)."""
    if start == 0:
        acc = m[0]
        out[0] = acc
        start = 1
    else:
        acc = out[start - 1]
    for i in range(start, m.shape[0]):
        acc = acc + m[i]
        out[i] = acc


@_inline
def _count_below(c: np.ndarray, target: float) -> int:
    q = 0
    for i in range(c.shape[0]):
        q += c[i] < target
    return q


@_inline
def _cut(c: np.ndarray, q: int, target: float, lo: float, hi: float) -> int:
    """search.HeuristicSearch._nearest_cut for one row, given ``q = (c < target).sum()``."""
    qi = int(_clip(float(q), lo, hi))
    qm = int(_clip(float(qi - 1), lo, hi))
    return qm if abs(c[qm] - target) < abs(c[qi] - target) else qi


@_inline
def _xi_row(
    wx: np.ndarray, wy: np.ndarray, sup: np.ndarray, bx0: float, bx1: float, by0: float, by1: float, xi: bool
) -> None:
    """search.HeuristicSearch._xi_update for one row: the new support, and zero weight outside it."""
    s0, s1, s2, s3 = sup[0], sup[1], sup[2], sup[3]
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
        for i in range(wx.shape[0]):
            fi = float(i)
            if fi < n0 or fi > n1:
                wx[i] = 0.0
    if n2 != s2 or n3 != s3:
        for i in range(wy.shape[0]):
            fi = float(i)
            if fi < n2 or fi > n3:
                wy[i] = 0.0
    sup[0], sup[1], sup[2], sup[3] = n0, n1, n2, n3


@_inline
def _plus(i: float, cut: float, c3: np.ndarray, split: bool) -> bool:
    """Whether window cell ``i`` is on the ``+A`` side of an axis's symbol map: above ``cut``, or, on an
    axis being ξ-split, above an odd number of the three cuts ``c3``."""
    if split:
        return (i > c3[0]) ^ (i > c3[1]) ^ (i > c3[2])
    return i > cut


@_inline
def _residual_row(
    w: np.ndarray, c: float, f: float, cut: float, c3: np.ndarray, split: bool, floor: float
) -> None:
    """Multiply the side of the symbol map that the symbol speaks against by ``f = exp(-|c|)``; weights
    that end below ``floor`` become 0 (``floor = 0``: none)."""
    lose_plus = c < 0.0
    for i in range(w.shape[0]):
        v = w[i] * (f if _plus(float(i), cut, c3, split) == lose_plus else 1.0)
        w[i] = v if v >= floor else 0.0


@_inline
def _update_axis(
    w: np.ndarray, residual: bool, c: float, f: float, cut: float, c3: np.ndarray, split: bool, mode: int
) -> tuple[float, int]:
    """One axis of search.HeuristicSearch._update after ξ (the residual symbol, the rescaling to a
    largest weight of 1, the floor); returns the row's sum and the first index of its largest weight.

    ``mode`` is that index before the update (weight 1). When it keeps its weight (ξ did not cut it and
    the symbol speaks for its side) the largest weight stays 1 there, so the rescaling is the identity
    and only the multiplied side can fall below the floor: one pass instead of three."""
    intact = w[mode] == 1.0
    if residual and f != 1.0:
        if intact and _plus(float(mode), cut, c3, split) != (c < 0.0):
            _residual_row(w, c, f, cut, c3, split, W_FLOOR)
            return _row_sum(w), mode
        _residual_row(w, c, f, cut, c3, split, 0.0)  # floored after the rescaling, as numpy does
    elif intact:
        return _row_sum(w), mode
    return _finish_row(w, _row_max(w))


#: Weights below this (relative to the largest, 1) are set to 0: such a cell holds less than 1e-150 of
#: the mass, and products of two weights then never reach the slow subnormal range. Must equal
#: search._W_FLOOR.
W_FLOOR = 1e-150


@_inline
def _finish_row(w: np.ndarray, mx: float) -> tuple[float, int]:
    """Rescale a row to a largest weight of exactly 1 (``w /= mx``, skipped when ``mx == 1``), set the
    weights below W_FLOOR to 0, and return the row's sum (numpy's pairwise order, :func:`_row_sum`)
    and the first index of the largest weight (``np.argmax``; -1 if no weight is 1 after all).
    Written as separate branch-free loops, which the compiler vectorises."""
    n = w.shape[0]
    if mx != 1.0:
        for i in range(n):
            w[i] = w[i] / mx
    first = n
    for i in range(n):
        v = w[i]
        v = v if v >= W_FLOOR else 0.0
        w[i] = v
        c = i if v == 1.0 else n
        first = c if c < first else first
    return _row_sum(w), (first if first < n else -1)


@_kernel
def compact_rows(a: np.ndarray, sel: np.ndarray) -> None:
    """``a[:len(sel)] = a[sel]`` in place, for increasing ``sel`` (rows only move towards the front)."""
    for k in range(sel.shape[0]):
        r = sel[k]
        if r != k:
            for q in range(a.shape[1]):
                a[k, q] = a[r, q]


@_kernel
def symbol_signs(
    i: np.ndarray,
    j: np.ndarray,
    cut: np.ndarray,
    c3: np.ndarray,
    sax: np.ndarray,
    sx: np.ndarray,
    sy: np.ndarray,
) -> None:
    """The guide's per-axis signs (±1) of the treasure's window cell ``(i, j)`` under each store row's
    symbol map (search.HeuristicSearch.guide)."""
    for r in range(i.shape[0]):
        sx[r] = 1.0 if _plus(i[r], cut[r, 0], c3[r], sax[r] == 0) else -1.0
        sy[r] = 1.0 if _plus(j[r], cut[r, 1], c3[r], sax[r] == 1) else -1.0


@_kernel
def entry_log_weights(
    wx: np.ndarray,
    wy: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    mux: np.ndarray,
    muy: np.ndarray,
    lam: np.ndarray,
    sup: np.ndarray,
) -> None:
    """Entry into phase 2: ``w = max(l - max(l), -700)`` with ``l = -Λ(o + i - μ)²/2`` inside the support
    (``-inf`` outside) per axis, as search.HeuristicSearch._enter computes them before ``exp``."""
    m, s = wx.shape
    for r in range(m):
        hl = -0.5 * lam[r]
        axes = ((wx[r], ox[r], mux[r], sup[r, 0], sup[r, 1]), (wy[r], oy[r], muy[r], sup[r, 2], sup[r, 3]))
        for w, o, mu, lo, hi in axes:
            mx = -np.inf
            for i in range(s):
                fi = float(i)
                if fi < lo or fi > hi:
                    v = -np.inf
                else:
                    t = (o + fi) - mu
                    v = hl * (t * t)
                w[i] = v
                mx = max(mx, v)
            for i in range(s):
                w[i] = max(w[i] - mx, -700.0)


@_kernel
def floor_weights(wx: np.ndarray, wy: np.ndarray, floor: float) -> None:
    """``w[w < floor] = 0`` for both axes, in place."""
    for w in (wx, wy):
        for r in range(w.shape[0]):
            for i in range(w.shape[1]):
                v = w[r, i]
                w[r, i] = v if v >= floor else 0.0


@_kernel
def xi_update(
    wx: np.ndarray,
    wy: np.ndarray,
    sup: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    px: np.ndarray,
    py: np.ndarray,
    xi: np.ndarray,
    h: float,
) -> None:
    """search.HeuristicSearch._xi_update for every store row, in place: fold ξ observed at ``p`` into
    the supports and zero the weights outside them (:func:`_xi_row`). Used with ``residual=false``; with
    the residual symbols :func:`step` does it in its pass."""
    for r in range(wx.shape[0]):
        bx0 = np.ceil(px[r] - h) - ox[r]
        bx1 = np.floor(px[r] + h) - ox[r]
        by0 = np.ceil(py[r] - h) - oy[r]
        by1 = np.floor(py[r] + h) - oy[r]
        _xi_row(wx[r], wy[r], sup[r], bx0, bx1, by0, by1, xi[r])


@_inline
def _best_unvisited(
    ex: np.ndarray, ey: np.ndarray, vir: np.ndarray, vjr: np.ndarray, nv: int, bj: int
) -> tuple[int, int]:
    """The most probable cell ``(i, j)`` not on the visited list (weights ``ex[i]·ey[j]``; ``bj`` is the
    index of the largest ``ey``, which is 1). In a window row ``i`` without visited cells the best cell
    is ``(i, bj)``; the few rows with visited cells are scanned with their visited columns masked out.
    Exact (search.HeuristicSearch._best_unvisited finds the same cell by rank pairs; the two can differ
    only between exactly equally probable cells)."""
    s = ex.shape[0]
    vrows = np.uint64(0)
    for q in range(nv):
        vrows |= np.uint64(1) << np.uint64(vir[q])
    best_w = -1.0
    best_i = best_j = 0
    for i in range(s):
        if (vrows >> np.uint64(i)) & np.uint64(1) == np.uint64(0):
            w = ex[i] * ey[bj]
            if w > best_w:
                best_w = w
                best_i, best_j = i, bj
    for i in range(s):
        if (vrows >> np.uint64(i)) & np.uint64(1) == np.uint64(1):
            vcols = np.uint64(0)
            for q in range(nv):
                if vir[q] == i:
                    vcols |= np.uint64(1) << np.uint64(vjr[q])
            for j in range(s):
                if (vcols >> np.uint64(j)) & np.uint64(1) == np.uint64(0):
                    w = ex[i] * ey[j]
                    if w > best_w:
                        best_w = w
                        best_i, best_j = i, j
    return best_i, best_j


@_kernel
def step(
    ex: np.ndarray,
    ey: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    sup: np.ndarray,
    vi: np.ndarray,
    vj: np.ndarray,
    vn: np.ndarray,
    cut: np.ndarray,
    c3: np.ndarray,
    sax: np.ndarray,
    amp: np.ndarray,
    mode: np.ndarray,
    wrow: np.ndarray,
    r0: int,
    r1: int,
    px: np.ndarray,
    py: np.ndarray,
    xi: np.ndarray,
    skip: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    flags: tuple[bool, bool, bool, bool, bool],
    params: tuple[float, float, float, float, float, float, float],
    ax: np.ndarray,
    ay: np.ndarray,
    splits: np.ndarray,
    visits: np.ndarray,
) -> None:
    """One phase-2 step of store rows ``r0 … r1-1``: with ``do_update``, search.HeuristicSearch._update
    (ξ, the residual symbol, the renormalisation), then _choose (the target of the
    move, the landing cell, the next symbol map). ``cx``, ``cy``, ``fx``, ``fy`` are indexed ``r - r0``;
    the observation (``px``, ``py``, ``xi``), ``skip`` and the outputs by the episode row ``wrow[r]``.

    :param mode: per row and axis, the first index of the largest weight (1), kept up to date here.
    :param skip: episode rows that have ended: their store rows are left as they are (action 0).
    :param flags: ``(do_update, context, search, residual, want_split)``.
    :param params: ``(split_below, h, k, height, width, diag, decided)``.
    :param ax: the scout's action (output, with ``ay``).
    :param splits: incremented where a ξ split was taken (output).
    :param visits: incremented where the landing cell joined the visited list (output; the caller
        guarantees the lists' capacity).
    """
    do_update, context, search, residual, want_split = flags
    split_below, h, k, height, width, diag, decided = params
    s = ex.shape[1]
    mx = np.empty(s)
    my = np.empty(s)
    cum_x = np.empty(s)  # cumulative marginals, shared by the ξ split and the symbol map
    cum_y = np.empty(s)
    for r in range(r0, r1):
        j0 = r - r0
        er = wrow[r]
        if skip[er]:
            ax[er] = 0.0
            ay[er] = 0.0
            continue
        exr, eyr, vir, vjr, nv = ex[r], ey[r], vi[r], vj[r], vn[r]
        if do_update:
            if context:
                bx0 = np.ceil(px[er] - h) - ox[r]
                bx1 = np.floor(px[er] + h) - ox[r]
                by0 = np.ceil(py[er] - h) - oy[r]
                by1 = np.floor(py[er] + h) - oy[r]
                _xi_row(exr, eyr, sup[r], bx0, bx1, by0, by1, xi[er])
            zx, bi = _update_axis(exr, residual, cx[j0], fx[j0], cut[r, 0], c3[r], sax[r] == 0, mode[r, 0])
            zy, bj = _update_axis(eyr, residual, cy[j0], fy[j0], cut[r, 1], c3[r], sax[r] == 1, mode[r, 1])
        else:  # rows whose largest weight is already exactly 1 (just entered, or updated by numpy)
            zx, bi = _finish_row(exr, 1.0)
            zy, bj = _finish_row(eyr, 1.0)
        if bi < 0:
            bi = _argmax(exr)
        if bj < 0:
            bj = _argmax(eyr)
        mode[r, 0] = bi
        mode[r, 1] = bj
        # -- the most probable unvisited cell (exact; search._rank_pairs) --------------------------------
        if search and _listed(vir, vjr, nv, bi, bj):
            bi, bj = _best_unvisited(exr, eyr, vir, vjr, nv, bj)
        bw = exr[bi] * eyr[bj]
        t_x = ox[r] + bi
        t_y = oy[r] + bj
        split_axis = -1
        split_cut = 0.0
        z = 0.0
        if residual or want_split:
            for i in range(s):
                mx[i] = exr[i] * zy
                my[i] = eyr[i] * zx
            z = zx * zy
            acc = 0.0
            for q in range(nv):
                ii, jj = vir[q], vjr[q]
                w = exr[ii] * eyr[jj]
                mx[ii] -= w
                my[jj] -= w
                acc += w
            z = z - acc
        # -- ξ split (search.HeuristicSearch._split) --------------------------------------------------------
        do_split = want_split and bw < split_below * z
        if do_split:
            _cumsum(mx, cum_x, 0)
            _cumsum(my, cum_y, 0)
            best = np.inf
            out_x = out_y = out_cut = 0.0
            out_axis = 0
            for axis in range(2):
                if axis == 0:
                    c, lo, hi, lo_o, hi_o = cum_x, sup[r, 0], sup[r, 1], sup[r, 2], sup[r, 3]
                    o_cut, o_oth, p_cut, p_oth = ox[r], oy[r], px[er], py[er]
                    size_cut, size_oth = height, width
                else:
                    c, lo, hi, lo_o, hi_o = cum_y, sup[r, 2], sup[r, 3], sup[r, 0], sup[r, 1]
                    o_cut, o_oth, p_cut, p_oth = oy[r], ox[r], py[er], px[er]
                    size_cut, size_oth = width, height
                ct = _cut(c, _count_below(c, 0.5 * z), 0.5 * z, lo, max(hi - 1, lo))
                # (written with selects and non-short-circuit tests: these branches are unpredictable)
                e = abs(c[ct] / z - 0.5)
                e = e if hi > lo else np.inf
                a = o_cut + ct
                cand0 = a - h
                cand1 = a + 1 + h
                d0 = abs(cand0 - p_cut)
                d1 = abs(cand1 - p_cut)
                d0 = d0 if (cand0 >= 0) & (cand0 <= size_cut) & (d0 <= k) else np.inf
                d1 = d1 if (cand1 >= 0) & (cand1 <= size_cut) & (d1 <= k) else np.inf
                pick1 = d1 < d0
                pos_cut = cand1 if pick1 else cand0
                dmin = d1 if pick1 else d0
                lo_c = max(o_oth + hi_o - h, 0.0)
                hi_c = min(o_oth + lo_o + h, size_oth)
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
            if best < np.inf:
                t_x, t_y = out_x, out_y
                split_axis, split_cut = out_axis, out_cut
                splits[er] += 1
        ax[er] = t_x - px[er]
        ay[er] = t_y - py[er]
        land_x = _clip(px[er] + _clip(t_x - px[er], -k, k), 0.0, height)
        land_y = _clip(py[er] + _clip(t_y - py[er], -k, k), 0.0, width)
        li_f = np.rint(land_x) - ox[r]
        lj_f = np.rint(land_y) - oy[r]
        inw = li_f >= 0 and li_f < s and lj_f >= 0 and lj_f < s
        li = int(_clip(li_f, 0.0, s - 1.0))
        lj = int(_clip(lj_f, 0.0, s - 1.0))
        new_visit = search and inw and not _listed(vir, vjr, nv, li, lj)
        if residual:
            excluded = False
            if new_visit:
                # the landing cell is excluded next step if the episode goes on
                w = exr[li] * eyr[lj]
                mx[li] -= w
                my[lj] -= w
                z -= w
                excluded = True
            if not do_split:
                _cumsum(mx, cum_x, 0)
                _cumsum(my, cum_y, 0)
            elif excluded:  # only the entries from the landing cell on change
                _cumsum(mx, cum_x, li)
                _cumsum(my, cum_y, lj)
            # -- the symbol map of the next step (search.HeuristicSearch._symbol_map) ----------------------
            z = max(z, 1e-300)
            for axis in range(2):
                c = cum_x if axis == 0 else cum_y
                cut[r, axis] = _cut(c, _count_below(c, 0.5 * z), 0.5 * z, 0.0, s - 2.0)
                if split_axis == axis:
                    a = split_cut
                    fa = c[int(a)]
                    t1 = 0.5 * fa
                    t2 = 0.5 * (fa + z)
                    c1 = float(_cut(c, _count_below(c, t1), t1, 0.0, max(a - 1, 0.0)))
                    c2 = float(_cut(c, _count_below(c, t2), t2, a + 1, s - 2.0))
                    c3[r, 0] = c1 if a >= 1 else -1.0
                    c3[r, 1] = a
                    c3[r, 2] = c2 if a + 1 <= s - 2 else s + 1.0
            sax[r] = split_axis
            dx = _row_max(mx) >= (1.0 - decided) * z
            dy = _row_max(my) >= (1.0 - decided) * z
            if dx and not dy:
                amp[r, 0], amp[r, 1] = 0.0, 1.0
            elif dy and not dx:
                amp[r, 0], amp[r, 1] = 1.0, 0.0
            else:
                amp[r, 0], amp[r, 1] = diag, diag
        if new_visit:
            vir[nv] = li
            vjr[nv] = lj
            vn[r] = nv + 1
            visits[er] += 1
