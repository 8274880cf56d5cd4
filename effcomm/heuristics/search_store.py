"""HC (Search)'s phase-2 store, the constants of the scheme, and the interface of its two backends.

The store (:class:`SearchStore`) holds one row per episode in the grid-posterior phase (paper-free
extension of Algorithm 1's phase 2; see :mod:`effcomm.heuristics.search`): the per-axis weights ``Px``,
``Py`` over the ``S = 2R+1`` window cells, the window origin, the support intervals, the visited list and
the symbol map of the next step. It owns its arrays (prefix views of buffers with a row for every
episode of the batch) and their compaction when episodes end.

A backend (:class:`SearchBackend`) runs the store's per-step work: the whole-array numpy reference
(:mod:`effcomm.heuristics.search_numpy`) or the compiled per-episode kernels
(:mod:`effcomm.heuristics.search_kernels`), which play exactly the same episodes. Both take the store's
arrays, the observation and the scheme's parameters as the named tuples below (the compiled kernels
too: numba passes named tuples of arrays and scalars by field).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from effcomm.envs.config import GuideScoutConfig

#: Per-axis amplitude when both axes are signalled: 2·DIAG² ≤ 1 exactly in floating point.
DIAG = float(np.nextafter(np.sqrt(0.5), 0.0))
#: An axis whose largest marginal probability exceeds 1 − DECIDED gets no power.
DECIDED = 1e-12
#: Per-axis weights below this (relative to the largest, 1) are set to 0: such a cell holds less than
#: 1e-150 of the mass, and products of two weights then never reach the slow subnormal range.
W_FLOOR = 1e-150
#: Initial capacity of the visited lists (doubled when full).
VISITED_CAPACITY = 8


class StoreArrays(NamedTuple):
    """The store's arrays, one row per store row (rows in no particular order)."""

    wrow: np.ndarray  #: (m,) int64: the episode (batch row) of each store row
    Px: np.ndarray  #: (m, S): per-axis weights over window cells ox + i (largest 1; 0 outside the support)
    Py: np.ndarray  #: (m, S): likewise over oy + j
    ox: np.ndarray  #: (m,): window origin, x
    oy: np.ndarray  #: (m,): window origin, y
    sup: np.ndarray  #: (m, 4): support intervals [lo_x, hi_x, lo_y, hi_y] in window indices
    vi: np.ndarray  #: (m, V) int8: visited cells (window indices), vn of them
    vj: np.ndarray  #: (m, V) int8
    vn: np.ndarray  #: (m,) int64
    cut: np.ndarray  #: (m, 2): the next symbol's cut per axis (+A above it)
    c3: np.ndarray  #: (m, 3): on the axis ``sax`` being ξ-split, three cuts (+A above an odd number)
    sax: np.ndarray  #: (m,) int64: the ξ-split axis of the symbol map (-1: none)
    amp: np.ndarray  #: (m, 2): the next symbol's amplitude per axis
    mode: np.ndarray  #: (m, 2) int64: first index of the largest weight (kept by the compiled backend)


class SearchParams(NamedTuple):
    """The scheme's parameters for one batch (options and game), as the backends read them."""

    context: bool  #: the scout observes ξ
    search: bool  #: termination-aware search (visited cells excluded)
    residual: bool  #: residual symbols with exact decoding
    split_below: float  #: ξ-split threshold on the best cell's probability
    half_k: float  #: k/2, the half-width of the context box ‖g − p‖∞ ≤ k/2
    radius: float  #: R = ⌈k/2⌉, the window rint(p) ± R
    k: float  #: the largest step per axis
    height: float  #: world height H (x in [0, H])
    width: float  #: world width W
    noise_var: float  #: σ_z²
    diag: float  #: DIAG
    decided: float  #: DECIDED
    floor: float  #: W_FLOOR
    #: with residual=false: the symbols are the per-axis clipped map of ``info=decentralized``
    #: (:func:`~effcomm.heuristics.search_numpy.add_clipped`) instead of HC's ``d·(g − p)``
    clipped: bool = False


