"""PettingZoo face of the guide–scout game: an AEC env whose agents ``guide`` and ``scout`` act in turn.

Each step ``t`` of the MA-POMDP (paper Sec. III) is two turns, the guide's and then the scout's:

* **guide** observes o₁ = ``(p_x, p_y, g_x, g_y)`` (positions in world units) and acts with
  ``Box(-1, 1, (2,))`` = ``(Re m, Im m)``; the game projects m onto the unit disk (|m|² ≤ 1 always
  holds) and applies the channel, m̂ = P(m) + z, with the noise it owns.
* **scout** observes o₂ = ``(Re m̂, Im m̂, p_x, p_y, ξ)``: this step's received symbol, its own position
  p⁽ᵗ⁻¹⁾ and the context bit ξ⁽ᵗ⁻¹⁾ (always 0 with ``context=False``). It never observes g. It acts with
  ``Box(-1, 1, (2,))`` in units of k: the move is ``k·a`` (like the Gymnasium face's ``a/k``), then the
  scout's position is clipped to the world.
* On a Rayleigh channel with receiver CSI (``channel="rayleigh"``, ``csi=True``) the scout also observes
  this step's gain: o₂ = ``(Re m̂, Im m̂, p_x, p_y, ξ, Re h, Im h)``; without CSI, and on AWGN, o₂ is
  as above. The global state :meth:`raw_env.state` then ends with ``(Re h, Im h)`` on any fading channel.
* On a binary channel (``channel="bsc"`` or ``"bec"``, ``bits`` uses a step) the guide acts with
  ``Box(-1, 1, (bits,))`` (the signs are sent) and the scout observes its ``bits`` received values in
  {−1, 0, +1} in place of (Re m̂, Im m̂); the state likewise.

Out-of-box actions are clipped to the box; NaN is refused (``ValueError``). Both agents get the shared
reward of Eqs. (9)–(11) (the game's :func:`~effcomm.envs.rules.shaping_reward`) at the scout's turn,
when the step ends; the guide's turn gives 0. The episode terminates when the scout arrives
(‖g − p‖∞ ≤ 0.5) and is truncated after ``steps_max`` steps; both agents then take one last ``None``
action each (PettingZoo's dead step) and leave ``agents``.

Observations are ``float64``: the scout's position is continuous, and a scheme that reasons on the
integer grid (the heuristics) then sees exactly what the batched game gives it, so a guide/scout pair
played here gives bit-for-bit the outcomes of the batched game on the same treasure and noise
(``tests/test_aec.py``). Learning code may cast them to ``float32``.

Episodes: after ``reset(seed=s)`` the env plays episodes 0, 1, 2, … of seed ``s`` (``reset()`` goes on
to the next one, ``options={"episode": i}`` jumps to episode ``i``): the evaluator's treasures and the
per-episode noise of the single-episode Gymnasium face :class:`~effcomm.envs.GuideScoutEnv`, so it plays
exactly the Gymnasium face's episodes; the batched evaluator draws its noise per block of episodes
(:mod:`effcomm.envs.streams`), so it agrees with ``effcomm eval`` statistically, not episode by episode.

Why not a ``ParallelEnv``: the scout's observation at step t contains m̂⁽ᵗ⁾, the channel output of the
guide's message of the *same* step, so the two agents cannot act simultaneously on observations made
before the step. See ``docs/environment.md``.

Use ``env(**config)`` (wrapped in PettingZoo's order-enforcing wrapper) or ``raw_env(**config)``; keyword
arguments are those of :class:`~effcomm.envs.config.GuideScoutConfig` plus ``render_mode``
(``"rgb_array"`` or ``"human"``, :mod:`effcomm.render`). PettingZoo is an optional dependency (the
``marl`` extra).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv
from pettingzoo.utils import wrappers

from effcomm.channel import make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.envs.streams import ArrayNoise, episode_fading_normals, episode_generator, episode_treasure

GUIDE = "guide"
SCOUT = "scout"
AGENTS = (GUIDE, SCOUT)
#: ``render()`` frames per second (``metadata["render_fps"]``); the same as :data:`effcomm.render.RENDER_FPS`.
RENDER_FPS = 4


def env(**kwargs: Any) -> AECEnv[str, np.ndarray, np.ndarray]:
    """The AEC env wrapped in PettingZoo's ``OrderEnforcingWrapper`` (the usual ``env()`` constructor).

    :param kwargs: :class:`~effcomm.envs.config.GuideScoutConfig` fields, ``config=``, ``render_mode=``.
    """
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))


class raw_env(AECEnv[str, np.ndarray, np.ndarray]):  # noqa: N801  (PettingZoo's naming convention)
    """The guide–scout AEC env (see the module docstring).

    :param config: game parameters (or give them as keyword arguments).
    :param render_mode: None, ``"rgb_array"`` (``render()`` returns the frame) or ``"human"`` (a matplotlib
        window, redrawn after ``reset()`` and every scout turn; needs an interactive matplotlib backend).
    :param kwargs: :class:`~effcomm.envs.config.GuideScoutConfig` fields.
    """

    metadata: dict[str, Any] = {
        "render_modes": ["rgb_array", "human"],
        "name": "guide_scout_v0",
        "is_parallelizable": False,
        "render_fps": RENDER_FPS,
    }

    def __init__(
        self, config: GuideScoutConfig | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        from effcomm.render import check_render_mode

        super().__init__()
        if config is None:
            config = GuideScoutConfig(**kwargs)
        elif kwargs:
            config = config.replace(**kwargs)
        self.config = config
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        h, w = float(config.height), float(config.width)
        inf = np.inf
        channel = make_channel(config)
        self._fading_kind = channel.fading
        #: The scout observes the fading gain (receiver CSI).
        self.scout_csi = channel.csi and channel.fading is not None
        self._bits = channel.bits
        gain_lo, gain_hi = [-inf, -inf], [inf, inf]
        # m̂: (Re, Im) of a complex channel, or a binary channel's bits values in {−1, 0, +1}.
        mhat_lo, mhat_hi = (
            ([-1.0] * self._bits, [1.0] * self._bits) if self._bits else ([-inf, -inf], [inf, inf])
        )
        scout_lo = [*mhat_lo, 0.0, 0.0, 0.0] + (gain_lo if self.scout_csi else [])
        scout_hi = [*mhat_hi, h, w, 1.0] + (gain_hi if self.scout_csi else [])
        self.possible_agents = list(AGENTS)
        self.observation_spaces = {
            GUIDE: spaces.Box(low=np.zeros(4), high=np.array([h, w, h, w]), dtype=np.float64),
            SCOUT: spaces.Box(low=np.array(scout_lo), high=np.array(scout_hi), dtype=np.float64),
        }
        sizes = {GUIDE: self._bits or 2, SCOUT: 2}
        self.action_spaces = {
            a: spaces.Box(low=-1.0, high=1.0, shape=(sizes[a],), dtype=np.float32) for a in AGENTS
        }
        #: The global state of :meth:`state`: ``(p_x, p_y, g_x, g_y, Re m̂, Im m̂, ξ)``.
        fading = self._fading_kind is not None
        self.state_space = spaces.Box(
            low=np.array([0.0, 0.0, 0.0, 0.0, *mhat_lo, 0.0] + (gain_lo if fading else [])),
            high=np.array([h, w, h, w, *mhat_hi, 1.0] + (gain_hi if fading else [])),
            dtype=np.float64,
        )
        self.agents: list[str] = []
        self._game: GuideScoutGame | None = None
        self._stream_seed = 0
        self._next_episode = 0
        #: Index of the episode being played (in the stream of the last seed), -1 before the first reset.
        self.episode = -1
        self._t = 0
        self._renderer: Any = None
        self._window: Any = None
        #: ``(steps, arrived)`` once the episode has ended, else None.
        self.outcome: tuple[int, bool] | None = None

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """The observation space of ``agent`` (the same object every call). :param agent: agent name."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space[Any]:
        """The action space of ``agent`` (the same object every call). :param agent: agent name."""
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> None:
        """Start the next episode; ``seed`` selects the episode stream and restarts it at episode 0;
        ``options={"episode": i}`` jumps to episode ``i`` of the current stream.

        :param seed: stream seed (a non-negative integer), or None to go on.
        :param options: ``{"episode": i}``; other keys are ignored.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            self._stream_seed = int(seed)
            self._next_episode = 0
        if options and "episode" in options:
            episode = options["episode"]
            if isinstance(episode, bool) or not isinstance(episode, int | np.integer) or episode < 0:
                raise ValueError(f"options['episode'] must be a non-negative integer, got {episode!r}")
            self._next_episode = int(episode)
        c = self.config
        self.episode = self._next_episode
        self._next_episode += 1
        g = episode_treasure(self._stream_seed, self.episode, c.height, c.width)
        # The Gymnasium face's per-episode noise (effcomm.envs.streams): the same episodes as GuideScoutEnv.
        width = self._bits or 2
        eps = episode_generator(self._stream_seed, self.episode).standard_normal((c.steps_max, 1, width))
        fading = None
        if self._fading_kind is not None:
            normals = episode_fading_normals(self._stream_seed, self.episode, c.steps_max, self._fading_kind)
            fading = ArrayNoise(normals[:, None, :])
        self._game = GuideScoutGame(c, g[None, :], ArrayNoise(eps), compute_reward=True, fading=fading)
        self._t = 0
        self.outcome = None
        self.agents = list(AGENTS)
        self.rewards = {a: 0.0 for a in AGENTS}
        self._cumulative_rewards = {a: 0.0 for a in AGENTS}
        self.terminations = {a: False for a in AGENTS}
        self.truncations = {a: False for a in AGENTS}
        self.infos: dict[str, dict[str, Any]] = {a: {} for a in AGENTS}
        self.agent_selection = GUIDE
        if self.render_mode == "human":
            self.render()

    def observe(self, agent: str) -> np.ndarray:
        """``agent``'s current observation: o₁ for the guide, o₂ for the scout (module docstring). Between
        the scout's move and the guide's next message the scout's entry shows the last m̂ with the new
        position and ξ.

        :param agent: ``"guide"`` or ``"scout"``.
        """
        game = self._require_game()
        o1 = game.guide_observation()
        if agent == GUIDE:
            return np.array([o1.px[0], o1.py[0], o1.gx[0], o1.gy[0]], dtype=np.float64)
        if agent == SCOUT:
            values = [*self._received(game), o1.px[0], o1.py[0], float(game.xi[0])]
            if self.scout_csi:
                gain = self._gain(game)
                values += [gain.real, gain.imag]
            return np.array(values, dtype=np.float64)
        raise ValueError(f"unknown agent {agent!r}; the agents are {', '.join(AGENTS)}")

    def state(self) -> np.ndarray:
        """The global state ``(p_x, p_y, g_x, g_y, Re m̂, Im m̂, ξ)`` (for centralized critics)."""
        game = self._require_game()
        o1 = game.guide_observation()
        values = [o1.px[0], o1.py[0], o1.gx[0], o1.gy[0], *self._received(game), float(game.xi[0])]
        if self._fading_kind is not None:
            gain = self._gain(game)
            values += [gain.real, gain.imag]
        return np.array(values, dtype=np.float64)

    def _received(self, game: GuideScoutGame) -> list[float]:
        """m̂ of row 0 as observation entries: (Re, Im), or a binary channel's bits values."""
        if self._bits:
            return [float(v) for v in game.mhat[0]]
        mhat = complex(game.mhat[0])
        return [mhat.real, mhat.imag]

    @staticmethod
    def _gain(game: GuideScoutGame) -> complex:
        """The last step's fading gain h (0 before the first message, like m̂)."""
        r = game.last_realisation
        return 0j if r is None or r.h is None else complex(r.h[0])

    def step(self, action: Any) -> None:
        """Apply the action of :attr:`agent_selection` (the guide's message or the scout's move) and hand
        the turn to the other agent; a finished agent's action must be None.

        :param action: ``(2,)`` array in ``[-1, 1]`` (clipped), or None for a finished agent.
        """
        agent = self.agent_selection
        if not self.agents:
            raise RuntimeError("the episode is over: call reset() before step()")
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        size = int(self.action_spaces[agent].shape[0])
        if action is None:
            raise ValueError(f"{agent} is still playing: its action must be a ({size},) array, got None")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (size,):
            raise ValueError(f"{agent}'s action must have {size} entries, got shape {np.shape(action)}")
        if np.isnan(a).any():
            raise ValueError(f"{agent}'s action contains NaN")
        a = np.clip(a, -1.0, 1.0)
        game = self._require_game()
        self._cumulative_rewards[agent] = 0.0
        if agent == GUIDE:
            game.transmit(a[None, :] if self._bits else np.array([a[0] + 1j * a[1]]))
            self._clear_rewards()
            self.agent_selection = SCOUT
        else:
            result = game.move(self.config.k * a[None, :])
            self._t += 1
            assert result.reward is not None
            reward = float(result.reward[0])
            terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
            self.rewards = {a_: reward for a_ in self.agents}
            if terminated or truncated:
                self.terminations = {a_: terminated for a_ in self.agents}
                self.truncations = {a_: truncated for a_ in self.agents}
                self.infos = {a_: {"is_success": terminated, "steps": self._t} for a_ in self.agents}
                self.outcome = (self._t, terminated)
            self.agent_selection = GUIDE
            if self.render_mode == "human":
                self.render()
        self._accumulate_rewards()

    def render(self) -> np.ndarray | None:
        """The current frame ``(H, W, 3) uint8`` (``render_mode="rgb_array"``; :mod:`effcomm.render`):
        the world with the scout's path, the treasure and the ξ window, and this step's message. The path
        is made of the states seen at earlier calls: render after every scout turn to have all of it
        (``"human"`` does, and shows the frame in a matplotlib window instead of returning it)."""
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() needs a render mode: make the env with render_mode='rgb_array'")
            return None
        game = self._require_game()
        if self._renderer is None:
            from effcomm.render import GameRenderer

            self._renderer = GameRenderer(self.config)
        frame = self._renderer.render(game, self._t, title=f"episode {self.episode}")
        if self.render_mode == "human":
            self._show(frame)
            return None
        return frame

    def _show(self, frame: np.ndarray) -> None:
        import matplotlib.pyplot as plt

        if self._window is None or not plt.fignum_exists(self._window[0].number):
            fig = plt.figure(figsize=(frame.shape[1] / 80, frame.shape[0] / 80), dpi=80)
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        else:
            self._window[1].set_data(frame)
        plt.pause(1.0 / self.metadata["render_fps"])

    def close(self) -> None:
        """Release the renderer's figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None

    def _require_game(self) -> GuideScoutGame:
        if self._game is None:
            raise RuntimeError("call reset() first")
        return self._game
