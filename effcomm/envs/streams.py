"""Per-episode random streams, shared by every face of the environment and the evaluator.

Episodes are grouped in fixed blocks of :data:`BLOCK` episodes. Block ``b`` of seed ``s`` has its own
generator, ``PCG64(SeedSequence(s, spawn_key=(b,)))``, which first draws the treasure positions of all
``BLOCK`` episodes (uniform on the integer grid), so episode ``i``'s treasure is the same whatever the
number of episodes, the chunk size, the number of workers, the scheme or the SNR (paired comparisons).

Channel noise is then drawn *lazily*, one step at a time and only for the episodes of the block that
are still running (so finished episodes cost nothing): at each step the block's generator draws a
``(running, 2)`` array of standard normals, in episode order (a binary channel draws ``(running, bits)``
normals instead, one per bit, :mod:`effcomm.channel`). The noise an episode sees therefore
depends on its block (which episodes of the block are still running), never on how blocks are grouped
into chunks or workers, so results are bit-identical for the same seed and episode count. Chunks are
made of whole blocks for that reason.

The single-episode Gymnasium face (:class:`~effcomm.envs.GuideScoutEnv`) uses the block's treasure and
a per-episode noise generator (``spawn_key=(b, 1 + j)``): the same treasure, statistically the same noise.

With a per-episode SNR (``GuideScoutConfig.snr_db_range``), block ``b`` has a third, separate generator
(``spawn_key=(b, 0)``, :func:`snr_generator`) that draws the SNRs of all ``BLOCK`` episodes at once, so
episode ``i``'s SNR is the same in every face, scheme and chunking, and the treasure and noise streams
above are not touched (a fixed-SNR run draws exactly what it drew before).

A fading channel (:class:`~effcomm.channel.RayleighChannel`) draws its gains' standard normals from
streams of their own, so the treasures and the noise z are exactly those of the AWGN channel at the same
seed (paired comparisons across channels): block fading draws one gain per episode for the whole block
at once (``spawn_key=(b, 0, 1)``, :func:`chunk_fading_normals`; the same gain in every face), fast
fading draws ``(running, 2)`` normals a step, lazily like the noise, from the block's fading generator
in the batched faces and from ``spawn_key=(b, 1 + j, 1)`` for an episode played on its own.
"""

from __future__ import annotations

import numpy as np

BLOCK = 4096


def block_generator(seed: int, block: int) -> np.random.Generator:
    """The generator of episode block ``block`` for ``seed``.

    :param seed: non-negative integer seed.
    :param block: block index (episodes ``block*BLOCK … block*BLOCK + BLOCK - 1``).
    """
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(block),))))


def episode_generator(seed: int, episode: int) -> np.random.Generator:
    """A generator for the noise of one episode played on its own (Gymnasium face).

    :param seed: run seed.
    :param episode: episode index.
    """
    block, j = divmod(int(episode), BLOCK)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(block, 1 + j))))


def snr_generator(seed: int, block: int) -> np.random.Generator:
    """The generator of the per-episode SNRs of episode block ``block`` (its own stream, ``spawn_key=(b, 0)``;
    the episodes' noise generators use ``(b, 1 + j)``).

    :param seed: run seed.
    :param block: block index.
    """
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(int(block), 0))))


def fading_generator(seed: int, block: int) -> np.random.Generator:
    """The generator of the fading gains of episode block ``block`` (``spawn_key=(b, 0, 1)``).

    :param seed: run seed. :param block: block index.
    """
    key = (int(block), 0, 1)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=key)))


def episode_fading_generator(seed: int, episode: int) -> np.random.Generator:
    """The generator of the fast-fading gains of one episode played on its own (``spawn_key=(b, 1 + j, 1)``).

    :param seed: run seed. :param episode: episode index.
    """
    block, j = divmod(int(episode), BLOCK)
    key = (block, 1 + j, 1)
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=key)))


def chunk_fading_normals(seed: int, start: int, stop: int) -> np.ndarray:
    """The ``(stop - start, 2)`` block-fading normals of episodes ``start … stop-1`` (one gain an episode,
    ``h = (ε_re + j ε_im)/√2``); blocks are drawn whole, so an episode's gain never depends on the chunking.

    :param seed: run seed. :param start: first episode index. :param stop: one past the last.
    """
    if not 0 <= start <= stop:
        raise ValueError(f"episode range [{start}, {stop}) must be non-negative and ordered")
    first, last = start // BLOCK, max(stop - 1, start) // BLOCK
    blocks = [fading_generator(seed, b).standard_normal((BLOCK, 2)) for b in range(first, last + 1)]
    return np.concatenate(blocks)[start - first * BLOCK : stop - first * BLOCK]


