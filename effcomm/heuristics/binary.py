"""HC (Bits), ``hc-bits``: a quantized, decentralized heuristic for the binary channels (BSC and BEC).

On ``channel="bsc"`` or ``"bec"`` the guide's message is ``bits`` reals a step whose signs are sent
(:mod:`effcomm.channel`): a step carries ``B = bits`` binary channel uses, each flipped (BSC) or erased
(BEC) with probability ``pb``. HC's scaled complex displacement has no meaning there, so this scheme
sends the displacement as bits instead: the guide sends the scout's displacement to the treasure per
axis in offset binary, most significant bit first, each bit repeated; the scout adds up the copies it
received, decides each bit, and moves at most k per axis toward the cell its bits point at. The two
halves share nothing: each keeps its own copy of a *frame record* computed from public information
only (the scout's positions, which the guide sees, and the context bit ξ, which the scout observes and
the guide computes from g and p), so both know at every step which bit each channel use carries.

Choices (the constants are :class:`BitRules`'s; chosen on evaluation seed 1, never on seed 0):

1. *Frames and their support.* A frame starts at step t₀ with the scout at p⁽ᵗ⁰⁻¹⁾. Its support per
   axis is the integer interval ``[lo, hi]`` that holds the treasure's coordinate: the world
   ``[0, H]`` (``[0, W]``), or, where ξ⁽ᵗ⁰⁻¹⁾ = 1, the box ``[⌈p − k/2⌉, ⌊p + k/2⌋]`` ∩ world (ξ = 1 says
   ``‖g − p‖∞ ≤ k/2`` exactly, per axis; ξ = 0 is not separable by axis and is not used). The frame's
   information per axis is the index ``g − lo`` — the displacement ``g − p`` plus the public offset
   ``p − lo`` — in ``n = ⌈log₂(hi − lo + 1)⌉`` bits (10 on the 512×512 world, 6 in the ξ-box of k = 32).
2. *Schedule (repetition and interleaving).* A frame's first pass sends its bits most significant
   first, the two axes interleaved level by level (x, y, x, y, …), each bit of level i repeated
   ``r_i`` times. A bit whose error moves the estimate by more than k/2 (``2^i > k/2``, an error ξ
   cannot catch at the wrong cell) gets ``r_far`` copies, the others ``r_near``; ``r`` is the smallest
   number of copies whose decoding error is at most ``far_error`` (``near_error``): on the BSC the
   majority of an odd number r of copies, P(more than r/2 flipped); on the BEC P(all r erased) =
   pb^r; r = 1 at pb = 0, and at most ``max_copies``. The first pass of a frame of the whole world
   must fit in ``pass_fraction`` of ``steps_max`` (``bits`` uses a step): while it does not, the
   larger of the two counts loses copies (two on the BSC, to stay odd; one on the BEC), down to 1.
   The channel uses of consecutive steps follow the pass; after the pass the schedule starts it again
   (more copies of every bit, MSB first) until the frame ends. A step whose uses outnumber a pass
   holds more than one pass.
3. *Decoding.* Each bit is sent as ``x = 2b − 1``. The log-likelihood ratio of a received copy y is
   ``y·log((1 − pb)/pb)`` on the BSC and ``±∞`` (0 for an erasure) on the BEC; every copy of a bit has
   the same |LLR|, so the scout keeps the sum ``S`` of the received values of each bit and decides
   ``b̂ = 1{S > 0}``: the per-bit majority on the BSC (ties undecided), any unerased copy on the BEC (an
   erasure is no information; all unerased copies agree). The LLRs themselves are never formed, so
   pb = 0 needs no special case and the decoding is exact there.
4. *The scout's target.* The decided bits bound the index from below (undecided bits 0) and above
   (undecided bits 1); both bounds are clipped to the support and the target is the cell nearest their
   midpoint (the support's centre before any bit, the decoded cell once all are decided). In a frame
   of the ξ-box (at most ``k + 1`` cells an axis) the scout decodes by maximum likelihood instead
   (``box_ml``): the log-likelihood of a cell c is ``Σ_i S_i·(2 b_i(c) − 1)`` up to |LLR|, over the
   support's cells — those of the ξ-box around the current p where ξ = 1 now — and ties (undecided
   bits) give the cell nearest the middle of the tied ones. Where ξ = 1 the target is clipped into the
   ξ-box around p. The scout moves ``clip(target − p, −k, k)``.
5. *End of a frame.* A frame of the whole world ends when ξ turns 1 (``box_switch``; both channels):
   the next frame's support is the ξ-box, six bits an axis instead of ten, and the old frame's sums
   are dropped (by then its passes have carried mostly the high bits, which the box makes moot). On
   the BSC, a frame also ends after its first pass has been sent in full, at the first
   step after which the scout *settled*: it moved less than k on both axes, i.e. it stands on its
   decoded cell. It has not arrived (the episode goes on), so a bit was wrong, and both halves start a
   new frame from the scout's position with the support of item 1 (the ξ-box, six bits an axis, when
   the error was small). The old frame's sums are dropped. On the BEC no decision is ever wrong (an
   unerased copy is exact), so a frame of the box never ends: its passes repeat until every bit is
   through and the scout arrives (a restart would throw away the bits already through).
6. *Refusals.* The scheme runs on the binary channels only, ``pb < 0.5`` on the BSC (at 0.5 nothing is
   conveyed) and ``pb < 1`` on the BEC; anything else is refused in one line.

There is no power to allocate (each use is one unit-energy bit, the reported power is 1 a step) and
no SNR. The guide half reads o₁ = (g, p) only and the scout half o₂ = (m̂, p, ξ) only
(``tests/test_binary_heuristics.py`` checks it as ``tests/test_decentralized.py`` does for HC).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from effcomm.channel import CHANNELS, channel_class, make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideObservation, ScoutObservation, linf
from effcomm.heuristics.halves import Halves
from effcomm.policies import register_policy

#: A move at least this fraction of k on an axis counts as "at the step limit" (the target is beyond).
_AT_LIMIT = 1.0 - 1e-9
#: Axis code of a channel use that carries no bit (a frame with no bits left: both axes known).
_NO_AXIS = 2
#: The channels' errors HC (Bits) decodes (:attr:`effcomm.channel.Channel.bit_errors`): symmetric flips
#: (majority of the copies) and erasures (any unerased copy).
_BIT_ERRORS = ("flip", "erasure")


@dataclass(frozen=True)
class BitRules:
    """The free constants of :mod:`effcomm.heuristics.binary` (items 2, 4 and 5 of its docstring).

    :param far_error: the largest decoding error per bit allowed for the bits whose error exceeds k/2.
    :param near_error: the same for the other bits (an error ξ catches next to the treasure).
    :param max_copies: the most copies of one bit in a pass.
    :param pass_fraction: the first pass of a frame of the world fits in this fraction of ``steps_max``
        (copies are taken off, from the larger count, until it does).
    :param box_switch: a frame of the world ends when ξ turns 1 (item 5).
    :param box_ml: the scout of a ξ-box frame decodes by maximum likelihood over the box's cells (item 4).
    """

    far_error: float = 1e-3
    near_error: float = 3e-3
    max_copies: int = 63
    pass_fraction: float = 1.0
    box_switch: bool = True
    box_ml: bool = True

    def __post_init__(self) -> None:
        if not (0.0 < self.far_error < 1.0 and 0.0 < self.near_error < 1.0):
            raise ValueError("far_error and near_error must be within (0, 1)")
        if not self.pass_fraction > 0.0:
            raise ValueError(f"pass_fraction must be > 0, got {self.pass_fraction!r}")
        if isinstance(self.max_copies, bool) or not (
            isinstance(self.max_copies, int) and self.max_copies >= 1
        ):
            raise ValueError(f"max_copies must be an integer >= 1, got {self.max_copies!r}")

    def copies(self, channel: str, pb: float, error: float) -> int:
        """The smallest number of copies whose decoding error is at most ``error`` (item 2).

        :param channel: a channel with flips, e.g. ``"bsc"`` (majority of an odd number of copies), or
            with erasures, e.g. ``"bec"`` (all erased) (:func:`bit_errors`).
        :param pb: the crossover or erasure probability. :param error: the target error.
        """
        if pb <= 0.0:
            return 1
        r = 1
        while r < self.max_copies and copy_error(channel, pb, r) > error:
            r += 2 if bit_errors(channel) == "flip" else 1
        return min(r, self.max_copies)


def bit_errors(channel: str) -> str:
    """A channel's errors as HC (Bits) decodes them (:attr:`~effcomm.channel.Channel.bit_errors`): ``"flip"``
    (the BSC) or ``"erasure"`` (the BEC).

    :param channel: a registered channel's name.
    :raises ValueError: one line, for a channel HC (Bits) has no receiver for.
    """
    kind = channel_class(channel).bit_errors
    if kind not in _BIT_ERRORS:
        raise ValueError(
            f"hc-bits sends bits: it runs on the {' and '.join(bit_channels())} channels only; got {channel}"
        )
    return kind


def bit_channels() -> list[str]:
    """The registered channels HC (Bits) runs on: those whose errors are flips or erasures."""
    return [name for name, kind in CHANNELS.items() if kind.sends_bits and kind.bit_errors in _BIT_ERRORS]


def copy_error(channel: str, pb: float, r: int) -> float:
    """P(a bit sent ``r`` times is decoded wrong): on the BSC, more than r/2 copies flipped (a tie, for
    even r, counted half); on the BEC, all r erased (the bit stays unknown).

    :param channel: a channel with flips (``"bsc"``) or erasures (``"bec"``), :func:`bit_errors`.
    :param pb: flip or erasure probability. :param r: copies.
    """
    if bit_errors(channel) == "erasure":
        return float(pb**r)
    total = 0.0
    for j in range(r + 1):
        term = math.comb(r, j) * pb**j * (1.0 - pb) ** (r - j)
        if 2 * j > r:
            total += term
        elif 2 * j == r:
            total += 0.5 * term
    return total


def frame_bits(size: np.ndarray) -> np.ndarray:
    """⌈log₂ size⌉: the bits of an index into ``size`` cells (0 for one cell). :param size: ``(n,)`` ≥ 1."""
    return np.ceil(np.log2(np.maximum(size, 1.0))).astype(np.int64)


class Schedule:
    """Which bit every channel use of a frame carries (item 2): for each pair ``(n_x, n_y)`` of bits per
    axis, the first pass as ``(axis, level)`` entries, cycled.

    :param n_max: the most bits on an axis. :param far: per level, whether its error exceeds k/2.
    :param r_far: copies of a far bit. :param r_near: copies of a near bit.
    """

    def __init__(self, n_max: int, far: np.ndarray, r_far: int, r_near: int) -> None:
        passes: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for nx in range(n_max + 1):
            for ny in range(n_max + 1):
                entries: list[tuple[int, int]] = []
                for level in range(max(nx, ny) - 1, -1, -1):
                    r = r_far if far[level] else r_near
                    for _ in range(r):
                        for axis, n_axis in ((0, nx), (1, ny)):
                            if level < n_axis:
                                entries.append((axis, level))
                passes[(nx, ny)] = entries or [(_NO_AXIS, 0)]
        longest = max(len(e) for e in passes.values())
        self.axis = np.full((n_max + 1, n_max + 1, longest), _NO_AXIS, dtype=np.int64)
        self.level = np.zeros((n_max + 1, n_max + 1, longest), dtype=np.int64)
        self.length = np.zeros((n_max + 1, n_max + 1), dtype=np.int64)
        for (nx, ny), entries in passes.items():
            arr = np.asarray(entries, dtype=np.int64)
            self.axis[nx, ny, : len(entries)] = arr[:, 0]
            self.level[nx, ny, : len(entries)] = arr[:, 1]
            self.length[nx, ny] = len(entries)

    def uses(self, nb: np.ndarray, first: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``(axis, level)`` of uses ``first … first + count − 1`` of each row's frame.

        :param nb: ``(n, 2)`` bits per axis. :param first: ``(n,)`` the frame's uses so far.
        :param count: uses this step (``bits``).
        """
        nx, ny = nb[:, 0:1], nb[:, 1:2]
        j = (first[:, None] + np.arange(count)[None, :]) % self.length[nx, ny]
        return self.axis[nx, ny, j], self.level[nx, ny, j]


