"""Gymnasium face of the guide–scout game with the *joint* guide+scout action (for SB3 training).

Observation (a ``Dict``; positions in world units):

* ``"guide"`` — o₁ = (p_x, p_y, g_x, g_y), what the guide sees (the critic's full state, too);
* ``"scout"`` — the scout's environmental observation (p_x, p_y, ξ); it never contains g;
* ``"noise"`` — z = (σ_z/√2)·ε, *this* step's channel noise (Re, Im), already scaled by the
  environment's SNR. The environment owns the channel, σ_z included: it exposes the realisation so that
  a policy's differentiable channel layer (:class:`effcomm.torch_channel.ChannelLayer`) computes
  m̂ = P(m) + z with exactly the noise the environment then applies, and it recomputes m̂ itself from
  the submitted message. A policy therefore holds no σ_z and is right at any SNR.
* ``"h"`` — only on a fading channel (``channel="rayleigh"``): h, *this* step's fading gain (Re, Im),
  the rest of the step's realisation (h, z), exposed for the same reason as ``"noise"`` (the
  differentiable layer computes m̂ = h·P(m) + z). It is the channel's, not the scout's: the scout may
  read it only where the channel gives the receiver CSI (``csi=True``, ``Channel.csi``); without CSI it
  is there for the channel layer alone. An AWGN env's observation has no ``"h"`` (unchanged).
* ``"snr_db"`` — only with ``observe_snr=True``: the episode's SNR in dB, ``(1,)`` in
  ``[−60, 60]`` (the same bounds at every SNR, so one checkpoint's space fits every env); with
  ``snr_db_range`` it is drawn per episode (:func:`effcomm.envs.streams.episode_snr_db`).

On a binary channel (``channel="bsc"`` / ``"bec"``) ``"noise"`` is replaced by the step's mask,
``"flips"`` / ``"erasures"`` ``(bits,)`` of 0/1, and the action by ``Box(-1, 1, (bits + 2,))``: the
``bits`` reals whose signs are sent, then (a_x/k, a_y/k); ``info["mhat"]`` is then the ``(bits,)`` received
values (:mod:`effcomm.channel`).

Action: ``Box(-1, 1, (4,))`` = (Re m, Im m, a_x/k, a_y/k). Out-of-box actions are clipped (Gymnasium
convention); the message is then projected onto the unit disk, so |m|² ≤ 1 always holds; the scout's
step is ``k·a``. ``info`` carries the m̂ the environment applied, ξ, and ``is_success``.

After ``reset(seed=s)`` the env plays episodes 0, 1, 2, … of seed ``s``: the same treasures as the
evaluator's episodes, and per-episode noise (see :mod:`effcomm.envs.streams`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from effcomm.channel import FADING_STD, SNR_DB_MAX, SNR_DB_MIN, Channel, make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.envs.streams import (
    EpisodeNoise,
    episode_fading_normals,
    episode_normals,
    episode_snr_db,
    episode_treasure,
)


def observation_space(config: GuideScoutConfig) -> spaces.Dict:
    """The joint-action faces' observation space (see the module docstring).

    :param config: the game; ``observe_snr`` adds the ``"snr_db"`` entry.
    """
    h, w = float(config.height), float(config.width)
    entries: dict[str, spaces.Space] = {
        "guide": spaces.Box(
            low=np.zeros(4, dtype=np.float32),
            high=np.array([h, w, h, w], dtype=np.float32),
            dtype=np.float32,
        ),
        "scout": spaces.Box(
            low=np.zeros(3, dtype=np.float32),
            high=np.array([h, w, 1.0], dtype=np.float32),
            dtype=np.float32,
        ),
    }
    channel = make_channel(config)
    if channel.bits:  # the binary channels' mask (1: flipped / erased)
        entries[channel.realisation_key] = spaces.Box(0.0, 1.0, shape=(channel.bits,), dtype=np.float32)
    else:
        entries["noise"] = spaces.Box(low=-np.inf, high=np.inf, shape=(2,), dtype=np.float32)
    if channel.fading is not None:
        entries["h"] = spaces.Box(low=-np.inf, high=np.inf, shape=(2,), dtype=np.float32)
    if config.observe_snr:
        entries["snr_db"] = spaces.Box(low=SNR_DB_MIN, high=SNR_DB_MAX, shape=(1,), dtype=np.float32)
    return spaces.Dict(entries)


def action_space(config: GuideScoutConfig) -> spaces.Box:
    """The joint action: (Re m, Im m, a_x/k, a_y/k), or a binary channel's ``bits`` reals (their signs are
    sent) and then (a_x/k, a_y/k). :param config: the game."""
    bits = make_channel(config).bits
    return spaces.Box(low=-1.0, high=1.0, shape=((bits or 2) + 2,), dtype=np.float32)


def observed_realisation(channel: Channel, eps: np.ndarray, std: Any) -> np.ndarray:
    """The observation's main realisation entry from the next step's normals ``(n, width)``: z = std·ε
    (Re, Im) for a complex channel, the binary channels' mask as 0/1. :param channel: the channel.
    :param eps: the normals. :param std: σ_z/√2, a number or ``(n, 1)``."""
    if channel.bits:
        return channel.realisation(eps, None).mask.astype(np.float32)
    return (std * eps).astype(np.float32)


def row_snr_db(game: GuideScoutGame) -> np.ndarray:
    """Every row's SNR in dB ``(n,)`` (the config's for a fixed SNR). :param game: the game."""
    if game.snr_db is not None:
        return game.snr_db
    return np.full(game.n_running, game.config.snr_db)


class GuideScoutEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Joint-action guide–scout environment (paper Sec. III). Keyword arguments are those of
    :class:`~effcomm.envs.config.GuideScoutConfig` (``height``, ``width``, ``k``, ``steps_max``,
    ``snr_db``, ``reward_distance``, ``context``, ``snr_db_range``, ``observe_snr``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self, config: GuideScoutConfig | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        super().__init__()
        from effcomm.render import check_render_mode

        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self._renderer: Any = None
        if config is None:
            config = GuideScoutConfig(**kwargs)
        elif kwargs:
            config = config.replace(**kwargs)
        self.config = config
        self.observation_space = observation_space(config)  # type: ignore[assignment]
        self.action_space = action_space(config)
        self._channel = make_channel(config)
        self._game: GuideScoutGame | None = None
        self._stream_seed = 0
        self._episode = 0
        self._noise: EpisodeNoise | None = None
        self._fading: EpisodeNoise | None = None
        self._fading_kind = make_channel(config).fading

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Start the next episode; ``seed`` selects the episode stream and restarts it at episode 0;
        ``options={"episode": i}`` jumps to episode ``i`` of the current stream."""
        super().reset(seed=seed)
        if seed is not None:
            self._stream_seed = int(seed)
            self._episode = 0
        if options and "episode" in options:
            self._episode = int(options["episode"])
        c = self.config
        g = episode_treasure(self._stream_seed, self._episode, c.height, c.width)
        width = self._channel.normals_per_step
        self._noise = EpisodeNoise(1, c.steps_max, width)
        normals = episode_normals(self._stream_seed, self._episode, c.steps_max, width)
        self._noise.load(np.array([0]), normals[None])
        snr = None
        if c.snr_db_range is not None:
            snr = np.array([episode_snr_db(self._stream_seed, self._episode, c.snr_db_range)])
        if self._fading_kind is not None:
            self._fading = EpisodeNoise(1, c.steps_max)
            normals = episode_fading_normals(self._stream_seed, self._episode, c.steps_max, self._fading_kind)
            self._fading.load(np.array([0]), normals[None])
        self._episode += 1
        self._game = GuideScoutGame(c, g[None, :], self._noise, snr_db=snr, fading=self._fading)
        return self._observation(), {"episode": self._episode - 1}

    def _observation(self) -> dict[str, np.ndarray]:
        game, noise = self._game, self._noise
        assert game is not None and noise is not None
        px, py, gx, gy = game.px[0], game.py[0], game.gx[0], game.gy[0]
        sd = game.noise_std if game.snr_db is None else game.noise_std[0]  # type: ignore[index]
        obs = {
            "guide": np.array([px, py, gx, gy], dtype=np.float32),
            "scout": np.array([px, py, float(game.xi[0])], dtype=np.float32),
        }
        obs[self._channel.realisation_key] = observed_realisation(self._channel, noise.peek()[0:1], sd)[0]
        if self._fading is not None:
            obs["h"] = (FADING_STD * self._fading.peek()[0]).astype(np.float32)
        if self.config.observe_snr:
            obs["snr_db"] = row_snr_db(game)[0:1].astype(np.float32)
        return obs

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply the joint action (Re m, Im m, a_x/k, a_y/k); see the module docstring."""
        if self._game is None or self._game.t >= self.config.steps_max or self._game.just_finished.any():
            raise RuntimeError("the episode is over (or was never started): call reset() before step()")
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        size = int(np.prod(self.action_space.shape or (4,)))
        if action.shape != (size,):
            raise ValueError(f"action must have {size} entries, got shape {np.shape(action)}")
        if np.isnan(action).any():
            raise ValueError("action contains NaN")
        action = np.clip(action, -1.0, 1.0)
        game = self._game
        if self._channel.bits:
            mhat = game.transmit(action[None, : size - 2])
        else:
            mhat = game.transmit(np.array([action[0] + 1j * action[1]]))
        result = game.move(self.config.k * action[None, size - 2 :])
        obs = self._observation()
        terminated = bool(result.terminated[0])
        truncated = bool(result.truncated[0])
        assert result.reward is not None
        received = mhat[0].copy() if self._channel.bits else complex(mhat[0])
        info = {"mhat": received, "xi": bool(game.xi[0]), "is_success": terminated}
        return obs, float(result.reward[0]), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """The current frame as an ``(H, W, 3) uint8`` array (``render_mode="rgb_array"``): the world with
        the scout's path, the treasure and the ξ window, and this step's message on the complex plane
        (:mod:`effcomm.render`). The path is made of the states seen at earlier ``render()`` calls, so call
        it after ``reset()`` and each ``step()`` (``RecordVideo`` does). ``"human"`` is not offered: it
        would have to draw from inside ``step()``. Without a render mode it warns and returns None."""
        if self.render_mode is None:
            gym.logger.warn("render() needs a render mode: make the env with render_mode='rgb_array'")
            return None
        if self._game is None:
            raise RuntimeError("call reset() before render()")
        config = self.config
        if self._game.snr_db is not None:  # drawn per episode: draw this episode's channel
            config = config.replace(snr_db=float(self._game.snr_db[0]), snr_db_range=None)
        if self._renderer is None or self._renderer.recorder.config != config:
            from effcomm.render import GameRenderer

            if self._renderer is not None:
                self._renderer.close()
            self._renderer = GameRenderer(config)
        return self._renderer.render(self._game, int(self._game.t), title=f"episode {self._episode - 1}")
