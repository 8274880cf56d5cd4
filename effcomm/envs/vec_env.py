"""A fast SB3 ``VecEnv`` of the joint-action guide–scout environment, vectorized in numpy.

:class:`GuideScoutVecEnv` steps ``n_envs`` episodes at once with exactly the semantics, observation and
action spaces of :class:`~effcomm.envs.guide_scout.GuideScoutEnv` (a ``DummyVecEnv`` of Python envs is an
order of magnitude slower): action ``(Re m, Im m, a_x/k, a_y/k)`` clipped to ``[-1, 1]``, the message
projected onto the unit disk and sent over the channel with this step's noise ``ε`` (exposed as
``obs["noise"]``), the scout's step ``k·a`` clipped to ``[-k, k]²`` and its position to the world, the
reward of Eqs. (9)–(11), termination at ``‖g − p‖∞ ≤ 0.5`` and truncation at ``steps_max``.

Finished episodes are reset automatically (SB3 convention): ``infos[i]["terminal_observation"]`` holds the
last observation, ``infos[i]["TimeLimit.truncated"]`` marks truncation, ``infos[i]["episode"]`` carries the
Monitor-style return/length and ``infos[i]["is_success"]`` the arrival flag.

Episodes come from :mod:`effcomm.envs.streams`: the vector env plays episodes ``0, 1, 2, …`` of stream
``seed + stream_offset``, handing the next episode index to whichever sub-env resets next (in sub-env
order), so a run is reproducible from its seed. With ``n_envs=1`` and ``stream_offset=0`` it plays the same
episodes, step for step, as ``GuideScoutEnv`` after ``reset(seed=seed)``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from effcomm.channel import AWGNChannel, project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.game import shaping_reward
from effcomm.envs.guide_scout import GuideScoutEnv
from effcomm.envs.streams import BLOCK, block_generator, draw_treasures, episode_generator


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
        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        self.config = config if config is not None else GuideScoutConfig()
        self.render_mode = None
        space_env = GuideScoutEnv(self.config)
        super().__init__(n_envs, space_env.observation_space, space_env.action_space)
        c = self.config
        self.channel = AWGNChannel(c.snr_db)
        self.stream_offset = int(stream_offset)
        self._stream_seed = int(seed) + self.stream_offset
        self._world = np.array([c.height, c.width], dtype=np.float64)
        n = n_envs
        self.g = np.zeros((n, 2))
        self.p = np.zeros((n, 2))
        self.xi = np.zeros(n, dtype=bool)
        self.t = np.zeros(n, dtype=np.int64)
        self.eps = np.zeros((n, c.steps_max, 2))
        self.episode_index = np.zeros(n, dtype=np.int64)
        self.ep_return = np.zeros(n)
        self.ep_start = np.zeros(n)
        self.next_episode = 0
        self._block: tuple[int, np.ndarray] | None = None
        self._actions: np.ndarray | None = None

    # -- episodes -------------------------------------------------------------------------------
    def _episode(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """Treasure ``(2,)`` and noise normals ``(steps_max, 2)`` of episode ``index`` (as GuideScoutEnv)."""
        c = self.config
        block, j = divmod(index, BLOCK)
        if self._block is None or self._block[0] != block:
            self._block = (
                block,
                draw_treasures(block_generator(self._stream_seed, block), c.height, c.width),
            )
        eps = episode_generator(self._stream_seed, index).standard_normal((c.steps_max, 1, 2))
        return self._block[1][j], eps[:, 0]

    def _reset_envs(self, idx: np.ndarray) -> None:
        now = time.time()
        for i in idx:
            g, eps = self._episode(self.next_episode)
            self.episode_index[i] = self.next_episode
            self.next_episode += 1
            self.g[i] = g
            self.eps[i] = eps
        self.p[idx] = self.config.start
        self.t[idx] = 0
        self.ep_return[idx] = 0.0
        self.ep_start[idx] = now
        self.xi[idx] = self._context(idx)

    def _context(self, idx: np.ndarray | slice) -> np.ndarray:
        if not self.config.context:
            return np.zeros(self.g[idx].shape[0], dtype=bool)
        return np.max(np.abs(self.g[idx] - self.p[idx]), axis=1) <= self.config.k / 2.0

    def _obs(self) -> dict[str, np.ndarray]:
        n = self.num_envs
        t = np.minimum(self.t, self.config.steps_max - 1)
        guide = np.concatenate([self.p, self.g], axis=1).astype(np.float32)
        scout = np.concatenate([self.p, self.xi[:, None]], axis=1).astype(np.float32)
        noise = self.eps[np.arange(n), t].astype(np.float32)
        return {"guide": guide, "scout": scout, "noise": noise}

    # -- VecEnv API -----------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Restart the stream (at the seed given to :meth:`seed`, if any) and start ``n_envs`` episodes."""
        if self._seeds[0] is not None:
            self._stream_seed = int(self._seeds[0]) + self.stream_offset
            self.next_episode = 0
            self._block = None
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
        c = self.config
        n = self.num_envs
        action = np.asarray(self._actions, dtype=np.float64).reshape(n, 4)
        self._actions = None
        if np.isnan(action).any():
            raise ValueError("action contains NaN")
        action = np.clip(action, -1.0, 1.0)
        # The channel is applied for fidelity with GuideScoutEnv (m̂ is reported in info).
        m = project_unit_disk(action[:, 0] + 1j * action[:, 1])
        eps = self.eps[np.arange(n), self.t]
        mhat = m + self.channel.noise_std_per_axis * (eps[:, 0] + 1j * eps[:, 1])
        p_before = self.p
        p = p_before + np.clip(c.k * action[:, 2:4], -c.k, c.k)
        np.clip(p, 0.0, self._world, out=p)
        self.p = p
        self.t += 1
        u = self.g - p
        dist_inf = np.max(np.abs(u), axis=1)
        terminated = dist_inf <= 0.5
        truncated = ~terminated & (self.t >= c.steps_max)
        u_r = u if c.reward_distance == "after" else self.g - p_before
        reward = shaping_reward(u_r, c.steps_max, terminated)
        self.ep_return += reward
        self.xi = (dist_inf <= c.k / 2.0) if c.context else np.zeros(n, dtype=bool)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{"mhat": complex(mhat[i])} for i in range(n)]
        if done.any():
            obs = self._obs()
            now = time.time()
            idx = np.flatnonzero(done)
            for i in idx:
                infos[i]["terminal_observation"] = {key: value[i].copy() for key, value in obs.items()}
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
                infos[i]["is_success"] = bool(terminated[i])
                infos[i]["episode"] = {
                    "r": float(self.ep_return[i]),
                    "l": int(self.t[i]),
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
