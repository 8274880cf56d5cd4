"""Draw one episode: the scout's path, the treasure, the belief over time, the phase and the messages."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from effcomm.channel import project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.envs.streams import BLOCK
from effcomm.io import atomic_write
from effcomm.policies import BatchedPolicy, make_policy
from effcomm.runner import run_episodes


@dataclass
class Trace:
    """Per-step record of one episode (step t = 1 … T)."""

    treasure: np.ndarray
    start: np.ndarray
    positions: list[np.ndarray] = field(default_factory=list)
    messages: list[complex] = field(default_factory=list)
    received: list[complex] = field(default_factory=list)
    xi: list[bool] = field(default_factory=list)
    diagnostics: list[dict[str, Any]] = field(default_factory=list)
    arrived: bool = False
    steps: int = 0


def trace_episode(policy: BatchedPolicy, config: GuideScoutConfig, seed: int, episode: int = 0) -> Trace:
    """Play episode ``episode`` of ``seed`` and record it: the same episode the evaluator plays.

    The channel noise of an episode depends on its block of :data:`~effcomm.envs.streams.BLOCK`
    episodes (the block's generator draws for the episodes still running, :mod:`effcomm.envs.streams`),
    so the whole block is played, as the evaluator does, and the episode is picked from it. This is the
    evaluator's episode for any run of at least ``(episode // BLOCK + 1) · BLOCK`` episodes (a shorter
    run cuts its last block short, which changes the noise of that block's episodes).

    :param policy: the scheme.
    :param config: game parameters.
    :param seed: run seed.
    :param episode: episode index (>= 0).
    """
    if isinstance(episode, bool) or not isinstance(episode, int | np.integer) or episode < 0:
        raise ValueError(f"episode must be a non-negative integer, got {episode!r}")
    start = (int(episode) // BLOCK) * BLOCK
    local = int(episode) - start
    trace: Trace | None = None
    done = False

    def record(game: GuideScoutGame, pol: BatchedPolicy, m: np.ndarray, a: np.ndarray) -> None:
        nonlocal trace, done
        if done:
            return
        rows = np.flatnonzero(game.ids == local)
        if rows.size == 0 or not game.live[rows[0]]:
            done = True  # the episode ended at an earlier step (its row is finished or dropped)
            return
        row = int(rows[0])
        if trace is None:
            trace = Trace(treasure=np.array([game.gx[row], game.gy[row]]), start=np.asarray(config.start))
        trace.positions.append(np.array([game.px[row], game.py[row]]))
        trace.messages.append(complex(project_unit_disk(m[row : row + 1])[0]))
        trace.received.append(complex(game.mhat[row]))
        trace.xi.append(bool(game.xi[row]))
        diag = getattr(pol, "diagnostics", None)
        trace.diagnostics.append({k: v[row] for k, v in diag().items()} if diag else {})

    outcomes = run_episodes(policy, config, seed, start, start + BLOCK, on_step=record)
    assert trace is not None
    trace.arrived = bool(outcomes.arrived[local])
    trace.steps = int(outcomes.steps[local])
    return trace


def plot_trace(trace: Trace, config: GuideScoutConfig, title: str, path: str | Path) -> Path:
    """Write the rollout figure of ``trace`` as PNG.

    :param trace: recorded episode.
    :param config: its parameters.
    :param title: figure title.
    :param path: output PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos = np.vstack([trace.start[None, :], np.array(trace.positions)])
    t = np.arange(1, trace.steps + 1)
    diags = trace.diagnostics
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.5))
    ax = axes[0, 0]
    ax.plot(pos[:, 0], pos[:, 1], ".-", lw=1, ms=4, label="scout path")
    ax.plot(*trace.start, "go", label="start")
    ax.plot(*trace.treasure, "r*", ms=14, label="treasure g")
    k = config.k
    gx, gy = trace.treasure
    ax.add_patch(
        plt.Rectangle((gx - k / 2, gy - k / 2), k, k, fill=False, ls=":", ec="r", label="ξ = 1 region")
    )
    if diags and "b2" in diags[0]:
        b2 = np.array([d["b2"] for d in diags])
        ax.plot(b2[:, 0], b2[:, 1], "x", color="purple", ms=4, alpha=0.6, label="belief mean b₂")
    ax.set_xlim(-5, config.height + 5)
    ax.set_ylim(-5, config.width + 5)
    ax.set_aspect("equal")
    ax.set_title("world")
    ax.legend(fontsize=7)

    ax = axes[0, 1]
    dist = np.max(np.abs(pos[1:] - trace.treasure[None, :]), axis=1)
    ax.semilogy(t, np.maximum(dist, 1e-3), "o-", ms=3, label="‖g − p‖∞")
    if diags and "b1" in diags[0]:
        phase1 = np.array([d.get("phase", 1) for d in diags]) == 1
        sd = np.sqrt(np.array([d["b1"] for d in diags]).sum(axis=1))
        ax.semilogy(t[phase1], np.maximum(sd[phase1], 1e-6), "s--", ms=3, label="belief RMS error √tr b₁")
    if diags and "var" in diags[0]:
        spread = np.sqrt(2.0 * np.array([d["var"] for d in diags]))
        ax.semilogy(t, np.maximum(spread, 1e-6), ":", label="likelihood spread √(2/Λ)")
    ax.axhline(0.5, color="k", lw=0.8, ls=":")
    ax.axhline(k / 2, color="r", lw=0.8, ls=":")
    ax.set_xlabel("step t")
    ax.set_title("distance and belief uncertainty")
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    ax.step(t, np.array(trace.xi, dtype=int), where="post", label="ξ (after move)")
    if diags and "phase" in diags[0]:
        ax.step(t, np.array([d["phase"] for d in diags]), where="post", label="phase")
    ax.plot(t, np.abs(np.array(trace.messages)) ** 2, "o", ms=3, label="|m|²")
    ax.set_xlabel("step t")
    ax.set_ylim(-0.1, 2.2)
    ax.set_title("context, phase and power")
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    m = np.array(trace.messages)
    mh = np.array(trace.received)
    sc = ax.scatter(m.real, m.imag, c=t, cmap="viridis", s=18, label="sent m")
    ax.scatter(mh.real, mh.imag, c=t, cmap="viridis", s=18, marker="x", label="received m̂")
    ax.add_patch(plt.Circle((0, 0), 1.0, fill=False, ls=":", ec="k"))
    ax.set_aspect("equal")
    ax.set_title("messages on the complex plane")
    ax.legend(fontsize=7)
    fig.colorbar(sc, ax=ax, label="step")

    outcome = f"arrived in {trace.steps} steps" if trace.arrived else f"failed ({trace.steps} steps)"
    fig.suptitle(f"{title} — {outcome}", fontsize=11)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    plt.close(fig)
    return Path(path)


