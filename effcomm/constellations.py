"""Context-conditioned constellations: what a scheme's guide sends as a function of u = g − p, split by ξ.

The messages come from *played* episodes (the evaluator's episodes ``0 … episodes-1`` of ``seed``,
through :class:`~effcomm.envs.GuideScoutGame`), not from synthetic observations: the heuristics and the
recurrent learned agents have memory, so what the guide sends depends on the episode so far, and only
played episodes show the messages the scout actually receives. Every step of every running episode
contributes one point: the message m⁽ᵗ⁾ as sent (after the projection onto the unit disk), the
displacement ``u = g − p⁽ᵗ⁻¹⁾`` the guide saw when it chose m⁽ᵗ⁾, and the context bit of that step,
``ξ = 1{‖u‖∞ ≤ k/2}`` (the bit the scout holds when it receives m⁽ᵗ⁾; with ``context=False`` the scout is
not told it, but the split is drawn by the same geometry).

The figure (:func:`plot_constellations`) has two columns, ξ = 0 and ξ = 1, and two rows: the messages on
the complex plane coloured by the direction of u (its angle atan2(u_y, u_x), a cyclic colour map), and
coloured by the distance ‖u‖∞ (log scale). The paper's point is that the context changes the code: with
ξ = 1 the guide only has to tell the scout about a k×k box, so it can spend the constellation on that.

Any :class:`~effcomm.policies.BatchedPolicy` spec works (``hc-2phase``, ``hc-search:…``, a ``.zip``
checkpoint loaded by :func:`~effcomm.policies.make_policy`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from effcomm.channel import project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.io import atomic_write
from effcomm.policies import BatchedPolicy, make_policy

#: The most episodes one call plays (one game, held in memory at once).
MAX_EPISODES = 1 << 17


@dataclass
class Messages:
    """One row per (episode, step) that a guide sent a message in.

    :param ux: g_x − p_x the guide saw.
    :param uy: g_y − p_y the guide saw.
    :param m: the message as sent (projected onto the unit disk), complex.
    :param xi: the step's context bit ``‖u‖∞ ≤ k/2``.
    :param t: the step (1 … steps_max).
    """

    ux: np.ndarray
    uy: np.ndarray
    m: np.ndarray
    xi: np.ndarray
    t: np.ndarray

    @property
    def size(self) -> int:
        """Number of messages."""
        return int(self.m.shape[0])

    def summary(self) -> dict[str, Any]:
        """Counts and mean power per context value (the JSON that the CLI prints)."""
        power = self.m.real**2 + self.m.imag**2
        out: dict[str, Any] = {"messages": self.size}
        for value in (0, 1):
            sel = self.xi == bool(value)
            out[f"messages_xi{value}"] = int(np.count_nonzero(sel))
            out[f"mean_power_xi{value}"] = float(power[sel].mean()) if sel.any() else None
        return out


def collect_messages(policy: BatchedPolicy, config: GuideScoutConfig, episodes: int, seed: int) -> Messages:
    """Play episodes ``0 … episodes-1`` of ``seed`` and record every message with its u and ξ.

    :param policy: the scheme.
    :param config: game parameters.
    :param episodes: number of episodes (1 … :data:`MAX_EPISODES`).
    :param seed: run seed (the evaluator's episodes).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if episodes > MAX_EPISODES:
        raise ValueError(f"episodes must be at most {MAX_EPISODES}, got {episodes}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    game = GuideScoutGame.from_seed(config, int(seed), 0, int(episodes), compute_reward=False)
    policy.reset(int(episodes), config)
    parts: list[tuple[np.ndarray, ...]] = []
    half_k = config.k / 2.0
    for t in range(1, config.steps_max + 1):
        o1 = game.guide_observation()
        m = policy.guide(o1)
        ux, uy = o1.gx - o1.px, o1.gy - o1.py
        xi = np.maximum(np.abs(ux), np.abs(uy)) <= half_k
        parts.append((ux.copy(), uy.copy(), project_unit_disk(np.asarray(m)), xi, np.full(ux.shape, t)))
        game.transmit(m)
        game.move(policy.scout(game.scout_observation()))
        keep = game.drop_finished()  # at once: every row the guide sees is a running episode
        if game.n_live == 0:
            break
        if keep is not None:
            policy.keep(keep)
    ux, uy, ms, xis, ts = (np.concatenate(c) for c in zip(*parts, strict=True))
    return Messages(ux=ux, uy=uy, m=ms.astype(np.complex128), xi=xis.astype(bool), t=ts.astype(np.int64))


def plot_constellations(
    messages: Messages,
    config: GuideScoutConfig,
    title: str,
    path: str | Path,
    max_points: int = 6000,
    seed: int = 0,
) -> Path:
    """Write the 2×2 constellation figure (module docstring) as PNG, atomically.

    :param messages: from :func:`collect_messages`.
    :param config: the game's parameters.
    :param title: figure title.
    :param path: output PNG.
    :param max_points: at most this many messages per panel (a seeded random subset; keeps the PNG small).
    :param seed: seed of the subset.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    if max_points < 1:
        raise ValueError(f"max_points must be >= 1, got {max_points}")
    rng = np.random.default_rng(seed)
    fig = Figure(figsize=(7.6, 6.6), dpi=80, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True, sharey=True)
    dist = np.maximum(np.maximum(np.abs(messages.ux), np.abs(messages.uy)), 0.5)
    angle = np.arctan2(messages.uy, messages.ux)
    dist_norm = LogNorm(vmin=0.5, vmax=max(float(config.height), float(config.width)))
    power = messages.m.real**2 + messages.m.imag**2
    mappables: list[Any] = [None, None]
    for col, value in enumerate((False, True)):
        idx = np.flatnonzero(messages.xi == value)
        # A random subset in random order, so that no step or episode is drawn on top of the others.
        shown = rng.permutation(idx)[:max_points]
        m = messages.m[shown]
        for row in range(2):
            ax = axes[row, col]
            ax.add_patch(Circle((0.0, 0.0), 1.0, fill=False, ls=":", ec="k", lw=0.8))
            if row == 0:
                sc = ax.scatter(
                    m.real, m.imag, c=angle[shown], cmap="twilight", vmin=-np.pi, vmax=np.pi, s=3, lw=0
                )
            else:
                sc = ax.scatter(m.real, m.imag, c=dist[shown], cmap="viridis", norm=dist_norm, s=3, lw=0)
            mappables[row] = sc
            ax.set_aspect("equal")
            ax.set_xlim(-1.1, 1.1)
            ax.set_ylim(-1.1, 1.1)
            ax.tick_params(labelsize=7)
            if row == 0:
                mean_p = f", mean |m|² {power[idx].mean():.2f}" if idx.size else ""
                ax.set_title(f"ξ = {int(value)}: {idx.size} messages{mean_p}", fontsize=8)
            if row == 1:
                ax.set_xlabel("Re m", fontsize=8)
            if col == 0:
                ax.set_ylabel("Im m", fontsize=8)
    cb = fig.colorbar(mappables[0], ax=list(axes[0]), shrink=0.95)
    cb.set_label("direction of u = g − p (rad)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    cb = fig.colorbar(mappables[1], ax=list(axes[1]), shrink=0.95)
    cb.set_label("distance ‖u‖∞ (world units)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=9)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=80))
    return Path(path)


def constellations(
    spec: str,
    config: GuideScoutConfig,
    path: str | Path,
    episodes: int = 2000,
    seed: int = 0,
    max_points: int = 6000,
) -> Messages:
    """Play ``episodes`` episodes with ``spec`` and draw its guide's constellation to ``path``.

    :param spec: policy spec or checkpoint path.
    :param config: game parameters.
    :param path: output PNG.
    :param episodes: episodes to play.
    :param seed: run seed.
    :param max_points: messages drawn per panel at most.
    """
    messages = collect_messages(make_policy(spec), config, episodes, seed)
    title = (
        f"{spec}: the guide's messages, SNR {config.snr_db:g} dB, {episodes} episodes of seed {seed} "
        f"(steps_max {config.steps_max})"
    )
    plot_constellations(messages, config, title, path, max_points=max_points, seed=seed)
    return messages
