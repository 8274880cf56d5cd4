"""Frames of one guide–scout episode as RGB arrays: the Gymnasium/PettingZoo ``render_mode="rgb_array"``
and the animated rollouts of ``effcomm rollout --gif``.

A frame has two panels:

* **world** — the world ``[0, H] × [0, W]``, the scout's path ``p⁽⁰⁾ … p⁽ᵗ⁾`` (dots joined by a line,
  the start as a green circle, the scout as a blue square), the treasure g (red star) and the
  **ξ window**: the box ``‖x − p⁽ᵗ⁾‖∞ ≤ k/2`` around the scout, i.e. the treasure positions for which
  the scout's next context bit is ξ = 1. It is drawn dashed, and filled green when the treasure is
  inside it (ξ⁽ᵗ⁾ = 1, the bit the scout receives with the next message; with ``context=False`` the
  scout receives 0 whatever the window shows). An inset zooms on the scout (±1.5 k), in the corner
  farthest from the scout and the treasure, since the last steps happen within a few pixels.
* **channel** — the complex plane with the unit circle (|m|² ≤ 1): this step's sent message m⁽ᵗ⁾
  (after the projection onto the unit disk; filled circle), the received m̂⁽ᵗ⁾ (cross), the noise
  between them (a grey segment), and the earlier steps' messages faded.

Drawing uses matplotlib's Agg canvas directly (no pyplot, no window, no global state), so frames can be
made in any process; :class:`FrameRenderer` draws the axes once and then only the artists that change
(blitting), a few milliseconds a frame. Matplotlib is imported when a renderer is made, never by
``import effcomm``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from effcomm.channel import noise_std_per_axis
from effcomm.envs.config import GuideScoutConfig
from effcomm.io import atomic_write

#: Frame size of the environments' ``render()`` in pixels (width, height).
DEFAULT_SIZE = (640, 320)
#: Frames per second of ``render()`` videos (``metadata["render_fps"]``) and of ``--gif`` animations.
RENDER_FPS = 4


def _channel_note(config: GuideScoutConfig) -> str:
    """``""`` on AWGN (the frames as they always were), else the channel (``", rayleigh (fast, CSI)"``)."""
    if config.channel == "awgn":
        return ""
    from effcomm.channel import make_channel

    return ", " + make_channel(config).describe()


@dataclass
class Frame:
    """What one frame shows: the episode up to and including step ``t``.

    :param treasure: g ``(2,)``.
    :param path: positions ``p⁽⁰⁾ … p⁽ᵗ⁾`` ``(t + 1, 2)`` (or those known, see
        :class:`EpisodeRecorder`).
    :param sent: messages m⁽¹⁾ … m⁽ᵗ⁾ as sent (after the projection onto the unit disk), complex.
    :param received: m̂⁽¹⁾ … m̂⁽ᵗ⁾, complex.
    :param t: the step shown (0: after reset, before any message).
    :param arrived: whether the scout has reached the treasure.
    :param title: text above the world panel (e.g. the policy and the episode).
    """

    treasure: np.ndarray
    path: np.ndarray
    sent: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.complex128))
    received: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.complex128))
    t: int = 0
    arrived: bool = False
    title: str = ""


class FrameRenderer:
    """Draws :class:`Frame` objects of one game configuration as ``(H, W, 3) uint8`` arrays.

    :param config: the game's parameters (world size, k, SNR for the complex plane's extent).
    :param size: frame size in pixels ``(width, height)``.
    :param dpi: resolution used to lay out the text.
    """

    def __init__(self, config: GuideScoutConfig, size: tuple[int, int] = DEFAULT_SIZE, dpi: int = 80) -> None:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Circle, Rectangle

        width_px, height_px = size
        if width_px < 64 or height_px < 64:
            raise ValueError(f"frame size must be at least 64×64 pixels, got {size}")
        self.config = config
        self.fig = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax_world, self.ax_msg = self.fig.subplots(1, 2, gridspec_kw={"width_ratios": [1, 1]})
        h, w, k = float(config.height), float(config.width), config.k
        margin = 0.02 * max(h, w)

        ax = self.ax_world
        ax.add_patch(Rectangle((0, 0), h, w, fill=False, ec="0.6", lw=0.8))
        (self._path,) = ax.plot([], [], ".-", color="tab:blue", lw=0.8, ms=3)
        (self._start,) = ax.plot([], [], "o", color="tab:green", ms=5)
        (self._scout,) = ax.plot([], [], "s", color="tab:blue", ms=5)
        (self._treasure,) = ax.plot([], [], "*", color="tab:red", ms=11)
        self._window = Rectangle((0, 0), k, k, fill=True, ls="--", lw=0.9, ec="tab:green", fc="none")
        ax.add_patch(self._window)
        ax.set_xlim(-margin, h + margin)
        ax.set_ylim(-margin, w + margin)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        self._world_title = ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", va="bottom", size=7)
        # A zoom on the scout (±1.5 k), in the corner of the world panel farthest from the scout and the
        # treasure: the last steps happen within a few k, a few pixels of the whole world.
        self._zooms = [self._make_zoom(corner) for corner in ((0, 0), (1, 0), (0, 1), (1, 1))]

        ax = self.ax_msg
        lowest = config.snr_db if config.snr_db_range is None else config.snr_db_range[0]
        sd = float(noise_std_per_axis(float(lowest)))  # the noisiest episode's σ_z/√2
        lim = float(min(1.25 + 3.0 * sd, 8.0))
        ax.add_patch(Circle((0.0, 0.0), 1.0, fill=False, ls=":", ec="k", lw=0.8))
        ax.axhline(0.0, color="0.85", lw=0.5)
        ax.axvline(0.0, color="0.85", lw=0.5)
        self._old_sent = ax.scatter([], [], s=6, color="tab:orange", alpha=0.25)
        self._old_recv = ax.scatter([], [], s=6, marker="x", color="tab:purple", alpha=0.25)
        (self._link,) = ax.plot([], [], "-", color="0.5", lw=0.8)
        (self._sent,) = ax.plot([], [], "o", color="tab:orange", ms=6, label="sent m")
        (self._recv,) = ax.plot([], [], "x", color="tab:purple", ms=7, mew=1.5, label="received m̂")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6, loc="upper right")
        self._msg_title = ax.text(0.5, 1.02, "", transform=ax.transAxes, ha="center", va="bottom", size=7)
        self.fig.subplots_adjust(left=0.06, right=0.98, bottom=0.08, top=0.88, wspace=0.2)
        # Blitting: the axes, ticks and legend are drawn once; each frame restores them and draws only the
        # artists that change (a full draw spends most of its time laying out tick labels).
        self._dynamic = [
            self._path, self._start, self._scout, self._treasure, self._window, self._world_title,
            self._old_sent, self._old_recv, self._link, self._sent, self._recv, self._msg_title,
        ]  # fmt: skip
        for artist in self._dynamic + [z["ax"] for z in self._zooms]:
            artist.set_animated(True)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def draw(self, frame: Frame) -> np.ndarray:
        """The frame as an ``(H, W, 3) uint8`` RGB array.

        :param frame: what to draw.
        """
        c, k = self.config, self.config.k
        path = np.asarray(frame.path, dtype=np.float64).reshape(-1, 2)
        g = np.asarray(frame.treasure, dtype=np.float64).reshape(2)
        p = path[-1]
        self._path.set_data(path[:, 0], path[:, 1])
        self._start.set_data([c.start[0]], [c.start[1]])
        self._scout.set_data([p[0]], [p[1]])
        self._treasure.set_data([g[0]], [g[1]])
        xi = bool(np.max(np.abs(g - p)) <= k / 2.0)
        self._window.set_xy((p[0] - k / 2.0, p[1] - k / 2.0))
        self._window.set_facecolor((0.17, 0.63, 0.17, 0.3) if xi else "none")
        status = "  arrived" if frame.arrived else ""
        head = f"{frame.title}\n" if frame.title else ""
        self._world_title.set_text(f"{head}t = {frame.t}/{c.steps_max}   ξ = {int(xi)}{status}")
        zoom = self._update_zoom(path, g, xi)

        sent = np.asarray(frame.sent, dtype=np.complex128).reshape(-1)
        recv = np.asarray(frame.received, dtype=np.complex128).reshape(-1)
        self._old_sent.set_offsets(np.column_stack([sent.real[:-1], sent.imag[:-1]]).reshape(-1, 2))
        self._old_recv.set_offsets(np.column_stack([recv.real[:-1], recv.imag[:-1]]).reshape(-1, 2))
        if sent.size and recv.size:
            m, mh = sent[-1], recv[-1]
            self._sent.set_data([m.real], [m.imag])
            self._recv.set_data([mh.real], [mh.imag])
            self._link.set_data([m.real, mh.real], [m.imag, mh.imag])
            text = f"step {frame.t}: |m|² = {abs(m) ** 2:.2f}, SNR {c.snr_db:g} dB{_channel_note(c)}"
        else:
            for artist in (self._sent, self._recv, self._link):
                artist.set_data([], [])
            text = f"no message yet, SNR {c.snr_db:g} dB{_channel_note(c)}"
        self._msg_title.set_text(text)
        self.canvas.restore_region(self._background)
        for artist in self._dynamic:
            self.fig.draw_artist(artist)
        self.fig.draw_artist(zoom)
        rgba = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(rgba[..., :3])

    def _make_zoom(self, corner: tuple[int, int]) -> dict[str, Any]:
        from matplotlib.patches import Rectangle

        size, pad = 0.36, 0.02
        x0 = pad if corner[0] == 0 else 1.0 - pad - size
        y0 = pad if corner[1] == 0 else 1.0 - pad - size
        ax = self.ax_world.inset_axes((x0, y0, size, size))
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_edgecolor("0.4")
        k, c = self.config.k, self.config
        ax.add_patch(Rectangle((0, 0), c.height, c.width, fill=False, ec="0.6", lw=0.8))
        window = Rectangle((0, 0), k, k, fill=True, ls="--", lw=0.9, ec="tab:green", fc="none")
        ax.add_patch(window)
        (path,) = ax.plot([], [], ".-", color="tab:blue", lw=0.8, ms=3)
        (scout,) = ax.plot([], [], "s", color="tab:blue", ms=4)
        (treasure,) = ax.plot([], [], "*", color="tab:red", ms=9)
        ax.text(0.03, 0.04, f"zoom ±{1.5 * k:g}", transform=ax.transAxes, size=5, color="0.3")
        h, w = float(c.height), float(c.width)
        where = np.array([(x0 + size / 2) * h, (y0 + size / 2) * w])
        return {"ax": ax, "window": window, "path": path, "scout": scout, "treasure": treasure, "at": where}

    def _update_zoom(self, path: np.ndarray, g: np.ndarray, xi: bool) -> Any:
        k = self.config.k
        p = path[-1]
        zoom = max(self._zooms, key=lambda z: min(np.abs(z["at"] - p).max(), np.abs(z["at"] - g).max()))
        half = 1.5 * k
        zoom["ax"].set_xlim(p[0] - half, p[0] + half)
        zoom["ax"].set_ylim(p[1] - half, p[1] + half)
        zoom["path"].set_data(path[:, 0], path[:, 1])
        zoom["scout"].set_data([p[0]], [p[1]])
        zoom["treasure"].set_data([g[0]], [g[1]])
        zoom["window"].set_xy((p[0] - k / 2.0, p[1] - k / 2.0))
        zoom["window"].set_facecolor((0.17, 0.63, 0.17, 0.3) if xi else "none")
        return zoom["ax"]

    def close(self) -> None:
        """Release the figure."""
        self.fig.clear()


class EpisodeRecorder:
    """Collects the frames' history from a live single-episode game (the environments' ``render()``).

    The game keeps only the present state, so the path and the earlier messages are the ones seen at
    earlier calls of :meth:`observe`. Call it after ``reset()`` and after every step (Gymnasium's
    ``RecordVideo`` and PettingZoo's render loops do) to have the whole path; a step that was not
    observed is missing from the path (the line joins the positions that were seen).

    :param config: the game's parameters.
    """

    def __init__(self, config: GuideScoutConfig) -> None:
        self.config = config
        self._game: Any = None
        self._t = -1
        self._path: list[np.ndarray] = []
        self._sent: list[complex] = []
        self._recv: list[complex] = []

    def observe(self, game: Any, t: int, arrived: bool, title: str = "") -> Frame:
        """Record the state of row 0 of ``game`` at step ``t`` and return the frame to draw.

        :param game: a :class:`~effcomm.envs.game.GuideScoutGame` with one episode (row 0).
        :param t: steps taken in the episode.
        :param arrived: whether the episode ended by arriving.
        :param title: frame title.
        """
        obs = game.guide_observation()
        p = np.array([float(obs.px[0]), float(obs.py[0])])
        g = np.array([float(obs.gx[0]), float(obs.gy[0])])
        if game is not self._game or t < self._t:
            self._game, self._t = game, -1
            self._path = [np.asarray(self.config.start, dtype=np.float64)]
            self._sent, self._recv = [], []
        if t > self._t:
            if t > 0:
                mhat = complex(game.mhat[0])
                sent_now = getattr(game, "last_sent", None)  # P(m) as the channel received it
                sent = complex(sent_now[0]) if sent_now is not None else mhat
                self._sent.append(sent)
                self._recv.append(mhat)
                self._path.append(p)
            self._t = t
        return Frame(
            treasure=g,
            path=np.array(self._path),
            sent=np.array(self._sent, dtype=np.complex128),
            received=np.array(self._recv, dtype=np.complex128),
            t=t,
            arrived=arrived,
            title=title,
        )


def trace_frames(trace: Any, title: str = "") -> list[Frame]:
    """The frames ``t = 0 … T`` of a recorded episode (:class:`effcomm.rollout.Trace`).

    :param trace: the recorded episode.
    :param title: frame title.
    """
    path = np.vstack([np.asarray(trace.start, dtype=np.float64)[None, :], *trace.positions])
    sent = np.array(trace.messages, dtype=np.complex128)
    recv = np.array(trace.received, dtype=np.complex128)
    return [
        Frame(
            treasure=np.asarray(trace.treasure, dtype=np.float64),
            path=path[: t + 1],
            sent=sent[:t],
            received=recv[:t],
            t=t,
            arrived=bool(trace.arrived and t == trace.steps),
            title=title,
        )
        for t in range(trace.steps + 1)
    ]


def write_gif(
    frames: Sequence[np.ndarray], path: str | Path, fps: float = RENDER_FPS, hold_last: int = 4
) -> Path:
    """Write RGB frames as a looping animated GIF (Pillow), atomically.

    :param frames: ``(H, W, 3) uint8`` arrays, all the same shape.
    :param path: output file.
    :param fps: frames per second.
    :param hold_last: how many frame durations the last frame stays (the outcome is readable).
    """
    from PIL import Image

    if not frames:
        raise ValueError("no frames to write")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    octree = Image.Quantize.FASTOCTREE  # fast, and exact enough for flat plot colours
    images = [
        Image.fromarray(np.asarray(f, dtype=np.uint8)).quantize(colors=64, method=octree) for f in frames
    ]
    duration = max(int(round(1000.0 / fps)), 20)
    durations = [duration] * len(images)
    durations[-1] = duration * max(1, hold_last)

    def write(tmp: str) -> None:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)

    return atomic_write(path, write)


class GameRenderer:
    """``render()`` of the single-episode environments: an :class:`EpisodeRecorder` and a
    :class:`FrameRenderer` together.

    :param config: the game's parameters.
    :param size: frame size in pixels ``(width, height)``.
    """

    def __init__(self, config: GuideScoutConfig, size: tuple[int, int] = DEFAULT_SIZE) -> None:
        from effcomm.channel import make_channel

        channel = make_channel(config)
        if channel.bits:
            raise ValueError(f"rendering draws complex symbols; the {channel.describe()} channel sends bits")
        self.recorder = EpisodeRecorder(config)
        self.drawer = FrameRenderer(config, size=size)

    def render(self, game: Any, t: int, title: str = "") -> np.ndarray:
        """The frame of row 0 of ``game`` after ``t`` steps, ``(H, W, 3) uint8``.

        :param game: a one-episode :class:`~effcomm.envs.game.GuideScoutGame`.
        :param t: steps taken in the episode.
        :param title: frame title.
        """
        obs = game.guide_observation()
        dist = max(abs(float(obs.gx[0]) - float(obs.px[0])), abs(float(obs.gy[0]) - float(obs.py[0])))
        arrived = t > 0 and dist <= 0.5
        return self.drawer.draw(self.recorder.observe(game, t, arrived, title))

    def close(self) -> None:
        """Release the figure."""
        self.drawer.close()


def check_render_mode(render_mode: str | None, modes: Sequence[str]) -> str | None:
    """Validate a ``render_mode`` argument (one clear line on error).

    :param render_mode: the requested mode, or None (no rendering).
    :param modes: the supported modes.
    :raises ValueError: an unsupported mode.
    """
    if render_mode is not None and render_mode not in modes:
        raise ValueError(
            f"render_mode must be None or one of {', '.join(repr(m) for m in modes)}, got {render_mode!r}"
        )
    return render_mode