def animate_trace(trace: Trace, config: GuideScoutConfig, title: str, path: str | Path) -> Path:
    """Write the episode as an animated GIF, one frame per step ``t = 0 … T`` (:mod:`effcomm.render`:
    the world with the path, the treasure and the ξ window, and each step's message on the complex plane).

    :param trace: recorded episode.
    :param config: its parameters.
    :param title: frame title.
    :param path: output GIF path.
    """
    from effcomm.render import FrameRenderer, trace_frames, write_gif

    drawer = FrameRenderer(config)
    try:
        images = [drawer.draw(frame) for frame in trace_frames(trace, title)]
    finally:
        drawer.close()
    return write_gif(images, path)


def rollout(
    spec: str,
    config: GuideScoutConfig,
    seed: int,
    episode: int,
    path: str | Path | None,
    gif: str | Path | None = None,
) -> Trace:
    """Trace episode ``episode`` of ``seed`` with policy ``spec``; draw it to ``path`` (PNG) and/or
    animate it to ``gif``.

    :param spec: policy spec or checkpoint path.
    :param config: game parameters.
    :param seed: run seed.
    :param episode: episode index.
    :param path: output PNG, or None for no PNG.
    :param gif: output animated GIF, or None.
    """
    trace = trace_episode(make_policy(spec), config, seed, episode)
    title = f"{spec}, SNR {config.snr_db:g} dB, seed {seed}, episode {episode}"
    if path is not None:
        plot_trace(trace, config, title, path)
    if gif is not None:
        animate_trace(trace, config, title, gif)
    return trace