class FrameRecord:
    """What both halves know of each episode's frame (items 1, 2 and 5), from public information only.

    Per episode: the frame's support ``[lo, hi]`` and bits per axis, the uses sent in the frame so far,
    and the scout's previous position (to tell a settled move from one of k).

    :param config: the game. :param n: episodes. :param schedule: the frames' schedule.
    :param restart: whether a frame ends when the scout settles on a wrong cell (item 5; the BSC).
    """

    _STATE = ("lo", "hi", "nb", "used", "px", "py", "restarted", "boxed")

    def __init__(
        self, config: GuideScoutConfig, n: int, schedule: Schedule, restart: bool, box_switch: bool
    ) -> None:
        self.config = config
        self.schedule = schedule
        self.restart = restart
        self.box_switch = box_switch
        self.bits = int(config.bits)
        self.size = np.array([float(config.height), float(config.width)])
        self.lo = np.zeros((n, 2))
        self.hi = np.tile(self.size, (n, 1))
        self.nb = np.zeros((n, 2), dtype=np.int64)
        self.used = np.zeros(n, dtype=np.int64)
        self.px = np.full(n, float(config.start[0]))
        self.py = np.full(n, float(config.start[1]))
        #: The rows whose frame started at this step (the scout clears their sums).
        self.restarted = np.ones(n, dtype=bool)
        #: The rows whose frame's support is the ξ-box (item 1).
        self.boxed = np.zeros(n, dtype=bool)
        self.t = 0

    def keep(self, idx: np.ndarray) -> None:
        for name in self._STATE:
            setattr(self, name, getattr(self, name).take(idx, axis=0))

    def step(self, px: np.ndarray, py: np.ndarray, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Update the record with this step's public observations (p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾) and return the
        ``(axis, level)`` of this step's ``bits`` uses, each ``(n, bits)``. Both halves call it once a step.

        :param px: the scout's positions, x. :param py: y. :param xi: ξ⁽ᵗ⁻¹⁾.
        """
        k = float(self.config.k)
        if self.t == 0:
            new = np.ones(px.shape[0], dtype=bool)
        elif self.restart:
            settled = (np.abs(px - self.px) < _AT_LIMIT * k) & (np.abs(py - self.py) < _AT_LIMIT * k)
            passed = self.used >= self.schedule.length[self.nb[:, 0], self.nb[:, 1]]
            new = settled & passed
        else:
            new = np.zeros(px.shape[0], dtype=bool)
        if self.box_switch and self.t > 0:
            new |= xi & ~self.boxed  # ξ turned 1 in a frame of the world: the ξ-box's frame (item 5)
        if new.any():
            rows = np.flatnonzero(new)
            p = np.stack([px[rows], py[rows]], axis=1)
            box = xi[rows, None]
            lo = np.where(box, np.maximum(np.ceil(p - k / 2.0), 0.0), 0.0)
            hi = np.where(box, np.minimum(np.floor(p + k / 2.0), self.size), self.size)
            self.lo[rows], self.hi[rows] = lo, hi
            self.nb[rows] = frame_bits(hi - lo + 1.0)
            self.used[rows] = 0
            self.boxed[rows] = xi[rows]
        self.restarted = new
        axis, level = self.schedule.uses(self.nb, self.used, self.bits)
        self.used = self.used + self.bits
        self.px, self.py = px.copy(), py.copy()
        self.t += 1
        return axis, level


def _record(config: GuideScoutConfig, n: int, rules: BitRules, scheme: str) -> FrameRecord:
    """Check the channel (item 6) and build a half's :class:`FrameRecord`."""
    channel = make_channel(config)
    if not channel.sends_bits or channel.bit_errors not in _BIT_ERRORS:
        raise ValueError(
            f"{scheme} sends bits: it runs on the {' and '.join(bit_channels())} channels only; "
            f"got {channel.describe()}"
        )
    flips = channel.bit_errors == "flip"
    top = 0.5 if flips else 1.0
    if not config.pb < top:
        raise ValueError(
            f"{scheme} needs pb < {top:g} on the {channel.name} (nothing gets through); got {config.pb:g}"
        )
    bits = frame_bits(np.array([float(config.height) + 1.0, float(config.width) + 1.0]))
    n_max = int(bits.max())
    far = 2.0 ** np.arange(max(n_max, 1)) > config.k / 2.0
    r_far = rules.copies(channel.name, config.pb, rules.far_error)
    r_near = rules.copies(channel.name, config.pb, rules.near_error)
    # The world's first pass must fit in pass_fraction of the steps: fewer copies, the larger first.
    n_far = sum(int(far[i]) for b in bits for i in range(int(b)))
    n_near = int(bits.sum()) - n_far
    budget = rules.pass_fraction * config.steps_max * config.bits
    less = 2 if flips else 1
    while n_far * r_far + n_near * r_near > budget and max(r_far, r_near) > 1:
        if r_near >= r_far:
            r_near = max(r_near - less, 1)
        else:
            r_far = max(r_far - less, 1)
    schedule = Schedule(n_max, far, r_far, r_near)
    return FrameRecord(config, n, schedule, restart=flips, box_switch=rules.box_switch)


class _BitHalf:
    """What both halves of HC (Bits) keep: the constants and their own copy of the frame record.

    :param rules: the constants.
    """

    name = "hc-bits"

    def __init__(self, rules: BitRules) -> None:
        self.rules = rules

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        self.config = config
        self.record = _record(config, n, self.rules, self.name)

    def keep(self, idx: np.ndarray) -> None:
        self.record.keep(idx)


class BitGuideHalf(_BitHalf):
    """The guide of HC (Bits): reads o₁ = (g, p) only and sends this step's bits of the frame's index.

    :param rules: the constants.
    """

    def act(self, obs: GuideObservation) -> np.ndarray:
        """``(n, bits)`` reals ``2b − 1``, b the bit each use carries (items 1–2)."""
        xi = (linf(obs.gx - obs.px, obs.gy - obs.py) <= self.config.k / 2.0) & self.config.context
        axis, level = self.record.step(obs.px, obs.py, xi)
        index = np.stack([obs.gx, obs.gy], axis=1) - self.record.lo  # g − lo per axis, integers
        index = np.rint(index).astype(np.int64)
        rows = np.arange(index.shape[0])[:, None]
        value = np.where(axis < _NO_AXIS, index[rows, np.minimum(axis, 1)], 1)
        bit = (value >> level) & 1
        return 2.0 * bit - 1.0


class BitScoutHalf(_BitHalf):
    """The scout of HC (Bits): reads o₂ = (m̂, p, ξ) only; sums the copies of each bit and moves.

    :param rules: the constants.
    """

    def reset(self, n: int, config: GuideScoutConfig) -> None:
        super().reset(n, config)
        self.n_max = self.record.schedule.length.shape[0] - 1
        self.sums = np.zeros((n, 2, max(self.n_max, 1)))
        self.target = np.tile(np.asarray(config.start, dtype=np.float64), (n, 1))

    def keep(self, idx: np.ndarray) -> None:
        super().keep(idx)
        self.sums = self.sums.take(idx, axis=0)
        self.target = self.target.take(idx, axis=0)

    def act(self, obs: ScoutObservation) -> tuple[np.ndarray, np.ndarray]:
        """Add this step's received values to their bits' sums (item 3), move toward the target (item 4)."""
        k = float(self.config.k)
        xi = obs.xi & self.config.context
        axis, level = self.record.step(obs.px, obs.py, xi)
        if self.record.restarted.any():
            self.sums[self.record.restarted] = 0.0
        n, width = self.sums.shape[0], self.sums.shape[2]
        carried = axis < _NO_AXIS
        rows = np.broadcast_to(np.arange(n)[:, None], axis.shape)
        flat = (rows * 2 + np.minimum(axis, 1)) * width + level
        y = np.where(carried, np.asarray(obs.mhat, dtype=np.float64), 0.0)
        self.sums += np.bincount(flat.ravel(), weights=y.ravel(), minlength=n * 2 * width).reshape(
            n, 2, width
        )
        nb = self.record.nb
        weights = 2.0 ** np.arange(width)
        active = np.arange(width)[None, None, :] < nb[:, :, None]
        one = active & (self.sums > 0.0)
        undecided = active & (self.sums == 0.0)
        low = (one * weights).sum(axis=2)
        high = ((one | undecided) * weights).sum(axis=2)
        top = self.record.hi - self.record.lo
        low, high = np.minimum(low, top), np.minimum(high, top)
        target = self.record.lo + np.rint((low + high) / 2.0)
        p = np.stack([obs.px, obs.py], axis=1)
        box_lo, box_hi = np.ceil(p - k / 2.0), np.floor(p + k / 2.0)
        if self.rules.box_ml and self.record.boxed.any():
            rows = np.flatnonzero(self.record.boxed)
            target[rows] = self._box_ml(rows, xi[rows], box_lo[rows], box_hi[rows])
        target = np.where(xi[:, None], np.clip(target, box_lo, box_hi), target)
        self.target = target  # the cell it heads for, ``(n, 2)`` (rollouts, tests)
        a = np.clip(target - p, -k, k)
        return a[:, 0], a[:, 1]

    def _box_ml(self, rows: np.ndarray, xi: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray:
        """Item 4 on a ξ-box frame: the maximum-likelihood cells of ``rows``, ``(len(rows), 2)``.

        Every copy has the same |LLR|, so the log-likelihood of a cell c is ``Σ_i S_i·(2 b_i(c) − 1)``
        up to a constant; the candidates are the support's cells, and those of the ξ-box around p where
        ξ = 1 now; ties (undecided bits) give the cell nearest the middle of the tied ones.
        """
        record = self.record
        lo, hi, nb = record.lo[rows], record.hi[rows], record.nb[rows]
        cells = int(np.max(hi - lo)) + 1
        c = np.arange(cells)
        width = self.sums.shape[2]
        signs = 2.0 * ((c[:, None] >> np.arange(width)[None, :]) & 1) - 1.0  # (cells, levels)
        active = np.arange(width)[None, None, :] < nb[:, :, None]
        score = np.einsum("raw,cw->rac", np.where(active, self.sums[rows], 0.0), signs)
        cell = lo[:, :, None] + c[None, None, :]
        valid = cell <= hi[:, :, None]
        inside = valid & (cell >= box_lo[:, :, None]) & (cell <= box_hi[:, :, None])
        valid = np.where(xi[:, None, None] & inside.any(axis=2, keepdims=True), inside, valid)
        score = np.where(valid, score, -np.inf)
        tied = score == score.max(axis=2, keepdims=True)
        first = np.argmax(tied, axis=2)
        last = cells - 1 - np.argmax(tied[:, :, ::-1], axis=2)
        return lo + np.rint((first + last) / 2.0)


class HCBits(Halves):
    """HC (Bits) (``hc-bits``): the :class:`~effcomm.policies.BatchedPolicy` the evaluator calls, owning
    a :class:`BitGuideHalf` and a :class:`BitScoutHalf` that share no state (module docstring).

    :param rules: the constants (options of the spec: ``hc-bits:far_error=1e-3,near_error=3e-3``).
    """

    def __init__(self, rules: BitRules | None = None) -> None:
        self.rules = rules or BitRules()
        self.name = "hc-bits"
        self.guide_half = BitGuideHalf(self.rules)
        self.scout_half = BitScoutHalf(self.rules)


def make_bits(**options: str | bool) -> HCBits:
    """``hc-bits`` from a spec's options (``far_error``, ``near_error``, ``max_copies``)."""
    known = {
        "far_error": float,
        "near_error": float,
        "max_copies": int,
        "pass_fraction": float,
        "box_switch": bool,
        "box_ml": bool,
    }
    values: dict[str, float | int | bool] = {}
    for key, value in options.items():
        if key not in known:
            raise ValueError(f"unknown option {key!r} of hc-bits; choose from {', '.join(known)}")
        if known[key] is bool:
            if not isinstance(value, bool):
                raise ValueError(f"hc-bits option {key} must be true or false, got {value!r}")
            values[key] = value
            continue
        try:
            values[key] = known[key](value)
        except (TypeError, ValueError):
            raise ValueError(f"hc-bits option {key} must be a number, got {value!r}") from None
    return HCBits(BitRules(**values))  # type: ignore[arg-type]


register_policy("hc-bits", make_bits)
