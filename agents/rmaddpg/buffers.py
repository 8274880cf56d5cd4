"""Replay buffer storing the recurrent memories (b₁, b₂, h) with every transition (paper Sec. IV-B).

Each transition is the paper's tuple ``(o⁽ᵗ⁾, o⁽ᵗ⁺¹⁾, a⁽ᵗ⁾, b⁽ᵗ⁾, b⁽ᵗ⁺¹⁾, r⁽ᵗ⁾, h⁽ᵗ⁾, h⁽ᵗ⁺¹⁾)`` for both
agents; the observation carries the channel noise ε of its step (so m̂ can be recomputed for any message)
and the joint action holds what the environment actually applied (the noisy, projected message and the
noisy, clipped step). The memories are those computed when the transition was collected (the stored,
possibly stale, hidden states of R-MADDPG).

:meth:`RecurrentReplayBuffer.sample` draws single transitions (the paper).
:meth:`RecurrentReplayBuffer.sample_sequences` draws windows of consecutive steps of one env (R2D2-style
sequence replay, an option beyond the paper): the memories stored at a window's first step start the
unroll, ``starts`` marks the steps where a new episode began inside the window (the unroll resets its
memories there), and the learner replays the window through time (:mod:`agents.rmaddpg.sequences`).

An SNR-conditioned policy's observation space has ``snr_db`` too: the buffer then stores it (and the next
step's) in two more columns; a space without it gives the same rows as before. The channel's realisation is
stored as the observation has it, widths from the space: the noise z (``noise``), or a binary channel's
mask (``flips`` / ``erasures``, ``bits`` columns) in the same place, and on a fading channel the gain
``h`` (and the next step's) in two more columns after everything else; an AWGN space gives the same rows
as before.

All fields of a transition live in one row of a single float32 array, so sampling a mini-batch is one
gather; the samples are returned as views (no copies) into the gathered block.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer
from stable_baselines3.common.vec_env import VecNormalize


def split_memories(stored: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The stored memories ``(B, 2 + C, G)`` as b₁ ``(B, G)``, b₂ ``(B, G)`` and the critics' h ``(B, C·G)``
    (views, no copies). :param stored: a sample's ``hidden`` or ``next_hidden`` (one step of a window)."""
    return stored[:, 0], stored[:, 1], stored[:, 2:].flatten(1)


class RecurrentReplaySamples(NamedTuple):
    """A mini-batch; every field is a float32 tensor with the batch as first axis."""

    guide_obs: torch.Tensor  # o₁⁽ᵗ⁾ = (p, g), (B, 4)
    scout_obs: torch.Tensor  # (p, ξ), (B, 3)
    noise: torch.Tensor  # the realisation entry at t: z (B, 2), or a binary channel's mask (B, bits)
    actions: torch.Tensor  # (m, a/k), (B, 4)
    rewards: torch.Tensor  # (B,)
    dones: torch.Tensor  # (B,) 1 if terminal (not a time-out, when handled)
    next_guide_obs: torch.Tensor
    next_scout_obs: torch.Tensor
    next_noise: torch.Tensor
    hidden: torch.Tensor  # (B, 2 + n_critics, gru) = (b₁, b₂, h…) at t
    next_hidden: torch.Tensor  # (B, 2 + n_critics, gru) at t+1
    snr_db: torch.Tensor | None = None  # (B, 1) the episode's SNR (SNR-conditioned spaces only)
    next_snr_db: torch.Tensor | None = None
    h: torch.Tensor | None = None  # (B, 2) the fading gain (fading channels only)
    next_h: torch.Tensor | None = None
    # Windows (:meth:`RecurrentReplayBuffer.sample_sequences`): every field is (T, B, ·), and
    starts: torch.Tensor | None = None  # (T, B) 1 where a new episode begins at step t > 0 of the window
    key: str = "noise"  # the observation's name of ``noise``: "noise", "flips" or "erasures"

    @property
    def obs(self) -> dict[str, torch.Tensor]:
        """The observations at t as the policy reads them (``guide``, ``scout``, the realisation entry[,
        ``h``][, ``snr_db``])."""
        out = {"guide": self.guide_obs, "scout": self.scout_obs, self.key: self.noise}
        if self.h is not None:
            out["h"] = self.h
        if self.snr_db is not None:
            out["snr_db"] = self.snr_db
        return out

    @property
    def next_obs(self) -> dict[str, torch.Tensor]:
        """The observations at t+1, like :attr:`obs`."""
        out = {"guide": self.next_guide_obs, "scout": self.next_scout_obs, self.key: self.next_noise}
        if self.next_h is not None:
            out["h"] = self.next_h
        if self.next_snr_db is not None:
            out["snr_db"] = self.next_snr_db
        return out


