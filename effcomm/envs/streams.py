"""Per-episode random streams, shared by every face of the environment and the evaluator.

Episodes are grouped in fixed blocks of :data:`BLOCK` episodes. Block ``b`` of seed ``s`` has its own
generator, ``PCG64(SeedSequence(s, spawn_key=(b,)))``, which first draws the treasure positions of all
``BLOCK`` episodes (uniform on the integer grid), so episode ``i``'s treasure is the same whatever the
number of episodes, the chunk size, the number of workers, the scheme or the SNR (paired comparisons).

Channel noise is then drawn *lazily*, one step at a time and only for the episodes of the block that
are still running (so finished episodes cost nothing): at each step the block's generator draws a
``(running, 2)`` array of standard normals, in episode order. The noise an episode sees therefore
depends on its block (which episodes of the block are still running), never on how blocks are grouped
into chunks or workers, so results are bit-identical for the same seed and episode count. Chunks are
made of whole blocks for that reason.

The single-episode Gymnasium face (:class:`~effcomm.envs.GuideScoutEnv`) uses the block's treasure and
a per-episode noise generator (``spawn_key=(b, 1 + j)``): the same treasure, statistically the same noise.

With a per-episode SNR (``GuideScoutConfig.snr_db_range``), block ``b`` has a third, separate generator
(``spawn_key=(b, 0)``, :func:`snr_generator`) that draws the SNRs of all ``BLOCK`` episodes at once, so
episode ``i``'s SNR is the same in every face, scheme and chunking, and the treasure and noise streams
above are not touched (a fixed-SNR run draws exactly what it drew before).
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
    """

    def __init__(self, generators: list[np.random.Generator], offsets: np.ndarray) -> None:
        self.generators = generators
        self.offsets = offsets

    def draw(self, ids: np.ndarray) -> np.ndarray:
        """:param ids: sorted chunk-local indices of the running episodes."""
        if len(self.generators) == 1:
            return self.generators[0].standard_normal((ids.shape[0], 2))
        cuts = np.searchsorted(ids, self.offsets)
        parts = [
            rng.standard_normal((int(cuts[b + 1] - cuts[b]), 2))
            for b, rng in enumerate(self.generators)
            if cuts[b + 1] > cuts[b]
        ]
        return np.concatenate(parts) if parts else np.empty((0, 2))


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


class EpisodeNoise(NoiseSource):
    """Per-row noise of whole episodes drawn in advance, each row with its own step counter (the
    Gymnasium env with one row, the SB3 vector env with one row per sub-env; rows restart independently).

    :param n: number of rows.
    :param steps_max: steps per episode.
    """

    def __init__(self, n: int, steps_max: int) -> None:
        self.eps = np.zeros((n, steps_max, 2))
        self.t = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)

    def load(self, rows: np.ndarray, eps: np.ndarray) -> None:
        """Give ``rows`` new episodes' normals and rewind them.

        :param rows: row indices. :param eps: ``(len(rows), steps_max, 2)`` standard normals.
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


def episode_normals(seed: int, episode: int, steps_max: int) -> np.ndarray:
    """The ``(steps_max, 2)`` channel normals of episode ``episode`` played on its own (Gymnasium faces).

    :param seed: stream seed. :param episode: episode index. :param steps_max: steps per episode.
    """
    return episode_generator(seed, episode).standard_normal((steps_max, 1, 2))[:, 0]


def chunk_streams(seed: int, start: int, stop: int, height: int, width: int) -> tuple[np.ndarray, BlockNoise]:
    """Treasures ``(n, 2)`` and the lazy noise source of episodes ``start … stop-1``.

    ``start`` must be a multiple of :data:`BLOCK` (chunks are whole blocks); ``stop`` may end a block
    early only for the last chunk of a run.

    :param seed: run seed.
    :param start: first episode index.
    :param stop: one past the last episode index.
    :param height: H.
    :param width: W.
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
    return np.concatenate(gs), BlockNoise(gens, np.asarray(offsets))


def episode_treasure(seed: int, episode: int, height: int, width: int) -> np.ndarray:
    """Episode ``episode``'s treasure ``(2,)`` (the same as in the evaluator).

    :param seed: run seed.
    :param episode: episode index.
    :param height: H.
    :param width: W.
    """
    block, j = divmod(int(episode), BLOCK)
    return draw_treasures(block_generator(seed, block), height, width)[j]
