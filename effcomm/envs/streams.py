"""Per-episode random streams, shared by every face of the environment and the evaluator.

Episodes are grouped in fixed blocks of :data:`BLOCK` episodes. Block ``b`` of seed ``s`` has its own
generator, ``PCG64(SeedSequence(s, spawn_key=(b,)))``, which draws, in this order,

1. the treasure positions ``g`` of its episodes, uniform on the integer grid, shape ``(BLOCK, 2)``;
2. standard normals ``ε`` for the channel noise, step-major, shape ``(steps, BLOCK, 2)``.

So episode ``i`` is the same episode whatever the chunk size, the number of workers, or the face
(batched evaluator, step-by-step decentralized game, Gymnasium env) that runs it; episodes are also
shared across SNRs (ε is scaled by σ_z/√2 at use) and, step-major, across ``steps_max`` values
(common random numbers make curves smoother and comparisons paired).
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


def draw_block(seed: int, block: int, height: int, width: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Treasures ``(BLOCK, 2)`` (int64) and noise normals ``(steps, BLOCK, 2)`` of one block.

    :param seed: seed of the run.
    :param block: block index.
    :param height: H; g_x is uniform on {0..H}.
    :param width: W; g_y is uniform on {0..W}.
    :param steps: number of channel uses to draw noise for.
    """
    rng = block_generator(seed, block)
    g = np.empty((BLOCK, 2), dtype=np.int64)
    g[:, 0] = rng.integers(0, height + 1, size=BLOCK)
    g[:, 1] = rng.integers(0, width + 1, size=BLOCK)
    eps = rng.standard_normal((steps, BLOCK, 2))
    return g, eps


def draw_episodes(
    seed: int, start: int, stop: int, height: int, width: int, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Treasures ``(n, 2)`` and noise normals ``(steps, n, 2)`` of episodes ``start … stop-1``.

    :param seed: seed of the run.
    :param start: first episode index (inclusive).
    :param stop: last episode index (exclusive).
    :param height: H.
    :param width: W.
    :param steps: number of channel uses.
    """
    if not 0 <= start <= stop:
        raise ValueError(f"invalid episode range [{start}, {stop})")
    first, last = start // BLOCK, (stop - 1) // BLOCK if stop > start else start // BLOCK - 1
    gs, es = [], []
    for b in range(first, last + 1):
        g, eps = draw_block(seed, b, height, width, steps)
        lo = max(start - b * BLOCK, 0)
        hi = min(stop - b * BLOCK, BLOCK)
        gs.append(g[lo:hi])
        es.append(eps[:, lo:hi])
    if not gs:
        return np.empty((0, 2), dtype=np.int64), np.empty((steps, 0, 2))
    return np.concatenate(gs), np.concatenate(es, axis=1)