def episode_fading_normals(seed: int, episode: int, steps_max: int, fading: str) -> np.ndarray:
    """The ``(steps_max, 2)`` gain normals of episode ``episode`` played on its own: block fading repeats
    the episode's one draw (the evaluator's, :func:`chunk_fading_normals`), fast fading draws one a step.

    :param seed: stream seed. :param episode: episode index. :param steps_max: steps per episode.
    :param fading: ``"fast"`` or ``"block"``.
    """
    if fading == "block":
        one = chunk_fading_normals(seed, int(episode), int(episode) + 1)
        return np.repeat(one, steps_max, axis=0)
    return episode_fading_generator(seed, episode).standard_normal((steps_max, 2))


def chunk_fading(seed: int, start: int, stop: int, fading: str) -> NoiseSource:
    """The gain normals of the batched game's episodes ``start … stop-1`` (``start`` on a block boundary):
    block fading gives each episode its own one draw every step, fast fading draws lazily like the noise.

    :param seed: run seed. :param start: first episode. :param stop: one past the last.
    :param fading: ``"fast"`` or ``"block"``.
    """
    if fading == "block":
        return RowNoise(chunk_fading_normals(seed, start, stop))
    if start % BLOCK or not 0 <= start < stop:
        raise ValueError(f"chunk [{start}, {stop}) must start on a block boundary and be non-empty")
    blocks = range(start // BLOCK, (stop - 1) // BLOCK + 1)
    offsets = [b * BLOCK - start for b in blocks] + [stop - start]
    return BlockNoise([fading_generator(seed, b) for b in blocks], np.asarray(offsets))


def draw_snr_db(rng: np.random.Generator, snr_db_range: tuple[float, float]) -> np.ndarray:
    """The ``(BLOCK,)`` SNRs (dB) of a block's episodes, uniform on ``[lo, hi)``.

    :param rng: the block's fresh SNR generator (:func:`snr_generator`).
    :param snr_db_range: ``(lo, hi)`` in dB.
    """
    lo, hi = snr_db_range
    return lo + (hi - lo) * rng.random(BLOCK)


def chunk_snr_db(seed: int, start: int, stop: int, snr_db_range: tuple[float, float]) -> np.ndarray:
    """The ``(stop - start,)`` SNRs of episodes ``start … stop-1`` (any range; blocks are drawn whole).

    :param seed: run seed. :param start: first episode index. :param stop: one past the last.
    :param snr_db_range: ``(lo, hi)`` in dB.
    """
    if not 0 <= start <= stop:
        raise ValueError(f"episode range [{start}, {stop}) must be non-negative and ordered")
    first, last = start // BLOCK, max(stop - 1, start) // BLOCK
    blocks = [draw_snr_db(snr_generator(seed, b), snr_db_range) for b in range(first, last + 1)]
    return np.concatenate(blocks)[start - first * BLOCK : stop - first * BLOCK]


def episode_snr_db(seed: int, episode: int, snr_db_range: tuple[float, float]) -> float:
    """Episode ``episode``'s SNR in dB (the same as in the evaluator).

    :param seed: run seed. :param episode: episode index. :param snr_db_range: ``(lo, hi)`` in dB.
    """
    block, j = divmod(int(episode), BLOCK)
    return float(draw_snr_db(snr_generator(seed, block), snr_db_range)[j])


def draw_treasures(rng: np.random.Generator, height: int, width: int) -> np.ndarray:
    """The ``(BLOCK, 2)`` integer treasures of a block, the first draw of its generator.

    :param rng: the block's fresh generator.
    :param height: H; g_x is uniform on {0..H}.
    :param width: W; g_y is uniform on {0..W}.
    """
    g = np.empty((BLOCK, 2), dtype=np.int64)
    g[:, 0] = rng.integers(0, height + 1, size=BLOCK)
    g[:, 1] = rng.integers(0, width + 1, size=BLOCK)
    return g


class NoiseSource:
    """Interface: standard normals ``(n, 2)`` for the running episodes ``ids`` at the next step."""

    def draw(self, ids: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class BlockNoise(NoiseSource):
    """Lazy per-block noise for a chunk of whole blocks (see the module docstring).

    :param generators: the blocks' generators (treasures already drawn), in order.
    :param offsets: chunk-local index of each block's first episode, plus the chunk size at the end.
    :param width: normals a running episode draws a step (2: Re z and Im z; a binary channel's bits).
    """

    def __init__(self, generators: list[np.random.Generator], offsets: np.ndarray, width: int = 2) -> None:
        self.generators = generators
        self.offsets = offsets
        self.width = int(width)

    def draw(self, ids: np.ndarray) -> np.ndarray:
        """:param ids: sorted chunk-local indices of the running episodes."""
        w = self.width
        if len(self.generators) == 1:
            return self.generators[0].standard_normal((ids.shape[0], w))
        cuts = np.searchsorted(ids, self.offsets)
        parts = [
            rng.standard_normal((int(cuts[b + 1] - cuts[b]), w))
            for b, rng in enumerate(self.generators)
            if cuts[b + 1] > cuts[b]
        ]
        return np.concatenate(parts) if parts else np.empty((0, w))


class ArrayNoise(NoiseSource):
    """Noise given in advance as ``eps[t, episode, :]`` (replays and hand-made tests).

    :param eps: standard normals ``(steps, n, 2)``.
    """

    def __init__(self, eps: np.ndarray) -> None:
        self.eps = np.asarray(eps, dtype=np.float64)
        self.t = 0

    def draw(self, ids: np.ndarray) -> np.ndarray:
        out = self.eps[self.t][ids]
        self.t += 1
        return out


class RowNoise(NoiseSource):
    """The same normals for a row at every step (block fading's one gain an episode).

    :param eps: ``(n, 2)`` standard normals, one pair per episode.
    """

    def __init__(self, eps: np.ndarray) -> None:
        self.eps = np.asarray(eps, dtype=np.float64)

    def draw(self, ids: np.ndarray) -> np.ndarray:
        return self.eps[ids]


class EpisodeNoise(NoiseSource):
    """Per-row noise of whole episodes drawn in advance, each row with its own step counter (the
    Gymnasium env with one row, the SB3 vector env with one row per sub-env; rows restart independently).

    :param n: number of rows.
    :param steps_max: steps per episode.
    :param width: normals a row draws a step (2; a binary channel's bits).
    """

    def __init__(self, n: int, steps_max: int, width: int = 2) -> None:
        self.eps = np.zeros((n, steps_max, int(width)))
        self.t = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)

    def load(self, rows: np.ndarray, eps: np.ndarray) -> None:
        """Give ``rows`` new episodes' normals and rewind them.

        :param rows: row indices. :param eps: ``(len(rows), steps_max, width)`` standard normals.
        """
        self.eps[rows] = eps
        self.t[rows] = 0

    def peek(self) -> np.ndarray:
        """Every row's normals for its next step ``(n, 2)`` (the last step's once an episode is over)."""
        return self.eps[self._rows, np.minimum(self.t, self.eps.shape[1] - 1)]

    def draw(self, ids: np.ndarray) -> np.ndarray:
        """:param ids: the rows that transmit (all rows of a game that never drops any)."""
        out = self.eps[ids, np.minimum(self.t[ids], self.eps.shape[1] - 1)]
        self.t[ids] += 1
        return out


def episode_normals(seed: int, episode: int, steps_max: int, width: int = 2) -> np.ndarray:
    """The ``(steps_max, width)`` channel normals of episode ``episode`` played on its own (Gymnasium faces).

    :param seed: stream seed. :param episode: episode index. :param steps_max: steps per episode.
    :param width: normals a step (2: Re z and Im z; a binary channel's bits).
    """
    return episode_generator(seed, episode).standard_normal((steps_max, 1, int(width)))[:, 0]


def chunk_streams(
    seed: int, start: int, stop: int, height: int, width: int, normals: int = 2
) -> tuple[np.ndarray, BlockNoise]:
    """Treasures ``(n, 2)`` and the lazy noise source of episodes ``start … stop-1``.

    ``start`` must be a multiple of :data:`BLOCK` (chunks are whole blocks); ``stop`` may end a block
    early only for the last chunk of a run.

    :param seed: run seed.
    :param start: first episode index.
    :param stop: one past the last episode index.
    :param height: H.
    :param width: W.
    :param normals: normals a running episode draws a step (2; a binary channel's bits).
    """
    if start % BLOCK or not 0 <= start < stop:
        raise ValueError(f"chunk [{start}, {stop}) must start on a block boundary and be non-empty")
    gs, gens, offsets = [], [], []
    for b in range(start // BLOCK, (stop - 1) // BLOCK + 1):
        rng = block_generator(seed, b)
        g = draw_treasures(rng, height, width)
        offsets.append(b * BLOCK - start)
        gs.append(g[: min(stop - b * BLOCK, BLOCK)])
        gens.append(rng)
    offsets.append(stop - start)
    return np.concatenate(gs), BlockNoise(gens, np.asarray(offsets), normals)


def episode_treasure(seed: int, episode: int, height: int, width: int) -> np.ndarray:
    """Episode ``episode``'s treasure ``(2,)`` (the same as in the evaluator).

    :param seed: run seed.
    :param episode: episode index.
    :param height: H.
    :param width: W.
    """
    block, j = divmod(int(episode), BLOCK)
    return draw_treasures(block_generator(seed, block), height, width)[j]
