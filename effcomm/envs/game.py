"""The guide–scout game, vectorized over episodes, with a decentralized stepping API.

One step ``t`` of the MA-POMDP (paper Sec. III) is three calls, in this order::

    obs1 = game.guide_observation()          # o₁ = (p⁽ᵗ⁻¹⁾, g): the guide sees everything
    mhat = game.transmit(m)                  # the environment applies the channel: m̂ = P(m) + z
    obs2 = game.scout_observation()          # o₂ = (m̂⁽ᵗ⁾, p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾): never g
    result = game.move(a)                    # p⁽ᵗ⁾ = clip(p⁽ᵗ⁻¹⁾ + clip(a, -k, k), world)

The game owns the noise realisation (drawn per episode from :mod:`effcomm.envs.streams`) and
enforces the power constraint by projecting every message onto the unit disk. Termination is checked
after each move (``‖g − p⁽ᵗ⁾‖∞ ≤ 0.5``), truncation at ``t = steps_max``. Finished episodes are dropped
from the working arrays by :meth:`GuideScoutGame.drop_finished`, so they stop costing work; their
outcomes stay in :attr:`GuideScoutGame.outcomes`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from effcomm.channel import AWGNChannel, project_unit_disk
from effcomm.envs.config import GuideScoutConfig
from effcomm.envs.streams import draw_episodes


@dataclass
class GuideObservation:
    """o₁ for the episodes still running: scout position ``p`` ``(n, 2)`` and treasure ``g`` ``(n, 2)``."""

    p: np.ndarray
    g: np.ndarray


@dataclass
class ScoutObservation:
    """o₂ for the episodes still running: received symbol ``mhat`` ``(n,)`` complex, own position ``p``
    ``(n, 2)`` and context bit ``xi`` ``(n,)`` bool. There is deliberately no treasure field."""

    mhat: np.ndarray
    p: np.ndarray
    xi: np.ndarray


@dataclass
class StepResult:
    """Per running episode (before dropping): reward (Eqs. 9–11, or None if not computed),
    terminated (arrived) and truncated (``t = steps_max`` without arriving)."""

    reward: np.ndarray | None
    terminated: np.ndarray
    truncated: np.ndarray

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


@dataclass
class EpisodeOutcomes:
    """Per-episode outcomes: steps taken, arrival, Σ|m|² and max |m|² over the episode."""

    steps: np.ndarray
    arrived: np.ndarray
    power_sum: np.ndarray
    power_max: np.ndarray

    @classmethod
    def empty(cls, n: int) -> EpisodeOutcomes:
        return cls(
            steps=np.zeros(n, dtype=np.int64),
            arrived=np.zeros(n, dtype=bool),
            power_sum=np.zeros(n),
            power_max=np.zeros(n),
        )


def context_bit(g: np.ndarray, p: np.ndarray, k: float) -> np.ndarray:
    """ξ = 1{‖g − p‖∞ ≤ k/2} (paper Sec. III).

    :param g: treasure positions ``(n, 2)``.
    :param p: scout positions ``(n, 2)``.
    :param k: maximum step size.
    """
    return np.max(np.abs(g - p), axis=-1) <= k / 2.0


def shaping_reward(u: np.ndarray, steps_max: int, arrived: np.ndarray) -> np.ndarray:
    """Eqs. (9)–(11): ``r = 10·1{arrived} − (10/steps_max)·log(‖u‖₁ + 1)``.

    ``arrived`` is ``‖g − p⁽ᵗ⁾‖∞ ≤ 0.5`` (Eq. 10); ``u`` is the displacement used by Eq. (11), measured
    after or before the move as :attr:`GuideScoutConfig.reward_distance` says.

    :param u: treasure minus scout position ``(n, 2)``.
    :param steps_max: episode length limit.
    :param arrived: termination flags ``(n,)``.
    """
    r_dist = -(10.0 / steps_max) * np.log(np.sum(np.abs(u), axis=-1) + 1.0)
    return np.where(arrived, 10.0, 0.0) + r_dist


class GuideScoutGame:
    """A batch of guide–scout episodes stepped together (decentralized API).

    :param config: world/channel parameters.
    :param g: integer treasure positions ``(n, 2)``.
    :param eps: standard normals for the channel noise, ``(steps, n, 2)`` with ``steps >= steps_max``.
    :param compute_reward: compute Eqs. (9)–(11) in :meth:`move` (evaluations switch it off).
    """

    def __init__(
        self, config: GuideScoutConfig, g: np.ndarray, eps: np.ndarray, compute_reward: bool = True
    ) -> None:
        g = np.asarray(g)
        if g.ndim != 2 or g.shape[1] != 2:
            raise ValueError(f"g must have shape (n, 2), got {g.shape}")
        if eps.shape[0] < config.steps_max or eps.shape[1:] != (g.shape[0], 2):
            raise ValueError(f"eps must have shape (>= {config.steps_max}, {g.shape[0]}, 2), got {eps.shape}")
        self.config = config
        self.channel = AWGNChannel(config.snr_db)
        self.compute_reward = compute_reward
        n = g.shape[0]
        self._eps = eps
        self.outcomes = EpisodeOutcomes.empty(n)
        self.t = 0
        self._world = np.array([config.height, config.width], dtype=np.float64)
        # Working arrays for the running episodes only.
        self.ids = np.arange(n)
        self.g = g.astype(np.float64)
        self.p = np.tile(np.asarray(config.start, dtype=np.float64), (n, 1))
        self.xi = self._context()
        self.mhat = np.zeros(n, dtype=np.complex128)
        self._power_sum = np.zeros(n)
        self._power_max = np.zeros(n)
        self._phase = 0  # 0: guide's turn, 1: scout's turn

    @classmethod
    def from_seed(
        cls, config: GuideScoutConfig, seed: int, start: int, stop: int, compute_reward: bool = True
    ) -> GuideScoutGame:
        """Episodes ``start … stop-1`` of ``seed`` (the same episodes every face of the env uses).

        :param config: parameters.
        :param seed: run seed.
        :param start: first episode index.
        :param stop: one past the last episode index.
        :param compute_reward: see the class docstring.
        """
        g, eps = draw_episodes(seed, start, stop, config.height, config.width, config.steps_max)
        return cls(config, g, eps, compute_reward=compute_reward)

    @property
    def n_running(self) -> int:
        return int(self.ids.shape[0])

    def _context(self) -> np.ndarray:
        if not self.config.context:
            return np.zeros(self.g.shape[0], dtype=bool)
        return context_bit(self.g, self.p, self.config.k)

    def guide_observation(self) -> GuideObservation:
        """o₁⁽ᵗ⁾ = (p⁽ᵗ⁻¹⁾, g) for the running episodes."""
        return GuideObservation(p=self.p, g=self.g)

    def transmit(self, m: np.ndarray) -> np.ndarray:
        """Apply the channel to the guide's messages and return m̂ (complex, one per running episode).

        Messages outside the unit disk are projected onto it (|m|² ≤ 1 always holds).

        :param m: complex messages ``(n_running,)``.
        """
        if self._phase != 0:
            raise RuntimeError("transmit() called twice without move()")
        m = np.asarray(m)
        if m.shape != (self.n_running,):
            raise ValueError(f"message must have shape ({self.n_running},), got {m.shape}")
        if np.isnan(m).any():
            raise ValueError("message contains NaN")
        m = project_unit_disk(m)
        power = m.real * m.real + m.imag * m.imag
        self._power_sum += power
        np.maximum(self._power_max, power, out=self._power_max)
        eps = self._eps[self.t][self.ids]
        self.mhat = m + self.channel.noise_std_per_axis * (eps[:, 0] + 1j * eps[:, 1])
        self._phase = 1
        return self.mhat

    def scout_observation(self) -> ScoutObservation:
        """o₂⁽ᵗ⁾ = (m̂⁽ᵗ⁾, p⁽ᵗ⁻¹⁾, ξ⁽ᵗ⁻¹⁾) for the running episodes; call after :meth:`transmit`."""
        if self._phase != 1:
            raise RuntimeError("scout_observation() needs transmit() first")
        return ScoutObservation(mhat=self.mhat, p=self.p, xi=self.xi)

    def move(self, a: np.ndarray) -> StepResult:
        """Apply the scout's actions, clipped to ``[-k, k]²``; the position is clipped to the world.

        :param a: actions ``(n_running, 2)``.
        """
        if self._phase != 1:
            raise RuntimeError("move() needs transmit() first")
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (self.n_running, 2):
            raise ValueError(f"action must have shape ({self.n_running}, 2), got {a.shape}")
        if np.isnan(a).any():
            raise ValueError("action contains NaN")
        k = self.config.k
        p_before = self.p
        p = p_before + np.clip(a, -k, k)
        np.clip(p, 0.0, self._world, out=p)
        self.p = p
        self.t += 1
        self._phase = 0
        u = self.g - p
        dist_inf = np.max(np.abs(u), axis=1)
        terminated = dist_inf <= 0.5
        truncated = ~terminated if self.t >= self.config.steps_max else np.zeros_like(terminated)
        reward = None
        if self.compute_reward:
            u_r = u if self.config.reward_distance == "after" else self.g - p_before
            reward = shaping_reward(u_r, self.config.steps_max, terminated)
        self.xi = (dist_inf <= k / 2.0) if self.config.context else np.zeros_like(terminated)
        self._last_done = terminated | truncated
        self._last_terminated = terminated
        return StepResult(reward=reward, terminated=terminated, truncated=truncated)

    def drop_finished(self) -> np.ndarray | None:
        """Record the outcomes of episodes that ended in the last :meth:`move` and drop them.

        Returns the boolean ``keep`` mask over the previous running set (so a policy can drop the same
        rows of its own state), or ``None`` if nothing ended.
        """
        done = self._last_done
        if not done.any():
            return None
        ended = self.ids[done]
        out = self.outcomes
        out.steps[ended] = self.t
        out.arrived[ended] = self._last_terminated[done]
        out.power_sum[ended] = self._power_sum[done]
        out.power_max[ended] = self._power_max[done]
        keep = ~done
        self.ids = self.ids[keep]
        self.g = self.g[keep]
        self.p = self.p[keep]
        self.xi = self.xi[keep]
        self.mhat = self.mhat[keep]
        self._power_sum = self._power_sum[keep]
        self._power_max = self._power_max[keep]
        return keep