def search_params(
    config: GuideScoutConfig, search: bool, residual: bool, split_below: float, clipped: bool = False
) -> SearchParams:
    """The :class:`SearchParams` of a batch of games ``config`` with these options."""
    half_k = config.k / 2.0
    return SearchParams(
        context=bool(config.context),
        search=search,
        residual=residual,
        split_below=split_below,
        half_k=half_k,
        radius=float(np.ceil(half_k)),  # the window rint(p) ± R holds every cell of the context box
        k=float(config.k),
        height=float(config.height),
        width=float(config.width),
        noise_var=float(config.noise_var),
        diag=DIAG,
        decided=DECIDED,
        floor=W_FLOOR,
        clipped=clipped,
    )


class StepObs(NamedTuple):
    """What the scout's phase-2 step reads, indexed by episode (batch row)."""

    px: np.ndarray  #: position before the move, x
    py: np.ndarray  #: position before the move, y
    xi: np.ndarray  #: ξ observed at p (bool)
    mhat: np.ndarray  #: the received symbol m̂ (complex)
    d: np.ndarray  #: HC's gain d of this step (shared, as in HC; read with residual=false), or the
    #: public gain of the clipped map (``clipped``)
    skip: np.ndarray  #: episodes that have ended (bool): their work may be skipped


class StepOut(NamedTuple):
    """What the step writes, indexed by episode."""

    ax: np.ndarray  #: the scout's action, x
    ay: np.ndarray  #: the scout's action, y
    splits: np.ndarray  #: ξ-split steps taken (int64, incremented)
    visits: np.ndarray  #: cells excluded by termination (int64, incremented)


class Entry(NamedTuple):
    """What entering phase 2 reads, indexed by episode: the position and HC's Gaussian statistics."""

    px: np.ndarray
    py: np.ndarray
    lam: np.ndarray  #: precision Λ of HC's likelihood
    wx: np.ndarray  #: precision-weighted sum of the estimates, x (μ = w/Λ)
    wy: np.ndarray


#: ``move_rows(fields, src, dst)``: ``f[dst] = f[src]`` for every 2-D byte view ``f`` of the fields.
RowMover = Callable[[tuple[np.ndarray, ...], np.ndarray, np.ndarray], None]


def move_rows_numpy(fields: tuple[np.ndarray, ...], src: np.ndarray, dst: np.ndarray) -> None:
    """:data:`RowMover` by fancy indexing (``src`` and ``dst`` disjoint)."""
    for f in fields:
        f[dst] = f[src]


