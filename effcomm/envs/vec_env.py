"""A fast SB3 ``VecEnv`` of the joint-action guide–scout environment: a thin adapter over the game.

:class:`GuideScoutVecEnv` steps ``n_envs`` episodes at once through one
:class:`~effcomm.envs.game.GuideScoutGame` whose rows are the sub-envs (a ``DummyVecEnv`` of Python
envs is an order of magnitude slower). The rules are the game's (:mod:`effcomm.envs.rules`); this module
only translates: the joint action ``(Re m, Im m, a_x/k, a_y/k)`` is clipped to ``[-1, 1]`` (Gymnasium
convention), the message goes to :meth:`~effcomm.envs.game.GuideScoutGame.transmit` (which projects it
onto the unit disk and adds this step's noise), the step ``k·a`` to
:meth:`~effcomm.envs.game.GuideScoutGame.move`; observations, rewards and ``info`` are those of
:class:`~effcomm.envs.guide_scout.GuideScoutEnv` (``obs["noise"]`` is this step's scaled noise z).

Finished episodes are restarted in place (SB3 convention): ``infos[i]["terminal_observation"]`` holds the
last observation, ``infos[i]["TimeLimit.truncated"]`` marks truncation, ``infos[i]["episode"]`` carries the
Monitor-style return/length, besides GuideScoutEnv's keys ``mhat``, ``xi`` and ``is_success``.

Episodes come from :mod:`effcomm.envs.streams`: the vector env plays episodes ``0, 1, 2, …`` of stream
``seed + stream_offset``, handing the next episode index to whichever sub-env resets next (in sub-env
order), so a run is reproducible from its seed; :meth:`GuideScoutVecEnv.start_at` continues a stream
(a resumed training run). With ``n_envs=1`` and ``stream_offset=0`` it plays the same episodes, step for
step, as ``GuideScoutEnv`` after ``reset(seed=seed)``. With ``snr_db_range`` each episode's SNR is that
episode's (:func:`~effcomm.envs.streams.draw_snr_db`, per block like the treasures), the same as in
``GuideScoutEnv`` and the evaluator; ``observe_snr`` adds ``obs["snr_db"]``. On a fading channel
``obs["h"]`` is this step's gain (GuideScoutEnv's), from the episode's own fading stream (block fading:
the evaluator's gain of that episode). On a binary channel the action has ``bits + 2`` entries and the
observation carries the step's mask (``"flips"`` / ``"erasures"``) in place of ``"noise"``, as in
``GuideScoutEnv``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from effcomm.channel import FADING_STD, make_channel
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import GuideScoutGame
from effcomm.envs.guide_scout import GuideScoutEnv, observed_realisation, row_snr_db
from effcomm.envs.streams import (
    BLOCK,
    EpisodeNoise,
    block_generator,
    draw_snr_db,
    draw_treasures,
    episode_fading_normals,
    episode_normals,
    fading_generator,
    snr_generator,
)


def config_for_env_id(env_id: str, **overrides: Any) -> GuideScoutConfig:
    """The :class:`GuideScoutConfig` of a registered env id, with some fields overridden.

    :param env_id: a key of :data:`effcomm.envs.ENV_IDS` (e.g. ``"effcomm/GuideScout-v0"``).
    :param overrides: config fields to change (``None`` values are ignored).
    :raises ValueError: unknown env id or invalid field.
    """
    from effcomm.envs import ENV_IDS

    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of {', '.join(sorted(ENV_IDS))}")
    kwargs = dict(ENV_IDS[env_id])
    kwargs.update({k: v for k, v in overrides.items() if v is not None})
    return GuideScoutConfig(**kwargs)


class GuideScoutVecEnv(VecEnv):
    """``n_envs`` joint-action guide–scout episodes stepped together, with auto-reset.

    :param config: world/channel parameters (or ``None`` for the paper's defaults).
    :param n_envs: number of parallel episodes.
    :param seed: seed of the episode stream (changed by :meth:`seed`, applied at the next reset).
    :param stream_offset: added to every seed to pick the stream (training uses an offset so that its
        episodes differ from the evaluation episodes of the same seed).
    """

    def __init__(
        self, config: GuideScoutConfig | None = None, n_envs: int = 32, seed: int = 0, stream_offset: int = 0
    ) -> None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, int | np.integer) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        self.config = config if config is not None else GuideScoutConfig()
        self.render_mode = None
        space_env = GuideScoutEnv(self.config)
        super().__init__(int(n_envs), space_env.observation_space, space_env.action_space)
        c = self.config
        n = self.num_envs
        self.stream_offset = int(stream_offset)
        self._stream_seed = int(seed) + self.stream_offset
        self._channel = make_channel(c)
        self.noise = EpisodeNoise(n, c.steps_max, self._channel.normals_per_step)
        snr = None if c.snr_db_range is None else np.full(n, c.snr_db_range[0])  # replaced at reset
        self._fading_kind = make_channel(c).fading
        self.fading = None if self._fading_kind is None else EpisodeNoise(n, c.steps_max)
        self._fading_block: tuple[int, np.ndarray] | None = None
        self.game = GuideScoutGame(
            c,
            np.zeros((n, 2), dtype=np.int64),
            self.noise,
            compute_reward=True,
            snr_db=snr,
            fading=self.fading,
        )
        self.episode_index = np.zeros(n, dtype=np.int64)
        self.ep_return = np.zeros(n)
        self.ep_start = np.zeros(n)
        self.next_episode = 0
        self._block: tuple[int, np.ndarray] | None = None
        self._snr_block: tuple[int, np.ndarray] | None = None
        self._actions: np.ndarray | None = None
        self._resume_at: int | None = None

    # -- episodes -------------------------------------------------------------------------------
    def _treasure(self, index: int) -> np.ndarray:
        """Episode ``index``'s treasure ``(2,)`` (the evaluator's and GuideScoutEnv's)."""
        c = self.config
        block, j = divmod(index, BLOCK)
        if self._block is None or self._block[0] != block:
            self._block = (
                block,
                draw_treasures(block_generator(self._stream_seed, block), c.height, c.width),
            )
        return self._block[1][j]

    def _snr_db(self, index: int) -> float:
        """Episode ``index``'s SNR (dB) with ``snr_db_range`` (the evaluator's and GuideScoutEnv's)."""
        rng = self.config.snr_db_range
        assert rng is not None
        block, j = divmod(index, BLOCK)
        if self._snr_block is None or self._snr_block[0] != block:
            self._snr_block = (block, draw_snr_db(snr_generator(self._stream_seed, block), rng))
        return float(self._snr_block[1][j])

    def _fading_normals(self, index: int) -> np.ndarray:
        """Episode ``index``'s ``(steps_max, 2)`` gain normals (GuideScoutEnv's; with block fading the
        evaluator's)."""
        steps = self.config.steps_max
        if self._fading_kind != "block":
            return episode_fading_normals(self._stream_seed, index, steps, "fast")
        block, j = divmod(index, BLOCK)
        if self._fading_block is None or self._fading_block[0] != block:
            self._fading_block = (
                block,
                fading_generator(self._stream_seed, block).standard_normal((BLOCK, 2)),
            )
        return np.repeat(self._fading_block[1][j : j + 1], steps, axis=0)

    def _reset_envs(self, idx: np.ndarray) -> None:
        c = self.config
        first = self.next_episode
        episodes = np.arange(first, first + idx.shape[0])
        self.next_episode += idx.shape[0]
        self.episode_index[idx] = episodes
        g = np.stack([self._treasure(int(e)) for e in episodes])
        width = self._channel.normals_per_step
        self.noise.load(
            idx, np.stack([episode_normals(self._stream_seed, int(e), c.steps_max, width) for e in episodes])
        )
        if self.fading is not None:
            self.fading.load(idx, np.stack([self._fading_normals(int(e)) for e in episodes]))
        snr = None
        if c.snr_db_range is not None:
            snr = np.array([self._snr_db(int(e)) for e in episodes])
        self.game.restart(idx, g, snr_db=snr)
        self.ep_return[idx] = 0.0
        self.ep_start[idx] = time.time()

    def start_at(self, episode: int) -> None:
        """Continue the stream at ``episode`` from the next :meth:`reset` on (a resumed training run).

        :param episode: the next episode index to hand out.
        """
        self._resume_at = int(episode)

    def _obs(self) -> dict[str, np.ndarray]:
        game = self.game
        guide = np.stack([game.px, game.py, game.gx, game.gy], axis=1).astype(np.float32)
        scout = np.stack([game.px, game.py, game.xi.astype(np.float64)], axis=1).astype(np.float32)
        sd = game.noise_std if game.snr_db is None else game.noise_std[:, None]  # type: ignore[index]
        obs = {"guide": guide, "scout": scout}
        obs[self._channel.realisation_key] = observed_realisation(self._channel, self.noise.peek(), sd)
        if self.fading is not None:
            obs["h"] = (FADING_STD * self.fading.peek()).astype(np.float32)
        if self.config.observe_snr:
            obs["snr_db"] = row_snr_db(game).astype(np.float32)[:, None]
        return obs

    # -- VecEnv API -----------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Restart the stream (at the seed given to :meth:`seed`, if any, or where :meth:`start_at`
        says) and start ``n_envs`` episodes."""
        if self._seeds[0] is not None:
            self._stream_seed = int(self._seeds[0]) + self.stream_offset
            self.next_episode = 0
            self._block = None
            self._snr_block = None
            self._fading_block = None
        if self._resume_at is not None:
            self.next_episode = self._resume_at
            self._resume_at = None
        self._reset_seeds()
        self._reset_options()
        self._reset_envs(np.arange(self.num_envs))
        self.reset_infos = [{"episode_index": int(e)} for e in self.episode_index]
        return self._obs()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Select the episode stream ``seed + stream_offset`` (applied at the next :meth:`reset`)."""
        if seed is None:
            seed = int(np.random.default_rng().integers(0, np.iinfo(np.uint32).max))
        self._seeds = [int(seed)] + [None] * (self.num_envs - 1)
        return [int(seed)] * self.num_envs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async() first"
        n, k = self.num_envs, self.config.k
        size = int(np.prod(self.action_space.shape or (4,)))
        action = np.asarray(self._actions, dtype=np.float64).reshape(n, size)
        self._actions = None
        if np.isnan(action).any():
            raise ValueError("action contains NaN")
        action = np.clip(action, -1.0, 1.0)
        game = self.game
        if self._channel.bits:
            mhat = game.transmit(action[:, : size - 2])
        else:
            mhat = game.transmit(action[:, 0] + 1j * action[:, 1])
        result = game.move((k * action[:, size - 2], k * action[:, size - 1]))
        assert result.reward is not None
        reward = result.reward
        self.ep_return += reward
        done = result.done
        infos: list[dict[str, Any]] = [
            {
                "mhat": mhat[i].copy() if self._channel.bits else complex(mhat[i]),
                "xi": bool(game.xi[i]),
                "is_success": bool(result.terminated[i]),
            }
            for i in range(n)
        ]
        if done.any():
            obs = self._obs()
            now = time.time()
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i]["terminal_observation"] = {key: value[i].copy() for key, value in obs.items()}
                infos[i]["TimeLimit.truncated"] = bool(result.truncated[i])
                infos[i]["episode"] = {
                    "r": float(self.ep_return[i]),
                    "l": int(game.steps[i]),
                    "t": round(now - self.ep_start[i], 6),
                }
            self._reset_envs(idx)
        return self._obs(), reward.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list:
        raise NotImplementedError("GuideScoutVecEnv has no per-env methods")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