class RecurrentReplayBuffer(BaseBuffer):
    """Uniform replay over transitions with their stored memories.

    :param buffer_size: maximum number of transitions (over all envs).
    :param observation_space: the env's Dict space (``guide``, ``scout``, ``noise``, and ``snr_db`` when
        the policy is SNR-conditioned).
    :param action_space: the joint action space ``Box(-1, 1, (4,))``.
    :param device: torch device of the samples.
    :param n_envs: number of parallel envs.
    :param optimize_memory_usage: not supported (must be False).
    :param handle_timeout_termination: treat truncation as non-terminal (bootstrap through time-outs).
    :param hidden_size: width of each memory (Table I: 64).
    :param n_critics: critics whose memories are stored beside b₁ and b₂ (1: the paper; 2: twin critics).
    :param realisation_key: the observation's realisation entry (the channel's ``realisation_key``, which
        :class:`~agents.rmaddpg.RMADDPG` passes from its policy's channel); None: the space's one entry
        that is not an agent's, the gain or the SNR.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        device: torch.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        hidden_size: int = 64,
        n_critics: int = 1,
        realisation_key: str | None = None,
    ) -> None:
        super().__init__(buffer_size, observation_space, action_space, device, n_envs=n_envs)
        if optimize_memory_usage:
            raise ValueError("RecurrentReplayBuffer does not support optimize_memory_usage")
        self.buffer_size = max(buffer_size // n_envs, 1)
        self.handle_timeout_termination = handle_timeout_termination
        self.hidden_size = hidden_size
        self.n_memories = 2 + int(n_critics)
        self.optimize_memory_usage = False
        keys = observation_space.spaces
        #: The observation's realisation entry (the channel's ``realisation_key``: ``noise``, or a binary
        #: channel's ``flips`` / ``erasures``).
        self.key = realisation_key or next(
            (k for k in keys if k not in ("guide", "scout", "h", "snr_db")), "noise"
        )
        if self.key not in keys:
            raise ValueError(f"the observation space has no {self.key!r} entry (the channel's realisation)")
        obs_dims = {key: int(observation_space[key].shape[0]) for key in ("guide", "scout", self.key)}  # type: ignore[index]
        obs_dims["noise"] = obs_dims[self.key]
        action_dim = int(action_space.shape[0])
        self.dims = {
            "guide_obs": obs_dims["guide"],
            "scout_obs": obs_dims["scout"],
            "noise": obs_dims["noise"],
            "actions": action_dim,
            "rewards": 1,
            "dones": 1,
            "ends": 1,  # the episode ended here (terminated or truncated): a window resets after it
            "next_guide_obs": obs_dims["guide"],
            "next_scout_obs": obs_dims["scout"],
            "next_noise": obs_dims["noise"],
            "hidden": self.n_memories * hidden_size,
            "next_hidden": self.n_memories * hidden_size,
        }
        self.observe_snr = "snr_db" in observation_space.spaces
        if self.observe_snr:
            snr_dim = int(observation_space["snr_db"].shape[0])  # type: ignore[index]
            self.dims.update(snr_db=snr_dim, next_snr_db=snr_dim)
        self.fading = "h" in keys
        if self.fading:
            self.dims.update(h=2, next_h=2)
        self.slices: dict[str, slice] = {}
        start = 0
        for name, dim in self.dims.items():
            self.slices[name] = slice(start, start + dim)
            start += dim
        self.row_size = start
        self.data = np.zeros((self.buffer_size, n_envs, self.row_size), dtype=np.float32)

    def add(
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        hidden: np.ndarray,
        next_hidden: np.ndarray,
    ) -> None:
        """Store one vector step.

        :param obs: observations at t (dict of ``(n_envs, ·)``).
        :param next_obs: observations at t+1 (the terminal observation where an episode ended).
        :param action: joint actions applied ``(n_envs, 4)``.
        :param reward: ``(n_envs,)``.
        :param done: ``(n_envs,)`` episode ended (terminated or truncated).
        :param infos: per-env infos (``TimeLimit.truncated`` marks time-outs).
        :param hidden: ``(n_envs, 2 + n_critics, gru)`` memories (b₁, b₂, h…) at t (or flattened).
        :param next_hidden: the memories at t+1, the same way.
        """
        row = self.data[self.pos]
        s = self.slices
        row[:, s["guide_obs"]] = obs["guide"]
        row[:, s["scout_obs"]] = obs["scout"]
        row[:, s["noise"]] = obs[self.key]
        row[:, s["actions"]] = action
        row[:, s["rewards"]] = np.asarray(reward).reshape(-1, 1)
        done = np.asarray(done, dtype=np.float32)
        row[:, s["ends"]] = done.reshape(-1, 1)
        if self.handle_timeout_termination:
            timeout = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=np.float32)
            done = done * (1.0 - timeout)
        row[:, s["dones"]] = done.reshape(-1, 1)
        row[:, s["next_guide_obs"]] = next_obs["guide"]
        row[:, s["next_scout_obs"]] = next_obs["scout"]
        row[:, s["next_noise"]] = next_obs[self.key]
        row[:, s["hidden"]] = np.asarray(hidden).reshape(self.n_envs, -1)
        row[:, s["next_hidden"]] = np.asarray(next_hidden).reshape(self.n_envs, -1)
        if self.observe_snr:
            row[:, s["snr_db"]] = obs["snr_db"]
            row[:, s["next_snr_db"]] = next_obs["snr_db"]
        if self.fading:
            row[:, s["h"]] = obs["h"]
            row[:, s["next_h"]] = next_obs["h"]
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> RecurrentReplaySamples:
        """Uniformly sample ``batch_size`` transitions (with replacement; numpy's global RNG, seeded by SB3).

        :param batch_size: mini-batch size.
        :param env: unused (no VecNormalize support).
        """
        upper = self.buffer_size if self.full else self.pos
        # SB3 convention: the global numpy RNG, seeded by ``set_random_seed``.
        flat = np.random.randint(0, upper * self.n_envs, size=batch_size)  # noqa: NPY002
        return self._get_samples(flat)

    def sample_sequences(self, n_windows: int, length: int) -> RecurrentReplaySamples:
        """Uniformly sample ``n_windows`` windows of ``length`` consecutive steps of one env each.

        A window never crosses the write position (the seam between the newest and the oldest steps);
        it may span episodes (``starts`` marks where a new one begins). numpy's global RNG, as
        :meth:`sample`.

        :param n_windows: B, windows per mini-batch. :param length: T, steps per window.
        :return: fields ``(T, B, ·)`` (``rewards``, ``dones``, ``starts``: ``(T, B)``); ``hidden`` holds
            the memories stored at each step, of which the learner uses the first.
        :raises ValueError: fewer than ``length`` steps stored per env.
        """
        stored = self.buffer_size if self.full else self.pos
        if stored < length:
            raise ValueError(f"the buffer holds {stored} steps per env, fewer than a window ({length})")
        first = np.random.randint(0, stored - length + 1, size=n_windows)  # noqa: NPY002
        env = np.random.randint(0, self.n_envs, size=n_windows)  # noqa: NPY002
        oldest = self.pos if self.full else 0  # logical step 0: the oldest one stored
        steps = (oldest + first[None, :] + np.arange(length)[:, None]) % self.buffer_size  # (T, B)
        samples = self._get_samples((steps * self.n_envs + env[None, :]).reshape(-1))
        fields: dict[str, Any] = {
            name: value.reshape(length, n_windows, *value.shape[1:])
            if isinstance(value, torch.Tensor)
            else value
            for name, value in samples._asdict().items()
        }
        ends = torch.from_numpy(self.data[steps, env[None, :], self.slices["ends"].start]).to(self.device)
        fields["starts"] = torch.cat((torch.zeros_like(ends[:1]), ends[:-1]), dim=0)
        return RecurrentReplaySamples(**fields)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> RecurrentReplaySamples:  # type: ignore[override]
        block = torch.from_numpy(self.data.reshape(-1, self.row_size)[batch_inds]).to(self.device)
        fields: dict[str, Any] = {}
        for name, sl in self.slices.items():
            if name == "ends":
                continue
            value = block[:, sl]
            if name in ("rewards", "dones"):
                value = value[:, 0]
            elif name in ("hidden", "next_hidden"):
                value = value.reshape(-1, self.n_memories, self.hidden_size)
            fields[name] = value
        return RecurrentReplaySamples(**fields, key=self.key)
