"""The decentralized, turn-taking face of the guide–scout game on which RecurrentPPO trains.

:class:`TurnTakingVecEnv` is an SB3 ``VecEnv`` of ``n_envs`` games stepped together through the project's
one implementation of the game (:class:`~effcomm.envs.game.GuideScoutGame`, via
:class:`~effcomm.envs.vec_env.GuideScoutVecEnv`, whose episode streams, per-episode channel noise and
in-place restarts it reuses). Each game step ``t`` of the MA-POMDP (paper Sec. III) is two vector steps,
like the turns of the PettingZoo AEC face (:mod:`effcomm.envs.aec`):

* **guide turn** — every sub-env shows the guide's o₁ = (p⁽ᵗ⁻¹⁾, g); the action ``(Re m, Im m)`` in
  ``[-1, 1]²`` goes to :meth:`~effcomm.envs.game.GuideScoutGame.transmit`, which projects m onto the unit
  disk and applies the channel m̂ = P(m) + z with the noise the environment owns. Reward 0.
* **scout turn** — every sub-env shows the scout's o₂ = (m̂⁽ᵗ⁾, p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾) and *nothing else*: the
  treasure columns are zero. The action ``a`` in ``[-1, 1]²`` is the move ``k·a``
  (:meth:`~effcomm.envs.game.GuideScoutGame.move`); the reward is the game's shaping reward of Eqs. (9)–(11)
  for this game step, the return both roles maximise. Episodes end here (arrival or ``steps_max`` steps)
  and restart in place with the guide's turn of the next episode (SB3 auto-reset:
  ``terminal_observation``, the Monitor-style ``episode`` entry, ``is_success``, and ``truncated`` for a
  time-out).

A time-out is terminal, not SB3's ``TimeLimit.truncated``: the game ends at ``steps_max`` (the failure
P_fail counts), there is nothing after it to bootstrap, and the critic's LSTM can count the steps taken.
Bootstrapping it with a time-unaware value would make the value targets those of an endless episode.

All sub-envs are always on the same turn (every episode starts with the guide), so one vector step is the
same role everywhere. Every observation is one ``Box`` row of :data:`OBS_DIM` numbers in world units:

=========  ==============================================  ==========================
columns    content                                         guide turn / scout turn
=========  ==============================================  ==========================
0, 1       role flags (is_guide, is_scout)                 (1, 0) / (0, 1)
2 … 5      o₁ = (p_x, p_y, g_x, g_y)                       set / **zero**
6 … 10     o₂ = (Re m̂, Im m̂, p_x, p_y, ξ)                  zero / set
11         t / steps_max, game steps taken (critic only)   set / set
=========  ==============================================  ==========================

Column 11 is read by the centralized critic only, never by the actors (:mod:`agents.recurrentppo.policies`):
with time-outs terminal (below) the value depends on the steps left.

:func:`guide_turn_obs` and :func:`scout_turn_obs` build these rows, here and in the checkpoint loader
(:mod:`agents.recurrentppo.loading`), so a trained policy sees the same numbers in ``effcomm eval`` as in
training. The policy (:mod:`agents.recurrentppo.policies`) keeps a separate memory per role, so the
scout's actions depend on the scout's own observations only (see ``docs/recurrentppo.md``).

A sample (SB3 ``timestep``) is one turn of one sub-env: a game step is two timesteps.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.vec_env import GuideScoutVecEnv

GUIDE = 0
SCOUT = 1
#: Columns of a turn observation (module docstring).
ROLE_COLUMNS = slice(0, 2)
GUIDE_COLUMNS = slice(2, 6)
SCOUT_COLUMNS = slice(6, 11)
TIME_COLUMN = 11
OBS_DIM = 12


def turn_observation_space(config: GuideScoutConfig) -> spaces.Box:
    """The ``Box`` of a turn observation for ``config``'s world (positions in world units).

    :param config: the game.
    """
    h, w, inf = float(config.height), float(config.width), np.inf
    low = np.array([0, 0, 0, 0, 0, 0, -inf, -inf, 0, 0, 0, 0], dtype=np.float32)
    high = np.array([1, 1, h, w, h, w, inf, inf, h, w, 1, 1], dtype=np.float32)
    return spaces.Box(low=low, high=high, dtype=np.float32)


def guide_turn_obs(
    px: np.ndarray, py: np.ndarray, gx: np.ndarray, gy: np.ndarray, t: np.ndarray | None = None
) -> np.ndarray:
    """Rows ``(n, OBS_DIM)`` of the guide's turn: flags (1, 0), o₁ = (p, g), the scout's columns zero.

    :param px: scout x ``(n,)``. :param py: scout y. :param gx: treasure x. :param gy: treasure y.
    :param t: the critic's column, t / steps_max (None: 0; the actors do not read it).
    """
    obs = np.zeros((px.shape[0], OBS_DIM), dtype=np.float32)
    obs[:, 0] = 1.0
    obs[:, GUIDE_COLUMNS] = np.stack([px, py, gx, gy], axis=1)
    if t is not None:
        obs[:, TIME_COLUMN] = t
    return obs


def scout_turn_obs(
    mhat: np.ndarray, px: np.ndarray, py: np.ndarray, xi: np.ndarray, t: np.ndarray | None = None
) -> np.ndarray:
    """Rows ``(n, OBS_DIM)`` of the scout's turn: flags (0, 1), o₂ = (m̂, p, ξ), the guide's columns zero
    (no argument can carry g).

    :param mhat: received symbols ``(n,)`` complex. :param px: scout x. :param py: scout y.
    :param xi: context bits ``(n,)``. :param t: the critic's column (see :func:`guide_turn_obs`).
    """
    obs = np.zeros((px.shape[0], OBS_DIM), dtype=np.float32)
    obs[:, 1] = 1.0
    obs[:, SCOUT_COLUMNS] = np.stack([mhat.real, mhat.imag, px, py, np.asarray(xi, dtype=np.float64)], axis=1)
    if t is not None:
        obs[:, TIME_COLUMN] = t
    return obs


class TurnTakingVecEnv(GuideScoutVecEnv):
    """``n_envs`` guide–scout games whose guide and scout act in turn (see the module docstring).

    :param config: world/channel parameters (or ``None`` for the paper's defaults).
    :param n_envs: number of parallel games.
    :param seed: seed of the episode stream (changed by :meth:`seed`, applied at the next reset).
    :param stream_offset: added to every seed to pick the stream (training uses its own stream).
    """

    def __init__(
        self, config: GuideScoutConfig | None = None, n_envs: int = 32, seed: int = 0, stream_offset: int = 0
    ) -> None:
        super().__init__(config, n_envs=n_envs, seed=seed, stream_offset=stream_offset)
        self.observation_space = turn_observation_space(self.config)
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=np.float32)
        #: Whose turn the next :meth:`step` is: :data:`GUIDE` or :data:`SCOUT`.
        self.turn = GUIDE

    def _turn_obs(self) -> np.ndarray:
        game = self.game
        t = game.steps / self.config.steps_max
        if self.turn == GUIDE:
            return guide_turn_obs(game.px, game.py, game.gx, game.gy, t)
        return scout_turn_obs(game.mhat, game.px, game.py, game.xi, t)

    def reset(self) -> VecEnvObs:
        """Start ``n_envs`` episodes (the stream as :class:`GuideScoutVecEnv` says); the guide's turn."""
        super().reset()
        self.turn = GUIDE
        return self._turn_obs()

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None, "step_async() first"
        n = self.num_envs
        action = np.asarray(self._actions, dtype=np.float64).reshape(n, 2)
        self._actions = None
        if np.isnan(action).any():
            raise ValueError("action contains NaN")
        action = np.clip(action, -1.0, 1.0)
        game = self.game
        if self.turn == GUIDE:
            game.transmit(action[:, 0] + 1j * action[:, 1])
            self.turn = SCOUT
            infos: list[dict[str, Any]] = [{} for _ in range(n)]
            return self._turn_obs(), np.zeros(n, dtype=np.float32), np.zeros(n, dtype=bool), infos
        k = self.config.k
        result = game.move((k * action[:, 0], k * action[:, 1]))
        assert result.reward is not None
        reward = result.reward
        self.ep_return += reward
        done = result.done
        self.turn = GUIDE
        infos = [{"is_success": bool(result.terminated[i])} for i in range(n)]
        if done.any():
            last = self._turn_obs()  # the guide's view of the finished games (for time-out bootstrapping)
            idx = np.flatnonzero(done)
            now = time.time()
            for i in idx:
                infos[i]["terminal_observation"] = last[i].copy()
                infos[i]["truncated"] = bool(result.truncated[i])  # terminal (module docstring)
                infos[i]["episode"] = {
                    "r": float(self.ep_return[i]),
                    "l": int(game.steps[i]),
                    "t": round(now - self.ep_start[i], 6),
                }
            self._reset_envs(idx)
        return self._turn_obs(), reward.astype(np.float32), done, infos