class SearchStore:
    """The phase-2 store of a batch of ``capacity`` episodes with ``size`` window cells per axis.

    Each field (:class:`StoreArrays`) is a prefix view of a buffer with a row for every episode of the
    batch (a store never holds more), so that entering episodes do not copy the store.

    :param capacity: episodes in the batch.
    :param size: window cells per axis, ``S = 2R+1`` (at most 127: the visited lists are int8).
    :param move_rows: the row copy used by :meth:`keep` (the compiled backend has its own).
    """

    def __init__(self, capacity: int, size: int, move_rows: RowMover = move_rows_numpy) -> None:
        if size > 127:
            raise ValueError(f"window of {size} cells too large for the visited lists (2⌈k/2⌉+1 ≤ 127)")
        self.capacity = capacity
        self.size = size
        self._move_rows = move_rows
        empty = StoreArrays(
            wrow=np.zeros(0, dtype=np.int64),
            Px=np.zeros((0, size)),
            Py=np.zeros((0, size)),
            ox=np.zeros(0),
            oy=np.zeros(0),
            sup=np.zeros((0, 4)),
            vi=np.zeros((0, VISITED_CAPACITY), dtype=np.int8),
            vj=np.zeros((0, VISITED_CAPACITY), dtype=np.int8),
            vn=np.zeros(0, dtype=np.int64),
            cut=np.zeros((0, 2)),
            c3=np.zeros((0, 3)),
            sax=np.zeros(0, dtype=np.int64),
            amp=np.zeros((0, 2)),
            mode=np.zeros((0, 2), dtype=np.int64),
        )
        #: The current fields (prefix views of the buffers).
        self.a = empty
        self._buf: dict[str, np.ndarray] = {}

    def __len__(self) -> int:
        return int(self.a.wrow.shape[0])

    def view(self, r0: int, r1: int) -> StoreArrays:
        """The fields of store rows ``r0 … r1-1`` (views: writes go to the store)."""
        return StoreArrays(*(f[r0:r1] for f in self.a))

    def extend(self, n: int) -> StoreArrays:
        """Add ``n`` rows (uninitialised) and return views of them."""
        n_old = len(self)
        n_new = n_old + n
        fields = []
        for name, cur in zip(StoreArrays._fields, self.a, strict=True):
            buf = self._buf.get(name)
            if buf is None or buf.shape[0] < n_new or buf.shape[1:] != cur.shape[1:]:
                grown = np.empty((max(n_new, self.capacity),) + cur.shape[1:], dtype=cur.dtype)
                grown[:n_old] = cur
                self._buf[name] = buf = grown
            fields.append(buf)
        self.a = StoreArrays(*(buf[:n_new] for buf in fields))
        return self.view(n_old, n_new)

    def reserve_visit(self, r0: int, r1: int) -> None:
        """Make room for one more visited cell in each of rows ``r0 … r1-1`` (doubles the capacity of
        all lists when one of them is full; the capacity never changes a result)."""
        if r1 <= r0 or int(self.a.vn[r0:r1].max()) < self.a.vi.shape[1]:
            return
        wide = {}
        for name in ("vi", "vj"):
            cur = getattr(self.a, name)
            buf = np.zeros((self._buf[name].shape[0], 2 * cur.shape[1]), dtype=cur.dtype)
            buf[: cur.shape[0], : cur.shape[1]] = cur
            self._buf[name] = buf
            wide[name] = buf[: cur.shape[0]]
        self.a = self.a._replace(**wide)

    def keep(self, mask: np.ndarray) -> None:
        """The batch keeps the episodes where ``mask`` is True: drop the other episodes' rows (the rows
        kept from the tail fill the holes in the front, in place in the buffers) and renumber ``wrow``.

        :param mask: ``(episodes,)`` bool over the batch before the drop.
        """
        kept = mask[self.a.wrow]
        if not kept.all():
            n_keep = int(kept.sum())
            holes = np.flatnonzero(~kept[:n_keep])
            movers = np.flatnonzero(kept[n_keep:]) + n_keep
            m = len(self)
            self._move_rows(tuple(f.view(np.uint8).reshape(m, -1) for f in self.a), movers, holes)
            self.a = StoreArrays(*(self._buf[name][:n_keep] for name in StoreArrays._fields))
        self.a.wrow[...] = (np.cumsum(mask) - 1)[self.a.wrow]

    def rows_of(self, episodes: np.ndarray, n_episodes: int) -> np.ndarray:
        """Store rows of ``episodes`` (batch rows of a batch of ``n_episodes``).

        :raises ValueError: an episode is not in the grid-posterior phase.
        """
        inv = np.full(n_episodes, -1, dtype=np.int64)
        inv[self.a.wrow] = np.arange(len(self))
        pos = inv[episodes]
        if (pos < 0).any():
            raise ValueError("episode not in the grid-posterior phase")
        return pos


class SearchBackend(Protocol):
    """The per-step work on the store; implementations play exactly the same episodes."""

    #: Whether the backend has one-time work per process (compiled kernels) that ``warm_up`` does.
    compiled: bool

    def move_rows(self, fields: tuple[np.ndarray, ...], src: np.ndarray, dst: np.ndarray) -> None:
        """:data:`RowMover` for :meth:`SearchStore.keep`."""

    def enter(self, store: SearchStore, rows: np.ndarray, e: Entry, prm: SearchParams) -> None:
        """Phase 2 starts for episodes ``rows``: append their store rows (HC's Gaussian restricted to the
        context box just observed, ξ = 1; with ``search`` the cell it stands on is visited)."""

    def step(
        self, store: SearchStore, r0: int, r1: int, update: bool, want_split: bool, obs: StepObs,
        prm: SearchParams, out: StepOut, noise_var: np.ndarray | None = None,
    ) -> None:
        """One phase-2 scout step of store rows ``r0 … r1-1``: with ``update``, fold ξ and this step's
        symbol into the posterior; then choose the move (best unvisited cell or a ξ split when
        ``want_split``), record the landing cell and compute the next symbol map; the actions go to
        ``out``. ``noise_var``: σ² of each episode's ``obs.mhat`` where it is not the game's one
        ``prm.noise_var`` (an equalised fading channel: m̂/h has σ²/|h|²; residual=false only)."""

    def guide(self, store: SearchStore, gx: np.ndarray, gy: np.ndarray, m: np.ndarray) -> None:
        """The guide's phase-2 residual symbols ``m[wrow]`` for treasures ``(gx, gy)`` (by episode)."""
